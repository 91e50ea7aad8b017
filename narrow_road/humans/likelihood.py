"""How human-like are the learned human players?  Log-likelihood of the study's human moves under every
model of the human side, in one table (``narrow-road human-ll``).

Rows (all on the scored games of the study export, per move, natural log):

* ``bc-<kind>``, ``laplace-vel``, ``laplace``, ``uniform`` - k-fold by game
  (:func:`narrow_road.humans.bc.cross_validate_bc`);
* ``population(...)`` - the calibrated population, k-fold on the same folds (the EM fit of
  :func:`narrow_road.humans.calibrate.fit_population` per fold, as ``held_out_table`` does);
* ``study-fit`` - the shipped population ``narrow_road/data/study-fit.json``, fitted on all these games
  (in-sample: an upper reference, not a held-out number);
* learned players not fitted to the moves (e.g. ``sb3:ppo-human``, a PPO player): scored on every game
  with their *stochastic* move probabilities mixed with ``eps`` of uniform-over-legal
  (``p = (1 - eps) p_model + eps / #legal``; a greedy network gives probability 0 to most human moves).

Two columns: ``all games`` and ``subset`` - the games of one fold (by default the fold a PPO player's
likelihood-bonus anchor never saw, read from its manifest), where *every* row is out of sample: the
k-fold rows' values restricted to those games, and the PPO player whose anchor (a BC model) was fitted
on the other folds only.
"""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from narrow_road.files import REPO_ROOT
from narrow_road.grid.rules import HUMAN
from narrow_road.humans.calibrate import Component, DEFAULT_TYPES, fit_population, mixture_loglik, trajectories
from narrow_road.registry import make_humans, saved_policies
from narrow_road.humans.bc import (BCError, _folds, _scored_games, cross_validate_bc, game_moves, holdout_mask,
                               load_bc, load_moves_dataset)

DEFAULT_EPS = 1e-3


def _player_game_ll(policy, games, cfg, eps: float) -> np.ndarray:
    m = game_moves(games, cfg)
    policy.reset(cfg, HUMAN, len(m.actions), np.random.default_rng(0))
    p = policy.action_probs(m.obs)
    if p is None:
        raise BCError(f"{getattr(policy, 'name', policy)} gives no move probabilities (a greedy or value-based "
                      f"model); use a stochastic player, e.g. sb3:NAME#stochastic")
    legal = m.obs.legal
    p = (1 - eps) * np.asarray(p, float) + eps * legal / legal.sum(axis=1, keepdims=True)
    lp = np.log(np.maximum(p[np.arange(len(m.actions)), m.actions], 1e-300))
    return np.bincount(m.game, weights=lp, minlength=len(games))


def human_players() -> list[str]:
    """SPECs of the shipped human-side saved players (manifest side ``human``), e.g. ``sb3:ppo-human``."""
    return [spec for spec, m in saved_policies() if m.get("side") == "human"]


def _anchor_split(policy) -> dict | None:
    """The held-out split of a PPO player's likelihood-bonus anchor (from its manifest), if any."""
    man = getattr(policy, "manifest", None) or {}
    meta = man.get("anchor_held_out")
    if meta:
        return meta
    spec = (man.get("env_config") or {}).get("anchor")
    if not spec or not str(spec).startswith("bc:"):
        return None
    path = Path(spec[3:])
    if not path.is_file():
        path = REPO_ROOT / spec[3:]
    try:
        return load_bc(path).meta.get("held_out")
    except BCError:
        return None


