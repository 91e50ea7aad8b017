"""Benchmark of the evaluation engine: episodes per second, ours beside a plain per-episode Python loop.

(a) a table agent against a fitted tabular (Laplace, velocity) human model;
(b) a table agent against the ``mixed`` scripted population.

Ours: :func:`narrow_road.experiments.engine.run_episodes` on the record-less path (all episodes step
together in numpy, finished games dropped, Markov players tabulated).  Plain: one game at a time with
:class:`narrow_road.experiments.plain.PlainRules` (scalar Python rules); in (a) the table and the model
are Python dicts (state -> action, state -> cumulative probabilities, `random.Random` draws); in (b) the
population's players are called on a batch of one each move, two ways: through their numpy path (the
players as first written) and through their scalar batch-1 path (a pure-Python fast path with identical
results, added for GridRoad-v0; a strong plain baseline).
For (a) two plain loops are timed: "study-style" players (the study's string-keyed table; the Laplace formula
from the counts at each move, random.choices) and players precomputed into Python dicts (a stronger baseline).
Throughput is episodes per CPU-second of this process (the machine is shared, so wall time is not ours).

Targets (issue 3): (a) >= 500,000 episodes/s, (b) >= 100,000 episodes/s on one core, >= 50x plain in both.

Evaluation at scale (issue 10, section 3), each beside the old way in the same run:

(c) comparisons of two agents' 1e6-episode samples (three measures, the shape `evaluate` compares): the
    bootstrap on the distinct values (:func:`narrow_road.stats.compare_counts`, 2,000
    multinomial resamples) beside the old resampling bootstrap (:func:`bootstrap_diff_ci`, 2,000 x n draws,
    timed on 200 resamples and scaled - it is linear in the resamples);
(d) ``narrow-road evaluate``'s work for three agents x 1e6 episodes against ``mixed`` (the chunked engine and
    the comparisons; wall and CPU seconds, the same call the command makes);
(e) memory: the chunked engine (:mod:`narrow_road.experiments.streaming`) for ``--stream-episodes``
    (default 1e8) episodes beside 1e6, and the old unchunked engine at 1e7, each in a fresh process
    (peak RSS from ``getrusage``; table agent vs the Laplace model, the Markov-chain path).
(f) ``narrow-road evaluate``'s work for three agents (sarl, careful, aggressive) x 1e6 episodes against the
    default humans ``study``: this checkout beside the package as it was before the chain path played typed
    humans (git REF, default the parent of the commit that added tests/test_engine_chain.py, exported with
    ``git archive``), each in a fresh process, alternating, CPU and wall seconds; both must give the same
    numbers (the chain plays the general loop's games);
(g) the chunked engine, careful vs the default humans ``study`` (the chain's typed path), 1e6 and
    ``--stream-episodes`` episodes in fresh processes: rate, peak RSS and the RSS after every chunk.
(h) ``--against CHECKOUT``: only (b)'s ours, this checkout beside another one (e.g. ``git worktree add --detach
    ../old main``), both trees' packages loaded in this one process (each side's ``narrow_road.*`` modules swapped
    into ``sys.modules`` for its runs) and run after run, alternating with the order flipped every turn (10 x
    ``--runs`` runs a side, 2 x with ``--quick``), so a change of machine speed lands on both; CPU seconds of each
    10,000-episode run; it prints both sides, the per-run ratio's median and p10-p90, the total, the load, and
    checks that both sides gave the same mean agent scores (the same seeds).
    Measured 2026-12-17 (helper mixed5, 2 shared cores, three other helpers at work): this checkout's fused
    population step against a2c58c0, 60 runs a side at load 5.3: ours 65-112k (median 79k), a2c58c0 55-109k
    (median 70k) episodes/CPU-s, per-run ratio median 1.13 (p10 0.97, p90 1.27), total 1.11.  Fresh processes
    alternating instead (12 turns of 10 runs, load 2.5-4.6): per-turn ratio 0.96-1.32, median 1.12.
Run: ``.venv/bin/python scripts/bench_evaluate.py [--episodes N] [--quick] [--scale-only] [--study-only]
[--old REF] [--against CHECKOUT] [--json [PATH]]``.  Pins itself to one core.  ``--json`` writes the rows (ids ``evaluate.*``, see
``scripts/benchjson.py``); ``--quick`` is 20,000 episodes in (a)/(b), 1e5 in (c), (d) and (f), 1e7 in (e)/(g).
"""
from __future__ import annotations

