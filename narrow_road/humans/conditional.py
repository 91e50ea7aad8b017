"""Feature-based conditional human models: a mixture of multinomial logits over relative features.

A participant of type k chooses among its legal moves with

    P(a | s) = exp(theta_k[:, a] . phi(s)) / sum over legal b of exp(theta_k[:, b] . phi(s)),

``phi`` the relative features of :mod:`narrow_road.humans.features` (gap, in the way / pulled over,
bays here and ahead, both players' last moves, the step).  Unlike the Laplace tables these generalise to
states the training games never reached.  A model has K types with weights ``w``; every game draws one
type at :meth:`ConditionalHumans.reset` (a person who pushes once pushes all game) and ``action_probs``
is that participant's exact distribution.

Fitting (:func:`fit_conditional`): maximise the per-game mixture likelihood (each game's moves all come
from one type: ``sum_g log sum_k w_k prod_m P_k(a_m | s_m)``, the target of EM, maximised directly by
L-BFGS on exact numpy gradients) minus a ridge penalty ``ridge/2 |theta|^2``, optionally minus
``no_timeout`` times the no-timeout prior (see :mod:`narrow_road.humans.study_model`; its exact
gradient by the adjoint of the outcome chain, :class:`~narrow_road.humans.outcomes.TimeoutChains`), and
optionally minus
``outcome_weight`` times an *outcome term* (simulated method of moments, computed exactly rather than
by simulation, see :mod:`narrow_road.humans.outcomes`): for every agent in the training games, the sum
over the moments ``collision rate``, ``mean agent score`` and ``mean steps`` of
((predicted - real) / SE_real)^2, the prediction being the model's exact expected value against that
agent as played in the training logs (:func:`played_agent_probs`; torch gradients).  Only the training
games' outcomes enter, so in a leave-one-agent-out fold the held-out agent's outcomes never do.

Saved as JSON (``format: narrow-road/conditional-humans``): the feature names, one coefficient matrix
per type, the weights and a ``meta`` object (how it was fitted, its validation numbers).

What the leave-one-agent-out validation showed is recorded in the docstring of
:mod:`narrow_road.humans.study_model`.
"""
from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from narrow_road.agents.table import TablePolicy
from narrow_road.data import safejson
from narrow_road.data.records import Dataset, GameRecord
from narrow_road.files import write_atomic
from narrow_road.grid.rules import AGENT, HUMAN, N_ACTIONS, NONE, GridConfig, cell_name
from narrow_road.grid.states import state_index
from narrow_road.humans.features import (FEATURES, N_FEATURES, N_HIST, human_features,
                                         observation_features, trajectory_history, update_history)
from narrow_road.humans.outcomes import Chain, TimeoutChains, agent_probs_on, real_moments, timeout_torch, universe
from narrow_road.humans.type_tables import masked_softmax, type_probs as _type_probs, tables as _type_tables
from narrow_road.policy import Observation, Policy, sample_legal
from narrow_road.registry import make_agent

HISTORY_FEATURES = [i for i, f in enumerate(FEATURES) if f in ("me_wait2+", "me_wait4+", "me_upped", "way_upped",
                                                                "o_wait2+")]
FORMAT = "narrow-road/conditional-humans"
# the fields of a variant of this format, the trait model with a lapse / its reading of the agent's moves
# (:class:`narrow_road.humans.lapse.LapseHumans`): the model loader reads a file with either through that
# module (its key in narrow_road.MODEL_FORMATS is LAPSE_VARIANT), without importing it for a plain file
LAPSE_FIELD, FEATURES_FIELD = "lapse", "agent_move_features"
LAPSE_VARIANT = FORMAT + "+lapse"
DEFAULT_MOMENTS = ("collision", "agent_score", "steps")


class ConditionalModelError(ValueError):
    """A conditional model that cannot be fitted, loaded or played as asked; says what and where."""


