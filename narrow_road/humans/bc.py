"""Behaviour cloning: human-like players learned from a dataset of human moves (the study export or a
collected dataset), and their held-out log-likelihood beside the Laplace and calibrated-population models.

A :class:`BCPlayer` maps side-relative state features (:func:`features`: my and the other's progress and
row, the gap, both players' last move, whether a bay is here / ahead) to a softmax over the *legal*
actions.  Two model kinds: ``logistic`` (multinomial logistic regression, L2, fitted by L-BFGS with an
exact gradient; numpy only) and ``mlp`` (one hidden layer, trained with torch on one thread, weights
exported so inference is numpy).  Because the features are side-relative, a player fitted on the human
side plays either side, and the scenario's ``grid:`` driver lifts it like any grid Policy.
Saved as JSON (``format: narrow-road/bc-player``); SPEC ``bc:PATH`` (humans).

Held-out quality: :func:`cross_validate_bc` is k-fold *by game* with the folds of
:func:`narrow_road.humans.laplace.fold_assignment` over the scored games (the same games and folds as
the Laplace ``cross_validate`` and the calibration's ``held_out_table`` for one seed).
"""
from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from narrow_road.data import safejson
from narrow_road.files import write_atomic
from narrow_road.data.io import read_dataset
from narrow_road.data.records import Dataset, GameRecord
from narrow_road.data.study import default_export_path, read_export
from narrow_road.grid.rules import HUMAN, N_ACTIONS, NONE, GridConfig
from narrow_road.humans.calibrate import held_out_table
from narrow_road.humans.laplace import LaplaceModel, fold_assignment
from narrow_road.humans.players import UniformRandomHuman
from narrow_road.policy import Observation, Policy, sample_legal
from narrow_road.registry import SpecError

FORMAT = "narrow-road/bc-player"
KINDS = ("logistic", "mlp")
_FLOOR = 1e-300


class BCError(ValueError):
    """Bad BC input (dataset, model file, kind); the message says what and where."""


class BCLoadError(BCError, SpecError):
    """A ``bc:PATH`` that names no loadable BC player (also a registry SpecError)."""


# ---- features ---------------------------------------------------------------------------------

def _last_move(cfg: GridConfig, side_sign_prog, cur, prev) -> np.ndarray:
    """(B,) code of the last move: 0 none yet, 1 advance, 2 stay, 3 down, 4 up."""
    out = np.zeros(len(cur), np.int64)
    has = prev != NONE
    p = np.where(has, prev, cur)
    rc, rp = cfg.row[cur], cfg.row[p]
    out[has & (cur == p)] = 2
    out[has & (rc > rp)] = 3
    out[has & (rc < rp)] = 4
    out[has & (rc == rp) & (cur != p)] = 1
    return out


def n_features(cfg: GridConfig) -> int:
    n = cfg.n
    return 2 * (n + 1) + (2 * n - 1) + 5 + 5 + 2 + 1


def features(obs: Observation) -> np.ndarray:
    """(B, F) side-relative features of a batch of observations (see module doc)."""
    cfg = obs.cfg
    n, B = cfg.n, len(obs.me)
    other_side = 1 - obs.side
    me_p = cfg.progress(obs.side, obs.me)
    ot_p = cfg.progress(other_side, obs.other)
    X = np.zeros((B, n_features(cfg)))
    r = np.arange(B)
    o = 0
    X[r, o + me_p] = 1; o += n                                            # noqa: E702
    X[:, o] = cfg.row[obs.me]; o += 1                                     # noqa: E702
    X[r, o + ot_p] = 1; o += n                                            # noqa: E702
    X[:, o] = cfg.row[obs.other]; o += 1                                  # noqa: E702
    gap = np.clip(obs.gap(), -(n - 1), n - 1)
    X[r, o + gap + n - 1] = 1; o += 2 * n - 1                             # noqa: E702
    X[r, o + _last_move(cfg, None, obs.me, obs.me_prev)] = 1; o += 5      # noqa: E702
    X[r, o + _last_move(cfg, None, obs.other, obs.other_prev)] = 1; o += 5  # noqa: E702
    col = cfg.col[obs.me]
    X[:, o] = cfg.bay_mask[col]; o += 1                                   # noqa: E702
    step = 1 if obs.side == HUMAN else -1
    ahead = np.clip(col + step, 0, n - 1)
    X[:, o] = cfg.bay_mask[ahead] & (ahead != col); o += 1                # noqa: E702
    X[:, o] = 1.0                                                          # bias
    return X