import argparse
import os
import random
import time

import numpy as np

import benchjson


def _one_core():
    try:
        cpu = sorted(os.sched_getaffinity(0))[0]
        os.sched_setaffinity(0, {cpu})
        return f"pinned to CPU {cpu}"
    except (AttributeError, OSError):
        return "not pinned (no sched_setaffinity)"


def _setup(cfg):
    from narrow_road.agents.table import TablePolicy, table_from_policy
    from narrow_road.data.study import default_export_path, read_export
    from narrow_road.humans.laplace import LaplaceModel
    from narrow_road.registry import make_agent

    path = default_export_path()
    if path is not None:
        ex = read_export(path, cfg)
        ds = ex.dataset.scored()
        table = ex.tables["carefulBehavior"]
        src = f"study export ({len(ds)} games), table carefulBehavior"
    else:
        from narrow_road.experiments.collect import collect
        ds = collect(cfg, humans="mixed", episodes_per_agent=300, seed=0)
        table = table_from_policy(make_agent("careful", cfg), cfg)
        src = "no export: model fitted on 1200 collected games, table of the careful rule"
    model = LaplaceModel.fit(ds, velocity=True, cfg=cfg)
    agent = TablePolicy(cfg, table, name="careful-table")
    return agent, model, src


def _plain_players(cfg, agent, model):
    """Python dicts of the same players, keyed by (agent, human, agent_prev, human_prev)."""
    from narrow_road.grid.states import reachable_velocity_states
    from narrow_road.experiments.tabulate import Tabulated

    a, h, ap, hp = (x.tolist() for x in reachable_velocity_states(cfg, include_parked=True))
    ta, tm = Tabulated(agent, cfg, 0), Tabulated(model, cfg, 1)
    from narrow_road.grid.states import state_index
    idx = state_index(cfg, np.array(a), np.array(h), np.array(ap), np.array(hp), velocity=True).tolist()
    act = {(x, y, z, w): int(ta.action[i]) for x, y, z, w, i in zip(a, h, ap, hp, idx)}
    cum = {(x, y, z, w): [float(tm.cum[k, i]) for k in range(4)] for x, y, z, w, i in zip(a, h, ap, hp, idx)}
    last = {(x, y, z, w): int(tm.last_legal[i]) for x, y, z, w, i in zip(a, h, ap, hp, idx)}

    def agent_choose(me, other, me_prev, other_prev, t, rng):
        return act[(me, other, me_prev, other_prev)]

    def human_choose(me, other, me_prev, other_prev, t, rng):
        key = (other, me, other_prev, me_prev)
        u = rng.random()
        c = cum[key]
        k = (c[0] < u) + (c[1] < u) + (c[2] < u) + (c[3] < u)
        return min(k, last[key])
    return agent_choose, human_choose