class ConditionalHumans(Policy):
    """K-type mixture of multinomial logits on the human side (see module doc)."""

    def __init__(self, cfg: GridConfig, theta, weights=None, *, name: str = "conditional",
                 meta: dict | None = None, type_names: list[str] | None = None):
        theta = np.asarray(theta, float)
        if theta.ndim == 2:
            theta = theta[None]
        if theta.ndim != 3 or theta.shape[1:] != (N_FEATURES, N_ACTIONS):
            raise ConditionalModelError(
                f"coefficients must have shape (types, {N_FEATURES}, {N_ACTIONS}), got {theta.shape}")
        K = theta.shape[0]
        w = np.full(K, 1.0 / K) if weights is None else np.asarray(weights, float)
        if w.shape != (K,) or (w < 0).any() or not np.isfinite(w).all() or abs(w.sum() - 1) > 1e-6:
            raise ConditionalModelError(f"type weights must be {K} non-negative numbers summing to 1, got {w.tolist()}")
        if not np.isfinite(theta).all():
            raise ConditionalModelError("coefficients must be finite")
        self.model_cfg, self.theta, self.weights = cfg, theta, w / w.sum()
        self.name, self.meta = name, dict(meta or {})
        self.type_names = list(type_names) if type_names else [f"type{k}" for k in range(K)]
        self.type = np.zeros(0, np.int64)
        self.reads_velocity_index = True     # the table path reads Observation.velocity_index when given
        self.uses_history = bool(np.abs(theta[:, HISTORY_FEATURES]).max() > 0)
        self.batch_independent = K == 1 and not self.uses_history
        self.hist = np.zeros((0, N_HIST), np.int64)
        self._hist_t = np.zeros(0, np.int64)

    @property
    def k(self) -> int:
        return self.theta.shape[0]

    # ---- Policy ----------------------------------------------------------------------------
    def _check_cfg(self, cfg: GridConfig) -> None:
        """Any board: the features are relative (gap, bays here / ahead, progress as a share of the
        road), so a model fitted on one board plays another - an extrapolation, noted in ``extrapolated``."""
        m = self.model_cfg
        self.extrapolated = (cfg.n, cfg.bays) != (m.n, m.bays)

    def reset(self, cfg: GridConfig, side: int, batch: int, rng: np.random.Generator) -> None:
        if side != HUMAN:
            raise ConditionalModelError(f"{self.name} plays the human side only")
        self._check_cfg(cfg)
        super().reset(cfg, side, batch, rng)
        self.hist = np.zeros((batch, N_HIST), np.int64)
        self._hist_t = np.zeros(batch, np.int64)
        if self.k == 1:
            self.type = np.zeros(batch, np.int64)
        else:
            cw = np.cumsum(self.weights)
            self.type = np.minimum(np.searchsorted(cw, rng.random(batch) * cw[-1], side="right"), self.k - 1)

    def compact(self, keep) -> None:
        self.type = self.type[keep]
        if self.uses_history:
            self.hist, self._hist_t = self.hist[keep], self._hist_t[keep]

    def _history(self, obs: Observation) -> np.ndarray | None:
        """The per-game history at ``obs``: each game's move is folded in once, when its ``obs.t`` changes
        (``t == 0`` starts afresh)."""
        if not self.uses_history:
            return None
        B = len(obs.me)
        if len(self.hist) != B:   # not reset for this batch (e.g. a likelihood call): start fresh
            self.hist, self._hist_t = np.zeros((B, N_HIST), np.int64), np.zeros(B, np.int64)
        t = np.asarray(obs.t, np.int64)
        new = t != self._hist_t
        if new.any():   # a game whose step changed has moved once more (the pilot's epochs may skip steps)
            upd = update_history(obs.cfg, self.hist[new], obs.agent[new], obs.human[new],
                                 obs.agent_prev[new], obs.human_prev[new])
            self.hist[new] = np.where((t[new] == 0)[:, None], 0, upd)
            self._hist_t[new] = t[new]
        return self.hist

    def participant_types(self) -> list[str]:
        return [self.type_names[i] for i in self.type]

    def type_probs(self, X: np.ndarray, legal: np.ndarray) -> np.ndarray:
        """(K, B, 4) every type's action probabilities for features X (B, F)."""
        return _type_probs(self.theta, X, legal)

    def _tables(self, cfg: GridConfig):
        """(map velocity index -> universe position (-1 outside), (K, T_TAB, U, 4) probabilities) of a
        Markov model on ``cfg``: every type's action probabilities at every reachable state and step
        (the features stop changing at step ``T_TAB - 1``), once per board
        (:func:`narrow_road.humans.type_tables.tables`: the shipped model's are precomputed)."""
        key = (cfg.n, cfg.bays)
        cache = self.__dict__.setdefault("_tab_cache", {})
        if key not in cache:
            cache[key] = _type_tables(cfg, self.theta)
        return cache[key]

    def action_probs(self, obs: Observation) -> np.ndarray:
        if not self.uses_history and (self.k == 1 or len(self.type) == len(obs.me)):
            pos, P = self._tables(obs.cfg)
            vi = obs.velocity_index
            if vi is None:
                vi = state_index(obs.cfg, obs.agent, obs.human, obs.agent_prev, obs.human_prev, velocity=True)
            p = pos[vi]
            ok = p >= 0
            t = np.minimum(np.asarray(obs.t, np.int64), P.shape[1] - 1)
            if ok.all():
                return P[0, t, p] if self.k == 1 else P[self.type, t, p]
            if ok.any():   # states off the table (finished games' collision cells...): only those from features
                out = np.empty((len(p), N_ACTIONS))
                out[ok] = P[0, t[ok], p[ok]] if self.k == 1 else P[self.type[ok], t[ok], p[ok]]
                bad = ~ok
                act = np.asarray(obs.active, bool)
                idle = bad & ~act      # a finished game's move is never played: any legal distribution will do
                if idle.any():
                    lg = obs.cfg.legal[obs.side, obs.me[idle]].astype(float)
                    out[idle] = lg / lg.sum(axis=1, keepdims=True)
                    bad &= act
                    if not bad.any():
                        return out
                sub = Observation(obs.cfg, obs.side, obs.me[bad], obs.other[bad], obs.me_prev[bad],
                                  obs.other_prev[bad], np.asarray(obs.t)[bad], act[bad])
                X = observation_features(sub, None)
                if self.k == 1:
                    out[bad] = masked_softmax(X @ self.theta[0], sub.legal)
                else:
                    out[bad] = masked_softmax(np.einsum("bf,bfa->ba", X, self.theta[self.type[bad]]), sub.legal)
                return out
        X = observation_features(obs, self._history(obs))
        legal = obs.legal
        if self.k == 1 or len(self.type) != len(X):
            if self.k > 1:   # no drawn participants for this batch: the population average
                return np.einsum("k,kba->ba", self.weights, self.type_probs(X, legal))
            return masked_softmax(X @ self.theta[0], legal)
        logits = np.einsum("bf,bfa->ba", X, self.theta[self.type])
        return masked_softmax(logits, legal)

    def act(self, obs: Observation, rng: np.random.Generator) -> np.ndarray:
        if obs.side != HUMAN:
            raise ConditionalModelError(f"{self.name} plays the human side only")
        return sample_legal(obs.legal, self.action_probs(obs), rng)

    # ---- likelihood ------------------------------------------------------------------------
    def game_loglik(self, games: list[GameRecord], cfg: GridConfig | None = None) -> np.ndarray:
        """(G,) log-likelihood of each game's human moves under the mixture (types per game)."""
        mv = moves(games, games[0].cfg if games else self.model_cfg, history=self.uses_history)
        if mv.n_moves == 0:
            return np.zeros(len(games))
        P = self.type_probs(mv.X, mv.legal)[:, np.arange(mv.n_moves), mv.y]      # (K, M)
        L = np.zeros((self.k, len(games)))
        np.add.at(L.T, mv.game, np.log(np.maximum(P, 1e-300)).T)
        m = L.max(axis=0)
        return m + np.log(np.einsum("k,kg->g", self.weights, np.exp(L - m)))

    # ---- persistence -----------------------------------------------------------------------
    def to_json(self) -> dict:
        c = self.model_cfg
        return {"format": FORMAT, "name": self.name, "n": c.n, "bays": list(c.bays) if c.bays is not None else None,
                "features": list(FEATURES), "actions": ["advance", "stay", "down", "up"],
                "types": [{"name": nm, "weight": float(w), "coef": np.round(th, 8).tolist()}
                          for nm, w, th in zip(self.type_names, self.weights, self.theta)],
                "meta": self.meta}

    def save(self, path) -> Path:
        return write_atomic(path, json.dumps(self.to_json(), indent=1) + "\n")

    @classmethod
    def from_json(cls, d, where: str = "model") -> "ConditionalHumans":
        if not isinstance(d, dict) or d.get("format") != FORMAT:
            got = d.get("format") if isinstance(d, dict) else type(d).__name__
            raise ConditionalModelError(f"{where}: not a narrow-road conditional humans file "
                                        f"(expected \"format\": \"{FORMAT}\", got {got!r})")
        try:
            cfg = GridConfig(n=int(d["n"]), bays=tuple(d["bays"]) if d.get("bays") is not None else None)
            feats, types = d["features"], d["types"]
            if list(feats) != list(FEATURES):
                raise ValueError(f"features {feats} are not this version's {list(FEATURES)}")
            if not isinstance(types, list) or not types:
                raise ValueError("'types' must be a non-empty list")
            theta = np.array([t["coef"] for t in types], dtype=float)
            weights = np.array([t["weight"] for t in types], dtype=float)
            names = [str(t.get("name", f"type{i}")) for i, t in enumerate(types)]
        except (KeyError, TypeError, ValueError) as e:
            raise ConditionalModelError(f"{where}: bad or missing field ({e})") from None
        meta = d.get("meta") or {}
        if not isinstance(meta, dict):
            raise ConditionalModelError(f"{where}: 'meta' must be an object")
        try:
            return cls(cfg, theta, weights, name=str(d.get("name") or "conditional"), meta=meta, type_names=names)
        except ConditionalModelError as e:
            raise ConditionalModelError(f"{where}: {e}") from None

    @classmethod
    def load(cls, path) -> "ConditionalHumans":
        path = Path(path)
        if not path.exists():
            raise ConditionalModelError(f"model file {path} does not exist")
        try:
            d = safejson.load_file(path, "conditional model JSON file")
        except safejson.JSONFileError as e:
            raise ConditionalModelError(f"model file is not valid JSON: {e}") from None
        return cls.from_json(d, where=str(path))


