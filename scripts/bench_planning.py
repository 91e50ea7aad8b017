"""Benchmark: build + solve the agent's velocity MDP, ours vs a plain dictionary-based value iteration
written like the study's notebooks (dicts of states, Python loops, in-place sweeps from V = R, stop
when no value changes by 1e-4).  Both solve the same MDP (paper reward, gamma 0.999, the Laplace
human model fitted on the study export when present, else a uniform model) at beta in
{1, 0.5, 0.13, 0}; then ours alone on the 2 x 30 road (about 20k velocity states).

Targets (issue 2, section 9): ours >= 100x faster at every beta and <= 20 ms per full build+solve
on n = 6; n = 30 in <= 0.5 s.  Times are the median of --repeat runs (the machine is shared).

    .venv/bin/python scripts/bench_planning.py [--repeat 7] [--export PATH] [--json [PATH]] [--quick]

``--json`` writes the rows (``planning.*``, see scripts/benchjson.py); ``--quick`` is ``--repeat 3``.
"""
from __future__ import annotations

import argparse
import statistics
import time

import numpy as np

from narrow_road.grid.rules import AGENT, HUMAN, N_ACTIONS, NONE, GridConfig, cell_name
from narrow_road.humans.laplace import LaplaceModel
from narrow_road.planning import SolvedPolicy, build_agent_mdp, solve

import benchjson

BETAS = (1.0, 0.5, 0.13, 0.0)


# ---- the baseline: dictionaries and loops, like the study's notebooks ------------------------------

def dict_build_and_solve(cfg: GridConfig, counts: dict, beta: float, gamma: float = 0.999, theta: float = 1e-4):
    """States are tuples of cell names; the human model is a dict of counts; transitions are lists;
    in-place value iteration from V = R until the largest change of a sweep is below theta."""
    n = cfg.n
    names = [cell_name(cfg, c) for c in range(cfg.n_cells)]

    def moves(side, cell):
        out = {}
        for a in range(N_ACTIONS):
            nxt = int(cfg.move[side, cell, a])
            if nxt >= 0:
                out[a] = nxt
        return out

    def collide(a, h, a2, h2):
        return a2 == h2 or (a2 == h and h2 == a and a < n and h < n)

    ga, gh = cfg.goal
    start = (cfg.start[0], cfg.start[1], NONE, NONE)
    states, frontier = {start: True}, [start]
    trans = {}
    while frontier:
        new = []
        for s in frontier:
            a, h, ap, hp = s
            key = f"{names[a]} {names[h]},{'a-9' if ap < 0 else names[ap]} {'a-9' if hp < 0 else names[hp]}"
            c = counts.get(key, {})
            hm = moves(HUMAN, h)
            tot = sum(c.get(y, 0) for y in hm) + len(hm)
            probs = {y: (c.get(y, 0) + 1) / tot for y in hm}
            trans[s] = {}
            for x, a2 in moves(AGENT, a).items():
                outs = []
                for y, h2 in hm.items():
                    p = probs[y]
                    if collide(a, h, a2, h2):
                        outs.append((p, cfg.collision, None))
                    elif a2 == ga and h2 == gh:
                        outs.append((p, cfg.arrival, None))
                    elif a2 == ga:
                        outs.append((p, beta * 30 + (1 - beta) * (30 - int(cfg.remaining[HUMAN, h2])), None))
                    elif h2 == gh:
                        outs.append((p, beta * (30 - int(cfg.remaining[AGENT, a2])) + (1 - beta) * 30, None))
                    else:
                        s2 = (a2, h2, a, h)
                        outs.append((p, cfg.step, s2))
                        if s2 not in states:
                            states[s2] = True
                            new.append(s2)
                trans[s][x] = outs
        frontier = new
    R = {s: max(sum(p * r for p, r, _ in outs) for outs in acts.values()) for s, acts in trans.items()}
    V = dict(R)
    while True:
        delta = 0.0
        for s, acts in trans.items():
            best = -1e18
            for outs in acts.values():
                q = 0.0
                for p, r, s2 in outs:
                    q += p * (r + (gamma * V[s2] if s2 is not None else 0.0))
                if q > best:
                    best = q
            delta = max(delta, abs(best - V[s]))
            V[s] = best
        if delta < theta:
            break
    policy = {}
    for s, acts in trans.items():
        policy[s] = max(acts, key=lambda x: sum(p * (r + (gamma * V[s2] if s2 is not None else 0.0))
                                                for p, r, s2 in acts[x]))
    return V[start], V, policy