def _study_style_players(cfg, table: dict, model):
    """The plain players as one would write them without the toolkit: the study's string-keyed
    table, and the Laplace formula evaluated from the counts at every move (random.choices)."""
    from narrow_road.grid.rules import STUDY_ACTIONS, cell_name
    from narrow_road.experiments.plain import PlainRules

    names = {c: cell_name(cfg, c) for c in range(-1, cfg.n_cells)}
    blue = {lab: i for i, lab in enumerate(STUDY_ACTIONS[0])}
    red = STUDY_ACTIONS[1]
    counts = model.to_json()["counts"]
    move = PlainRules(cfg).move[1]

    def agent_choose(me, other, me_prev, other_prev, t, rng):
        return blue[table[f"{names[me]} {names[other]},{names[me_prev]} {names[other_prev]}"]]

    def human_choose(me, other, me_prev, other_prev, t, rng):
        c = counts.get(f"{names[other]} {names[me]},{names[other_prev]} {names[me_prev]}", {})
        legal = [a for a in range(4) if move[me][a] >= 0]
        return rng.choices(legal, weights=[c.get(red[a], 0) + 1 for a in legal])[0]
    return agent_choose, human_choose


def _time(fn, min_s=0.5):
    """CPU seconds per call of ``fn`` (process time: the machine is shared, wall time is not ours)."""
    n, t0 = 0, time.process_time()
    while True:
        fn()
        n += 1
        dt = time.process_time() - t0
        if dt >= min_s:
            return dt / n


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--episodes", type=int, default=400_000, help="episodes per run of ours")
    ap.add_argument("--quick", action="store_true", help="smaller runs (a smoke test, not a measurement)")
    ap.add_argument("--scale-only", action="store_true", help="only (c)-(e), the evaluation-at-scale rows")
    ap.add_argument("--stream-episodes", type=int, default=100_000_000, help="episodes of the (e) streaming run")
    ap.add_argument("--study-only", action="store_true", help="only (f), evaluate vs study, old beside new")
    ap.add_argument("--old", default=None, help="git REF of the old side of (f)")
    ap.add_argument("--runs", type=int, default=1, help="runs of each side in (f)")
    ap.add_argument("--against", default=None, metavar="CHECKOUT",
                    help="only (b)'s ours: this checkout beside CHECKOUT (another tree of the package), fresh processes")
    ap.add_argument("--child", nargs=3, help=argparse.SUPPRESS)
    benchjson.add_arguments(ap, quick=False)
    args = ap.parse_args()
    if args.child:
        return _child(*args.child)
    pin = _one_core()
    if args.against:
        return against_rows(args, pin)
    if args.study_only:
        return study_rows(args)
    if args.scale_only:
        scale_rows(args)
        return study_rows(args)
    from narrow_road.experiments.engine import run_episodes
    from narrow_road.experiments.plain import PlainRules, policy_chooser
    from narrow_road.grid.rules import GridConfig
    from narrow_road.registry import make_humans

    cfg = GridConfig()
    agent, model, src = _setup(cfg)
    N = 20_000 if args.quick else args.episodes
    rules = PlainRules(cfg)
    a_plain, h_plain = _plain_players(cfg, agent, model)
    rows = []

    # (a) table agent vs Laplace model
    run_episodes(cfg, agent, model, 1000, seed=0, record=False)      # warm up (tabulation caches)
    t_ours = _time(lambda: run_episodes(cfg, agent, model, N, seed=1, record=False))
    ours_a = run_episodes(cfg, agent, model, N, seed=1, record=False).summary
    n_plain = 2_000 if args.quick else 20_000
    a_study, h_study = _study_style_players(cfg, agent.table, model)
    for label, (pa, ph) in (("plain loop, study-style players", (a_study, h_study)),
                            ("plain loop, precomputed dict players", (a_plain, h_plain))):
        rr = random.Random(0)
        t0 = time.process_time()
        games = [rules.play(pa, ph, None, rr) for _ in range(n_plain)]
        t_plain = time.process_time() - t0
        rows.append((f"(a) table vs Laplace model [{label}]", N / t_ours, n_plain / t_plain, 500_000,
                     ours_a.agent_score.mean, float(np.mean([g.agent_score for g in games]))))

    # (b) table agent vs the mixed population
    mixed = make_humans("mixed", cfg)
    Nb = max(N // 2, 10_000)
    run_episodes(cfg, agent, mixed, 1000, seed=0, record=False)
    t_ours = _time(lambda: run_episodes(cfg, agent, mixed, Nb, seed=1, record=False))
    ours_b = run_episodes(cfg, agent, mixed, Nb, seed=1, record=False).summary
    n_plain_b = 100 if args.quick else 1_000
    for label, fast in (("players' numpy path on a batch of one", False), ("players' scalar batch-1 path", True)):
        plain_mixed = make_humans("mixed", cfg)
        plain_mixed.fastpath = fast
        rng = np.random.default_rng(0)
        scores = []
        n_b = n_plain_b * (10 if fast else 1)
        t0 = time.process_time()
        for _ in range(n_b):
            plain_mixed.reset(cfg, 1, 1, rng)     # a fresh participant per game
            g = rules.play(a_plain, policy_chooser(plain_mixed, cfg, 1), None, rng)
            scores.append(g.agent_score)
        t_plain = time.process_time() - t0
        rows.append((f"(b) table vs mixed population [plain loop, {label}]", Nb / t_ours, n_b / t_plain, 100_000,
                     ours_b.agent_score.mean, float(np.mean(scores))))

    print(f"bench_evaluate: {src}; {pin}; ours: {N} / {Nb} episodes per run, record-less; "
          "episodes per CPU-second (process time)")
    print(f"{'case':80s} {'ours eps/s':>12s} {'plain eps/s':>12s} {'ratio':>8s} {'target':>10s}  "
          f"{'mean agent score ours / plain':>30s}")
    ok = True
    ids = ("evaluate.laplace.study-style", "evaluate.laplace.dict", "evaluate.mixed.numpy-batch1",
           "evaluate.mixed.scalar-batch1")
    for rid, (name, ours, plain, target, sa, sp) in zip(ids, rows):
        ratio = ours / plain
        benchjson.row(rid, name.split("[")[0].strip()[4:] + f", {N if rid.startswith('evaluate.l') else Nb:,} "
                      "episodes, record-less", ours, "episodes/CPU-s", peer=plain,
                      peer_name=name.split("[")[1].rstrip("]"), target=f">= {target}")
        good = ours >= target and ratio >= 50
        ok &= good
        print(f"{name:80s} {ours:12,.0f} {plain:12,.0f} {ratio:7.0f}x {target:10,d}  {sa:14.2f} / {sp:<14.2f}"
              f" {'OK' if good else 'BELOW TARGET'}")
    print("all targets met" if ok else "some targets missed (see the rows above)")
    scale_rows(args)
    study_rows(args)


def _child(mode: str, episodes: str, chunk: str):
    """One engine run in this (fresh) process; prints episodes, CPU seconds, peak RSS in MB."""
    import resource
    from narrow_road.experiments.engine import run_episodes
    from narrow_road.experiments.streaming import evaluate_stream
    from narrow_road.grid.rules import GridConfig
    cfg = GridConfig()
    E, C = int(episodes), int(chunk)
    if mode == "stream-study":
        return _child_study(cfg, E, C)
    agent, model, _ = _setup(cfg)
    run_episodes(cfg, agent, model, 1000, 0, record=False)          # tabulate / chain tables outside the timing
    t0 = time.process_time()
    if mode == "stream":
        r = evaluate_stream(cfg, agent, model, E, 0, chunk=C)
        m = r.summary.agent_score.mean
    else:
        r = run_episodes(cfg, agent, model, E, 0, record=False)
        m = r.summary.agent_score.mean
    t = time.process_time() - t0
    rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    print(f"{E} {t:.3f} {rss:.1f} {m:.6f}")


def _rss_mb() -> float:
    """Resident memory now (VmRSS), MB."""
    with open("/proc/self/status") as f:
        for line in f:
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024
    return float("nan")


def _child_study(cfg, E: int, C: int):
    """(g): the chunked engine, careful vs the default study humans (the chain path), E episodes in chunks
    of C; one line per chunk on stderr (chunk, episodes/s of that chunk in CPU time, RSS now), then
    ``episodes CPU-seconds peak-RSS-MB mean first-chunk-rate min-RSS max-RSS`` on stdout."""
    import resource
    import sys
    from narrow_road.experiments.streaming import evaluate_stream
    from narrow_road.registry import make_agent, make_humans
    agent, humans = make_agent("careful", cfg), make_humans("study", cfg)
    from narrow_road.experiments.engine import run_episodes
    run_episodes(cfg, agent, humans, 1000, 0, record=False)      # tables built outside the timing
    rates, rss = [], []
    last = [time.process_time()]

    def progress(done, total):
        now = time.process_time()
        rates.append(C / (now - last[0]))
        last[0] = now
        rss.append(_rss_mb())
        if done == 1 or done % max(1, total // 20) == 0 or done == total:
            print(f"chunk {done}/{total}: {rates[-1]:,.0f} eps/CPU-s, RSS {rss[-1]:.0f} MB", file=sys.stderr,
                  flush=True)
    t0 = time.process_time()
    r = evaluate_stream(cfg, agent, humans, E, 0, chunk=C, progress=progress, agent_name="careful",
                        humans_name="study")
    t = time.process_time() - t0
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    print(f"{E} {t:.3f} {peak:.1f} {r.summary.agent_score.mean:.6f} {rates[0]:.1f} {min(rss):.1f} {max(rss):.1f}")


def _load_tree(tree):
    """This package as it is in ``tree``, loaded beside any other tree's: its ``narrow_road.*`` modules (taken out
    of ``sys.modules`` again) and a function running (b)'s ours there (seed -> mean agent score)."""
    import sys
    for k in [k for k in sys.modules if k == "narrow_road" or k.startswith("narrow_road.")]:
        del sys.modules[k]
    sys.path.insert(0, str(tree))
    try:
        from narrow_road.experiments.engine import run_episodes
        from narrow_road.grid.rules import GridConfig
        from narrow_road.registry import make_humans
        cfg = GridConfig()
        agent, _, _ = _setup(cfg)
        mixed = make_humans("mixed", cfg)
        run_episodes(cfg, agent, mixed, 1000, seed=0, record=False)      # tables built outside the timing
        mods = {k: v for k, v in sys.modules.items() if k == "narrow_road" or k.startswith("narrow_road.")}
    finally:
        sys.path.remove(str(tree))
    if not mods["narrow_road"].__file__.startswith(str(tree)):
        raise SystemExit(f"--against: {tree} did not load its own narrow_road ({mods['narrow_road'].__file__})")
    return mods, (lambda seed: run_episodes(cfg, agent, mixed, 10_000, seed=seed, record=False).summary.agent_score.mean)


def against_rows(args, pin: str):
    """(h): (b)'s ours in this checkout and in ``args.against``, both loaded in this process, run after run."""
    import statistics
    import sys
    from pathlib import Path
    here, there = Path(__file__).resolve().parents[1], Path(args.against).resolve()
    if not (there / "narrow_road").is_dir():
        raise SystemExit(f"--against {there}: no narrow_road package there")
    sides = {"ours": _load_tree(here), "theirs": _load_tree(there)}

    def use(side):      # each side's functions see their own modules (their function-level imports too)
        for k in [k for k in sys.modules if k == "narrow_road" or k.startswith("narrow_road.")]:
            del sys.modules[k]
        sys.modules.update(sides[side][0])
    runs = max(4, 10 * args.runs) if not args.quick else max(4, 2 * args.runs)
    cpu, means = {"ours": [], "theirs": []}, {}
    for r in range(runs):
        for side in (("ours", "theirs") if r % 2 == 0 else ("theirs", "ours")):
            use(side)
            c0 = time.process_time()
            means.setdefault(side, []).append(sides[side][1](1 + r % 3))
            cpu[side].append(time.process_time() - c0)
    use("ours")
    ratios = [t / o for o, t in zip(cpu["ours"], cpu["theirs"])]
    rate = {k: [10_000 / x for x in v] for k, v in cpu.items()}
    q = statistics.quantiles(ratios, n=10)
    print(f"bench_evaluate --against: (b) table vs mixed, 10,000 episodes a run, {runs} runs a side in this process, "
          f"alternating (the order flipped every turn); episodes per CPU-second; {pin}; load {os.getloadavg()[0]:.1f}")
    for side, tree in (("ours", here), ("theirs", there)):
        v = rate[side]
        print(f"  {side:6s} ({tree}): {min(v):,.0f}-{max(v):,.0f}, median {statistics.median(v):,.0f}")
    print(f"  ratio ours / theirs per run: median {statistics.median(ratios):.3f} (p10 {q[0]:.3f}, p90 {q[-1]:.3f}), "
          f"total CPU {sum(cpu['theirs']) / sum(cpu['ours']):.3f}; mean agent scores "
          f"{'equal' if means['ours'] == means['theirs'] else 'DIFFER'}")


def _run_child(mode, episodes, chunk=1_000_000):
    import subprocess
    import sys
    out = subprocess.run([sys.executable, __file__, "--child", mode, str(episodes), str(chunk)], check=True,
                         capture_output=True, text=True).stdout.split()
    return int(out[0]), float(out[1]), float(out[2]), float(out[3])


def scale_rows(args):
    from narrow_road.cli.experiments import evaluate_agents
    from narrow_road.stats import ValueCounts, bootstrap_diff_ci, compare_counts
    from narrow_road.grid.rules import GridConfig
    from narrow_road.registry import make_agent, make_humans
    from narrow_road.experiments.engine import run_episodes

    cfg = GridConfig()
    n = 100_000 if args.quick else 1_000_000
    print(f"\nevaluation at scale (CPU seconds of this process unless said; {n:,} episodes per agent)")
    # (c) comparisons
    ra = run_episodes(cfg, make_agent("sarl", cfg), make_humans("mixed", cfg), n, 0, record=False).episodes
    rb = run_episodes(cfg, make_agent("careful", cfg), make_humans("mixed", cfg), n, 0, record=False).episodes
    pairs = [(ra.agent_score, rb.agent_score), (ra.human_score, rb.human_score), (ra.welfare, rb.welfare)]
    t0 = time.process_time()
    new = [compare_counts(ValueCounts.of(x), ValueCounts.of(y), np.random.default_rng(0)) for x, y in pairs]
    t_new = time.process_time() - t0
    t0 = time.process_time()
    old = bootstrap_diff_ci(pairs[0][0], pairs[0][1], np.random.default_rng(0), n_boot=200)
    t_old = (time.process_time() - t0) * 10 * 3           # 2,000 resamples, three measures
    print(f"(c) one comparison of {n:,} vs {n:,} episodes, 3 measures, 2,000 resamples: distinct-value bootstrap "
          f"{t_new:.3f} s, resampling bootstrap {t_old:.1f} s (200 resamples timed, scaled): {t_old / t_new:,.0f}x; "
          f"CI agent score {new[0].diff_low:+.3f}..{new[0].diff_high:+.3f} vs {old.low:+.3f}..{old.high:+.3f}")
    benchjson.row("evaluate.comparisons", f"compare two agents' {n:,}-episode samples, 3 measures, 2,000 resamples",
                  t_new, "CPU s", peer=t_old, peer_name="resampling bootstrap (200 timed, scaled)", better="lower")
    # (d) three agents x 1e6, the evaluate command's work
    t0, w0 = time.process_time(), time.perf_counter()
    rep = evaluate_agents(cfg, ["sarl", "careful", "aggressive"], "mixed", n, 0)
    t_d, w_d = time.process_time() - t0, time.perf_counter() - w0
    print(f"(d) evaluate, three agents x {n:,} episodes vs mixed, {len(rep['comparisons'])} comparisons: "
          f"{t_d:.2f} CPU s ({w_d:.2f} s wall on a shared machine); target < 10 s "
          f"{'OK' if t_d < 10 else 'ABOVE TARGET'}; the old bootstrap alone: {t_old * 2:.0f} s")
    benchjson.row("evaluate.3-agents-mixed", f"evaluate's work, 3 agents x {n:,} episodes vs mixed", t_d, "CPU s",
                  better="lower", target="< 10", wall=w_d)
    # (e) memory and rate, fresh processes
    E = 10_000_000 if args.quick else args.stream_episodes
    e1, c1, m1, _ = _run_child("stream", 1_000_000)
    eN, cN, mN, _ = _run_child("stream", E)
    eU, cU, mU, _ = _run_child("unchunked", 10_000_000)
    print(f"(e) table agent vs Laplace model (chain path), fresh process each: chunked 1e6: {e1 / c1:,.0f} eps/s, "
          f"peak RSS {m1:,.0f} MB; chunked {E:.0e}: {eN / cN:,.0f} eps/s ({eN / cN / (e1 / c1):.2f}x the 1e6 rate), "
          f"peak RSS {mN:,.0f} MB {'OK' if mN < 1024 else 'ABOVE 1 GB'}; old unchunked engine 1e7: "
          f"{eU / cU:,.0f} eps/s, peak RSS {mU:,.0f} MB ({mU / mN:.1f}x the chunked {E:.0e})")
    benchjson.row("evaluate.stream.rss", f"chunked engine, {E:,} episodes vs Laplace, peak RSS", mN, "MB",
                  peer=mU, peer_name="old unchunked engine at 1e7", better="lower", target="< 1024")
    benchjson.row("evaluate.stream.rate", f"chunked engine, {E:,} episodes vs Laplace", eN / cN, "episodes/CPU-s",
                  peer=e1 / c1, peer_name="the same at 1e6")
    # (g) the same against the default humans (study: the chain's typed path), RSS after every chunk
    import subprocess
    import sys
    for n_eps in (1_000_000, E):
        w0 = time.perf_counter()
        out = subprocess.run([sys.executable, __file__, "--child", "stream-study", str(n_eps), "1000000"], check=True,
                             capture_output=True, text=True).stdout.split()
        wall = time.perf_counter() - w0
        ne, cpu, peak, _, first, lo, hi = (float(x) for x in out)
        print(f"(g) careful vs study, chunked, fresh process: {ne:.0e} episodes {ne / cpu:,.0f} eps/CPU-s "
              f"(first 1e6 chunk {first:,.0f}), {wall:.0f} s wall (load {os.getloadavg()[0]:.1f}), peak RSS "
              f"{peak:,.0f} MB, RSS after each chunk {lo:,.0f}-{hi:,.0f} MB {'OK' if peak < 1024 else 'ABOVE 1 GB'}")
        if n_eps == E:
            benchjson.row("evaluate.study-stream", f"chunked engine, careful vs study, {ne:,.0f} episodes",
                          ne / cpu, "episodes/CPU-s", target=None, peak_rss_mb=peak, wall=wall,
                          rss_chunks=[lo, hi])


STUDY_CHILD = """
import json, sys, time
c0, w0 = time.process_time(), time.perf_counter()
from narrow_road.cli.experiments import evaluate_agents
from narrow_road.grid.rules import GridConfig
c1, w1 = time.process_time(), time.perf_counter()
rep = evaluate_agents(GridConfig(), ["sarl", "careful", "aggressive"], "study", int(sys.argv[1]), 0)
c2, w2 = time.process_time(), time.perf_counter()
import resource
print(json.dumps({"cpu": c2 - c0, "wall": w2 - w0, "import_cpu": c1 - c0, "work_cpu": c2 - c1,
                  "rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
                  "means": [r.summary.agent_score.mean for r in rep["results"]],
                  "chain": [r.meta.get("chain") for r in rep["results"]]}))
"""


# the old trees patch typer 0.29's flag help on import (``cli.vocab.plain_flags``); the venv now has typer 0.28,
# which lacks the patched method: mark the patch as done (it only changes --help's look)
OLD_PRELUDE = """
try:
    from typer import core as _core
    _core.TyperOption._narrow_road_plain_flags = True
except ImportError:
    pass
"""


def study_rows(args):
    """(f): evaluate vs study, this checkout beside the old tree, fresh processes, alternating."""
    import json
    import statistics
    import subprocess
    import sys
    import tempfile
    from pathlib import Path
    sys.path.insert(0, str(Path(__file__).resolve().parent))
    from bench_startup import ROOT, _git, baseline_tree

    n = 100_000 if args.quick else 1_000_000
    ref = args.old
    if ref is None:
        added = _git("log", "--diff-filter=A", "--format=%H", "--", "tests/test_engine_chain.py").splitlines()
        ref = f"{added[-1]}^" if added else "HEAD"
    with tempfile.TemporaryDirectory() as tmp:
        old_tree, what = baseline_tree(ref, Path(tmp) / "old")
        if old_tree is None:
            print(f"(f) skipped: {what}")
            return
        env = {k: v for k, v in os.environ.items() if k != "PYTHONDONTWRITEBYTECODE"}
        env["PYTHONPYCACHEPREFIX"] = str(Path(tmp) / "pyc")
        from narrow_road.data.study import ENV_VAR, default_export_path
        export = default_export_path()     # the old tree sits in a temporary folder: name the export for both
        if export is not None:
            env[ENV_VAR] = str(export)
        runs = {"old": [], "new": []}
        for _ in range(max(1, args.runs)):
            for side, tree in (("old", old_tree), ("new", ROOT)):
                code = (OLD_PRELUDE if side == "old" else "") + STUDY_CHILD
                r = subprocess.run([sys.executable, "-c", code, str(n)], capture_output=True, text=True,
                                   env=dict(env, PYTHONPATH=str(tree)), cwd=tree, check=True)
                runs[side].append(json.loads(r.stdout.strip().splitlines()[-1]))
    load = os.getloadavg()[0]

    def med(side, k):
        return statistics.median(x[k] for x in runs[side])
    same = runs["old"][0]["means"] == runs["new"][0]["means"]
    print(f"\n(f) evaluate, three agents x {n:,} episodes vs study (load {load:.1f}; median of {len(runs['new'])}; "
          f"old = {what}):")
    for k, label in (("cpu", "CPU s, whole process"), ("work_cpu", "CPU s, after imports"), ("wall", "wall s"),
                     ("rss_mb", "peak RSS MB")):
        o, w = med("old", k), med("new", k)
        print(f"    {label:24s} old {o:8.2f}   new {w:8.2f}   ratio {o / w:5.2f}x")
    print(f"    chain path: old {runs['old'][0]['chain']}, new {runs['new'][0]['chain']}; mean agent scores "
          f"{'identical' if same else 'differ'}: {runs['new'][0]['means']}" +
          ("" if same else " (the old tree's `study` is an older model: the default became the trait model at "
           "5b1d8a1; the chain's games equal the general loop's in tests/test_engine_chain.py)") + "; target < 10 s "
          f"{'OK' if med('new', 'wall') < 10 else 'ABOVE TARGET'} (wall)")
    old_id = what.split()[-1].strip("()")
    benchjson.row("evaluate.3-agents-study", f"evaluate, 3 agents x {n:,} episodes vs study, fresh process, wall",
                  med("new", "wall"), "s wall", peer=med("old", "wall"), peer_name=f"the engine at {old_id}",
                  better="lower", target="< 10", cpu=med("new", "cpu"), peer_cpu=med("old", "cpu"),
                  rss_mb=med("new", "rss_mb"), same_means=same)


if __name__ == "__main__":
    benchjson.run(main)