# ---- training data --------------------------------------------------------------------------

@dataclass
class Moves:
    """The human moves of some games as a fit sees them: features, legal moves, the move, the game."""

    X: np.ndarray       # (M, F)
    legal: np.ndarray   # (M, 4)
    y: np.ndarray       # (M,)
    game: np.ndarray    # (M,) index of the game in the list given

    @property
    def n_moves(self) -> int:
        return len(self.y)


def moves(games: list[GameRecord], cfg: GridConfig, history: bool = True) -> Moves:
    """Features, legal masks and actions of the human moves of ``games`` (checked against ``cfg``);
    ``history=False`` leaves the history features at zero.  One feature call for all games."""
    A, H, AP, HP, Y, TT, GI, HIST = [], [], [], [], [], [], [], []
    for i, g in enumerate(games):
        if (g.n, tuple(g.bays) if g.bays is not None else None) != (cfg.n, cfg.bays):
            raise ConditionalModelError(f"game {g.game_id}: grid n={g.n} bays={g.bays} is not the model's "
                                        f"n={cfg.n} bays={cfg.bays}")
        T = g.steps
        if T == 0:
            continue
        a = np.asarray(g.agent_cells, np.int64)
        h = np.asarray(g.human_cells, np.int64)
        y = np.asarray(g.human_actions, np.int64)
        if len(a) != T or len(h) != T or len(y) != T:
            raise ConditionalModelError(f"game {g.game_id}: cells and actions of different lengths")
        A.append(a), H.append(h), Y.append(y), TT.append(np.arange(T)), GI.append(np.full(T, i))
        AP.append(np.concatenate([[NONE], a[:-1]])), HP.append(np.concatenate([[NONE], h[:-1]]))
        if history:
            HIST.append(trajectory_history(cfg, a, h))
    if not A:
        return Moves(np.zeros((0, N_FEATURES)), np.zeros((0, 4), bool), np.zeros(0, np.int64), np.zeros(0, np.int64))
    a, h, ap, hp, y, tt, gi = (np.concatenate(v) for v in (A, H, AP, HP, Y, TT, GI))
    legal = cfg.legal[HUMAN, h]
    bad = (y < 0) | (y >= N_ACTIONS)
    bad |= ~legal[np.arange(len(y)), np.clip(y, 0, N_ACTIONS - 1)]
    if bad.any():
        k = int(np.flatnonzero(bad)[0])
        raise ConditionalModelError(f"game {games[gi[k]].game_id}, move {int(tt[k])}: illegal human action "
                                    f"{int(y[k])} from {cell_name(cfg, int(h[k]))}")
    X = human_features(cfg, a, h, ap, hp, tt, np.concatenate(HIST) if history else None)
    return Moves(X, legal, y, gi)