def _masked_softmax(logits: np.ndarray, legal: np.ndarray) -> np.ndarray:
    z = np.where(legal, logits, -np.inf)
    z = z - z.max(axis=1, keepdims=True)
    e = np.exp(z)
    return e / e.sum(axis=1, keepdims=True)


# ---- the player -------------------------------------------------------------------------------

class BCPlayer(Policy):
    """A behaviour-cloned player (either side); ``act`` samples its probabilities with the given rng."""

    batch_independent = True
    velocity_markov = True     # its probabilities are a function of the velocity state alone

    def __init__(self, cfg: GridConfig, kind: str, weights: dict, name: str = "bc", meta: dict | None = None):
        if kind not in KINDS:
            raise BCError(f"BC model kind must be one of {', '.join(KINDS)}, got {kind!r}")
        self.trained_cfg, self.kind, self.name, self.meta = cfg, kind, name, meta or {}
        self.weights = {k: np.asarray(v, float) for k, v in weights.items()}

    def reset(self, cfg, side, batch, rng):
        if (cfg.n, cfg.bays) != (self.trained_cfg.n, self.trained_cfg.bays):
            raise BCError(f"{self.name} was fitted on n={self.trained_cfg.n}, bays={self.trained_cfg.bays}; "
                          f"cannot play n={cfg.n}, bays={cfg.bays}")
        super().reset(cfg, side, batch, rng)

    def logits(self, X: np.ndarray) -> np.ndarray:
        w = self.weights
        if self.kind == "logistic":
            return X @ w["W"]
        h = np.maximum(X @ w["W1"] + w["b1"], 0.0)
        return h @ w["W2"] + w["b2"]

    def action_probs(self, obs: Observation) -> np.ndarray:
        return _masked_softmax(self.logits(features(obs)), obs.legal)

    def act(self, obs: Observation, rng: np.random.Generator) -> np.ndarray:
        return sample_legal(obs.legal, self.action_probs(obs), rng)

    def to_json(self) -> dict:
        c = self.trained_cfg
        return {"format": FORMAT, "kind": self.kind, "name": self.name, "n": c.n,
                "bays": list(c.bays) if c.bays is not None else None, "n_features": n_features(c),
                "weights": {k: v.tolist() for k, v in self.weights.items()}, "meta": self.meta}

    def save(self, path) -> Path:
        return write_atomic(path, json.dumps(self.to_json()) + "\n")


_SHAPES = {"logistic": {"W": ("f", N_ACTIONS)}, "mlp": {"W1": ("f", "h"), "b1": ("h",), "W2": ("h", N_ACTIONS),
                                                        "b2": (N_ACTIONS,)}}


def _check_weights(d: dict, nf: int, where: str) -> None:
    """A BC file's weights: the kind's arrays, finite numbers, shapes that fit the features."""
    kind, w = d.get("kind"), d.get("weights")
    if kind not in _SHAPES:
        raise BCLoadError(f"{where}: kind must be one of {', '.join(_SHAPES)}, got {kind!r:.40}")
    if not isinstance(w, dict) or set(w) != set(_SHAPES[kind]):
        raise BCLoadError(f"{where}: weights must be an object with {', '.join(_SHAPES[kind])}")
    dims = {"f": nf}
    for name, shape in _SHAPES[kind].items():
        try:
            a = np.asarray(w[name], dtype=float)
        except (TypeError, ValueError, OverflowError):
            raise BCLoadError(f"{where}: weights {name} is not an array of numbers") from None
        if a.ndim != len(shape) or not np.isfinite(a).all():
            raise BCLoadError(f"{where}: weights {name} must be a {len(shape)}-d array of finite numbers")
        for size, want in zip(a.shape, shape):
            want = dims.setdefault(want, size) if isinstance(want, str) else want
            if size != want:
                raise BCLoadError(f"{where}: weights {name} has shape {a.shape}, which does not fit "
                                  f"{nf} features and {N_ACTIONS} actions")


