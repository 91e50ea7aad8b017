"""Fit and validate the shipped humans SPEC `study` -> narrow_road/humans/study.json.

Fits narrow_road.humans.study_model.STUDY_RECIPE on every scored game of the export, validates the recipe
by leaving one agent out (each fold refitted on the other agents' games, simulated against the held-out
agent as played) and in-sample, and writes the model with a manifest holding those numbers.
Usage: python scripts/fit_study_humans.py [EXPORT] [--episodes N] [--seed S] [--out PATH]
(five fits of the trait model with the no-timeout prior: 44 s CPU, 9 minutes wall at load ~10)."""
from __future__ import annotations

import argparse
import hashlib
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from loao_humans import played_spec, score, summarise  # noqa: E402

from narrow_road.data.records import Dataset  # noqa: E402
from narrow_road.data.study import default_export_path, read_study_dataset  # noqa: E402
from narrow_road.grid.rules import GridConfig  # noqa: E402
from narrow_road.humans.study_model import STUDY_PATH, STUDY_RECIPE  # noqa: E402
from narrow_road.humans.study_recipes import fit_recipe  # noqa: E402


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("export", nargs="?", default=str(default_export_path()))
    ap.add_argument("--episodes", type=int, default=20000)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--out", default=str(STUDY_PATH))
    ap.add_argument("--harness-episodes", type=int, default=10000,
                    help="games per agent of the validate-humans run stored beside (0: skip)")
    args = ap.parse_args(argv)
    cfg = GridConfig()
    ds = read_study_dataset(args.export).scored()
    t0 = time.time()
    fits = {}

    def fit(train):      # one fit per training set, shared by both validations below
        key = tuple(sorted(g.game_id for g in train))
        if key not in fits:
            fits[key] = fit_recipe(STUDY_RECIPE, Dataset(list(train), source=ds.source), cfg, np.random.default_rng(0))
        return fits[key]
    rows = []
    for b in ds.behaviors():
        train = Dataset([g for g in ds if g.behavior != b], source=ds.source)
        m = fit(train.games)
        rows.append(score(m, b, [g for g in ds if g.behavior == b], cfg, args.episodes, args.seed))
        print(f"fold {b}: real {rows[-1]['real']:.2f} pred {rows[-1]['pred']:.2f}", file=sys.stderr, flush=True)
    model = fit(ds.games)
    ins = [score(model, b, [g for g in ds if g.behavior == b], cfg, args.episodes, args.seed) for b in ds.behaviors()]
    clean = lambda r: {k: (bool(v) if isinstance(v, (bool, np.bool_)) else (round(float(v), 4) if not isinstance(v, str) else v))  # noqa: E731
                       for k, v in r.items()}
    model.meta = {"manifest": {
        "recipe": STUDY_RECIPE,
        "fitted_by": "python scripts/fit_study_humans.py",
        "export": Path(args.export).name,
        "export_sha256": hashlib.sha256(Path(args.export).read_bytes()).hexdigest(),
        "games": len(ds), "behaviors": ds.behaviors(),
        "validation": {
            "method": "leave one agent out: fit on the other behaviors' scored games, simulate against the "
                      "held-out agent as played (randomBehavior: fresh-random; the others: their tables)",
            "episodes": args.episodes, "seed": args.seed, "agents_as_played": {b: played_spec(b).split('/')[-1] for b in ds.behaviors()},
            "leave_one_agent_out": {"rows": [clean(r) for r in rows], "summary": clean(summarise(rows))},
            "in_sample": {"rows": [clean(r) for r in ins], "summary": clean(summarise(ins))},
            "targets": "chi2 of mean agent score and of collision counts < 9.49 (4 agents); every real mean "
                       "inside its 95% predictive interval"},
        "seconds": round(time.time() - t0, 1)}}
    if args.harness_episodes:   # the shipped harness (validate-humans) on the same fits
        import copy
        from narrow_road.data.study import read_export
        from narrow_road.experiments.engine import run_episodes
        from narrow_road.humans.recipe import Recipe
        from narrow_road.humans.validation import validate
        ex = read_export(args.export)
        rec = Recipe("study", lambda d, c, rng: copy.deepcopy(fit([g for g in d.games])), "the study recipe")
        rep = validate(ex.dataset, [rec], simulate=run_episodes, tables=ex.tables, episodes=args.harness_episodes,
                       seed=0, folds=0)
        keep = ("kind", "score_mae", "score_mae_noise", "collision_mae_pp", "collision_mae_noise_pp", "rank_corr",
                "coverage_score", "coverage_collision", "chi2_score", "chi2_collisions", "chi2_critical", "dist_ll",
                "dist_ll_reference")
        model.meta["manifest"]["validate_humans"] = {
            "command": f"narrow-road validate-humans --humans study --episodes {args.harness_episodes} --folds 0",
            "note": "the harness's agents as played: randomBehavior = played:EXPORT#randomBehavior (its logged "
                    "moves), the others their tables; fits shared with the rows above",
            "summaries": {s_.kind: {**{k: (round(v, 4) if isinstance(v, float) else v) for k, v in vars(s_).items()
                                       if k in keep}, "passes": bool(s_.passes)} for s_ in rep.summaries},
            "rows": [{"behavior": r.behavior, "kind": r.kind,
                      **{q: {k: (round(v, 4) if isinstance(v, float) else v) for k, v in r.quantities[q].items()}
                         for q in ("agent_score", "collision_rate")}} for r in rep.rows]}
        for s_ in rep.summaries:
            print(f"validate-humans {s_.kind}: chi2 score {s_.chi2_score:.2f} collisions {s_.chi2_collisions:.2f} "
                  f"MAE {s_.score_mae:.2f} / {s_.collision_mae_pp:.2f} pp cover {s_.coverage_score:.2f} / "
                  f"{s_.coverage_collision:.2f}", file=sys.stderr, flush=True)
    model.save(args.out)
    s, si = summarise(rows), summarise(ins)
    print(f"LOAO chi2 score {s['chi_s']:.2f} collisions {s['chi_c']:.2f} MAE {s['mae_s']:.2f} / {s['mae_c']:.1f}pp "
          f"cover {s['cover']}/4 | in-sample {si['chi_s']:.2f} {si['chi_c']:.2f} -> {args.out}")


if __name__ == "__main__":
    sys.exit(main())
