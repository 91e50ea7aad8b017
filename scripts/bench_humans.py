"""Benchmark the models of people: fit time and full leave-one-agent-out validation time per model class.

    .venv/bin/python scripts/bench_humans.py [--export PATH] [--models laplace,laplace-vel,bc,...]
                                             [--episodes 4000] [--folds 5] [--seed 0]

For each recipe (narrow_road.humans.recipe; default: every registered one) it times one fit on every
scored game of the export, then the whole `validate-humans` run of that model alone (leave one agent out
against the four agents as played, the in-sample row, the k-fold move likelihood, the distributional
score), and prints them side by side with the ratio to the fastest model and the budget (the validation of
`study` should take under 2 minutes on a 2-core machine).  Times are wall-clock seconds of one run on a
possibly shared machine, measured back to back; CPU seconds beside them say how much was ours.

``--loglik`` first compares calibration's per-game move likelihood of each player type (what every EM
fit of a population - and so `narrow-road human-ll` - spends its time in) the step-by-step way and the
all-at-once way (:func:`narrow_road.humans.calibrate._game_loglik_flat`), side by side, same numbers.

``--human-ll`` times the whole ``narrow-road human-ll`` table (BC / Laplace k-fold, the calibrated population
by EM per fold, study-fit; no SB3 players, which both ways load alike) the old way - every move scored
per call, BLAS threads left as they are - and the new way (each distinct (parameters, state) scored once
on the state tables, BLAS held to one thread during the EM fit), back to back in one run: CPU and
wall-clock seconds, the ratio, and whether every number of the table is identical (issue 8 §6: under 60 s).
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from narrow_road.data.study import default_export_path, read_export  # noqa: E402
from narrow_road.experiments.engine import run_episodes  # noqa: E402
from narrow_road.grid.rules import GridConfig  # noqa: E402
from narrow_road.humans.recipe import RECIPES, recipe_names  # noqa: E402
from narrow_road.humans.validation import validate  # noqa: E402

BUDGET_S = 120.0


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--export", type=Path, default=None)
    ap.add_argument("--models", default=None, help="comma-separated recipe names (default: every recipe)")
    ap.add_argument("--episodes", type=int, default=4000)
    ap.add_argument("--folds", type=int, default=5)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--loglik", action="store_true", help="also: step-by-step vs all-at-once move likelihood")
    ap.add_argument("--human-ll", action="store_true", help="only: the human-ll table, old way vs new way")
    a = ap.parse_args(argv)
    export = a.export or default_export_path()
    if export is None:
        sys.exit("no study export found: pass --export PATH or set NARROW_ROAD_STUDY_EXPORT")
    ex = read_export(export)
    ds = ex.dataset.scored()
    cfg = GridConfig()
    names = [m.strip() for m in a.models.split(",")] if a.models else recipe_names()
    unknown = [m for m in names if m not in RECIPES]
    if unknown:
        sys.exit(f"unknown recipes {unknown}; recipes: {', '.join(recipe_names())}")
    if a.loglik:
        bench_loglik(ds)
    if a.human_ll:
        bench_human_ll(export, a.folds, a.seed)
        return
    rows = []
    for name in names:
        r = RECIPES[name]
        t0, c0 = time.perf_counter(), time.process_time()
        r.fit(ds, cfg, np.random.default_rng(a.seed))
        fit_w, fit_c = time.perf_counter() - t0, time.process_time() - c0
        t0, c0 = time.perf_counter(), time.process_time()
        rep = validate(ex.dataset, [r], simulate=run_episodes, tables=ex.tables, episodes=a.episodes, seed=a.seed,
                       folds=a.folds)
        val_w, val_c = time.perf_counter() - t0, time.process_time() - c0
        s = next(x for x in rep.summaries if x.kind == "loao")
        rows.append((name, fit_w, fit_c, val_w, val_c, s.fit_seconds, s.score_mae, s.chi2_score))
        print(f"  {name}: fit {fit_w:.2f} s, validation {val_w:.1f} s", file=sys.stderr, flush=True)
    fastest = min(r[3] for r in rows)
    print(f"\nvalidation: {a.episodes} episodes per agent and fit, {a.folds}-fold move likelihood, seed {a.seed}; "
          f"budget {BUDGET_S:.0f} s\n")
    print(f"{'model':<14}{'fit s':>8}{'fit cpu':>9}{'validate s':>12}{'cpu':>8}{'of it fits':>12}"
          f"{'x fastest':>11}{'budget':>8}{'LOAO MAE':>10}{'chi2':>8}")
    for name, fw, fc, vw, vc, vf, mae, chi in rows:
        print(f"{name:<14}{fw:>8.2f}{fc:>9.2f}{vw:>12.1f}{vc:>8.1f}{vf:>12.1f}{vw / fastest:>11.1f}"
              f"{'ok' if vw < BUDGET_S else 'OVER':>8}{mae:>10.2f}{chi:>8.1f}")


def bench_loglik(ds, reps: int = 5):
    import narrow_road.humans.calibrate as C
    from narrow_road.humans.players import TYPES
    traj = C.trajectories(ds.games).tile(3)        # as fit_type scores d + 1 parameter sets at once
    rng = np.random.default_rng(0)
    flat = C._stateless
    print(f"\nper-game move likelihood of each player type, {traj.games} games ({reps} calls each)")
    print(f"{'type':<10}{'step-by-step ms':>17}{'all at once ms':>16}{'ratio':>8}{'same numbers':>14}")
    for name in TYPES:
        params = {p.name: (np.round(rng.uniform(p.lo, p.hi, traj.games)) if p.integer else
                           rng.uniform(p.lo, p.hi, traj.games)) for p in TYPES[name].params()}
        out, ms = {}, {}
        for way, fn in (("loop", lambda player: False), ("flat", flat)):
            C._stateless = fn
            t0 = time.perf_counter()
            for _ in range(reps):
                out[way] = C.game_loglik(name, params, traj)
            ms[way] = 1000 * (time.perf_counter() - t0) / reps
        C._stateless = flat
        print(f"{name:<10}{ms['loop']:>17.1f}{ms['flat']:>16.1f}{ms['loop'] / ms['flat']:>8.1f}"
              f"{str(bool(np.array_equal(out['loop'], out['flat']))):>14}")


def bench_human_ll(export, folds: int, seed: int) -> None:
    import narrow_road.humans.calibrate as C
    from narrow_road.humans.likelihood import human_loglik_table
    out, cpu, wall = {}, {}, {}
    for way, fast in (("old", False), ("new", True)):
        C._tabulated, C._blas_one = fast, fast
        try:
            t0, c0 = time.perf_counter(), time.process_time()
            out[way] = human_loglik_table(export, k=folds, seed=seed, players=[])
            wall[way], cpu[way] = time.perf_counter() - t0, time.process_time() - c0
        finally:
            C._tabulated = C._blas_one = True
        print(f"  human-ll {way}: {cpu[way]:.1f} s CPU, {wall[way]:.1f} s wall", file=sys.stderr, flush=True)
    same = out["old"]["rows"] == out["new"]["rows"]
    print(f"\nhuman-ll table ({folds}-fold, seed {seed}, {out['new']['games']} games; no SB3 players): "
          f"target under 60 s")
    print(f"{'way':<6}{'CPU s':>9}{'wall s':>9}")
    for way in ("old", "new"):
        print(f"{way:<6}{cpu[way]:>9.1f}{wall[way]:>9.1f}")
    print(f"ratio old / new: {cpu['old'] / cpu['new']:.1f}x CPU, {wall['old'] / wall['new']:.1f}x wall; "
          f"identical numbers: {same}")


if __name__ == "__main__":
    main()
