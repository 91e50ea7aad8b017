"""Benchmark: exploitability of a strategy pair, ours (vectorised game graph + backward induction)
against a plain dictionary-based version written like the study's notebooks (one state and one
action pair at a time, Python scalars).  Both run in this one process; the script checks that they
agree and prints the times and the ratio.

    .venv/bin/python scripts/bench_equilibria.py [--n 6] [--horizon 200] [--repeat 3] [--json [PATH]]

``--json`` writes the rows (``equilibria.*``, see scripts/benchjson.py); ``--quick`` is ``--repeat 1``.
"""
from __future__ import annotations

import argparse
import time

import numpy as np

from narrow_road.agents.rule_based import RulePolicy
from narrow_road.equilibria import exploitability
from narrow_road.equilibria import game as game_mod
from narrow_road.grid.rules import AGENT, HUMAN, GridConfig, collides
from narrow_road.policy import Observation

import benchjson


# ---- the plain way --------------------------------------------------------------------------

def plain_step(cfg, s, aa, ha):
    """One move of the web game on a state tuple; returns (next state or None, r_agent, r_human)."""
    a, h, ap, hp, home = s
    if home:
        aa = 1
    a2, h2 = int(cfg.move[AGENT, a, aa]), int(cfg.move[HUMAN, h, ha])
    ra = 0.0 if home else cfg.step
    rh = cfg.step
    if bool(collides(cfg, a, h, a2, h2)):
        return None, ra + cfg.collision, rh + cfg.collision
    home2 = home
    if not home and a2 == cfg.goal[AGENT]:
        ra += cfg.arrival
        home2 = True
    if h2 == cfg.goal[HUMAN]:
        rh += cfg.arrival
        if not home2:
            ra += cfg.step * int(cfg.remaining[AGENT, a2]) + cfg.arrival
        return None, ra, rh
    return (a2, h2, a, h, home2), ra, rh


def plain_action(cfg, policy, side, s):
    a, h, ap, hp, _ = s
    if side == AGENT:
        o = Observation(cfg, AGENT, np.array([a]), np.array([h]), np.array([ap]), np.array([hp]),
                        np.zeros(1, int), np.ones(1, bool))
    else:
        o = Observation(cfg, HUMAN, np.array([h]), np.array([a]), np.array([hp]), np.array([ap]),
                        np.zeros(1, int), np.ones(1, bool))
    return int(policy.act(o, None)[0])


def plain_exploitability(cfg, agent, human, horizon):
    start = (cfg.start[0], cfg.start[1], -1, -1, False)
    states, frontier = {start}, [start]
    while frontier:
        nxt = []
        for s in frontier:
            for aa in range(4):
                if not (s[4] or cfg.legal[AGENT, s[0], aa]):
                    continue
                for ha in range(4):
                    if not cfg.legal[HUMAN, s[1], ha]:
                        continue
                    t, _, _ = plain_step(cfg, s, aa, ha)
                    if t is not None and t not in states:
                        states.add(t)
                        nxt.append(t)
        frontier = nxt
    pol = {s: (plain_action(cfg, agent, AGENT, s), plain_action(cfg, human, HUMAN, s)) for s in states}
    out = {}
    for side in (AGENT, HUMAN):
        V = {s: 0.0 for s in states}   # strategy values
        W = {s: 0.0 for s in states}   # best-response values
        for _ in range(horizon):
            V2, W2 = {}, {}
            for s in states:
                pa, ph = pol[s]
                t, ra, rh = plain_step(cfg, s, pa, ph)
                V2[s] = (ra if side == AGENT else rh) + (V[t] if t is not None else 0.0)
                best = -1e18
                for x in range(4):
                    if side == AGENT and not (s[4] or cfg.legal[AGENT, s[0], x]):
                        continue
                    if side == HUMAN and not cfg.legal[HUMAN, s[1], x]:
                        continue
                    t, ra, rh = plain_step(cfg, s, x, ph) if side == AGENT else plain_step(cfg, s, pa, x)
                    v = (ra if side == AGENT else rh) + (W[t] if t is not None else 0.0)
                    best = max(best, v)
                W2[s] = best
            V, W = V2, W2
        out[side] = (V[start], W[start])
    return out


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=6)
    ap.add_argument("--horizon", type=int, default=200)
    ap.add_argument("--repeat", type=int, default=3)
    benchjson.add_arguments(ap)      # --quick: one timed run per side (--repeat 1)
    args = ap.parse_args()
    if args.quick:
        args.repeat = 1
    cfg = GridConfig(n=args.n)
    pairs = [("aggressive", "careful"), ("careful", "aggressive"), ("semi-aggressive", "semi-careful")]
    print(f"n={args.n}, horizon={args.horizon}; time per pair (best of {args.repeat})")
    print(f"{'pair':32s} {'plain s':>9s} {'ours s':>9s} {'ratio':>8s}  agree")
    for a, h in pairs:
        A, H = RulePolicy(a), RulePolicy(h)
        t_plain = []
        for _ in range(1 if args.n > 6 else args.repeat):
            t0 = time.perf_counter()
            ref = plain_exploitability(cfg, A, H, args.horizon)
            t_plain.append(time.perf_counter() - t0)
        t_ours = []
        for _ in range(args.repeat):
            game_mod.game_graph.cache_clear()           # include building the graph
            t0 = time.perf_counter()
            e = exploitability(cfg, A, H, horizon=args.horizon)
            t_ours.append(time.perf_counter() - t0)
        agree = all(abs(ref[s][0] - r.value) < 1e-9 and abs(ref[s][1] - r.best_response) < 1e-9
                    for s, r in ((AGENT, e.agent), (HUMAN, e.human)))
        tp, to = min(t_plain), min(t_ours)
        print(f"{a + ' vs ' + h:32s} {tp:9.3f} {to:9.4f} {tp / to:7.1f}x  {agree}")
        benchjson.row(f"equilibria.exploitability.{a}-{h}", f"exploitability of {a} vs {h}, n={args.n}, "
                      f"horizon {args.horizon}", to * 1e3, "ms", peer=tp * 1e3, peer_name="plain dict version",
                      better="lower", agree=agree)


if __name__ == "__main__":
    benchjson.run(main)