def played_agent_probs(games: list[GameRecord], cfg: GridConfig, table: dict | None = None) -> np.ndarray:
    """(U, 4) the agent as its logged moves show it, on every state of :func:`outcomes.universe`: the
    observed action frequencies where the logs have the state; elsewhere the ``table`` (a study table
    ``{key: label}``) if given and every logged move agrees with it, else a uniform legal move."""
    a, h, ap, hp, idx, _ = universe(cfg)
    U = len(a)
    counts = np.zeros((U, N_ACTIONS))
    for g in games:
        if g.steps == 0:
            continue
        ga = np.asarray(g.agent_cells, np.int64)
        gh = np.asarray(g.human_cells, np.int64)
        gap_ = np.concatenate([[NONE], ga[:-1]])
        ghp = np.concatenate([[NONE], gh[:-1]])
        gi = state_index(cfg, ga, gh, gap_, ghp, velocity=True)
        pos = np.minimum(np.searchsorted(idx, gi), U - 1)
        ok = (idx[pos] == gi) & (ga != cfg.goal[AGENT])
        np.add.at(counts, (pos[ok], np.asarray(g.agent_actions, np.int64)[ok]), 1.0)
    fallback = None
    if table is not None:
        tp = agent_probs_on(cfg, TablePolicy(cfg, table, fallback="stay"))
        seen = counts.sum(axis=1) > 0
        if (counts[seen] * (1 - tp[seen])).sum() == 0:
            fallback = tp
    if fallback is None:
        fallback = cfg.legal[AGENT, a].astype(float)
        fallback /= fallback.sum(axis=1, keepdims=True)
    seen = counts.sum(axis=1) > 0
    p = np.where(seen[:, None], counts / np.maximum(counts.sum(axis=1, keepdims=True), 1), fallback)
    parked = a == cfg.goal[AGENT]
    p[parked] = 0.0
    p[parked, 1] = 1.0
    return p


def _export_tables(dataset: Dataset) -> dict:
    """The agents' tables of the study export the dataset was read from, when it was one."""
    src = getattr(dataset, "source", "") or ""
    if not src.endswith(".json"):
        return {}
    # the study export's reader (data.study, and data.validate) only for a fit: playing a model needs neither
    # (tests/test_layers.py: LAZY_FOR_STARTUP)
    from narrow_road.data.study import read_export
    try:
        return read_export(src).tables
    except Exception:  # noqa: BLE001 - no tables: the logs alone describe the agents
        return {}


# ---- fitting --------------------------------------------------------------------------------

@dataclass
class FitConfig:
    """How :func:`fit_conditional` fits.  types: K; ridge: L2 on the coefficients (per type);
    outcome_weight: weight of the outcome (method of moments) term, 0 = moves only; moments: which
    expected outcomes it matches; max_iter: L-BFGS iterations; restarts (K > 1): the number of jittered
    starts of the moves-only fit, the one of highest likelihood kept (the mixture likelihood has several
    local maxima: on the study's games the starts land on 2-5 of them, up to ~15 log-likelihood apart);
    screen > 0 (with restarts > 1): each start runs only ``screen`` iterations, and the ``keep`` most
    likely are run to convergence."""

    types: int = 1
    ridge: float = 1.0
    outcome_weight: float = 0.0
    moments: tuple[str, ...] = DEFAULT_MOMENTS
    max_iter: int = 400
    spread: float = 1.0
    history: bool = False
    extra: dict = field(default_factory=dict)
    no_timeout: float = 0.0
    probes: tuple[str, ...] = ()
    restarts: int = 1
    screen: int = 0
    keep: int = 3


# the no-timeout prior's probe agents (FitConfig.no_timeout): the toolkit's rule agents that yield or wait,
# none of them an agent of the study (its four are aggressive, semi-aggressive, random, semi-careful)
NO_TIMEOUT_PROBES = ("careful", "theorem-B", "theorem-B-yield")


