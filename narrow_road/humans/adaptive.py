"""People who adapt to the agent within a game: a conditional logit whose features include a capped
summary of what the agent has done so far this game.

The Markov features of :mod:`narrow_road.humans.features` see only the last move of each player, so a
person facing an agent that has come on at every move and one that has already stopped once behave
alike in the same cells.  This model adds the summary ``z = (p, w)`` of the game so far:

* ``p``: the agent's moves *toward the human while both were on the road* (the agent ahead, not
  parked), capped at :data:`PUSH_CAP` (2);
* ``w``: 1 once the agent has waited - stayed or pulled over while not parked - at some move *before
  its last one* (the last move is already a Markov feature, ``o_stay`` / ``o_down``; ``w`` says whether
  it has done so before).

and the features (:data:`ADAPT_FEATURES`): ``o_push1``, ``o_push2+``, ``o_waited`` and their interactions
with the human being in the agent's way within three columns (``push_way``, ``waited_way``) and with the
human waiting in a bay with the agent still to come (``push_bway``, ``waited_bway``).  The history
features of :mod:`.features` (the human's own waits) are left out: the model is Markov in the
*augmented* state (velocity state, ``z``), 6 summary values.

Because the summary is a function of the game's path with a finite range, the outcome chain of
:mod:`narrow_road.humans.outcomes` runs on the augmented state (:func:`augment_chain`: every velocity
state of the chain once per summary value, each transition sending ``z`` to its update), so the exact
outcome probabilities, the no-timeout prior of :mod:`narrow_road.humans.conditional` (with its exact
adjoint gradient, :class:`~narrow_road.humans.outcomes.TimeoutChains`) and the engine's simulation all
work: :class:`AdaptiveHumans` keeps each game's summary itself, folding in each move once when the
observation's step changes (the way :class:`~narrow_road.humans.conditional.ConditionalHumans` keeps
its history), and ``action_probs`` is the exact distribution of the game's participant given it.

Fitting (:func:`fit_adaptive`): the per-game mixture likelihood of K types (each game's moves from one
type) minus ``ridge/2 |theta|^2`` minus ``no_timeout`` times the no-timeout prior, by L-BFGS on exact
numpy gradients; the starts as :func:`~narrow_road.humans.conditional.fit_conditional`'s.  Its settings
are the shipped ``study``'s (3 types, ridge 1, prior weight 1), fixed a priori; the summary's caps and
features were fixed before any held-out fold was scored (after one look at how often people pulled
over at a gap of one, by agent and summary value).  The recipe ``adaptive`` (``narrow-road
validate-humans EXPORT --humans adaptive``) refits it per fold; ``adaptive-inner`` chooses the parts of
the summary (none / pushes / pushes and waits) per fit by leaving one of its own training agents out.
What the validation showed (not adopted: it fixes the semi-aggressive fold for 3 of 5 seeds but
breaks the random and semi-careful folds in all 5) is in the docstring of
:mod:`narrow_road.humans.study_model`.

Saved as JSON (``format: narrow-road/adaptive-humans``): the feature names, one coefficient matrix per
type, the weights and a ``meta`` object; nothing in a file runs code.
"""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from narrow_road.agents.played import played_policy
from narrow_road.data import safejson
from narrow_road.data.records import Dataset, GameRecord
from narrow_road.files import write_atomic
from narrow_road.grid.rules import AGENT, HUMAN, N_ACTIONS, NONE, GridConfig
from narrow_road.grid.states import n_states, state_index
from narrow_road.humans.conditional import (HISTORY_FEATURES, NO_TIMEOUT_PROBES, ConditionalModelError, FitConfig,
                                            Moves, _export_tables, _fit_moves_numpy, _last_sum, _moves_objective,
                                            _probe_chains, _softmax4, masked_softmax, moves)
from narrow_road.humans.features import FEATURES, T_CAP, T_SCALE, human_features, last_move
from narrow_road.humans.outcomes import Chain, TimeoutChains, agent_probs_on, universe
from narrow_road.humans.recipe_registry import Recipe, register_recipe
from narrow_road.policy import Observation, Policy, sample_legal

FORMAT = "narrow-road/adaptive-humans"
PUSH_CAP = 2
N_SUMMARY = (PUSH_CAP + 1) * 2          # z = p + (PUSH_CAP + 1) * w
ADAPT_FEATURES = ("o_push1", "o_push2+", "o_waited", "push_way", "push_bway", "waited_way", "waited_bway")
MARKOV = [i for i in range(len(FEATURES)) if i not in HISTORY_FEATURES]
ADAPTIVE_FEATURES = tuple(FEATURES[i] for i in MARKOV) + ADAPT_FEATURES
N_ADAPTIVE = len(ADAPTIVE_FEATURES)
_NEAR = [FEATURES.index(f) for f in ("way1", "way2", "way3")]
_BWAY = [FEATURES.index(f) for f in ("bway1", "bway2", "bway3+")]
T_TAB = int(T_CAP * T_SCALE) + 1        # the features stop changing at step T_TAB - 1
# which summary features a fit uses: both parts, the pushes only, or none (the Markov logit of ``study``)
SUMMARY_PARTS = {"push": ("o_push1", "o_push2+", "push_way", "push_bway"),
                 "wait": ("o_waited", "waited_way", "waited_bway")}
