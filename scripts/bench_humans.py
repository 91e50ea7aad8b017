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

``--fit-ways`` (only): the conditional-logit recipes with the no-timeout prior (the previous ``study``,
three free types: ``logit-3-nt``) fitted and fully validated
(`validate-humans`: leave one agent out, in-sample, the k-fold move likelihood) the old way - the prior
through torch autograd, dense features (``conditional._fast_fit = False``) - and the new way (the
numpy adjoint, sparse features), back to back in one run: wall and CPU seconds, the ratio, the machine's
load average, and the fitted objective of both ways (the same fit: equal to the optimiser's tolerance).
``--old-folds K`` (default 0) is the move-likelihood k of the old way's validation: its full run (five
more fits) costs about 7 minutes of CPU (its five fits at --folds 0: 197 s CPU, 582 s wall at load 6.4), so by default the old way runs the leave-one-agent-out and
in-sample fits only, and the table adds the new way at the same k beside it; ``--no-old`` skips the old
way's validation altogether.  The validation numbers of both ways are printed under the times.  The shipped ``study`` (the trait
model, :mod:`narrow_road.humans.random_effects`) has no old way: its fit and full validation are timed the
new way only, in the same run.  Measured 2026-12-17 (``--fit-ways --quick``, load 6.6): one fit of
``study`` 9.2 s CPU / 17.4 s wall against the three-type logit's 1.2 / 2.3 (old way 36.4 / 81.8); its
validation (1,000 games, 2 folds) 46.8 s CPU / 109 s wall against 9.3 / 24.4; the whole default
``validate-humans $E --humans study`` (4,000 games, 5 folds) 67-76 s CPU, 173-248 s wall at load 6-9.

``--json [PATH]`` writes the rows (``humans.*``, see scripts/benchjson.py); ``--quick``: 1,000 episodes per
agent and fit, a 2-fold move likelihood, and ``--fit-ways`` without the old way's validation (its fit is kept).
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

import benchjson  # noqa: E402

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
    ap.add_argument("--fit-ways", action="store_true", help="only: the study fit and validation, old way vs new")
    ap.add_argument("--no-old", action="store_true", help="with --fit-ways: time the old way's fit only")
    ap.add_argument("--old-folds", type=int, default=0, help="with --fit-ways: the old way's --folds (default 0)")
    benchjson.add_arguments(ap)
    a = ap.parse_args(argv)
    if a.quick:
        a.episodes, a.folds, a.no_old = min(a.episodes, 1000), min(a.folds, 2), True
    export = a.export or default_export_path()
    if export is None:
        sys.exit("no study export found: pass --export PATH or set NARROW_ROAD_STUDY_EXPORT")
    ex = read_export(export)
    ds = ex.dataset.scored()
    cfg = GridConfig()
    names = [m.strip() for m in a.models.split(",")] if a.models else recipe_names()
    known = set(recipe_names())   # loads every recipe module (RECIPES is then complete)
    unknown = [m for m in names if m not in known]
    if unknown:
        sys.exit(f"unknown recipes {unknown}; recipes: {', '.join(recipe_names())}")
    if a.loglik:
        bench_loglik(ds)
    if a.human_ll:
        bench_human_ll(export, a.folds, a.seed)
        return
    if a.fit_ways:
        bench_fit_ways(ex, ds, cfg, a)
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
        benchjson.row(f"humans.validate.{name}", f"validate-humans of {name} alone ({a.episodes:,} episodes per agent, "
                      f"{a.folds}-fold LL), wall", vw, "s wall", better="lower", target=f"< {BUDGET_S:.0f}",
                      cpu=vc, fit_wall=fw, fit_cpu=fc)


# the study recipe before the trait model (three free types): the recipe the old way of --fit-ways times
PREVIOUS_STUDY_RECIPE = {"kind": "ensemble", "members": [
    {"weight": 1.0, "recipe": "conditional", "settings": {"types": 3, "ridge": 1.0, "history": False,
                                                          "outcome_weight": 0.0, "no_timeout": 1.0}}]}


def _has_old_way(spec: dict) -> bool:
    """Only the conditional logit has the old way (torch autograd, dense features)."""
    return all(m.get("recipe") == "conditional" for m in spec.get("members", [spec]))


def _one_start(spec: dict) -> dict:
    """``spec`` (STUDY_RECIPE's form) with one start of the moves-only fit (the recipe before restarts)."""
    import copy
    if not _has_old_way(spec):    # the trait model's starts are part of its recipe
        return spec
    out = copy.deepcopy(spec)
    for m in out.get("members", [out]):
        for key in ("restarts", "screen", "keep"):
            m.get("settings", {}).pop(key, None)
    return out