def _agents_for(games: list[GameRecord], cfg: GridConfig, tables: dict) -> dict[str, tuple]:
    out = {}
    by: dict[str, list] = {}
    for g in games:
        if g.behavior is not None:
            by.setdefault(g.behavior, []).append(g)
    for b, gs in sorted(by.items()):
        if len(gs) < 2:
            continue
        chain = Chain.build(cfg, played_agent_probs(gs, cfg, tables.get(b)))
        out[b] = (chain, real_moments(gs))
    return out


# True: the move likelihood on sparse features, and the no-timeout prior without an outcome term in
# numpy with its exact adjoint gradient (outcomes.TimeoutChains); False: the old way (dense features,
# the prior through torch autograd), kept for scripts/bench_humans.py - the same fit, slower
_fast_fit = True


def _last_max(z: np.ndarray) -> np.ndarray:
    """max over the last axis of length 4 (slices: far cheaper than a reduction over a short axis)."""
    return np.maximum(np.maximum(z[..., 0], z[..., 1]), np.maximum(z[..., 2], z[..., 3]))[..., None]


def _last_sum(z: np.ndarray) -> np.ndarray:
    return (z[..., 0] + z[..., 1] + z[..., 2] + z[..., 3])[..., None]


def _softmax4(z: np.ndarray) -> np.ndarray:
    """Softmax over the last axis (length 4; -inf = an illegal move, probability 0)."""
    ez = np.exp(z - _last_max(z))
    return ez / _last_sum(ez)


def _moves_objective(mv: Moves, G: int, K: int, ridge: float):
    """fg(x) -> (loss, gradient) of the negative per-game mixture log-likelihood plus the ridge penalty,
    ``x`` = (theta (K, F, 4) flat, log-weights of types 1..K-1 against type 0), in numpy.  The moves
    share few distinct (features, legal moves) rows (about a quarter), so the types' probabilities are
    computed once per distinct row (sparse features: most are 0/1 indicators, all K types in one
    product) and the gradient is gathered per row."""
    if not _fast_fit:
        return _moves_objective_dense(mv, G, K, ridge)
    from scipy import sparse  # scipy is heavy to import: loaded only when used
    F, M = mv.X.shape[1], len(mv.y)
    rows, inv = np.unique(np.hstack([mv.X, mv.legal]), axis=0, return_inverse=True)
    inv = inv.reshape(-1)
    Ru = len(rows)
    Xs = sparse.csr_matrix(rows[:, :F])
    XsT = Xs.T.tocsr()
    neg = np.where(rows[:, F:] > 0, 0.0, -np.inf)[:, None, :]             # (Ru, 1, 4)
    k = np.arange(K)[None]
    at_y = ((inv[:, None] * K + k) * N_ACTIONS + mv.y[:, None]).ravel()   # (M K) into (Ru, K, 4)
    at_row = (inv[:, None] * K + k).ravel()                                # (M K) into (Ru, K)
    to_game = (k * G + mv.game[:, None]).ravel()                           # (M K) into (K, G)
    nth = K * F * N_ACTIONS

    def fg(x):
        th = x[:nth].reshape(K, F, N_ACTIONS)
        lw = np.concatenate([[0.0], x[nth:]])
        logw = lw - np.logaddexp.reduce(lw)
        z = (Xs @ th.transpose(1, 0, 2).reshape(F, K * N_ACTIONS)).reshape(Ru, K, N_ACTIONS) + neg
        zm = _last_max(z)
        ez = np.exp(z - zm)
        se = _last_sum(ez)
        P = ez / se                                                            # (Ru, K, 4)
        lp = np.maximum(z.ravel()[at_y] - (zm + np.log(se)).ravel()[at_row], math.log(1e-300))   # (M K)
        L = np.bincount(to_game, lp, minlength=K * G).reshape(K, G)
        A = L + logw[:, None]
        m = A.max(axis=0)
        lse = m + np.log(np.exp(A - m).sum(axis=0))
        R = np.exp(A - lse)                                                    # (K, G) posteriors
        loss = -lse.sum() + 0.5 * ridge * (th ** 2).sum()
        Rm = R.T[mv.game].ravel()                                              # (M K)
        B1 = np.bincount(at_y, Rm, minlength=Ru * K * N_ACTIONS).reshape(Ru, K, N_ACTIONS)
        Y = B1 - P * _last_sum(B1)                 # sum over the row's moves of R (onehot(y) - P)
        gth = -(XsT @ Y.reshape(Ru, K * N_ACTIONS)).reshape(F, K, N_ACTIONS).transpose(1, 0, 2) + ridge * th
        gw = -(R.sum(axis=1) - G * np.exp(logw))[1:]
        return loss, np.concatenate([gth.ravel(), gw])

    return fg