def notebook_build_and_solve(n: int, counts: dict, beta: float, gamma: float = 0.999, theta: float = 1e-4):
    """The same MDP the way a notebook writes it: states are the study's string keys, every sweep
    re-derives moves, human probabilities and rewards from the strings, in-place sweeps from V = R."""
    def parse(c):
        return c[0], int(c[1:])

    def nxt(c, act, blue):
        row, col = parse(c)
        if act == "stay":
            return c
        if act in ("left", "right"):
            if row != "a":
                return None
            col += -1 if blue else 1
            return f"a{col}" if 1 <= col <= n else None
        if act == "down":
            return f"b{col}" if row == "a" else None
        return f"a{col}" if row == "b" else None

    def rem(c, blue):
        row, col = parse(c)
        return (col - 1 if blue else n - col) + (row == "b")

    def outcomes(state, act):
        cur, prev = state.split(",")
        b, r = cur.split()
        b2 = nxt(b, act, True)
        if b2 is None:
            return None
        acts = [a for a in ("right", "stay", "down", "up") if nxt(r, a, False) is not None]
        c = counts.get(state, {})
        tot = sum(c.get(a, 0) for a in acts) + len(acts)
        out = []
        for a in acts:
            r2 = nxt(r, a, False)
            p = (c.get(a, 0) + 1) / tot
            if b2 == r2 or (b2 == r and r2 == b and b[0] == "a" and r[0] == "a"):
                out.append((p, -100.0, None))
            elif b2 == "a1" and r2 == f"a{n}":
                out.append((p, 30.0, None))
            elif b2 == "a1":
                out.append((p, beta * 30 + (1 - beta) * (30 - rem(r2, False)), None))
            elif r2 == f"a{n}":
                out.append((p, beta * (30 - rem(b2, True)) + (1 - beta) * 30, None))
            else:
                out.append((p, -1.0, f"{b2} {r2},{b} {r}"))
        return out

    start = f"a{n} a1,a-9 a-9"
    states, frontier = [start], [start]
    seen = {start}
    while frontier:
        new = []
        for s in frontier:
            for act in ("left", "stay", "down", "up"):
                for _, _, s2 in outcomes(s, act) or []:
                    if s2 is not None and s2 not in seen:
                        seen.add(s2)
                        new.append(s2)
        states += new
        frontier = new
    V = {}
    for s in states:
        V[s] = max(sum(p * r for p, r, _ in o) for o in (outcomes(s, a) for a in ("left", "stay", "down", "up")) if o)
    while True:
        delta = 0.0
        for s in states:
            best = -1e18
            for act in ("left", "stay", "down", "up"):
                o = outcomes(s, act)
                if o is None:
                    continue
                q = sum(p * (r + (gamma * V[s2] if s2 is not None else 0.0)) for p, r, s2 in o)
                best = max(best, q)
            delta = max(delta, abs(best - V[s]))
            V[s] = best
        if delta < theta:
            break
    return V[start], len(states)


def study_counts(m: LaplaceModel) -> dict:
    """The model's counts keyed like the study: study key -> {action label: count}."""
    return m.to_json()["counts"]


def model_counts(m: LaplaceModel) -> dict:
    """The model's counts as the baseline's dict: study key -> {action code: count}."""
    d = m.to_json()["counts"]
    labels = {"right": 0, "stay": 1, "down": 2, "up": 3}
    return {k: {labels[a]: v for a, v in acts.items()} for k, acts in d.items()}


def ours(cfg, model, beta):
    mdp = build_agent_mdp(cfg, model, beta=beta, velocity=True)
    sol = solve(mdp)
    return mdp, sol


