"""Two changes to the trait model (:mod:`narrow_road.humans.random_effects`) for issue 8's random-agent fold:
a *lapse* (recipe ``trait-lapse``) and the agent's last move *read as the human sees it* (``trait-pulled``).

**A lapse (trembling hand).**  Participant ``z`` (the per-game assertiveness) moves with

    P(a | s, z) = (1 - eps) softmax over legal b of (theta0 + z D)[:, b] . phi(s)  +  eps / n_legal(s):

with probability ``eps`` a move is a uniform draw among the legal moves, whatever the state and the
participant - one number for everyone, fitted by maximum likelihood on the training games only, jointly
with ``theta0`` and ``D`` (the move likelihood over the 9 Gauss-Hermite nodes of ``z``, then the
no-timeout prior at weight 1 with the lapsed probabilities inside the outcome chain).  Nothing in it names
an agent.  Result: the maximum-likelihood ``eps`` is 0 in every fold and in sample (the penalised
objective of the fold without random rises with eps held fixed: 1165.6 at 1e-4, 1167.5 at 0.01, 1172.0
at 0.03, 1193.1 at 0.1), so ``trait-lapse`` is the trait model (exact LOAO chi-square 4.95 / 3.95 both).
And it could not be otherwise: on synthetic games with a true lapse of 0.3 (120 games, 856 moves) the
free fit also puts eps at 0 - the ridge-penalised logit (~300 coefficients) absorbs a uniform tremble,
the likelihood only finds the lapse with the true coefficients held fixed (the test).  Not identifiable
here; any eps chosen otherwise would be a setting picked by its effect on the folds.

**The agent's last move as the human sees it (``trait-pulled``: the candidate).**  The base features
code the agent's last move as advance / stay / down / up whatever its position, so "the agent stayed"
is one coefficient for an agent that holds its place on the road and one that waits pulled over in a
bay.  The three training agents' games almost only show the first (of their 5 moves with both cars
pulled over and the agent ahead having stayed, against 167 where it had just pulled over), so the fold's
model reads an agent waiting in its bay as an agent holding the road - and waits.  ``pulled-over``
(:func:`agent_move_features`) counts a stay *in a bay, ahead of or beside the human* with ``o_down`` (the
agent is yielding: it went down or waits down there) and leaves ``o_stay`` to an agent that held the
road.  A recoding of two features from the others (no new coefficient, no agent label, the same for any
unseen agent), fixed after the diagnosis below and before any fold was scored with it; every other setting
is the trait model's (9 nodes, ridge 1 on both, best of 3 starts of ``D`` by training likelihood, the
no-timeout prior at weight 1).  Leave one agent out with the harness (10,000 and 2,000 games, seeds 0-4,
beside ``study`` in the same runs): every target met for every seed at both sizes (chi-square 2.86-5.02
/ 2.27-4.92, 4 of 4 inside both intervals, the random fold inside by 2.4-6.2 points; the held-out move
log-likelihood within the fits' start noise of the trait's: -0.6023 vs -0.6028 in one run, -0.5964 vs
-0.5934 in another) - the table is in :mod:`narrow_road.humans.study_model`.  Not yet ``study`` (what
shipping needs is listed there).

**The diagnosis (looked at the random agent's games; ``scripts/diagnose_fold_humans.py``).**  The trait
fold without random (fitted on aggressive, semi-aggressive, semi-careful), against random as played:
exact -47.5 / 51.1% collisions (real -59.4 / 58.5%, 82 games), simulated steps 8.8 vs 11.5.
* *Where the collisions differ*: the commonest real collision is the agent coming up out of its bay one
  column ahead into the lane cell the human advances into - 35% of the real games, 24% of the simulated
  (the other kinds agree within 1-4 pp).  Many random games follow a few fixed agent sequences (e.g.
  "stay four times, pull over, stay, come up" in about 20 games): people drive up, the agent pulls over
  as they do, people come back up from their bay (89% of their moves with both pulled over and the agent
  one ahead having just pulled over; the model 65%; 82% when the agent had stayed in its bay, the model
  18%), advance, and the agent comes up into them.  The state "human in the lane, agent pulled over one
  ahead, agent stayed" occurs 0.78 times per real game and 0.37 per simulated one.
* *States never reached in training*: 48% of the random games' human moves (453 of 945) are in classes
  (lane / bay, agent on the road / pulled over, gap, the agent's last move) that the training agents'
  games never show; the model extrapolates most of them well (with the agent on the road three or more
  ahead having stayed: people advance 82%, model 88%), the largest miss among them is people waiting in
  a bay with the agent stopped beside them on the road (171 moves: they stay 98%, the model 78%), which
  makes the model *less* kind, not more.
* *Seen states, different response*: the agent on the road two ahead having stayed - against random
  people advance 76%, against the training agents they stay 72% (the model: 53% advance): an agent that
  follows no table is answered differently, which no feature of the state can teach from the other three.
* *The model class*: fitted on all four agents (random's games seen) the trait model still predicts
  random at -50.0 / 52.5% - most of the miss is what these Markov features can express, not only the
  unseen agent.  ``pulled-over`` recovers 4 of the 12 points in the fold (-51.5 / 54.1%, exact).

:class:`LapseHumans` is a :class:`~narrow_road.humans.conditional.ConditionalHumans` (nodes = types) whose
move probabilities, per-game likelihood (``type_probs`` on the base features) and tables (``_tables``:
the lapse included, what ``action_probs``, the ensemble's chain path and the outcome chain read) carry the
lapse and the feature reading; it saves as the conditional format plus ``lapse`` and
``agent_move_features`` fields (read back by :meth:`LapseHumans.from_json`).
"""
from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from narrow_road.data.records import Dataset, GameRecord
from narrow_road.grid.rules import HUMAN, N_ACTIONS, GridConfig
from narrow_road.humans.conditional import FEATURES_FIELD, LAPSE_FIELD as LAPSE_FORMAT_FIELD, LAPSE_VARIANT
from narrow_road.humans.conditional import (HISTORY_FEATURES, NO_TIMEOUT_PROBES, ConditionalHumans,
                                            ConditionalModelError, Moves, _fit_moves_numpy, _last_sum, _moves_objective,
                                            _probe_chains, _softmax4, _universe_features, moves)