def _moves_objective_dense(mv: Moves, G: int, K: int, ridge: float):
    """:func:`_moves_objective` as it was before the sparse features (the old way of
    ``scripts/bench_humans.py``)."""
    F = mv.X.shape[1]
    X, y, game = mv.X, mv.y, mv.game
    neg = np.where(mv.legal, 0.0, -np.inf)
    onehot = np.zeros((len(y), N_ACTIONS))
    onehot[np.arange(len(y)), y] = 1.0
    nth = K * F * N_ACTIONS

    def fg(x):
        th = x[:nth].reshape(K, F, N_ACTIONS)
        lw = np.concatenate([[0.0], x[nth:]])
        logw = lw - np.logaddexp.reduce(lw)
        z = np.stack([X @ th[k] for k in range(K)]) + neg
        z = z - z.max(axis=2, keepdims=True)
        ez = np.where(np.isfinite(z), np.exp(z), 0.0)
        P = ez / ez.sum(axis=2, keepdims=True)
        lp = np.log(np.maximum(P[:, np.arange(len(y)), y], 1e-300))            # (K, M)
        L = np.zeros((K, G))
        for k in range(K):
            L[k] = np.bincount(game, lp[k], minlength=G)
        A = L + logw[:, None]
        m = A.max(axis=0)
        lse = m + np.log(np.exp(A - m).sum(axis=0))
        R = np.exp(A - lse)                                                    # (K, G) posteriors
        loss = -lse.sum() + 0.5 * ridge * (th ** 2).sum()
        Rm = R[:, game]                                                        # (K, M)
        gth = -np.stack([X.T @ (Rm[k][:, None] * (onehot - P[k])) for k in range(K)]) + ridge * th
        gw = -(R.sum(axis=1) - G * np.exp(logw))[1:]
        return loss, np.concatenate([gth.ravel(), gw])

    return fg


def _fit_moves_numpy(mv: Moves, G: int, K: int, ridge: float, x0: np.ndarray, max_iter: int):
    """Maximise the per-game mixture likelihood minus the ridge penalty (numpy value and gradient,
    L-BFGS): returns (theta (K, F, 4), weights (K,), scipy result)."""
    from scipy.optimize import minimize  # scipy is heavy to import: loaded only when used
    nth = K * mv.X.shape[1] * N_ACTIONS
    res = minimize(_moves_objective(mv, G, K, ridge), x0, jac=True, method="L-BFGS-B", options={"maxiter": max_iter})
    th = res.x[:nth].reshape(K, mv.X.shape[1], N_ACTIONS)
    lw = np.concatenate([[0.0], res.x[nth:]])
    return th, np.exp(lw - np.logaddexp.reduce(lw)), res


def fit_conditional(dataset: Dataset | list[GameRecord], cfg: GridConfig | None = None,
                    fit: FitConfig | None = None, rng: np.random.Generator | None = None, *,
                    agents: dict | None = None, name: str = "conditional") -> ConditionalHumans:
    """Fit a :class:`ConditionalHumans` on the scored games (see module doc).  ``agents`` (behavior ->
    (Chain, real moments)) overrides the agents as played that the outcome term uses."""
    fit = fit or FitConfig()
    rng = np.random.default_rng(0) if rng is None else rng
    games = [g for g in (dataset.games if isinstance(dataset, Dataset) else dataset) if g.scored]
    if not games:
        raise ConditionalModelError("no scored games to fit on")
    cfg = cfg or games[0].cfg
    mv = moves(games, cfg, history=fit.history)
    if fit.history and (fit.outcome_weight > 0 or fit.no_timeout > 0):
        raise ConditionalModelError("the outcome and no-timeout terms need a Markov model: history features "
                                    "with outcome_weight or no_timeout > 0 are not supported")
    K, F, G = int(fit.types), N_FEATURES, len(games)
    if K < 1:
        raise ConditionalModelError(f"types must be >= 1, got {K}")
    if int(fit.restarts) < 1:
        raise ConditionalModelError(f"restarts must be >= 1, got {fit.restarts}")
    # start: one type from zeros; K types spread along 'advance' around the one-type solution, jittered;
    # with restarts > 1 the moves-only fit runs from that many jitters and the best likelihood is kept
    starts = []
    if K == 1:
        theta, w, res = _fit_moves_numpy(mv, G, K, fit.ridge, np.zeros(F * N_ACTIONS), fit.max_iter)
    else:
        base = fit_conditional(games, cfg, FitConfig(1, fit.ridge, 0.0, fit.moments, fit.max_iter,
                                                     history=fit.history), rng)
        best, pool = None, []
        screened = fit.screen > 0 and fit.restarts > 1
        for _ in range(int(fit.restarts)):
            th = np.repeat(base.theta, K, axis=0)
            shift = np.linspace(-fit.spread, fit.spread, K)
            th[:, FEATURES.index("bias"), 0] += shift
            for f in ("way1", "way2", "bway1", "bway2"):
                th[:, FEATURES.index(f), 0 if f.startswith("way") else 3] += shift
            th += 0.01 * rng.standard_normal(th.shape)
            if not fit.history:
                th[:, HISTORY_FEATURES] = 0.0
            x0 = np.concatenate([th.ravel(), np.zeros(K - 1)])
            cand = _fit_moves_numpy(mv, G, K, fit.ridge, x0, fit.screen if screened else fit.max_iter)
            starts.append(float(cand[2].fun))
            if screened:
                pool.append(cand)
            elif best is None or cand[2].fun < best[2].fun:
                best = cand
        if screened:   # finish the most likely few of the screened starts
            for cand in sorted(pool, key=lambda c: c[2].fun)[:int(fit.keep)]:
                x0 = np.concatenate([cand[0].ravel(), np.log(cand[1][1:] / cand[1][0])])
                done = _fit_moves_numpy(mv, G, K, fit.ridge, x0, fit.max_iter)
                if best is None or done[2].fun < best[2].fun:
                    best = done
        theta, w, res = best
    if fit.outcome_weight > 0 or (fit.no_timeout > 0 and not _fast_fit):
        theta, w, res = _fit_with_outcomes(dataset, games, cfg, mv, fit, agents,
                                           np.concatenate([theta.ravel(), np.log(w[1:] / w[0])]))
    elif fit.no_timeout > 0:
        theta, w, res = _fit_no_timeout_numpy(cfg, mv, fit, G, np.concatenate([theta.ravel(), np.log(w[1:] / w[0])]))
    if not fit.history:   # their features were zero: keep the model Markov exactly
        theta[:, HISTORY_FEATURES] = 0.0
    order = np.argsort(-w, kind="stable")
    meta = {"fitted_on": {"games": G, "moves": int(mv.n_moves),
                          "behaviors": sorted({g.behavior for g in games if g.behavior})},
            "fit": {"types": K, "ridge": fit.ridge, "history": fit.history, "outcome_weight": fit.outcome_weight,
                    "no_timeout": fit.no_timeout, "probes": list(fit.probes or NO_TIMEOUT_PROBES) if fit.no_timeout else [],
                    "moments": list(fit.moments), "objective": float(res.fun), "iterations": int(res.nit),
                    "restarts": int(fit.restarts), "start_objectives": [round(v, 4) for v in starts],
                    "converged": bool(res.success)}}
    return ConditionalHumans(cfg, theta[order], w[order], name=name, meta=meta)