VARIANTS = {"markov": (), "push": ("push",), "push+wait": ("push", "wait")}


def dropped_columns(parts) -> list[int]:
    """Columns of :data:`ADAPTIVE_FEATURES` a fit using only ``parts`` of the summary keeps at zero."""
    keep = {f for p in parts for f in SUMMARY_PARTS[p]}
    return [ADAPTIVE_FEATURES.index(f) for f in ADAPT_FEATURES if f not in keep]


class AdaptiveModelError(ConditionalModelError):
    """An adaptive model that cannot be fitted, loaded or played as asked; says what and where."""


# ---- the summary --------------------------------------------------------------------------------

def pushed(cfg: GridConfig, agent_prev, human_prev, agent) -> np.ndarray:
    """(B,) bool: the move from ``agent_prev`` to ``agent`` was the agent coming on toward the human
    while both were on the road, the agent ahead of the human and not parked (prev NONE: False)."""
    ap, hp, a = (np.asarray(v, np.int64) for v in (agent_prev, human_prev, agent))
    has = (ap != NONE) & (hp != NONE)
    aps, hps = np.where(has, ap, 0), np.where(has, hp, 0)
    lane = (cfg.row[aps] == 0) & (cfg.row[hps] == 0) & (cfg.col[aps] > cfg.col[hps]) & (aps != cfg.goal[AGENT])
    return has & lane & (last_move(cfg, a, ap) == 0)


def waited(cfg: GridConfig, agent, agent_prev) -> np.ndarray:
    """(B,) bool: the move from ``agent_prev`` to ``agent`` was a wait (stay or pull over) of an agent
    not parked (prev NONE: False)."""
    a, ap = np.asarray(agent, np.int64), np.asarray(agent_prev, np.int64)
    lm = last_move(cfg, a, ap)
    return (ap != NONE) & ((lm == 1) | (lm == 2)) & (np.where(ap != NONE, ap, 0) != cfg.goal[AGENT])


def summary_code(p, w) -> np.ndarray:
    return np.asarray(p, np.int64) + (PUSH_CAP + 1) * np.asarray(w, np.int64)


def trajectory_summary(cfg: GridConfig, agent, human) -> np.ndarray:
    """(T,) the summary code before each move of a logged game (cells before each move): the same
    numbers as :class:`AdaptiveHumans` folds in along the game."""
    a, h = np.asarray(agent, np.int64), np.asarray(human, np.int64)
    T = len(a)
    out = np.zeros(T, np.int64)
    if T < 2:
        return out
    push = pushed(cfg, a[:-1], h[:-1], a[1:])           # move k -> k+1
    wait = waited(cfg, a[1:], a[:-1])
    p = np.minimum(np.cumsum(push), PUSH_CAP)           # p before move k+1
    W = np.cumsum(wait) > 0                             # waited at some move up to k+1
    w = np.concatenate([[False], W[:-1]])               # ... before the last one
    out[1:] = summary_code(p, w)
    return out