from narrow_road.grid.states import state_index
from narrow_road.humans.features import FEATURES, N_FEATURES, human_features, observation_features
from narrow_road.humans.outcomes import TimeoutChains, universe
from narrow_road.humans.random_effects import TraitConfig, quadrature, scored_games, trait_mask
from narrow_road.humans.random_effects import _objective as _trait_objective
from narrow_road.humans.recipe_registry import Recipe, register_recipe
from narrow_road.humans.type_tables import _pos, steps
from narrow_road.policy import Observation

# this variant's key in narrow_road.MODEL_FORMATS (its files' ``format`` is the conditional one, with a LAPSE_FIELD
# and / or a FEATURES_FIELD)
FORMAT = LAPSE_VARIANT
EPS_START = 0.05
VARIANTS = ("base", "pulled-over")
_IX = {name: i for i, name in enumerate(FEATURES)}


def pulled_over(X: np.ndarray) -> np.ndarray:
    """(B,) 0/1: the agent is pulled over in front of the human or beside it (read from the base
    features: ``obay1``, ``obay2+``, ``both_bay``, or ``beside`` with the human on the road)."""
    return np.minimum(X[:, _IX["obay1"]] + X[:, _IX["obay2+"]] + X[:, _IX["both_bay"]]
                      + X[:, _IX["beside"]] * (1.0 - X[:, _IX["me_bay"]]), 1.0)


def agent_move_features(X: np.ndarray, variant: str) -> np.ndarray:
    """The base features with the agent's last move read as the human sees it (``variant``):
    ``base`` = as they are; ``pulled-over`` = an agent that stays in a bay is still pulled over - its
    stay counts with ``o_down`` (it went down or waits in a bay: it is yielding) and ``o_stay`` is left
    for an agent that held its place on the road."""
    if variant == "base":
        return X
    if variant != "pulled-over":
        raise ConditionalModelError(f"agent move features must be one of {', '.join(VARIANTS)}, got {variant!r}")
    X = np.array(X, float, copy=True)
    po = pulled_over(X)
    st = X[:, _IX["o_stay"]].copy()
    X[:, _IX["o_down"]] = np.maximum(X[:, _IX["o_down"]], st * po)
    X[:, _IX["o_stay"]] = st * (1.0 - po)
    return X


def uniform_legal(legal: np.ndarray) -> np.ndarray:
    lg = np.asarray(legal, float)
    return lg / np.maximum(lg.sum(axis=-1, keepdims=True), 1.0)