def _probe_chains(cfg: GridConfig, specs) -> list:
    """The no-timeout prior's probe agents as outcome chains on ``cfg`` (cached per board and probes)."""
    key = (cfg, tuple(specs))
    if key not in _PROBE_CACHE:
        _PROBE_CACHE[key] = [Chain.build(cfg, agent_probs_on(cfg, make_agent(spec, cfg))) for spec in specs]
    return _PROBE_CACHE[key]


_PROBE_CACHE: dict = {}


def _universe_features(cfg: GridConfig):
    """(X (T', U, F), legal (U, 4)): the human's features in every state of :func:`outcomes.universe` at
    steps 0..T'-1, T' the first step from which they no longer change (so step t >= T' - 1 reads row
    T' - 1, as :func:`outcomes.timeout_grad` does); cached per board."""
    key = cfg
    if key not in _UFEAT_CACHE:
        ua, uh, uap, uhp, _, _ = universe(cfg)
        T, U = cfg.max_steps, len(ua)
        X = human_features(cfg, np.tile(ua, T), np.tile(uh, T), np.tile(uap, T), np.tile(uhp, T),
                           np.repeat(np.arange(T), U)).reshape(T, U, N_FEATURES)
        t0 = T - 1
        while t0 > 0 and np.array_equal(X[t0 - 1], X[T - 1]):
            t0 -= 1
        _UFEAT_CACHE[key] = (np.ascontiguousarray(X[:t0 + 1]), cfg.legal[HUMAN, uh])
    return _UFEAT_CACHE[key]


_UFEAT_CACHE: dict = {}


def _no_timeout_objective(cfg: GridConfig, K: int, G: int, specs):
    """fg(th (K, F, 4), w (K,)) -> (the no-timeout prior's negative log-likelihood
    ``-G sum_probes log(1 - P_timeout(probe))``, d/dth, d/dw), exact, in numpy: the human's move
    probabilities only on the states the probes can reach (sparse features), the chain and its adjoint
    by :class:`~narrow_road.humans.outcomes.TimeoutChains`."""
    from scipy import sparse  # scipy is heavy to import: loaded only when used

    tc = TimeoutChains(_probe_chains(cfg, specs))
    Xu, legal_u = _universe_features(cfg)
    Tp, _, F = Xu.shape
    L = len(tc.states)
    Xs = sparse.csr_matrix(Xu[:, tc.states].reshape(Tp * L, F))              # rows (step, state)
    XsT = Xs.T.tocsr()
    neg = np.tile(np.where(legal_u[tc.states], 0.0, -np.inf)[:, None, :], (Tp, 1, 1))     # (T' L, 1, 4)

    def fg(th, w):
        z = (Xs @ th.transpose(1, 0, 2).reshape(F, K * N_ACTIONS)).reshape(Tp * L, K, N_ACTIONS) + neg
        ph = _softmax4(z).reshape(Tp, L, K, N_ACTIONS)
        P, st = tc.forward(ph)                                            # (probes, K)
        p_to = P @ w
        cap = np.minimum(p_to, 1 - 1e-12)                                 # torch.clamp: no gradient above
        loss = float(-G * np.log1p(-cap).sum())
        c = np.where(p_to <= 1 - 1e-12, G / (1 - cap), 0.0)              # (probes,)
        gph = tc.backward(ph, st, c[:, None] * w[None, :])
        gz = ph * (gph - _last_sum(gph * ph))                             # (T', L, K, 4)
        gth = (XsT @ gz.reshape(Tp * L, K * N_ACTIONS)).reshape(F, K, N_ACTIONS).transpose(1, 0, 2)
        return loss, gth, c @ P

    return fg