def adapt_columns(X: np.ndarray, z) -> np.ndarray:
    """(B, 7) the adaptive features from the Markov features ``X`` (B, len(FEATURES)) and summary codes."""
    z = np.asarray(z, np.int64)
    p, w = z % (PUSH_CAP + 1), (z // (PUSH_CAP + 1)).astype(float)
    near = X[:, _NEAR].sum(axis=1) > 0
    bway = X[:, _BWAY].sum(axis=1) > 0
    p1, p2 = (p == 1).astype(float), (p >= 2).astype(float)
    return np.stack([p1, p2, w, p2 * near, p2 * bway, w * near, w * bway], axis=1)


def adaptive_features(cfg: GridConfig, agent, human, agent_prev, human_prev, t, z) -> np.ndarray:
    """(B, N_ADAPTIVE) the model's features: the Markov features of :func:`human_features` and
    :func:`adapt_columns`."""
    X = human_features(cfg, agent, human, agent_prev, human_prev, t)
    return np.hstack([X[:, MARKOV], adapt_columns(X, z)])


def _augment_moves(mv: Moves, zs: np.ndarray) -> Moves:
    return Moves(np.hstack([mv.X[:, MARKOV], adapt_columns(mv.X, zs)]), mv.legal, mv.y, mv.game)


def adaptive_moves(games: list[GameRecord], cfg: GridConfig) -> Moves:
    """Features (with the summary), legal masks and actions of the human moves of ``games``."""
    mv = moves(games, cfg, history=False)
    zs = [trajectory_summary(cfg, g.agent_cells, g.human_cells) for g in games if g.steps > 0]
    return _augment_moves(mv, np.concatenate(zs) if zs else np.zeros(0, np.int64))


# ---- the chain on the augmented state ----------------------------------------------------------------

def augment_chain(chain: Chain) -> Chain:
    """The outcome chain on (summary, velocity state): position ``z * U + u``; the agent's move
    probabilities and every reward as in ``chain`` for each z; a transition from (z, u) to velocity
    state u' goes to (z', u') with z' the summary's update (module doc)."""
    cfg = chain.cfg
    a, h, ap, _, _, _ = universe(cfg)
    U = len(a)
    dest = chain.dest
    cont = dest >= 0
    d = np.where(cont, dest, 0)
    push = pushed(cfg, np.broadcast_to(a[:, None, None], d.shape), np.broadcast_to(h[:, None, None], d.shape),
                  a[d]) & cont                                                    # (U, 4, 4)
    wait = waited(cfg, a, ap)                                                     # (U,)
    Z = N_SUMMARY
    z = np.arange(Z)
    p, w = z % (PUSH_CAP + 1), z // (PUSH_CAP + 1)
    p2 = np.minimum(p[:, None, None, None] + push[None], PUSH_CAP)               # (Z, U, 4, 4)
    w2 = w[:, None, None, None] | wait[None, :, None, None]
    dest_aug = np.where(cont[None], summary_code(p2, w2) * U + d[None], -1).reshape(Z * U, N_ACTIONS, N_ACTIONS)
    tile = lambda v: np.tile(v, (Z,) + (1,) * (v.ndim - 1))  # noqa: E731
    return Chain(cfg, tile(chain.agent_p), dest_aug, tile(chain.crash), tile(chain.r_agent), tile(chain.r_human),
                 tile(chain.human_first), chain.start)


def augmented_universe(cfg: GridConfig):
    """(agent, human, agent_prev, human_prev, z) of every augmented state, position ``z * U + u``."""
    a, h, ap, hp, _, _ = universe(cfg)
    Z, U = N_SUMMARY, len(a)
    return (np.tile(a, Z), np.tile(h, Z), np.tile(ap, Z), np.tile(hp, Z), np.repeat(np.arange(Z), U))


def universe_features(cfg: GridConfig, steps: int) -> np.ndarray:
    """(steps, Z U, F) the features of every augmented state (position ``z * U + u``) at steps
    0..steps-1: the Markov features once per velocity state and step, the summary's columns per z;
    cached per board and number of steps (shared by every model)."""
    key = (cfg, int(steps))
    if key not in _UX_CACHE:
        a, h, ap, hp, _, _ = universe(cfg)
        U, Z = len(a), N_SUMMARY
        X = human_features(cfg, np.tile(a, steps), np.tile(h, steps), np.tile(ap, steps), np.tile(hp, steps),
                           np.repeat(np.arange(steps), U))                       # (steps U, F0)
        out = np.empty((steps, Z, U, N_ADAPTIVE))
        Xm = X[:, MARKOV].reshape(steps, U, -1)
        for z in range(Z):
            out[:, z, :, :len(MARKOV)] = Xm
            out[:, z, :, len(MARKOV):] = adapt_columns(X, np.full(len(X), z)).reshape(steps, U, -1)
        _UX_CACHE[key] = out.reshape(steps, Z * U, N_ADAPTIVE)
    return _UX_CACHE[key]


_UX_CACHE: dict = {}


def _augmented_features(cfg: GridConfig):
    """(X (T', Z U, F), legal (Z U, 4)) the features of every augmented state at steps 0..T'-1 (T' the
    first step from which they no longer change; step t >= T' - 1 reads row T' - 1); cached per board."""
    if cfg not in _AFEAT_CACHE:
        X = universe_features(cfg, min(cfg.max_steps, T_TAB))
        T = len(X)
        t0 = T - 1
        while t0 > 0 and np.array_equal(X[t0 - 1], X[T - 1]):
            t0 -= 1
        _AFEAT_CACHE[cfg] = (np.ascontiguousarray(X[:t0 + 1]), cfg.legal[HUMAN, augmented_universe(cfg)[1]])
    return _AFEAT_CACHE[cfg]


_AFEAT_CACHE: dict = {}
_APROBE_CACHE: dict = {}


def _augmented_probes(cfg: GridConfig, specs) -> TimeoutChains:
    key = (cfg, tuple(specs))
    if key not in _APROBE_CACHE:
        _APROBE_CACHE[key] = TimeoutChains([augment_chain(c) for c in _probe_chains(cfg, specs)])
    return _APROBE_CACHE[key]


def _no_timeout_objective(cfg: GridConfig, K: int, G: int, specs, drop=()):
    """fg(th (K, F, 4), w (K,)) -> (``-G sum_probes log(1 - P_timeout(probe))``, d/dth, d/dw): the
    no-timeout prior of :mod:`narrow_road.humans.conditional` on the augmented chain, exact."""
    from scipy import sparse  # scipy is heavy to import: loaded only when used

    tc = _augmented_probes(cfg, specs)
    Xu, legal_u = _augmented_features(cfg)
    Tp, _, F = Xu.shape
    L = len(tc.states)
    Xl = Xu[:, tc.states].copy()
    Xl[..., list(drop)] = 0.0
    Xs = sparse.csr_matrix(Xl.reshape(Tp * L, F))
    XsT = Xs.T.tocsr()
    neg = np.tile(np.where(legal_u[tc.states], 0.0, -np.inf)[:, None, :], (Tp, 1, 1))

    def fg(th, w):
        zl = (Xs @ th.transpose(1, 0, 2).reshape(F, K * N_ACTIONS)).reshape(Tp * L, K, N_ACTIONS) + neg
        ph = _softmax4(zl).reshape(Tp, L, K, N_ACTIONS)
        P, st = tc.forward(ph)
        p_to = P @ w
        cap = np.minimum(p_to, 1 - 1e-12)
        loss = float(-G * np.log1p(-cap).sum())
        c = np.where(p_to <= 1 - 1e-12, G / (1 - cap), 0.0)
        gph = tc.backward(ph, st, c[:, None] * w[None, :])
        gz = ph * (gph - _last_sum(gph * ph))
        gth = (XsT @ gz.reshape(Tp * L, K * N_ACTIONS)).reshape(F, K, N_ACTIONS).transpose(1, 0, 2)
        return loss, gth, c @ P

    return fg


# ---- the policy -----------------------------------------------------------------------------------

class AdaptiveHumans(Policy):
    """K-type mixture of multinomial logits on the Markov features and the game's summary (module doc)."""

    batch_independent = False
    reads_velocity_index = True

    def __init__(self, cfg: GridConfig, theta, weights=None, *, name: str = "adaptive", meta: dict | None = None):
        theta = np.asarray(theta, float)
        if theta.ndim == 2:
            theta = theta[None]
        if theta.ndim != 3 or theta.shape[1:] != (N_ADAPTIVE, N_ACTIONS):
            raise AdaptiveModelError(f"coefficients must have shape (types, {N_ADAPTIVE}, {N_ACTIONS}), got {theta.shape}")
        K = theta.shape[0]
        w = np.full(K, 1.0 / K) if weights is None else np.asarray(weights, float)
        if w.shape != (K,) or (w < 0).any() or not np.isfinite(w).all() or abs(w.sum() - 1) > 1e-6:
            raise AdaptiveModelError(f"type weights must be {K} non-negative numbers summing to 1, got {w.tolist()}")
        if not np.isfinite(theta).all():
            raise AdaptiveModelError("coefficients must be finite")
        self.model_cfg, self.theta, self.weights = cfg, theta, w / w.sum()
        self.name, self.meta = name, dict(meta or {})
        self.type = np.zeros(0, np.int64)
        self._state = (np.zeros(0, np.int64),) * 4     # p, w, waited so far, the step last folded in

    @property
    def k(self) -> int:
        return self.theta.shape[0]

    def _check_cfg(self, cfg: GridConfig) -> None:
        self.extrapolated = (cfg.n, cfg.bays) != (self.model_cfg.n, self.model_cfg.bays)

    def reset(self, cfg: GridConfig, side: int, batch: int, rng: np.random.Generator) -> None:
        if side != HUMAN:
            raise AdaptiveModelError(f"{self.name} plays the human side only")
        self._check_cfg(cfg)
        super().reset(cfg, side, batch, rng)
        self._state = tuple(np.zeros(batch, np.int64) for _ in range(4))
        if self.k == 1:
            self.type = np.zeros(batch, np.int64)
        else:
            cw = np.cumsum(self.weights)
            self.type = np.minimum(np.searchsorted(cw, rng.random(batch) * cw[-1], side="right"), self.k - 1)

    def compact(self, keep) -> None:
        self.type = self.type[keep]
        self._state = tuple(s[keep] for s in self._state)

    def summary(self, obs: Observation) -> np.ndarray:
        """(B,) each game's summary code at ``obs``: a game's move is folded in once, when its ``obs.t``
        changes (``t == 0`` starts afresh)."""
        B = len(obs.me)
        if len(self._state[0]) != B:   # not reset for this batch (e.g. a likelihood call): start fresh
            self._state = tuple(np.zeros(B, np.int64) for _ in range(4))
        p, w, W, last_t = self._state
        t = np.asarray(obs.t, np.int64)
        new = t != last_t
        if new.all():    # every game moved once more (the engine's usual step): no masks
            push = pushed(obs.cfg, obs.agent_prev, obs.human_prev, obs.agent)
            wait = waited(obs.cfg, obs.agent, obs.agent_prev)
            fresh = t == 0
            np.copyto(p, np.where(fresh, 0, np.minimum(p + push, PUSH_CAP)))
            np.copyto(w, np.where(fresh, 0, W))
            np.copyto(W, np.where(fresh, 0, W | wait))
            np.copyto(last_t, t)
        elif new.any():
            push = pushed(obs.cfg, obs.agent_prev[new], obs.human_prev[new], obs.agent[new])
            wait = waited(obs.cfg, obs.agent[new], obs.agent_prev[new])
            fresh = t[new] == 0
            p[new] = np.where(fresh, 0, np.minimum(p[new] + push, PUSH_CAP))
            w[new] = np.where(fresh, 0, W[new])
            W[new] = np.where(fresh, 0, W[new] | wait)
            last_t[new] = t[new]
        return summary_code(p, w)

    def type_probs(self, X: np.ndarray, legal: np.ndarray) -> np.ndarray:
        """(K, B, 4) every type's action probabilities for features X (B, F)."""
        return masked_softmax(np.einsum("bf,kfa->kba", X, self.theta), legal[None])

    def _tables(self, cfg: GridConfig):
        """(velocity index -> universe position (-1 outside), (K, T_TAB, Z U, 4) probabilities)."""
        key = (cfg.n, cfg.bays)
        cache = self.__dict__.setdefault("_tab_cache", {})
        if key not in cache:
            c = GridConfig(n=cfg.n, bays=cfg.bays)
            X = universe_features(c, T_TAB).reshape(-1, N_ADAPTIVE)
            ZU = X.shape[0] // T_TAB
            legal = np.tile(c.legal[HUMAN, augmented_universe(c)[1]], (T_TAB, 1))
            z = (X @ self.theta.transpose(1, 0, 2).reshape(N_ADAPTIVE, -1)).reshape(len(X), self.k, N_ACTIONS)
            P = np.ascontiguousarray(masked_softmax(z.transpose(1, 0, 2), legal[None]).reshape(self.k, T_TAB, ZU, N_ACTIONS))
            _, _, _, _, idx, _ = universe(c)
            pos = np.full(n_states(cfg, True), -1, np.int64)
            pos[idx] = np.arange(len(idx))
            cache[key] = (pos, len(idx), P)
        return cache[key]

    def action_probs(self, obs: Observation) -> np.ndarray:
        z = self.summary(obs)
        typed = len(self.type) == len(obs.me)
        if self.k > 1 and not typed:   # no drawn participants for this batch: the population average
            X = adaptive_features(obs.cfg, obs.agent, obs.human, obs.agent_prev, obs.human_prev, obs.t, z)
            return np.einsum("k,kba->ba", self.weights, self.type_probs(X, obs.legal))
        typ = self.type if self.k > 1 else np.zeros(len(obs.me), np.int64)
        pos, U, P = self._tables(obs.cfg)
        vi = obs.velocity_index
        if vi is None:
            vi = state_index(obs.cfg, obs.agent, obs.human, obs.agent_prev, obs.human_prev, velocity=True)
        p = pos[vi]
        K, T, ZU, _ = P.shape
        t = np.minimum(np.asarray(obs.t, np.int64), T - 1)
        flat = P.reshape(K * T * ZU, N_ACTIONS)      # a view: the tables are contiguous
        at = (typ * T + t) * ZU + z * U + p
        ok = p >= 0
        if ok.all():
            return flat.take(at, axis=0)
        out = flat.take(np.where(ok, at, 0), axis=0)
        bad = ~ok   # states off the table (a finished game's cells...)
        idle = bad & ~np.asarray(obs.active, bool)
        if idle.any():   # a finished game's move is never played: any legal distribution will do
            lg = obs.legal[idle].astype(float)
            out[idle] = lg / lg.sum(axis=1, keepdims=True)
            bad &= ~idle
        if bad.any():    # from the features
            X = adaptive_features(obs.cfg, obs.agent[bad], obs.human[bad], obs.agent_prev[bad], obs.human_prev[bad],
                                  np.asarray(obs.t)[bad], z[bad])
            out[bad] = masked_softmax(np.einsum("bf,bfa->ba", X, self.theta[typ[bad]]), obs.legal[bad])
        return out

    def act(self, obs: Observation, rng: np.random.Generator) -> np.ndarray:
        if obs.side != HUMAN:
            raise AdaptiveModelError(f"{self.name} plays the human side only")
        return sample_legal(obs.legal, self.action_probs(obs), rng)

    def game_loglik(self, games: list[GameRecord], cfg: GridConfig | None = None) -> np.ndarray:
        """(G,) log-likelihood of each game's human moves under the mixture (types per game)."""
        mv = adaptive_moves(games, games[0].cfg if games else self.model_cfg)
        if mv.n_moves == 0:
            return np.zeros(len(games))
        P = self.type_probs(mv.X, mv.legal)[:, np.arange(mv.n_moves), mv.y]
        L = np.zeros((self.k, len(games)))
        np.add.at(L.T, mv.game, np.log(np.maximum(P, 1e-300)).T)
        m = L.max(axis=0)
        return m + np.log(np.einsum("k,kg->g", self.weights, np.exp(L - m)))

    def human_probs(self, cfg: GridConfig) -> np.ndarray:
        """(K, T_TAB, Z U, 4) each type's move probabilities on the augmented universe (step t >= T_TAB
        reads row T_TAB - 1): what :meth:`Chain.moments` of :func:`augment_chain` takes."""
        return self._tables(cfg)[2]

    # ---- persistence -----------------------------------------------------------------------
    def to_json(self) -> dict:
        c = self.model_cfg
        return {"format": FORMAT, "name": self.name, "n": c.n, "bays": list(c.bays) if c.bays is not None else None,
                "features": list(ADAPTIVE_FEATURES), "push_cap": PUSH_CAP, "actions": ["advance", "stay", "down", "up"],
                "types": [{"weight": float(w), "coef": np.round(th, 8).tolist()} for w, th in zip(self.weights, self.theta)],
                "meta": self.meta}

    def save(self, path) -> Path:
        return write_atomic(path, json.dumps(self.to_json(), indent=1) + "\n")

    @classmethod
    def from_json(cls, d, where: str = "model") -> "AdaptiveHumans":
        if not isinstance(d, dict) or d.get("format") != FORMAT:
            got = d.get("format") if isinstance(d, dict) else type(d).__name__
            raise AdaptiveModelError(f"{where}: not a narrow-road adaptive humans file (expected \"format\": "
                                     f"\"{FORMAT}\", got {got!r})")
        try:
            cfg = GridConfig(n=int(d["n"]), bays=tuple(d["bays"]) if d.get("bays") is not None else None)
            if list(d["features"]) != list(ADAPTIVE_FEATURES) or int(d.get("push_cap", -1)) != PUSH_CAP:
                raise ValueError(f"features / push_cap are not this version's {list(ADAPTIVE_FEATURES)} / {PUSH_CAP}")
            types = d["types"]
            if not isinstance(types, list) or not types:
                raise ValueError("'types' must be a non-empty list")
            theta = np.array([t["coef"] for t in types], dtype=float)
            weights = np.array([t["weight"] for t in types], dtype=float)
        except (KeyError, TypeError, ValueError) as e:
            raise AdaptiveModelError(f"{where}: bad or missing field ({e})") from None
        meta = d.get("meta") or {}
        if not isinstance(meta, dict):
            raise AdaptiveModelError(f"{where}: 'meta' must be an object")
        try:
            return cls(cfg, theta, weights, name=str(d.get("name") or "adaptive"), meta=meta)
        except AdaptiveModelError as e:
            raise AdaptiveModelError(f"{where}: {e}") from None

    @classmethod
    def load(cls, path) -> "AdaptiveHumans":
        path = Path(path)
        if not path.exists():
            raise AdaptiveModelError(f"model file {path} does not exist")
        try:
            d = safejson.load_file(path, "adaptive model JSON file")
        except safejson.JSONFileError as e:
            raise AdaptiveModelError(f"model file is not valid JSON: {e}") from None
        return cls.from_json(d, where=str(path))


# ---- fitting ----------------------------------------------------------------------------------------

ADAPTIVE_FIT = FitConfig(types=3, ridge=1.0, no_timeout=1.0)


def fit_adaptive(dataset: Dataset | list[GameRecord], cfg: GridConfig | None = None, fit: FitConfig | None = None,
                 rng: np.random.Generator | None = None, *, name: str = "adaptive",
                 parts=("push", "wait")) -> AdaptiveHumans:
    """Fit an :class:`AdaptiveHumans` on the scored games (module doc); ``fit`` uses ``types``, ``ridge``,
    ``max_iter``, ``spread``, ``no_timeout`` and ``probes`` of :class:`FitConfig` (default
    :data:`ADAPTIVE_FIT`); ``parts``: the parts of the summary used (:data:`SUMMARY_PARTS`; the other
    summary features stay zero; none = the Markov logit)."""
    from scipy.optimize import minimize  # scipy is heavy to import: loaded only when used
    fit = fit or ADAPTIVE_FIT
    rng = np.random.default_rng(0) if rng is None else rng
    games = [g for g in (dataset.games if isinstance(dataset, Dataset) else dataset) if g.scored and g.steps > 0]
    if not games:
        raise AdaptiveModelError("no scored games to fit on")
    cfg = cfg or games[0].cfg
    mv = adaptive_moves(games, cfg)
    drop = dropped_columns(parts)
    mv.X[:, drop] = 0.0
    K, F, G = int(fit.types), N_ADAPTIVE, len(games)
    if K < 1:
        raise AdaptiveModelError(f"types must be >= 1, got {K}")
    theta, w, res = _fit_moves_numpy(mv, G, 1, fit.ridge, np.zeros(F * N_ACTIONS), fit.max_iter)
    if K > 1:   # the conditional fit's start: the one-type solution, spread along 'advance', jittered
        th = np.repeat(theta, K, axis=0)
        shift = np.linspace(-fit.spread, fit.spread, K)
        th[:, ADAPTIVE_FEATURES.index("bias"), 0] += shift
        for f in ("way1", "way2", "bway1", "bway2"):
            th[:, ADAPTIVE_FEATURES.index(f), 0 if f.startswith("way") else 3] += shift
        th += 0.01 * rng.standard_normal(th.shape)
        theta, w, res = _fit_moves_numpy(mv, G, K, fit.ridge, np.concatenate([th.ravel(), np.zeros(K - 1)]),
                                         fit.max_iter)
    moves_res = float(res.fun)
    if fit.no_timeout > 0:
        nth = K * F * N_ACTIONS
        moves_fg = _moves_objective(mv, G, K, fit.ridge)
        prior_fg = _no_timeout_objective(cfg, K, G, fit.probes or NO_TIMEOUT_PROBES, drop)

        def fg(x):
            loss, g = moves_fg(x)
            th = x[:nth].reshape(K, F, N_ACTIONS)
            lw = np.concatenate([[0.0], x[nth:]])
            ww = np.exp(lw - np.logaddexp.reduce(lw))
            pl, pth, pw = prior_fg(th, ww)
            g = g.copy()
            g[:nth] += fit.no_timeout * pth.ravel()
            g[nth:] += fit.no_timeout * (ww * (pw - ww @ pw))[1:]
            return loss + fit.no_timeout * pl, g

        x0 = np.concatenate([theta.ravel(), np.log(w[1:] / w[0])])
        res = minimize(fg, x0, jac=True, method="L-BFGS-B", options={"maxiter": fit.max_iter})
        theta = res.x[:nth].reshape(K, F, N_ACTIONS)
        lw = np.concatenate([[0.0], res.x[nth:]])
        w = np.exp(lw - np.logaddexp.reduce(lw))
    theta[:, drop] = 0.0
    order = np.argsort(-w, kind="stable")
    meta = {"fitted_on": {"games": G, "moves": int(mv.n_moves), "behaviors": sorted({g.behavior for g in games if g.behavior})},
            "fit": {"types": K, "ridge": fit.ridge, "no_timeout": fit.no_timeout, "push_cap": PUSH_CAP,
                    "summary_parts": list(parts),
                    "probes": list(fit.probes or NO_TIMEOUT_PROBES) if fit.no_timeout else [],
                    "moves_objective": moves_res, "objective": float(res.fun), "iterations": int(res.nit),
                    "converged": bool(res.success)}}
    return AdaptiveHumans(cfg, theta[order], w[order], name=name, meta=meta)


def exact_outcomes(m: AdaptiveHumans, chain: Chain) -> dict[str, float]:
    """The expected outcomes (:data:`narrow_road.humans.outcomes.MOMENTS` and ``timeout``) of ``m`` - its
    types mixed by weight - against the agent of ``chain`` (a velocity-state chain, augmented here), exactly:
    :meth:`Chain.moments` on the augmented chain, all K types at once, with elementwise sums (a BLAS dot
    over the augmented chain's ~50k transitions is slow on a shared machine)."""
    aug = augment_chain(chain)
    P = m.human_probs(chain.cfg)                                 # (K, T, ZU, 4)
    K, T, ZU, _ = P.shape
    dest = aug.dest.reshape(-1)
    cont = dest >= 0
    dc = dest[cont]
    ev = {"collision": aug.crash, "agent_score": aug.r_agent, "human_score": aug.r_human,
          "human_first": aug.human_first}
    mass = np.zeros((K, ZU))
    mass[:, aug.start] = 1.0
    out = dict.fromkeys(("collision", "agent_score", "human_score", "human_first", "steps"), 0.0)
    w = m.weights
    for t in range(chain.cfg.max_steps):
        J = mass[:, :, None, None] * aug.agent_p[None, :, :, None] * P[:, min(t, T - 1), :, None, :]   # (K, ZU, 4, 4)
        out["steps"] += float(w @ mass.sum(axis=1))
        Jw = np.tensordot(w, J, axes=1) if K > 1 else J[0]
        for k, v in ev.items():
            out[k] += float((Jw * v).sum())
        Jf = J.reshape(K, -1)
        mass = np.stack([np.bincount(dc, Jf[k, cont], minlength=ZU) for k in range(K)])
    out["timeout"] = float(w @ mass.sum(axis=1))
    return out


def _exact_outcomes(m: AdaptiveHumans, chain: Chain) -> tuple[float, float]:
    """(mean agent score, collision rate) of ``m`` against ``chain``'s agent, exactly."""
    mom = exact_outcomes(m, chain)
    return mom["agent_score"], mom["collision"]


def inner_loao(dataset: Dataset, cfg: GridConfig, fit: FitConfig, rng: np.random.Generator,
               variants=tuple(VARIANTS)) -> tuple[str, dict]:
    """Choose the summary variant by leaving one agent out *within* ``dataset``'s games (a fold's training
    agents): for each variant and each of its behaviors, fit on the others, predict that agent (as its
    logged moves show it) exactly, and add the score and collision chi-squares of the targets; the lowest
    total wins (ties: the simpler variant).  Returns (variant, the table of inner chi-squares)."""
    from narrow_road.humans.validation import game_features  # it imports scipy.stats: heavy, loaded only when used

    games = [g for g in dataset.games if g.scored and g.steps > 0]
    behaviors = sorted({g.behavior for g in games if g.behavior})
    if len(behaviors) < 2:
        return variants[0], {}
    tables = _export_tables(dataset)
    ds = Dataset(games, [], dataset.source)
    chains, real = {}, {}
    for b in behaviors:
        chains[b] = Chain.build(cfg, agent_probs_on(cfg, played_policy(ds, b, tables.get(b), cfg, name=b)))
        f = game_features([g for g in games if g.behavior == b], cfg)
        real[b] = (f.values("agent_score"), f.values("collision_rate"))
    table, best = {}, None
    for v in variants:
        tot = 0.0
        for b in behaviors:
            m = fit_adaptive(Dataset([g for g in games if g.behavior != b], [], dataset.source), cfg, fit, rng,
                             parts=VARIANTS[v])
            ps, pc = _exact_outcomes(m, chains[b])
            sc, co = real[b]
            n = len(sc)
            pc_ = min(max(pc, 1e-3), 1 - 1e-3)
            chi = ((ps - sc.mean()) / (sc.std(ddof=1) / np.sqrt(n))) ** 2 + (co.sum() - n * pc_) ** 2 / (n * pc_ * (1 - pc_))
            table[f"{v} without {b}"] = round(float(chi), 3)
            tot += chi
        table[v] = round(float(tot), 3)
        if best is None or tot < best[1]:
            best = (v, tot)
    return best[0], table


def fit_adaptive_inner(dataset: Dataset, cfg: GridConfig, rng: np.random.Generator) -> AdaptiveHumans:
    """The recipe ``adaptive-inner``: the summary variant chosen by :func:`inner_loao` on the games given,
    then fitted on all of them (the choice and its table in ``meta["inner_loao"]``)."""
    v, table = inner_loao(dataset, cfg, ADAPTIVE_FIT, rng)
    m = fit_adaptive(dataset, cfg, ADAPTIVE_FIT, rng, parts=VARIANTS[v], name="adaptive-inner")
    m.meta["inner_loao"] = {"chosen": v, "chi2": table}
    return m


register_recipe(Recipe("adaptive", lambda ds, cfg, rng: fit_adaptive(ds, cfg, ADAPTIVE_FIT, rng),
                       "people who adapt within a game: the three-type logit with the no-timeout prior, its "
                       "features plus a capped summary of the agent's game so far (pushes on, has waited)"))
register_recipe(Recipe("adaptive-inner", fit_adaptive_inner,
                       "adaptive, with the summary's parts (none / pushes / pushes + waits) chosen per fit by "
                       "leaving one of its own training agents out (exact outcome chi-squares)"))

__all__ = ["AdaptiveHumans", "AdaptiveModelError", "ADAPTIVE_FEATURES", "ADAPT_FEATURES", "ADAPTIVE_FIT",
           "N_ADAPTIVE", "N_SUMMARY", "PUSH_CAP", "augment_chain", "adaptive_features", "adaptive_moves", "fit_adaptive",
           "trajectory_summary", "FORMAT", "VARIANTS", "SUMMARY_PARTS", "inner_loao", "fit_adaptive_inner", "exact_outcomes"]