class LapseHumans(ConditionalHumans):
    """A ConditionalHumans whose every move lapses to a uniform legal move with probability ``lapse`` and
    whose features read the agent's last move as ``features`` says (:func:`agent_move_features`)."""

    def __init__(self, cfg: GridConfig, theta, weights=None, *, lapse: float = 0.0, features: str = "base", **kw):
        super().__init__(cfg, theta, weights, **kw)
        lapse = float(lapse)
        if not (0.0 <= lapse < 1.0) or not math.isfinite(lapse):
            raise ConditionalModelError(f"lapse must be in [0, 1), got {lapse}")
        if features not in VARIANTS:
            raise ConditionalModelError(f"agent move features must be one of {', '.join(VARIANTS)}, got {features!r}")
        if self.uses_history:
            raise ConditionalModelError("a lapse model is Markov: its history coefficients must be zero")
        self.lapse, self.features = lapse, features

    def _mix(self, p: np.ndarray, legal: np.ndarray) -> np.ndarray:
        if not self.lapse:
            return p
        return (1.0 - self.lapse) * p + self.lapse * uniform_legal(legal)

    def _logit_probs(self, X: np.ndarray, legal: np.ndarray) -> np.ndarray:
        return super().type_probs(agent_move_features(X, self.features), legal)

    def type_probs(self, X: np.ndarray, legal: np.ndarray) -> np.ndarray:
        """(K, B, 4) for the *base* features X (B, F) (:func:`moves`, :func:`observation_features`)."""
        return self._mix(self._logit_probs(X, legal), legal)

    def _logit_tables(self, cfg: GridConfig):
        """(pos, P (K, T_TAB, U, 4)): the logit's tables (no lapse) on this model's features."""
        if self.features == "base":
            return super()._tables(cfg)
        ua, uh, uap, uhp, idx, _ = universe(GridConfig(n=cfg.n, bays=cfg.bays))
        T, U = steps(), len(ua)
        X = human_features(cfg, np.tile(ua, T), np.tile(uh, T), np.tile(uap, T), np.tile(uhp, T),
                           np.repeat(np.arange(T), U))
        P = self._logit_probs(X, np.tile(cfg.legal[HUMAN, uh], (T, 1))).reshape(self.k, T, U, N_ACTIONS)
        return _pos(cfg, idx), P

    def _tables(self, cfg: GridConfig):
        """(pos, P (K, T_TAB, U, 4)): every type's move probabilities, lapse included, at every reachable
        state and step (what ``action_probs`` plays, the ensemble's chain path and the outcome chain read)."""
        key = (cfg.n, cfg.bays)
        cache = self.__dict__.setdefault("_lapse_tab_cache", {})
        if key not in cache:
            pos, P = self._logit_tables(cfg)
            if self.lapse:
                uh = universe(GridConfig(n=cfg.n, bays=cfg.bays))[1]
                P = self._mix(P, cfg.legal[HUMAN, uh][None, None])
            cache[key] = (pos, P)
        return cache[key]

    lapse_tables = _tables

    def action_probs(self, obs: Observation) -> np.ndarray:
        B = len(obs.me)
        if self.k > 1 and len(self.type) != B:
            # no drawn participants for this batch: the population average (type_probs carries the lapse)
            return np.einsum("k,kba->ba", self.weights, self.type_probs(observation_features(obs), obs.legal))
        pos, P = self._tables(obs.cfg)
        vi = obs.velocity_index
        if vi is None:
            vi = state_index(obs.cfg, obs.agent, obs.human, obs.agent_prev, obs.human_prev, velocity=True)
        p = pos[vi]
        ok = p >= 0
        ty = self.type if self.k > 1 else np.zeros(B, np.int64)
        t = np.minimum(np.asarray(obs.t, np.int64), P.shape[1] - 1)
        if ok.all():
            return P[ty, t, p]
        out = np.empty((B, N_ACTIONS))
        out[ok] = P[ty[ok], t[ok], p[ok]]
        bad = ~ok      # states off the table (finished games' collision cells...): from the features
        X = observation_features(obs)[bad]
        out[bad] = self.type_probs(X, obs.legal[bad])[ty[bad], np.arange(int(bad.sum()))]
        return out

    def to_json(self) -> dict:
        d = super().to_json()
        d[LAPSE_FORMAT_FIELD] = float(self.lapse)
        d[FEATURES_FIELD] = self.features
        return d

    @classmethod
    def from_json(cls, d, where: str = "model") -> "LapseHumans":
        base = ConditionalHumans.from_json(d, where)
        try:
            lapse = float(d.get(LAPSE_FORMAT_FIELD, 0.0))
        except (TypeError, ValueError):
            raise ConditionalModelError(f"{where}: 'lapse' must be a number") from None
        try:
            return cls(base.model_cfg, base.theta, base.weights, lapse=lapse, features=d.get(FEATURES_FIELD, "base"),
                       name=base.name, meta=base.meta, type_names=base.type_names)
        except ConditionalModelError as e:
            raise ConditionalModelError(f"{where}: {e}") from None