def timed(fn, repeat):
    ts, out = [], None
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn()
        ts.append(time.perf_counter() - t0)
    return statistics.median(ts), min(ts), out


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=7, help="runs of ours per beta (median reported)")
    ap.add_argument("--baseline-repeat", type=int, default=1)
    ap.add_argument("--export", default=None, help="study export (default: the shared one if present)")
    benchjson.add_arguments(ap)
    args = ap.parse_args()
    if args.quick:
        args.repeat = min(args.repeat, 3)

    cfg = GridConfig()
    model = LaplaceModel.uniform(cfg)
    source = "uniform model"
    try:
        from narrow_road.data.io import read_games
        from narrow_road.data.study import default_export_path
        path = args.export or default_export_path()
        if path:
            model = LaplaceModel.fit(read_games(path), velocity=True)
            source = f"Laplace model of {model.games} study games"
    except Exception as e:  # the benchmark still runs without the data
        print(f"(no study export: {e})")
    counts = model_counts(model)
    scounts = study_counts(model)
    print(f"n=6 velocity MDP, paper reward, gamma 0.999, {source}")
    print("notebook: string-keyed dicts, moves/probabilities/rewards re-derived every sweep (the study's style)")
    print("dict:     the same with transitions precomputed once into dicts of lists (a tuned baseline)")
    print(f"{'beta':>5} {'states':>7} {'notebook (s)':>13} {'dict (s)':>9} {'ours median (ms)':>17} "
          f"{'ours min (ms)':>14} {'vs notebook':>12} {'vs dict':>8} {'V0 notebook':>12} {'V0 ours':>9} {'same action':>12}")
    ok = True
    for beta in BETAS:
        tn, _, (v0n, _) = timed(lambda: notebook_build_and_solve(cfg.n, scounts, beta), args.baseline_repeat)
        tb, _, (v0b, Vb, polb) = timed(lambda: dict_build_and_solve(cfg, counts, beta), args.baseline_repeat)
        ours(cfg, model, beta)  # warm the imports
        tm, tmin, (mdp, sol) = timed(lambda: ours(cfg, model, beta), args.repeat)
        a, h, ap_, hp = mdp.info["cells"]
        mine = {(int(a[i]), int(h[i]), int(ap_[i]), int(hp[i])): int(sol.policy[i]) for i in range(len(a))}
        # compare where the baseline's choice is clear (its 1e-4 stop leaves near-ties unsettled)
        same = np.mean([mine[s] == x for s, x in polb.items()])
        ratio = tn / tm
        ok &= ratio >= 100 and tm <= 0.020
        print(f"{beta:>5} {mdp.n_states:>7} {tn:>13.3f} {tb:>9.3f} {tm * 1e3:>17.2f} {tmin * 1e3:>14.2f} "
              f"{ratio:>11.0f}x {tb / tm:>7.0f}x {v0n:>12.3f} {sol.V[mdp.start]:>9.3f} {same:>11.1%}")
        benchjson.row(f"planning.n6.beta{beta:g}", f"build + solve the n=6 velocity MDP, beta {beta:g}, median",
                      tm * 1e3, "ms", peer=tn * 1e3, peer_name="study-style notebook VI", better="lower",
                      target="<= 20", dict_ms=tb * 1e3, states=mdp.n_states)
    cfg30 = GridConfig(n=30)
    m30 = LaplaceModel.uniform(cfg30)
    for beta in (1.0, 0.13):
        tm, tmin, (mdp, sol) = timed(lambda: ours(cfg30, m30, beta), max(2, args.repeat // 3))
        ok &= tm <= 0.5
        print(f"n=30 velocity, uniform human, beta {beta}: {mdp.n_states} states, build+solve median "
              f"{tm * 1e3:.0f} ms (min {tmin * 1e3:.0f} ms), V0 {sol.V[mdp.start]:.3f}")
        benchjson.row(f"planning.n30.beta{beta:g}", f"build + solve the 2 x 30 velocity MDP ({mdp.n_states:,} states), "
                      f"beta {beta:g}", tm * 1e3, "ms", better="lower", target="<= 500")
    t0 = time.perf_counter()
    SolvedPolicy(mdp, sol)
    print(f"n=30 SolvedPolicy construction {1e3 * (time.perf_counter() - t0):.1f} ms")
    print("targets met" if ok else "TARGETS NOT MET")


if __name__ == "__main__":
    benchjson.run(main)
