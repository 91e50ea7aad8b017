"""Leave one agent out at several simulation sizes from ONE set of fits per seed: the numbers
``narrow-road validate-humans EXPORT --humans A --humans B --episodes N --folds 0 --seed S`` prints for
each N, without refitting per N (the fits of one seed do not depend on N: the harness draws them from
the seed alone, in the same order, so each fit is cached by recipe, seed and training games and reused).
A development script for issue 8 (the `study` random fold is inside its interval at 10k simulated games
and outside at 2k: both sizes are wanted for every seed).
Usage: python scripts/loao_sizes_humans.py --humans A [--humans B ...] [--seeds 0 1 2] [--episodes 10000 2000]
       [--json PATH]
Prints one line per model, kind, size and seed (chi-squares, MAE, coverage, per-agent score and collisions)."""
from __future__ import annotations

import argparse
import json
import sys

from narrow_road.agents.played import read_source
from narrow_road.data.study import default_export_path
from narrow_road.experiments.engine import run_episodes
from narrow_road.files import write_atomic
from narrow_road.humans.recipe import Recipe, resolve
from narrow_road.humans.validation import validate


def cached(rec: Recipe, seed: int, store: dict) -> Recipe:
    def fit(ds, cfg, rng):
        key = (rec.name, seed, tuple(sorted(g.game_id for g in ds.games)))
        if key not in store:
            store[key] = rec.fit(ds, cfg, rng)
        return store[key]
    return Recipe(rec.name, fit, rec.description, rec.refitted)


def short(b: str) -> str:
    return b.replace("Behavior", "")


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--humans", action="append", required=True)
    ap.add_argument("--seeds", type=int, nargs="+", default=[0])
    ap.add_argument("--episodes", type=int, nargs="+", default=[10000, 2000])
    ap.add_argument("--export", default=str(default_export_path()))
    ap.add_argument("--json")
    args = ap.parse_args(argv)
    ds, tables = read_source(args.export)
    out = []
    for seed in args.seeds:
        store: dict = {}
        recs = [cached(resolve(h), seed, store) for h in args.humans]
        for n in args.episodes:
            rep = validate(ds, recs, simulate=run_episodes, tables=tables, episodes=n, seed=seed, folds=0)
            d = rep.to_dict()
            for s in d["summaries"]:
                per = [r for r in d["rows"] if r["model"] == s["model"] and r["kind"] == s["kind"]]
                agents = "  ".join(
                    f"{short(r['behavior'])} {r['quantities']['agent_score']['pred']:.1f}"
                    f"{'' if r['quantities']['agent_score']['covered'] else '!'}"
                    f"/{100 * r['quantities']['collision_rate']['pred']:.0f}%"
                    f"{'' if r['quantities']['collision_rate']['covered'] else '!'}" for r in per)
                print(f"seed {seed} n {n:5d} {s['model']:13s} {s['kind']:9s} chi2 {s['chi2_score']:5.2f} / "
                      f"{s['chi2_collisions']:5.2f}  MAE {s['score_mae']:4.1f} / {s['collision_mae_pp']:3.1f}pp  "
                      f"cov {round(4 * s['coverage_score'])}/4 {round(4 * s['coverage_collision'])}/4  {agents}", flush=True)
            out.append({"seed": seed, "episodes": n, "summaries": d["summaries"], "rows": d["rows"]})
            if args.json:                     # after every run: a long job's finished seeds are kept
                write_atomic(args.json, json.dumps(out, indent=1))


if __name__ == "__main__":
    sys.exit(main())