def _sigmoid(s: float) -> float:
    return 0.0 if s < -700 else 1.0 / (1.0 + math.exp(-s))


def trait_parts(theta: np.ndarray, tc: TraitConfig) -> tuple[np.ndarray, np.ndarray]:
    """(theta0, D) of a fitted trait model's node coefficients ``theta0 + z_q D`` (exact: the nodes are
    symmetric, sum w z = 0 and sum w z^2 = 1)."""
    z, w = quadrature(tc.nodes)
    th0 = np.einsum("q,qfa->fa", w, theta)
    D = np.einsum("q,qfa->fa", w * z, theta) / float(w @ z ** 2)
    return th0, D


def _lapse_objective(mv, G: int, cfg: GridConfig, tc: TraitConfig, features: str = "base", lapse: float | None = None):
    """fg(x) of the negative penalised log-likelihood with lapses on the ``features`` variant of the base
    features in ``mv``; x = (theta0, D[mask], logit eps) with the lapse free (``lapse=None``), else
    (theta0, D[mask]) with the lapse fixed at ``lapse``."""
    free = lapse is None
    zero = not free and float(lapse) == 0.0
    z, w = quadrature(tc.nodes)
    Q, F = len(z), N_FEATURES
    mask = trait_mask(tc.scope)
    n0, nd = F * N_ACTIONS, int(mask.sum())
    live0 = np.ones((F, N_ACTIONS), bool)
    live0[HISTORY_FEATURES] = False
    X, y, game = agent_move_features(mv.X, features), mv.y, mv.game
    M = len(y)
    neg = np.where(mv.legal, 0.0, -np.inf)[None]                       # (1, M, 4)
    u = uniform_legal(mv.legal)                                        # (M, 4)
    u_y = u[np.arange(M), y]
    onehot = np.zeros((M, N_ACTIONS))
    onehot[np.arange(M), y] = 1.0
    logw = np.log(w)
    to_game = (np.arange(Q)[:, None] * G + game[None]).ravel()
    lw_nodes = np.log(w[1:] / w[0])
    moves_fg = _moves_objective(Moves(X, mv.legal, y, game), G, Q, 0.0) if zero else None
    from scipy import sparse  # scipy is heavy to import: loaded only when used
    prior = None
    if tc.no_timeout > 0:
        tcs = TimeoutChains(_probe_chains(cfg, tc.probes or NO_TIMEOUT_PROBES))
        Xu, legal_u = _universe_features(cfg)
        Tp = Xu.shape[0]
        Xp = agent_move_features(np.ascontiguousarray(Xu[:, tcs.states]).reshape(-1, F), features)   # (T' L, F)
        neg_p = np.where(legal_u[tcs.states], 0.0, -np.inf)[None, :, None, :]
        u_p = uniform_legal(legal_u[tcs.states])[None, :, None, :]
        prior = (tcs, sparse.csr_matrix(Xp), sparse.csr_matrix(Xp.T), Tp, neg_p, u_p)
    XT = sparse.csr_matrix(X.T)
    X = sparse.csr_matrix(X)

    def unpack(x):
        th0 = x[:n0].reshape(F, N_ACTIONS) * live0
        D = np.zeros((F, N_ACTIONS))
        D[mask] = x[n0:n0 + nd]
        s = float(x[n0 + nd]) if free else (math.log(lapse / (1 - lapse)) if lapse > 0 else -math.inf)
        return th0, D, s

    def fg(x):
        th0, D, s = unpack(x)
        eps = _sigmoid(s)
        th = th0[None] + z[:, None, None] * D[None]                    # (Q, F, 4)
        thm = th.transpose(1, 0, 2).reshape(F, Q * N_ACTIONS)
        if zero:   # no lapse: the trait model's sparse per-row move likelihood (conditional._moves_objective)
            loss, g = moves_fg(np.concatenate([th.ravel(), lw_nodes]))
            gth, geps = g[:Q * n0].reshape(Q, F, N_ACTIONS), 0.0
        else:
            ps = _softmax4((X @ thm).reshape(M, Q, N_ACTIONS).transpose(1, 0, 2) + neg)   # (Q, M, 4)
            ps_y = ps[:, np.arange(M), y]
            p_y = (1 - eps) * ps_y + eps * u_y
            lp = np.log(np.maximum(p_y, 1e-300))
            L = np.bincount(to_game, lp.ravel(), minlength=Q * G).reshape(Q, G)
            A = L + logw[:, None]
            mx = A.max(axis=0)
            lse = mx + np.log(np.exp(A - mx).sum(axis=0))
            R = np.exp(A - lse)[:, game]                                   # (Q, M) posteriors
            loss = -lse.sum()
            c = R / np.maximum(p_y, 1e-300)
            gz = -((1 - eps) * c * ps_y)[..., None] * (onehot[None] - ps)  # d loss / d logits (Q, M, 4)
            gth = (XT @ gz.transpose(1, 0, 2).reshape(M, Q * N_ACTIONS)).reshape(F, Q, N_ACTIONS).transpose(1, 0, 2)
            geps = -float((c * (u_y[None] - ps_y)).sum())
        if prior is not None:
            tcs, Xp, XpT, Tp, neg_p, u_p = prior
            zz = (Xp @ thm).reshape(Tp, -1, Q, N_ACTIONS) + neg_p
            ph = _softmax4(zz)                                         # (T', L, Q, 4)
            pl_ = ph if zero else (1 - eps) * ph + eps * u_p
            P, st = tcs.forward(pl_)
            p_to = P @ w
            cap = np.minimum(p_to, 1 - 1e-12)
            loss += tc.no_timeout * float(-G * np.log1p(-cap).sum())
            cc = np.where(p_to <= 1 - 1e-12, G / (1 - cap), 0.0)
            gpl = tc.no_timeout * tcs.backward(pl_, st, cc[:, None] * w[None, :])
            if not zero:
                geps += float((gpl * (u_p - ph)).sum())
            gph = (1 - eps) * gpl
            gzz = ph * (gph - _last_sum(gph * ph))
            gth = gth + (XpT @ gzz.reshape(-1, Q * N_ACTIONS)).reshape(F, Q, N_ACTIONS).transpose(1, 0, 2)
        loss += 0.5 * tc.ridge * (th0 ** 2).sum() + 0.5 * tc.trait_ridge * (D ** 2).sum()
        g0 = (gth.sum(axis=0) + tc.ridge * th0) * live0
        gD = np.einsum("q,qfa->fa", z, gth) + tc.trait_ridge * D
        return float(loss), np.concatenate([g0.ravel(), gD[mask]] + ([[geps * eps * (1 - eps)]] if free else []))

    def thetas(x):
        th0, D, s = unpack(x)
        return th0[None] + z[:, None, None] * D[None], _sigmoid(s)

    return fg, thetas, n0, nd


