"""Leave-one-agent-out validation of human-model recipes (a development script; the shipped harness is
`narrow-road validate-humans`).  For each behavior: fit on the other behaviors' games, simulate against
that agent as played (randomBehavior: fresh-random; the others: their tables), compare with the real
games.  Usage: python scripts/loao_humans.py RECIPE [RECIPE ...] [--episodes N] [--insample]"""
from __future__ import annotations

import argparse
import json
import sys
import time

import numpy as np

from narrow_road.data.records import Dataset
from narrow_road.data.study import default_export_path, read_study_dataset
from narrow_road.experiments.engine import run_episodes
from narrow_road.grid.rules import COLLISION, GridConfig
from narrow_road.registry import make_agent

EXPORT = str(default_export_path())


def played_spec(b: str) -> str:
    return "fresh-random" if b == "randomBehavior" else f"table:{EXPORT}#{b}"


def recipes():
    from narrow_road.humans.conditional import FitConfig, fit_conditional
    R = {}
    for K in (1, 2, 3):
        for ow in (0.0, 0.1, 0.3, 1.0, 3.0):
            for ridge in (0.3, 1.0, 3.0):
                R[f"mnl-k{K}-o{ow}-r{ridge}"] = (lambda ds, cfg, rng, K=K, ow=ow, ridge=ridge:
                                                 fit_conditional(ds, cfg, FitConfig(K, ridge, ow), rng))

    for K in (1, 2, 3):
        for ridge in (0.3, 1.0, 3.0):
            R[f"mnlh-k{K}-r{ridge}"] = (lambda ds, cfg, rng, K=K, ridge=ridge:
                                        fit_conditional(ds, cfg, FitConfig(K, ridge, history=True), rng))

    def laplace(ds, cfg, rng):
        from narrow_road.humans.laplace import LaplaceModel
        return LaplaceModel.fit(ds, velocity=True, cfg=cfg)

    def bc(ds, cfg, rng):
        from narrow_road.humans.bc import fit_bc
        return fit_bc(ds, cfg)
    from narrow_road.humans.ensemble import HumansEnsemble
    for K in (1, 2, 3):
        for wb in (0.3, 0.5, 0.7):
            R[f"ens-bc{wb}-k{K}"] = (lambda ds, cfg, rng, K=K, wb=wb: HumansEnsemble(
                [bc(ds, cfg, rng), fit_conditional(ds, cfg, FitConfig(K, 1.0), rng)], [wb, 1 - wb]))
    from narrow_road.humans.soft_response import fit_soft_response
    for lam in (1.0, 3.0, 10.0, 30.0):
        R[f"klrl-{lam}"] = (lambda ds, cfg, rng, lam=lam: fit_soft_response(ds, cfg, lam, rng))
    for ow in (0.1, 0.3, 1.0):
        R[f"mnl-k1-coll{ow}"] = (lambda ds, cfg, rng, ow=ow: fit_conditional(
            ds, cfg, FitConfig(1, 1.0, ow, moments=("collision",)), rng))
        R[f"ens-bc0.5-k1coll{ow}"] = (lambda ds, cfg, rng, ow=ow: HumansEnsemble(
            [bc(ds, cfg, rng), fit_conditional(ds, cfg, FitConfig(1, 1.0, ow, moments=("collision",)), rng)], [0.5, 0.5]))
    R["laplace-vel"] = laplace
    R["bc"] = bc
    return R


def score(model, b, games, cfg, episodes, seed):
    r = run_episodes(cfg, make_agent(played_spec(b), cfg), model, episodes, seed, record=False)
    e = r.episodes
    sa = np.array([g.agent_score for g in games])
    n = len(sa)
    real_m, real_se = sa.mean(), sa.std(ddof=1) / np.sqrt(n)
    pm, psd = e.agent_score.mean(), e.agent_score.std(ddof=1)
    pc = float((e.outcome == COLLISION).mean())
    kc = sum(g.outcome == "collision" for g in games)
    pc_ = min(max(pc, 1e-3), 1 - 1e-3)
    pi_s = (pm - 1.96 * psd / np.sqrt(n), pm + 1.96 * psd / np.sqrt(n))
    sd_c = np.sqrt(pc_ * (1 - pc_) / n)
    pi_c = (pc - 1.96 * sd_c, pc + 1.96 * sd_c)
    return dict(behavior=b, n=n, real=real_m, se=real_se, pred=pm, chi_s=((pm - real_m) / real_se) ** 2,
                real_c=kc / n, pred_c=pc, chi_c=(kc - n * pc_) ** 2 / (n * pc_ * (1 - pc_)),
                in_s=pi_s[0] <= real_m <= pi_s[1], in_c=pi_c[0] <= kc / n <= pi_c[1])


def summarise(rows):
    return dict(chi_s=sum(r["chi_s"] for r in rows), chi_c=sum(r["chi_c"] for r in rows),
                mae_s=float(np.mean([abs(r["pred"] - r["real"]) for r in rows])),
                mae_c=100 * float(np.mean([abs(r["pred_c"] - r["real_c"]) for r in rows])),
                cover=sum(r["in_s"] and r["in_c"] for r in rows))


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("recipes", nargs="+")
    ap.add_argument("--episodes", type=int, default=20000)
    ap.add_argument("--insample", action="store_true")
    ap.add_argument("--json")
    args = ap.parse_args(argv)
    cfg = GridConfig()
    ds = read_study_dataset().scored()
    R = recipes()
    out = {}
    for name in args.recipes:
        t0 = time.time()
        fit = R[name]
        rows, ins = [], []
        for b in ds.behaviors():
            train = Dataset([g for g in ds if g.behavior != b], source=ds.source)
            test = [g for g in ds if g.behavior == b]
            m = fit(train, cfg, np.random.default_rng(0))
            rows.append(score(m, b, test, cfg, args.episodes, 1))
        if args.insample:
            m = fit(ds, cfg, np.random.default_rng(0))
            ins = [score(m, b, [g for g in ds if g.behavior == b], cfg, args.episodes, 1) for b in ds.behaviors()]
        s = summarise(rows)
        line = (f"{name:24s} LOAO chi2 score {s['chi_s']:6.2f} coll {s['chi_c']:6.2f} MAE {s['mae_s']:5.2f} "
                f"{s['mae_c']:5.1f}pp cover {s['cover']}/4")
        if ins:
            si = summarise(ins)
            line += f" | in-sample chi2 {si['chi_s']:6.2f} {si['chi_c']:6.2f} MAE {si['mae_s']:5.2f} {si['mae_c']:5.1f}pp cover {si['cover']}/4"
        print(line + f"  ({time.time() - t0:.0f}s)", flush=True)
        for r in rows:
            print(f"    {r['behavior'][:14]:14s} real {r['real']:7.2f}±{r['se']:.2f} pred {r['pred']:7.2f} "
                  f"coll {r['real_c']:.3f} vs {r['pred_c']:.3f}  chi {r['chi_s']:5.2f} {r['chi_c']:5.2f}", flush=True)
        out[name] = dict(loao=rows, insample=ins)
    if args.json:
        json.dump(out, open(args.json, "w"), default=float, indent=1)


if __name__ == "__main__":
    sys.exit(main())
