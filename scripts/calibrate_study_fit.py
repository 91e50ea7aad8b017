"""Regenerate narrow_road/data/study-fit.json: the population calibrated on the study export's human moves.

    .venv/bin/python scripts/calibrate_study_fit.py [--export PATH] [--folds 5] [--types yielder,pusher,...]

Fits the mixture on every scored game of the export (maximum likelihood, EM + L-BFGS-B, see
narrow_road.humans.calibrate), then runs the k-fold held-out comparison with the Laplace models and
records both in the JSON's ``meta``.  Only parameters are written - never games.
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from narrow_road.files import write_atomic  # noqa: E402
from narrow_road.data.records import Dataset  # noqa: E402
from narrow_road.data.study import default_export_path, read_export  # noqa: E402
from narrow_road.humans.calibrate import (DEFAULT_TYPES, fit_population, held_out_table,  # noqa: E402
                                               trajectories)
from narrow_road.humans.populations import STUDY_FIT_PATH  # noqa: E402


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--export", type=Path, default=None, help="study export JSON (default: the shared one)")
    ap.add_argument("--folds", type=int, default=5)
    ap.add_argument("--types", default=",".join(DEFAULT_TYPES))
    ap.add_argument("--seed", type=int, default=0, help="seed of the fold assignment")
    ap.add_argument("--max-iter", type=int, default=25)
    ap.add_argument("--out", type=Path, default=STUDY_FIT_PATH)
    a = ap.parse_args(argv)
    export = a.export or default_export_path()
    if export is None:
        sys.exit("no study export found: pass --export PATH or set NARROW_ROAD_STUDY_EXPORT")
    types = [t.strip() for t in a.types.split(",") if t.strip()]
    ds = read_export(export).dataset
    games = Dataset([g for g in ds.games if g.scored and g.steps > 0])
    traj = trajectories(games)
    t0 = time.perf_counter()
    fit = fit_population(traj, types, max_iter=a.max_iter,
                         progress=lambda i, n, ll: print(f"  EM {i}: log-likelihood {ll:.2f}", flush=True))
    print(f"fit on {fit.games} games / {fit.moves} moves: {fit.ll_per_move:.4f} per move "
          f"({time.perf_counter() - t0:.0f} s)")
    rows = held_out_table(games, k=a.folds, types=types, rng=np.random.default_rng(a.seed), max_iter=a.max_iter,
                          progress=lambda f, k: print(f"  fold {f}/{k} done", flush=True))
    for r in rows:
        print(f"  {r.model:<50} held-out LL/move {r.ll_per_move:.4f}   LL/game {r.ll_per_game:.3f}")
    pop = fit.population(
        "study-fit",
        "calibrated by maximum likelihood on the human moves of the study export's scored games",
        meta={"source": Path(export).name, "types": types, "folds": a.folds, "fold_seed": a.seed,
              "held_out": [{"model": r.model, "ll_per_move": r.ll_per_move, "ll_per_game": r.ll_per_game,
                            "moves": r.moves, "games": r.games} for r in rows],
              "generated_by": "scripts/calibrate_study_fit.py"})
    spec = pop.to_spec()
    write_atomic(a.out, json.dumps(spec, indent=2) + "\n")
    print(f"wrote {a.out}")


if __name__ == "__main__":
    main()