def load_bc(path, cfg: GridConfig | None = None) -> BCPlayer:
    p = Path(path)
    try:
        d = safejson.load_file(p, "BC player JSON file")
    except safejson.JSONFileError as e:
        raise BCLoadError(f"cannot read BC player: {e}. Valid form: bc:PATH to a JSON written by "
                          f"`narrow-road bc --out PATH`") from None
    return bc_from_json(d, str(path), cfg)


def bc_from_json(d, where: str, cfg: GridConfig | None = None) -> BCPlayer:
    """A BC player from its JSON object (as written by :meth:`BCPlayer.to_json`); ``where`` names the
    source in errors."""
    path = where
    if not isinstance(d, dict) or d.get("format") != FORMAT:
        raise BCLoadError(f"{path}: not a BC player file (format must be {FORMAT!r})")
    try:
        tc = GridConfig(*safejson.board_fields(d, str(path)))
    except safejson.JSONFileError as e:
        raise BCLoadError(str(e)) from None
    _check_weights(d, n_features(tc), str(path))
    if d.get("n_features") != n_features(tc):
        raise BCLoadError(f"{path}: written for {d.get('n_features')} features, this version uses {n_features(tc)}")
    if cfg is not None and cfg.n != tc.n:
        raise BCLoadError(f"{path}: fitted on n={tc.n} columns; the game has n={cfg.n} (a BC player's "
                          "features one-hot the column, so it plays only roads of the length it was fitted on)")
    meta = d.get("meta") or {}
    if not isinstance(meta, dict) or not isinstance(d.get("name", ""), str):
        raise BCLoadError(f"{path}: 'meta' must be an object and 'name' a string")
    meta = dict(meta)
    if cfg is not None and not np.array_equal(cfg.bay_mask, tc.bay_mask):
        # the features say whether my column / the next one has a pull-over cell, so another bay layout
        # is well defined - an extrapolation from the study's boards (a bay in every column)
        meta["extrapolated_bays"] = {"fitted": tc.bays, "played": cfg.bays}
        tc = cfg
    return BCPlayer(tc, d["kind"], d["weights"], name=d.get("name", f"bc:{path}"), meta=meta)


# ---- data -------------------------------------------------------------------------------------

@dataclass
class Moves:
    """The human moves of some games as one batch: observations (human side), actions, game index."""

    obs: Observation
    actions: np.ndarray
    game: np.ndarray


def game_moves(games: list[GameRecord], cfg: GridConfig, side: int = HUMAN) -> Moves:
    parts = []
    for gi, g in enumerate(games):
        if g.steps == 0:
            continue
        if g.n != cfg.n or (tuple(g.bays) if g.bays is not None else None) != cfg.bays:
            raise BCError(f"game {g.game_id}: grid n={g.n} bays={g.bays}, expected n={cfg.n} bays={cfg.bays}")
        a = np.asarray(g.agent_cells, np.int64)
        h = np.asarray(g.human_cells, np.int64)
        ap = np.concatenate([[NONE], a[:-1]])
        hp = np.concatenate([[NONE], h[:-1]])
        act = np.asarray(g.human_actions if side == HUMAN else g.agent_actions, np.int64)
        parts.append((a, h, ap, hp, np.arange(len(a)), act, np.full(len(a), gi)))
    if not parts:
        raise BCError("no moves to learn from (every game is empty)")
    a, h, ap, hp, t, act, gi = (np.concatenate([p[i] for p in parts]) for i in range(7))
    if side == HUMAN:
        obs = Observation(cfg, HUMAN, h, a, hp, ap, t, np.ones(len(a), bool))
    else:
        obs = Observation(cfg, 1 - HUMAN, a, h, ap, hp, t, np.ones(len(a), bool))
    legal = obs.legal
    bad = ~legal[np.arange(len(act)), np.clip(act, 0, 3)] | (act < 0) | (act > 3)
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        raise BCError(f"game {games[gi[i]].game_id}: move {int(t[i])} action {int(act[i])} is illegal there")
    return Moves(obs, act, gi)