def fit_lapse(dataset: Dataset | list[GameRecord], cfg: GridConfig | None = None, tc: TraitConfig | None = None,
              rng: np.random.Generator | None = None, *, features: str = "base", lapse: float | None = None,
              name: str = "trait-lapse") -> LapseHumans:
    """Fit the trait model on the ``features`` variant (:func:`agent_move_features`) with the lapse rate
    free (``lapse=None``: maximum likelihood) or fixed, on the scored games -> a :class:`LapseHumans`.
    The stages of :func:`~narrow_road.humans.random_effects.fit_trait` (its objective, its restarts and
    their draws from ``rng``): the one-type fit from zeros, the moves-only trait fit from ``restarts``
    random starts of ``D`` (the most likely kept); then the lapse joined (moves only), then the no-timeout
    prior added (its chain is the expensive part: run once)."""
    from scipy.optimize import minimize  # scipy is heavy to import: loaded only when used
    tc = tc or TraitConfig()
    rng = np.random.default_rng(0) if rng is None else rng
    games = scored_games(dataset, tc)
    if lapse is not None and not 0.0 <= float(lapse) < 1.0:
        raise ConditionalModelError(f"lapse must be in [0, 1), got {lapse}")
    cfg = cfg or games[0].cfg
    mv = moves(games, cfg, history=False)
    mv_f = Moves(agent_move_features(mv.X, features), mv.legal, mv.y, mv.game)
    G, F = len(games), N_FEATURES
    opts = {"maxiter": int(tc.max_iter)}
    base_th, _, _ = _fit_moves_numpy(mv_f, G, 1, tc.ridge, np.zeros(F * N_ACTIONS), int(tc.max_iter))
    fg0, _, _, _, nd = _trait_objective(mv_f, G, cfg, tc, prior=False)
    res, starts = None, []
    for _ in range(int(tc.restarts)):
        x0 = np.concatenate([base_th[0].ravel(), tc.start_scale * rng.standard_normal(nd)])
        r = minimize(fg0, x0, jac=True, method="L-BFGS-B", options=opts)
        starts.append(round(float(r.fun), 4))
        if res is None or r.fun < res.fun:
            res = r
    x = res.x if lapse is not None else np.concatenate([res.x, [math.log(EPS_START / (1 - EPS_START))]])
    stages = ([replace(tc, no_timeout=0.0)] if lapse is None else []) + ([tc] if tc.no_timeout > 0 else [])
    _, thetas, _, _ = _lapse_objective(mv, G, cfg, replace(tc, no_timeout=0.0), features, lapse)
    for st in stages:
        fg, thetas, _, _ = _lapse_objective(mv, G, cfg, st, features, lapse)
        res = minimize(fg, x, jac=True, method="L-BFGS-B", options=opts)
        x = res.x
    th, eps = thetas(x)
    th[:, HISTORY_FEATURES] = 0.0
    z, w = quadrature(tc.nodes)
    meta = {"fitted_on": {"games": G, "moves": int(mv.n_moves),
                          "behaviors": sorted({g.behavior for g in games if g.behavior})},
            "fit": {"model": "trait-lapse", "features": features, "lapse": float(eps),
                    "lapse_fitted": lapse is None, "nodes": int(tc.nodes), "scope": tc.scope, "ridge": tc.ridge,
                    "trait_ridge": tc.trait_ridge, "no_timeout": tc.no_timeout,
                    "probes": list(tc.probes or NO_TIMEOUT_PROBES) if tc.no_timeout else [],
                    "restarts": int(tc.restarts), "start_objectives": starts, "objective": float(res.fun),
                    "iterations": int(res.nit), "converged": bool(res.success)}}
    return LapseHumans(cfg, th, w, lapse=eps, features=features, name=name, meta=meta,
                       type_names=[f"z={v:+.2f}" for v in z])