def bench_fit_ways(ex, ds, cfg, a) -> None:
    import os

    import narrow_road.humans.conditional as C
    from narrow_road.humans.recipe import Recipe
    from narrow_road.humans.study_model import STUDY_RECIPE
    from narrow_road.humans.study_recipes import fit_recipe
    specs = {"study": STUDY_RECIPE}
    if _one_start(STUDY_RECIPE) != STUDY_RECIPE:
        specs["study-1start"] = _one_start(STUDY_RECIPE)
    if not _has_old_way(STUDY_RECIPE):     # the old way is the conditional logit's: time the previous study
        specs["logit-3-nt"] = PREVIOUS_STUDY_RECIPE
    rows, numbers = [], []
    for name, spec in specs.items():
        rec = Recipe(name, lambda d, c, rng, spec=spec: fit_recipe(spec, d, c, rng), name)
        t = {}
        runs = [("old", a.old_folds)] + ([("new", a.old_folds)] if a.old_folds != a.folds else []) + [("new", a.folds)]
        if not _has_old_way(spec):
            runs = [("new", a.folds)]
        for way, folds in runs:
            C._fast_fit = way == "new"
            try:
                load = os.getloadavg()[0]
                t0, c0 = time.perf_counter(), time.process_time()
                m = rec.fit(ds, cfg, np.random.default_rng(a.seed))
                fw, fc = time.perf_counter() - t0, time.process_time() - c0
                obj = m.members[0].meta["fit"]["objective"] if hasattr(m, "members") else m.meta["fit"]["objective"]
                vw = vc = float("nan")
                if way == "new" or not a.no_old:
                    t0, c0 = time.perf_counter(), time.process_time()
                    rep = validate(ex.dataset, [rec], simulate=run_episodes, tables=ex.tables, episodes=a.episodes,
                                   seed=a.seed, folds=folds)
                    vw, vc = time.perf_counter() - t0, time.process_time() - c0
                    numbers += [(name, way, folds, s_) for s_ in rep.summaries]
                t[(way, folds)] = (fw, fc, vw, vc, obj, (load + os.getloadavg()[0]) / 2)
            finally:
                C._fast_fit = True
            print(f"  {name} {way} folds {folds}: fit {fw:.1f} s, validation {vw:.1f} s wall", file=sys.stderr, flush=True)
        rows.append((name, t))
    print(f"\nstudy fit and full validation ({a.episodes} episodes per agent and fit, seed {a.seed}), old way "
          f"(torch autograd, dense features) vs new (numpy adjoint, sparse); budget {BUDGET_S:.0f} s wall for the "
          f"whole validation ({a.folds}-fold move likelihood); load = the 1-min load average during the run (2 cores)")
    print(f"{'recipe':<14}{'way':<5}{'folds':>6}{'fit s':>8}{'fit cpu':>9}{'validate s':>12}{'cpu':>8}{'load':>6}"
          f"{'budget':>8}{'objective':>14}")
    for name, t in rows:
        for (way, folds), (fw, fc, vw, vc, obj, load) in t.items():
            ok = "-" if vw != vw or folds != a.folds else ("ok" if vw < BUDGET_S else "OVER")
            print(f"{name:<14}{way:<5}{folds:>6}{fw:>8.1f}{fc:>9.1f}{vw:>12.1f}{vc:>8.1f}{load:>6.1f}{ok:>8}{obj:>14.4f}")
        if ("old", a.old_folds) not in t:   # no old way (the trait model): its fit and validation alone
            n = t[("new", a.folds)]
            benchjson.row(f"humans.fit.{name}", f"one fit of {name} (numpy adjoint, sparse features), CPU", n[1],
                          "CPU s", better="lower", wall=n[0])
            benchjson.row(f"humans.fit-validate.{name}", f"validate-humans of {name} ({a.episodes:,} episodes per "
                          f"agent, {a.folds}-fold LL), wall", n[2], "s wall", better="lower",
                          target=f"< {BUDGET_S:.0f}", cpu=n[3])
            continue
        o, n = t[("old", a.old_folds)], t[("new", a.old_folds)]
        print(f"{name:<14}ratio old / new: fit {o[0] / n[0]:.1f}x wall, {o[1] / n[1]:.1f}x CPU; validation "
              f"(folds {a.old_folds}) {o[2] / n[2]:.1f}x wall, {o[3] / n[3]:.1f}x CPU; objective difference "
              f"{abs(o[4] - n[4]):.2e}")
        benchjson.row(f"humans.fit.{name}", f"one fit of {name} (numpy adjoint, sparse features), CPU", n[1], "CPU s",
                      peer=o[1], peer_name="torch autograd, dense features", better="lower", wall=n[0],
                      peer_wall=o[0], objective_diff=abs(o[4] - n[4]))
        vw, vc = t[("new", a.folds)][2:4]
        benchjson.row(f"humans.fit-validate.{name}", f"validate-humans of {name} ({a.episodes:,} episodes per agent, "
                      f"{a.folds}-fold LL), wall", vw, "s wall", better="lower", target=f"< {BUDGET_S:.0f}", cpu=vc)
    print(f"\n{'recipe':<14}{'way':<5}{'folds':>6}{'rows':>10}{'chi2 score':>11}{'chi2 coll':>10}{'MAE':>7}{'MAE pp':>8}"
          f"{'coverage':>10}{'move LL':>9}")
    for name, way, folds, s_ in numbers:
        print(f"{name:<14}{way:<5}{folds:>6}{s_.kind:>10}{s_.chi2_score:>11.2f}{s_.chi2_collisions:>10.2f}"
              f"{s_.score_mae:>7.2f}{s_.collision_mae_pp:>8.2f}{f'{s_.coverage_score:.2f}/{s_.coverage_collision:.2f}':>10}"
              f"{s_.move_ll:>9.4f}")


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
        benchjson.row(f"humans.loglik.{name}", f"per-game move likelihood of type {name}, {traj.games} games",
                      ms["flat"], "ms", peer=ms["loop"], peer_name="step by step", better="lower",
                      same=bool(np.array_equal(out["loop"], out["flat"])))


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
    benchjson.row("humans.human-ll", f"the human-ll table ({folds}-fold, no SB3 players), CPU", cpu["new"], "CPU s",
                  peer=cpu["old"], peer_name="every move scored per call", better="lower", target="< 60",
                  wall=wall["new"], peer_wall=wall["old"], same=same)


if __name__ == "__main__":
    benchjson.run(main)