def human_loglik_table(export=None, *, k: int = 5, seed: int = 0, players: list[str] | None = None,
                       eps: float = DEFAULT_EPS, bc_kind: str = "logistic", population: bool = True,
                       study_fit: bool = True, subset: dict | None = None, pop_max_iter: int = 25,
                       pop_types: tuple[str, ...] | None = None,
                       progress=None) -> dict:
    """The comparison table (see module doc).  ``players``: humans SPECs of learned players not fitted
    to the moves (default: every shipped human-side SB3 player); ``subset``: ``{"k", "seed", "fold"}`` of
    the second column (default: the first player's anchor split, else fold 0 of this k-fold).
    ``pop_types``: the population's player types (default: calibrate's ``DEFAULT_TYPES``).
    ``progress(done, total, label)`` is called as the parts finish.  Returns ``{"rows": [...], ...}``
    with per row: model, kind, ll_all (per move), ll_subset (per move), moves, games, note."""
    if isinstance(k, bool) or not isinstance(k, int) or k < 2:
        raise ValueError(f"k-fold needs k >= 2 folds, got {k!r}")
    if not (0 <= float(eps) < 1):
        raise BCError(f"eps must be in [0, 1), got {eps!r}")
    ds = load_moves_dataset(export)
    games = _scored_games(ds)
    if len(games) < k:
        raise BCError(f"{k}-fold needs at least {k} scored games, got {len(games)}")
    cfg = games[0].cfg
    moves = np.array([g.steps for g in games])
    players = human_players() if players is None else list(players)
    pols = {}
    for spec in players:
        pol = make_humans(spec if "#" in spec or not spec.startswith("sb3:") else spec + "#stochastic", cfg)
        pols[spec] = pol
    if subset is None:
        for pol in pols.values():
            subset = _anchor_split(pol)
            if subset:
                break
    subset = subset or {"k": k, "seed": seed, "fold": 0}
    sub = holdout_mask(len(games), int(subset["k"]), int(subset["seed"]), int(subset["fold"]))
    total = 1 + int(population) + int(study_fit) + len(pols)
    done = 0

    def tick(label):
        nonlocal done
        done += 1
        if progress is not None:
            progress(done, total, label)

    per_game: list[tuple[str, str, np.ndarray, str]] = []
    for name, v in cross_validate_bc(ds, k=k, seed=seed, kind=bc_kind).items():
        per_game.append((name, f"{k}-fold held-out", v, ""))
    tick("bc / laplace / uniform")
    if population:
        types = tuple(pop_types or DEFAULT_TYPES)
        traj = trajectories(games)
        fold = _folds(len(games), k, seed)
        v = np.empty(len(games))
        for f in range(k):
            tr, te = np.flatnonzero(fold != f), np.flatnonzero(fold == f)
            fit = fit_population(traj.subset(tr), types, max_iter=pop_max_iter)
            v[te] = fit.game_loglik(traj.subset(te))
        per_game.append(("population(" + ",".join(types) + ")", f"{k}-fold held-out", v,
                         "calibrated by EM per fold"))
        tick("calibrated population")
    if study_fit:
        path = Path(__file__).resolve().parents[1] / "data" / "study-fit.json"
        if path.is_file():
            import json

            d = json.loads(path.read_text())
            comps = [Component(c["type"], float(c["weight"]), dict(c["params"])) for c in d["components"]]
            per_game.append(("study-fit", "in-sample", mixture_loglik(comps, trajectories(games)),
                             "shipped population, fitted on all these games"))
        tick("study-fit")
    for spec, pol in pols.items():
        v = _player_game_ll(pol, games, cfg, eps)
        sp = _anchor_split(pol)
        if sp and (int(sp["k"]), int(sp["seed"]), int(sp["fold"])) == (int(subset["k"]), int(subset["seed"]),
                                                                        int(subset["fold"])):
            note = (f"PPO; likelihood-bonus anchor fitted on the other folds: subset held out, all games "
                    f"partly in-sample; eps={eps:g}")
            kind = "trained (anchor held out on subset)"
        elif sp:
            note, kind = f"anchor split differs from the subset's; eps={eps:g}", "trained"
        else:
            note, kind = f"not fitted to these moves; eps={eps:g}", "trained, not fitted"
        per_game.append((spec, kind, v, note))
        tick(spec)
    rows = []
    for name, kind, v, note in per_game:
        rows.append({"model": name, "kind": kind, "ll_all": float(v.sum() / moves.sum()),
                     "ll_subset": float(v[sub].sum() / moves[sub].sum()), "moves": int(moves.sum()),
                     "games": len(games), "subset_moves": int(moves[sub].sum()), "subset_games": int(sub.sum()),
                     "note": note})
    for r in rows:
        if not (math.isfinite(r["ll_all"]) and math.isfinite(r["ll_subset"])):
            r["note"] = (r["note"] + "; " if r["note"] else "") + "non-finite"
    return {"rows": rows, "k": k, "seed": seed, "eps": eps, "subset": dict(subset), "games": len(games),
            "moves": int(moves.sum()), "source": str(export) if export else "study export"}


__all__ = ["human_loglik_table", "human_players", "DEFAULT_EPS"]
