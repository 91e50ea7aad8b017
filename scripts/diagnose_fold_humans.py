"""Where does a leave-one-agent-out fold's prediction go wrong?  Fit RECIPE on every agent but BEHAVIOR,
then compare, on BEHAVIOR's real games, people's moves with the fold model's exact move probabilities
(the population average over its types) grouped by interpretable state classes - the human in the lane or
a bay, the agent on the road or pulled over, the gap (columns ahead of the human; ``clear`` = passed or
parked), the agent's last move - each with how often the class occurs in the training agents' games and
how often per game in the real and the simulated games; then the outcomes: real vs simulated collision
rate, score, steps, who passed first, and the collision's kind (where the two cars were and what each did).
With ``--in-sample`` the same for the model fitted on every game (what the model class can do when it has
seen the agent).  A development script for issue 8 (the random agent's fold: narrow_road/humans/lapse.py
records what it showed).  Looking at the held-out agent's games this way is diagnosis, not fitting.
Usage: python scripts/diagnose_fold_humans.py [RECIPE] [--behavior B] [--episodes N] [--seed S] [--top K]"""
from __future__ import annotations

import argparse
import sys
from collections import Counter

import numpy as np

from narrow_road.agents.played import played_policy
from narrow_road.data.records import Dataset
from narrow_road.data.study import default_export_path, read_export
from narrow_road.experiments.engine import run_episodes
from narrow_road.grid.rules import ACTION_NAMES, AGENT, NONE, GridConfig
from narrow_road.humans.conditional import moves
from narrow_road.humans.features import last_move
from narrow_road.humans.recipe import resolve
from narrow_road.humans.validation import game_features

MOVE = np.array(["none", "came on", "stayed", "pulled over", "went back up"])


def classes(cfg: GridConfig, games) -> tuple[np.ndarray, np.ndarray]:
    """(class label per human move, agent action per move) of ``games``."""
    a = np.concatenate([np.asarray(g.agent_cells) for g in games])
    h = np.concatenate([np.asarray(g.human_cells) for g in games])
    ap = np.concatenate([np.r_[NONE, np.asarray(g.agent_cells)[:-1]] for g in games])
    ya = np.concatenate([np.asarray(g.agent_actions) for g in games])
    gap = cfg.col[a] - cfg.col[h]
    clear = (a == cfg.goal[AGENT]) | (gap < 0)
    gp = np.where(clear, "clear", np.where(gap >= 3, "3+", gap.astype(str)))
    om = MOVE[last_move(cfg, a, ap) + 1]
    lab = [f"{'bay ' if cfg.row[x] else 'lane'} | agent {'pulled' if cfg.row[y] else 'road  '} | gap {g:5s} | "
           f"agent {m}" for x, y, g, m in zip(h, a, gp, om)]
    return np.array(lab), ya


def fmt(v) -> str:
    return " ".join(f"{x:.2f}" for x in v)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("recipe", nargs="?", default="trait")
    ap.add_argument("--behavior", default="randomBehavior")
    ap.add_argument("--episodes", type=int, default=4000)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--top", type=int, default=24)
    ap.add_argument("--in-sample", action="store_true")
    ap.add_argument("--export", default=str(default_export_path()))
    args = ap.parse_args(argv)
    cfg = GridConfig()
    ex = read_export(args.export)
    ds = Dataset([g for g in ex.dataset.games if g.scored and g.steps > 0], [], ex.dataset.source)
    b = args.behavior
    train = [g for g in ds.games if g.behavior != b]
    test = [g for g in ds.games if g.behavior == b]
    fit_on = ds.games if args.in_sample else train
    m = resolve(args.recipe, cfg).fit(Dataset(fit_on, [], ds.source), cfg, np.random.default_rng(args.seed))
    mv = moves(test, cfg, history=False)
    P = np.einsum("k,kma->ma", m.weights, m.type_probs(mv.X, mv.legal))
    sim = run_episodes(cfg, played_policy(ds, b, ex.tables.get(b), cfg), m, args.episodes, 7 + args.seed,
                       record=True).dataset.games
    c_te, ya_te = classes(cfg, test)
    c_tr, _ = classes(cfg, train)
    c_si, ya_si = classes(cfg, sim)
    y_si = np.concatenate([np.asarray(g.human_actions) for g in sim])
    n_te, n_si = len(test), len(sim)
    print(f"{args.recipe} fitted on {'every game' if args.in_sample else 'every agent but ' + b}; "
          f"moves of {b}'s {n_te} real games (probabilities: {', '.join(ACTION_NAMES)})")
    lp = np.log(np.maximum(P[np.arange(mv.n_moves), mv.y], 1e-300))
    print(f"move log-likelihood per move on them: {lp.mean():.4f}")
    print(f"{'class':55s} {'n':>4s} {'train':>5s} {'/game real sim':>14s} | people real | model | simulated people")
    for c in sorted(set(c_te), key=lambda c: -np.sum(c_te == c))[:args.top]:
        s, ss = c_te == c, c_si == c
        real = np.bincount(mv.y[s], minlength=4) / s.sum()
        simr = np.bincount(y_si[ss], minlength=4) / max(ss.sum(), 1)
        print(f"{c:55s} {s.sum():4d} {int(np.sum(c_tr == c)):5d} {s.sum() / n_te:6.2f} {ss.sum() / n_si:6.2f} | "
              f"{fmt(real)} | {fmt(P[s].mean(0))} | {fmt(simr)}")
    for name, games in (("real", test), ("simulated", sim)):
        f = game_features(games, cfg)
        coll = f.outcome == 1
        kinds = Counter()
        for g, k in zip(games, coll):
            if k:
                a, h = g.agent_cells[-1], g.human_cells[-1]
                kinds[(f"agent {'pulled' if cfg.row[a] else 'road'}", f"human {'bay' if cfg.row[h] else 'lane'}",
                       f"gap {int(cfg.col[a] - cfg.col[h])}", f"agent {ACTION_NAMES[g.agent_actions[-1]]}",
                       f"human {ACTION_NAMES[g.human_actions[-1]]}")] += 1
        first = np.bincount(f.first, minlength=4) / len(games)
        print(f"{name}: {len(games)} games, agent score {f.agent_score.mean():.1f}, collisions {coll.mean():.3f}, "
              f"steps {f.steps.mean():.2f}, first none/agent/human/both {fmt(first)}")
        for k, v in kinds.most_common(6):
            print(f"    {' '.join(k):55s} {v / len(games):.3f} of games")
    return 0


if __name__ == "__main__":
    sys.exit(main())