def _scored_games(dataset: Dataset) -> list[GameRecord]:
    return [g for g in dataset.games if g.scored and g.steps > 0]


# ---- fitting ----------------------------------------------------------------------------------

def fit_logistic(X, legal, y, l2: float = 3.0) -> dict:
    from scipy.optimize import minimize  # scipy is heavy to import: loaded on first use
    F = X.shape[1]
    Y = np.zeros((len(y), N_ACTIONS))
    Y[np.arange(len(y)), y] = 1

    def f(w):
        W = w.reshape(F, N_ACTIONS)
        P = _masked_softmax(X @ W, legal)
        ll = np.log(np.maximum(P[np.arange(len(y)), y], _FLOOR)).sum()
        g = X.T @ (P - Y) + 2 * l2 * W
        return -ll + l2 * (W ** 2).sum(), g.ravel()

    res = minimize(f, np.zeros(F * N_ACTIONS), jac=True, method="L-BFGS-B", options={"maxiter": 500})
    return {"W": res.x.reshape(F, N_ACTIONS)}


def fit_mlp(X, legal, y, hidden: int = 32, epochs: int = 300, weight_decay: float = 1e-3,
            lr: float = 0.02, seed: int = 0) -> dict:
    import torch  # torch is heavy to import: loaded only when used
    torch.set_num_threads(1)
    g = torch.Generator().manual_seed(seed)
    Xt = torch.tensor(X, dtype=torch.float32)
    mask = torch.tensor(legal)
    yt = torch.tensor(y)
    F = X.shape[1]
    W1 = (torch.randn(F, hidden, generator=g) * (2.0 / F) ** 0.5).requires_grad_()
    b1 = torch.zeros(hidden, requires_grad=True)
    W2 = (torch.randn(hidden, N_ACTIONS, generator=g) * (1.0 / hidden) ** 0.5).requires_grad_()
    b2 = torch.zeros(N_ACTIONS, requires_grad=True)
    opt = torch.optim.Adam([W1, b1, W2, b2], lr=lr, weight_decay=weight_decay)
    for _ in range(epochs):
        opt.zero_grad()
        logits = torch.relu(Xt @ W1 + b1) @ W2 + b2
        logits = logits.masked_fill(~mask, -1e9)
        loss = torch.nn.functional.cross_entropy(logits, yt)
        loss.backward()
        opt.step()
    return {k: v.detach().numpy().astype(float) for k, v in (("W1", W1), ("b1", b1), ("W2", W2), ("b2", b2))}


def fit_bc(dataset: Dataset | list[GameRecord], cfg: GridConfig | None = None, kind: str = "logistic",
           seed: int = 0, epochs: int = 300, l2: float = 3.0, name: str | None = None) -> BCPlayer:
    """Fit a BC player on the human moves of the scored games of ``dataset``."""
    if kind not in KINDS:
        raise BCError(f"BC model kind must be one of {', '.join(KINDS)}, got {kind!r}")
    games = _scored_games(dataset) if isinstance(dataset, Dataset) else list(dataset)
    if not games:
        raise BCError("no scored games with moves to learn from")
    cfg = cfg or games[0].cfg
    m = game_moves(games, cfg)
    X, legal = features(m.obs), m.obs.legal
    w = fit_logistic(X, legal, m.actions, l2=l2) if kind == "logistic" else \
        fit_mlp(X, legal, m.actions, epochs=epochs, seed=seed)
    return BCPlayer(cfg, kind, w, name=name or f"bc-{kind}",
                    meta={"games": len(games), "moves": int(len(m.actions)), "seed": seed, "l2": l2,
                          "epochs": epochs if kind == "mlp" else None})