# the recipes (``narrow-road validate-humans --humans NAME``), every setting the trait model's (9 nodes, best
# of 3 starts, ridge 1, no-timeout prior 1), fixed a priori: ``trait-lapse`` adds one lapse rate fitted
# with it; ``trait-pulled`` reads the agent's last move as pulled over / holding the road (no lapse)
LAPSE_CONFIG = TraitConfig()


def fit_lapse_recipe(dataset: Dataset, cfg: GridConfig, rng: np.random.Generator) -> LapseHumans:
    return fit_lapse(dataset, cfg, LAPSE_CONFIG, rng, name="trait-lapse")


def fit_pulled_recipe(dataset: Dataset, cfg: GridConfig, rng: np.random.Generator) -> LapseHumans:
    return fit_lapse(dataset, cfg, LAPSE_CONFIG, rng, features="pulled-over", lapse=0.0, name="trait-pulled")


register_recipe(Recipe("trait-lapse", fit_lapse_recipe,
                       "the trait model (9 nodes, best of 3 starts, ridge 1, no-timeout prior 1) with a lapse: each "
                       "move a uniform legal draw with probability eps, eps fitted jointly by maximum likelihood"))
register_recipe(Recipe("trait-pulled", fit_pulled_recipe,
                       "the trait model (9 nodes, best of 3 starts, ridge 1, no-timeout prior 1) with the agent's last "
                       "move read as the human sees it: an agent that stays in a bay is still pulled over (o_down), "
                       "o_stay only for an agent holding the road"))

__all__ = ["LapseHumans", "fit_lapse", "fit_lapse_recipe", "fit_pulled_recipe", "LAPSE_CONFIG", "VARIANTS",
           "agent_move_features", "pulled_over", "trait_parts", "uniform_legal"]
