"""Leave one agent out with no simulation noise: fit each RECIPE on every agent but one (for each of the
four) and push the fit through the exact outcome chain against the held-out agent as played; print the
score and collision chi-squares (real standard errors; collisions binomial at the predicted rate) and each
agent's expected score / collision rate.  Each fold's fit draws from SeedSequence([seed, fold index, 8]),
so two recipes in one call see the same generators.  Only for Markov conditional models (their
``_tables``: the trait models, ``trait-lapse``, ``trait-pulled``).
A development script for issue 8 (narrow_road/humans/lapse.py quotes its numbers).
Usage: python scripts/exact_loao_humans.py RECIPE[,RECIPE...] [--seeds 0 1]
Measured (2026-12-17, load 6-10, seed 0): trait 4.95 / 3.95 (random -47.5 / 51%), trait-lapse 4.95 / 3.94
(eps 0 in every fold), trait-pulled 3.37 / 2.66 (random -51.5 / 54%); 54 / 128 / 128 s for the four fits."""
from __future__ import annotations

import argparse
import sys
import time

import numpy as np

from narrow_road.agents.played import played_policy
from narrow_road.data.records import Dataset
from narrow_road.data.study import default_export_path, read_export
from narrow_road.grid.rules import GridConfig
from narrow_road.humans.outcomes import Chain, agent_probs_on
from narrow_road.humans.recipe import resolve
from narrow_road.humans.validation import game_features


def expected(model, chain: Chain, cfg: GridConfig) -> dict:
    """Exact expected agent score and collision rate of a Markov conditional model (its types' tables)."""
    _, P = model._tables(cfg)
    out = {"agent_score": 0.0, "collision": 0.0}
    for k in range(model.k):
        mo = chain.moments(P[k])
        for q in out:
            out[q] += model.weights[k] * mo[q]
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("recipes")
    ap.add_argument("--seeds", type=int, nargs="+", default=[0])
    ap.add_argument("--export", default=str(default_export_path()))
    args = ap.parse_args(argv)
    cfg = GridConfig()
    ex = read_export(args.export)
    ds = Dataset([g for g in ex.dataset.games if g.scored and g.steps > 0], [], ex.dataset.source)
    behs = sorted({g.behavior for g in ds.games})
    chains = {b: Chain.build(cfg, agent_probs_on(cfg, played_policy(ds, b, ex.tables.get(b), cfg))) for b in behs}
    real = {b: game_features([g for g in ds.games if g.behavior == b], cfg) for b in behs}
    print("real: " + "; ".join(f"{b.replace('Behavior', '')} {real[b].agent_score.mean():.1f} / "
                               f"{100 * (real[b].outcome == 1).mean():.0f}%" for b in behs))
    for name in args.recipes.split(","):
        rec = resolve(name, cfg)
        for s in args.seeds:
            t0 = time.perf_counter()
            c2s = c2c = 0.0
            parts = []
            for i, b in enumerate(behs):
                train = Dataset([g for g in ds.games if g.behavior != b], [], ds.source)
                m = rec.fit(train, cfg, np.random.default_rng(np.random.SeedSequence([s, i, 8])))
                e, r = expected(m, chains[b], cfg), real[b]
                n, k, p = len(r), int((r.outcome == 1).sum()), e["collision"]
                c2s += ((e["agent_score"] - r.agent_score.mean()) / (r.agent_score.std(ddof=1) / np.sqrt(n))) ** 2
                c2c += (k - n * p) ** 2 / (n * p * (1 - p))
                lapse = getattr(m, "lapse", None)
                parts.append(f"{b.replace('Behavior', '')} {e['agent_score']:.1f} / {100 * p:.0f}%"
                             + (f" (lapse {lapse:.3f})" if lapse else ""))
            print(f"{name} seed {s}: chi2 {c2s:.2f} / {c2c:.2f}; " + "; ".join(parts)
                  + f" ({time.perf_counter() - t0:.0f} s)", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