def _fit_no_timeout_numpy(cfg: GridConfig, mv: Moves, fit: FitConfig, G: int, x0: np.ndarray):
    """The move likelihood plus ``no_timeout`` x the no-timeout prior (no outcome term), maximised by
    L-BFGS on the exact numpy gradient; the objective of :func:`_fit_with_outcomes` with
    ``outcome_weight = 0``, started from the moves-only solution ``x0``."""
    from scipy.optimize import minimize  # scipy is heavy to import: loaded only when used
    K, F = int(fit.types), N_FEATURES
    nth = K * F * N_ACTIONS
    moves_fg = _moves_objective(mv, G, K, fit.ridge)
    prior_fg = _no_timeout_objective(cfg, K, G, fit.probes or NO_TIMEOUT_PROBES)

    def fg(x):
        loss, g = moves_fg(x)
        th = x[:nth].reshape(K, F, N_ACTIONS)
        lw = np.concatenate([[0.0], x[nth:]])
        w = np.exp(lw - np.logaddexp.reduce(lw))
        pl, pth, pw = prior_fg(th, w)
        g = g.copy()
        g[:nth] += fit.no_timeout * pth.ravel()
        g[nth:] += fit.no_timeout * (w * (pw - w @ pw))[1:]       # through w = softmax(0, x[nth:])
        return loss + fit.no_timeout * pl, g

    res = minimize(fg, x0, jac=True, method="L-BFGS-B", options={"maxiter": fit.max_iter})
    th = res.x[:nth].reshape(K, F, N_ACTIONS)
    lw = np.concatenate([[0.0], res.x[nth:]])
    return th, np.exp(lw - np.logaddexp.reduce(lw)), res


def _fit_with_outcomes(dataset, games, cfg, mv, fit: FitConfig, agents, x0):
    """The move likelihood plus ``outcome_weight`` x the outcome term (torch gradients through the
    exact outcome chain), started from the moves-only solution ``x0``."""
    import torch  # torch is heavy to import: loaded only when used
    from scipy.optimize import minimize  # scipy is heavy to import: loaded only when used

    torch.set_num_threads(1)
    K, F, G = int(fit.types), N_FEATURES, len(games)
    dt = torch.float64
    X = torch.as_tensor(mv.X, dtype=dt)
    neg = torch.as_tensor(np.where(mv.legal, 0.0, -1e30), dtype=dt)
    y = torch.as_tensor(mv.y)
    gidx = torch.as_tensor(mv.game)
    if fit.outcome_weight <= 0:
        agents = {}
    elif agents is None:
        tables = _export_tables(dataset) if isinstance(dataset, Dataset) else {}
        agents = _agents_for(games, cfg, tables)
    probes = []
    if fit.no_timeout > 0:
        probes = [Chain.build(cfg, agent_probs_on(cfg, make_agent(spec, cfg))) for spec in
                  (fit.probes or NO_TIMEOUT_PROBES)]
    ua, uh, uap, uhp, _, _ = universe(cfg)
    T = cfg.max_steps
    tt = np.repeat(np.arange(T), len(ua))
    Xu = human_features(cfg, np.tile(ua, T), np.tile(uh, T), np.tile(uap, T), np.tile(uhp, T), tt)
    Xu = torch.as_tensor(Xu.reshape(T, len(ua), F), dtype=dt)
    neg_u = torch.as_tensor(np.where(cfg.legal[HUMAN, uh], 0.0, -1e30), dtype=dt)
    targets = {b: {m: real[m] for m in fit.moments} for b, (_, real) in agents.items()}
    nth = K * F * N_ACTIONS

    def objective(v):
        th = v[:nth].reshape(K, F, N_ACTIONS)
        logw = torch.log_softmax(torch.cat([torch.zeros(1, dtype=dt), v[nth:]]), 0)
        logits = torch.einsum("mf,kfa->kma", X, th) + neg
        lp = torch.log_softmax(logits, dim=2).gather(2, y[None, :, None].expand(K, -1, 1))[..., 0]
        L = torch.zeros(K, G, dtype=dt).index_add(1, gidx, lp)
        loss = -torch.logsumexp(L + logw[:, None], dim=0).sum() + 0.5 * fit.ridge * (th ** 2).sum()
        ph = torch.softmax(torch.einsum("tuf,kfa->ktua", Xu, th) + neg_u, dim=3)
        w = logw.exp()
        chi = torch.zeros((), dtype=dt)
        for b, (chain, _) in agents.items():
            mom = [chain.moments_torch(ph[k]) for k in range(K)]
            for mname, (real, se) in targets[b].items():
                pred = sum(w[k] * mom[k][mname] for k in range(K))
                chi = chi + ((pred - real) / se) ** 2
        # the no-timeout prior: none of the G training games timed out; had they been played against a
        # probe agent, that has likelihood (1 - P(timeout))^G
        nt = torch.zeros((), dtype=dt)
        for chain in probes:
            p_to = (w * timeout_torch(chain, ph)).sum()
            nt = nt - G * torch.log1p(-torch.clamp(p_to, max=1 - 1e-12))
        return loss + fit.outcome_weight * chi + fit.no_timeout * nt

    def fg(x):
        v = torch.tensor(x, dtype=dt, requires_grad=True)
        loss = objective(v)
        loss.backward()
        return float(loss.detach()), v.grad.numpy().copy()

    res = minimize(fg, x0, jac=True, method="L-BFGS-B", options={"maxiter": fit.max_iter})
    th = res.x[:nth].reshape(K, F, N_ACTIONS)
    lw = np.concatenate([[0.0], res.x[nth:]])
    return th, np.exp(lw - np.logaddexp.reduce(lw)), res


__all__ = ["ConditionalHumans", "ConditionalModelError", "FitConfig", "fit_conditional", "moves",
           "played_agent_probs", "FORMAT", "masked_softmax"]