def policy_game_loglik(policy: Policy, games: list[GameRecord], cfg: GridConfig) -> np.ndarray:
    """(G,) log-likelihood of each game's human moves under a batch-independent policy with action_probs."""
    m = game_moves(games, cfg)
    policy.reset(cfg, HUMAN, len(m.actions), np.random.default_rng(0))
    p = policy.action_probs(m.obs)
    if p is None:
        raise BCError(f"{getattr(policy, 'name', policy)} gives no action probabilities (deterministic)")
    lp = np.log(np.maximum(p[np.arange(len(m.actions)), m.actions], _FLOOR))
    return np.bincount(m.game, weights=lp, minlength=len(games))


def _folds(n_games: int, k: int, seed: int) -> np.ndarray:
    if k < 2 or n_games < k:
        raise BCError(f"k-fold needs k >= 2 and at least k games (k={k}, games={n_games})")
    return fold_assignment(n_games, k, np.random.default_rng(seed))


def holdout_mask(n_games: int, k: int, seed: int, fold: int) -> np.ndarray:
    """(n_games,) bool: the games of ``fold`` in the k-fold assignment used by :func:`cross_validate_bc`
    (and the calibration's ``held_out_table``) for ``seed`` over the scored games."""
    if not 0 <= int(fold) < int(k):
        raise BCError(f"fold must be in 0..{k - 1} for k={k}, got {fold!r}")
    return _folds(n_games, int(k), int(seed)) == int(fold)


def fit_bc_excluding_fold(dataset: Dataset, k: int = 5, seed: int = 0, fold: int = 0, kind: str = "logistic",
                          epochs: int = 300, l2: float = 3.0) -> BCPlayer:
    """A BC player fitted on the scored games *outside* fold ``fold`` of the k-fold assignment (seed
    ``seed``); its meta records the split, so models built on it (e.g. a PPO player with a likelihood
    bonus) can be scored on the games it never saw."""
    games = _scored_games(dataset)
    held = holdout_mask(len(games), k, seed, fold)
    tr = [g for g, h in zip(games, held) if not h]
    player = fit_bc(tr, games[0].cfg, kind=kind, seed=seed, epochs=epochs, l2=l2,
                    name=f"bc-{kind}-excl-fold{fold}of{k}")
    player.meta["held_out"] = {"k": int(k), "seed": int(seed), "fold": int(fold), "games": int(held.sum()),
                               "of_games": len(games),
                               "assignment": "narrow_road.humans.laplace.fold_assignment(n_scored_games, k, "
                                             "numpy.random.default_rng(seed)) == fold"}
    return player


def cross_validate_bc(dataset: Dataset, k: int = 5, seed: int = 0, kind: str = "logistic", epochs: int = 300,
                      l2: float = 3.0, progress=None) -> dict[str, np.ndarray]:
    """k-fold by game: per-game held-out log-likelihood of BC, the Laplace models (with / without
    velocity, when the planning module is present) and the uniform model, on the same folds."""
    games = _scored_games(dataset)
    cfg = games[0].cfg if games else GridConfig()
    fold = _folds(len(games), k, seed)
    names = [f"bc-{kind}", "uniform", "laplace-vel", "laplace"]
    ll = {n: np.empty(len(games)) for n in names}
    for f in range(k):
        tr = [g for g, i in zip(games, fold) if i != f]
        te_idx = np.flatnonzero(fold == f)
        te = [games[i] for i in te_idx]
        player = fit_bc(tr, cfg, kind=kind, seed=seed, epochs=epochs, l2=l2)
        ll[f"bc-{kind}"][te_idx] = policy_game_loglik(player, te, cfg)
        ll["uniform"][te_idx] = policy_game_loglik(UniformRandomHuman(), te, cfg)
        for vel, n in ((True, "laplace-vel"), (False, "laplace")):
            lm = LaplaceModel.fit(Dataset(tr), velocity=vel, cfg=cfg)
            ll[n][te_idx] = _laplace_ll(lm, te)
        if progress is not None:
            progress(f + 1, k)
    return ll


