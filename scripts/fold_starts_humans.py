"""Is a recipe's leave-one-agent-out prediction pinned down by its training games?  Fit one fold (every
agent but BEHAVIOR) from N independently seeded generators and print each fit's exact expected outcome
against the held-out agent as played (the harness's ``played:`` agent, pushed through the outcome
chain: no simulation noise), its training objective, and the spread over the N fits.
A development script for issue 8 (the `study` fold without semi-aggressive reached 7 maxima in 20 starts,
predicting -61 to -73; see narrow_road/humans/study_model.py and random_effects.py).
Usage: python scripts/fold_starts_humans.py RECIPE [--behavior B] [--starts N] [--first-seed S] [--json PATH]
Measured (2026-12-17, load 6-12): trait, semiAggressiveBehavior, 20 starts: see random_effects.py."""
from __future__ import annotations

import argparse
import json
import sys
import time

import numpy as np

from narrow_road.agents.played import played_policy
from narrow_road.data.records import Dataset
from narrow_road.data.study import default_export_path, read_export
from narrow_road.grid.rules import GridConfig
from narrow_road.humans.ensemble import HumansEnsemble
from narrow_road.humans.outcomes import Chain, agent_probs_on
from narrow_road.humans.recipe import resolve
from narrow_road.humans.validation import game_features


def expected(model, chain: Chain, cfg: GridConfig) -> dict:
    """Exact expected agent score and collision rate of a (mixture of) conditional model(s)."""
    members = list(zip(model.members, model.weights)) if isinstance(model, HumansEnsemble) else [(model, 1.0)]
    out = {"agent_score": 0.0, "collision": 0.0}
    for m, wm in members:
        _, P = m._tables(cfg)
        for k in range(m.k):
            mo = chain.moments(P[k])
            for q in out:
                out[q] += wm * m.weights[k] * mo[q]
    return out


def objective(model) -> float:
    m = model.members[0] if isinstance(model, HumansEnsemble) else model
    return float(m.meta.get("fit", {}).get("objective", float("nan")))


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("recipe")
    ap.add_argument("--behavior", default="semiAggressiveBehavior")
    ap.add_argument("--starts", type=int, default=20)
    ap.add_argument("--first-seed", type=int, default=0)
    ap.add_argument("--export", default=str(default_export_path()))
    ap.add_argument("--json")
    args = ap.parse_args(argv)
    cfg = GridConfig()
    ex = read_export(args.export)
    ds = Dataset([g for g in ex.dataset.games if g.scored and g.steps > 0], [], ex.dataset.source)
    b = args.behavior
    train = Dataset([g for g in ds.games if g.behavior != b], [], ds.source)
    test = [g for g in ds.games if g.behavior == b]
    chain = Chain.build(cfg, agent_probs_on(cfg, played_policy(ds, b, ex.tables.get(b), cfg)))
    real = game_features(test, cfg)
    print(f"{b}: real {real.agent_score.mean():.2f} / {100 * (real.outcome == 1).mean():.1f}% collisions "
          f"({len(test)} games); {args.recipe}, {args.starts} starts", flush=True)
    rec = resolve(args.recipe, cfg)
    rows = []
    for s in range(args.first_seed, args.first_seed + args.starts):
        t0 = time.perf_counter()
        m = rec.fit(train, cfg, np.random.default_rng(np.random.SeedSequence([s, 8])))
        e = expected(m, chain, cfg)
        mm = m.members[0] if isinstance(m, HumansEnsemble) else m
        starts = mm.meta.get("fit", {}).get("start_objectives", [])
        rows.append({"seed": s, "score": e["agent_score"], "collision": e["collision"], "objective": objective(m),
                     "start_objectives": starts})
        print(f"  seed {s:3d}: {e['agent_score']:7.2f} / {100 * e['collision']:5.1f}%  objective {rows[-1]['objective']:.3f}"
              f"  starts {starts}  ({time.perf_counter() - t0:.0f} s)", flush=True)
    sc = np.array([r["score"] for r in rows])
    ob = np.array([r["objective"] for r in rows])
    print(f"spread over {len(rows)} fits: score {sc.min():.2f} .. {sc.max():.2f} ({sc.max() - sc.min():.2f} points), "
          f"{len(np.unique(ob.round(2)))} distinct objectives {ob.min():.2f} .. {ob.max():.2f}")
    if args.json:
        json.dump({"behavior": b, "recipe": args.recipe, "rows": rows}, open(args.json, "w"), indent=1)


if __name__ == "__main__":
    sys.exit(main())