def _laplace_ll(model, games):
    out = np.empty(len(games))
    for i, g in enumerate(games):
        a = np.asarray(g.agent_cells, np.int64)
        h = np.asarray(g.human_cells, np.int64)
        ap = np.concatenate([[NONE], a[:-1]])
        hp = np.concatenate([[NONE], h[:-1]])
        p = model.action_probs(a, h, ap, hp)
        out[i] = np.log(np.maximum(p[np.arange(len(h)), np.asarray(g.human_actions)], _FLOOR)).sum()
    return out


def load_moves_dataset(path) -> Dataset:
    """A study export (.json) or a toolkit dataset (.jsonl / .parquet); None = the shared study export."""
    if path is None:
        path = default_export_path()
        if path is None:
            raise BCError("no study export found; pass --export PATH (a study export or a dataset)")
    p = Path(path)
    if not p.is_file():
        raise BCError(f"no such file: {p}")
    if p.suffix in (".jsonl", ".parquet"):
        return read_dataset(p)
    return read_export(p).dataset


def fit_and_report(export, out, kind: str = "logistic", folds: int = 5, seed: int = 0, epochs: int = 300,
                   progress: bool = True, population: bool = False, extra_players: dict | None = None) -> dict:
    """Fit a BC player on all scored games, write it to ``out`` (None: nothing), and report held-out log-likelihood
    per move (k-fold by game) beside uniform and Laplace (and, with ``population=True``, the calibrated
    population of :func:`narrow_road.humans.calibrate.held_out_table`).  ``extra_players``:
    name -> humans Policy not fitted to these data (e.g. a PPO-trained human), scored on every game."""
    if isinstance(folds, bool) or not isinstance(folds, int) or (folds != 0 and folds < 2):
        raise BCError(f"folds must be 0 (skip the held-out score) or >= 2, got {folds!r}")
    if isinstance(epochs, bool) or not isinstance(epochs, int) or epochs < 1:
        raise BCError(f"epochs must be a positive integer, got {epochs!r}")
    ds = load_moves_dataset(export)
    games = _scored_games(ds)
    if not games:
        raise BCError(f"{export}: no scored games with moves")
    cfg = games[0].cfg
    moves = sum(g.steps for g in games)
    rows = []
    if folds:
        ll = cross_validate_bc(ds, k=folds, seed=seed, kind=kind, epochs=epochs)
        for n, v in ll.items():
            rows.append({"model": n, "moves": moves, "games": len(games), "mean_loglik": float(v.sum() / moves),
                         "note": "held-out"})
        if population:
            for r in held_out_table(ds, k=folds, rng=np.random.default_rng(seed), laplace=False):
                if r.model != "uniform":
                    rows.append({"model": r.model, "moves": r.moves, "games": r.games,
                                 "mean_loglik": r.ll_per_move, "note": "held-out (calibrated, same folds)"})
    for n, pol in (extra_players or {}).items():
        v = policy_game_loglik(pol, games, cfg)
        rows.append({"model": n, "moves": moves, "games": len(games), "mean_loglik": float(v.sum() / moves),
                     "note": "not fitted to these data"})
    player = fit_bc(ds, cfg, kind=kind, seed=seed, epochs=epochs, name=f"bc-{kind}")
    player.meta["held_out"] = rows
    player.meta["source"] = str(export) if export else "study export"
    if out is not None:          # None: report only, nothing written
        player.save(out)
    return {"out": None if out is None else str(out), "folds": folds, "seed": seed, "kind": kind, "held_out": rows,
            "games": len(games), "moves": moves}


__all__ = ["BCPlayer", "BCError", "BCLoadError", "fit_bc", "fit_bc_excluding_fold", "holdout_mask", "load_bc", "features", "n_features", "cross_validate_bc",
           "policy_game_loglik", "game_moves", "fit_and_report", "load_moves_dataset", "KINDS"]
