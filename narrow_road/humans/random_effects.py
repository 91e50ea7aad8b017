"""A conditional logit with a continuous per-game trait: each game's participant draws an
"assertiveness" ``z ~ N(0, 1)`` that shifts their move utilities along one fitted direction.

Participant ``z`` chooses among the legal moves with

    P(a | s, z) = softmax over legal b of (theta0 + z D)[:, b] . phi(s),

``phi`` the relative features of :mod:`narrow_road.humans.features`, ``theta0`` the population's
coefficients and ``D`` the direction the trait moves them (``scope`` says which coefficients it may
move: ``all``, or only the push-vs-yield columns ``advance`` and ``up``).  A game's moves all come
from one ``z``; the likelihood integrates ``z`` out by Gauss-Hermite quadrature with ``nodes`` nodes
(``sum_q w_q prod_m P(a_m | s_m, z_q)``), so the fitted model *is* a discrete mixture of ``nodes``
types with the quadrature's fixed weights and coefficients ``theta0 + z_q D``: it is returned as a
:class:`~narrow_road.humans.conditional.ConditionalHumans` and plays, saves, loads and is scored by
the outcome chain exactly as the free K-type mixture does (each game draws one node).

Why: the free three-type mixture of ``study`` has label switching and many likelihood maxima on a
fold's games, and which one a start reaches moves its prediction for the held-out agent by up to 12
points.  Here the types are not free: their weights are fixed, their coefficients lie on one line,
and the only symmetry (``D -> -D``) leaves the model unchanged.  Fitted by L-BFGS on the exact numpy
gradients of :mod:`narrow_road.humans.conditional` (the mixture move likelihood of the nodes, chained
to ``theta0`` and ``D``), with a ridge on ``theta0`` (``ridge``) and on ``D`` (``trait_ridge``, both
fixed a priori), plus the no-timeout prior (``no_timeout``, weight 1 as in ``study``).  ``D = 0`` is
a stationary point (all nodes alike), so the start is the one-type fit with a small random ``D``
drawn from the generator passed in; the move likelihood is maximised from there first, then the
prior is added (two stages: the prior's chain is the expensive part, and it only moves the fit a
little from the moves-only maximum).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from narrow_road.data.records import Dataset, GameRecord
from narrow_road.grid.rules import N_ACTIONS, GridConfig
from narrow_road.humans.conditional import (HISTORY_FEATURES, NO_TIMEOUT_PROBES, ConditionalHumans,
                                            ConditionalModelError, FitConfig, _moves_objective,
                                            _no_timeout_objective, fit_conditional, moves)
from narrow_road.humans.features import N_FEATURES
from narrow_road.humans.recipe_registry import Recipe, register_recipe

SCOPES = ("all", "push")


@dataclass
class TraitConfig:
    """How :func:`fit_trait` fits: nodes (Gauss-Hermite nodes of the trait), scope (which coefficients
    the trait moves: ``all`` or ``push`` = the advance and up columns), ridge on ``theta0``,
    trait_ridge on ``D``, no_timeout (weight of the no-timeout prior), start_scale (s.d. of the random
    start of ``D``), max_iter (L-BFGS iterations), restarts (that many random starts of ``D``, the fit of
    highest penalised likelihood on the training games kept)."""

    nodes: int = 9
    scope: str = "all"
    ridge: float = 1.0
    trait_ridge: float = 1.0
    no_timeout: float = 1.0
    start_scale: float = 0.3
    max_iter: int = 400
    probes: tuple[str, ...] = ()
    restarts: int = 3


def quadrature(nodes: int) -> tuple[np.ndarray, np.ndarray]:
    """(z, w): Gauss-Hermite nodes and weights for the expectation over z ~ N(0, 1)."""
    x, w = np.polynomial.hermite.hermgauss(int(nodes))
    return np.sqrt(2.0) * x, w / np.sqrt(np.pi)


def trait_mask(scope: str) -> np.ndarray:
    """(F, 4) the coefficients the trait may move (never the history features: the model is Markov)."""
    if scope not in SCOPES:
        raise ConditionalModelError(f"trait scope must be one of {', '.join(SCOPES)}, got {scope!r}")
    m = np.zeros((N_FEATURES, N_ACTIONS), bool)
    if scope == "all":
        m[:] = True
    else:
        m[:, [0, 3]] = True
    m[HISTORY_FEATURES] = False
    return m


def traits_objective(mv, G: int, cfg: GridConfig, Z: np.ndarray, w: np.ndarray, mask: np.ndarray, tc, prior: bool = True):
    """The penalised objective of a model whose game draws latent traits ``Z`` (Q nodes x R traits, weights
    ``w``), each moving the ``mask``ed coefficients along its own direction: ``theta_q = theta0 + sum_r
    Z[q, r] D_r``.  ``tc`` carries ``ridge``, ``trait_ridge``, ``no_timeout`` and ``probes``.  Returns
    ``(fg, thetas, w, n0, nd)``: loss and gradient of the packed ``[theta0, D[:, mask]]``, the nodes' thetas,
    the weights, and the two blocks' sizes.  One trait (R = 1) is :func:`_objective`; more,
    :mod:`narrow_road.humans.two_traits`."""
    Q, R, F = len(w), Z.shape[1], N_FEATURES
    n0, nd = F * N_ACTIONS, int(mask.sum())
    live0 = np.ones((F, N_ACTIONS), bool)
    live0[HISTORY_FEATURES] = False
    moves_fg = _moves_objective(mv, G, Q, 0.0)
    lw = np.log(w[1:] / w[0])
    prior_fg = (_no_timeout_objective(cfg, Q, G, tc.probes or NO_TIMEOUT_PROBES)
                if prior and tc.no_timeout > 0 else None)

    def unpack(x):
        th0 = x[:n0].reshape(F, N_ACTIONS) * live0
        D = np.zeros((R, F, N_ACTIONS))
        D[:, mask] = x[n0:].reshape(R, nd)
        return th0, D

    def thetas(x):
        th0, D = unpack(x)
        return th0[None] + np.einsum("qr,rfa->qfa", Z, D)

    def fg(x):
        th0, D = unpack(x)
        th = th0[None] + np.einsum("qr,rfa->qfa", Z, D)
        loss, g = moves_fg(np.concatenate([th.ravel(), lw]))
        gth = g[:Q * n0].reshape(Q, F, N_ACTIONS)
        if prior_fg is not None:
            pl, pth, _ = prior_fg(th, w)
            loss += tc.no_timeout * pl
            gth = gth + tc.no_timeout * pth
        loss += 0.5 * tc.ridge * (th0 ** 2).sum() + 0.5 * tc.trait_ridge * (D ** 2).sum()
        g0 = (gth.sum(axis=0) + tc.ridge * th0) * live0
        gD = np.einsum("qr,qfa->rfa", Z, gth) + tc.trait_ridge * D
        return float(loss), np.concatenate([g0.ravel(), gD[:, mask].ravel()])

    return fg, thetas, w, n0, R * nd


def _objective(mv, G: int, cfg: GridConfig, tc: TraitConfig, prior: bool = True):
    """The one-trait objective (module doc): :func:`traits_objective` on the Gauss-Hermite nodes of z."""
    z, w = quadrature(tc.nodes)
    return traits_objective(mv, G, cfg, z[:, None], w, trait_mask(tc.scope), tc, prior)


def scored_games(dataset, tc) -> list:
    """The scored games a trait model is fitted on, after checking the config every trait model shares
    (``nodes`` >= 2, ``restarts`` >= 1); a clear error when there is nothing to fit."""
    games = [g for g in (dataset.games if isinstance(dataset, Dataset) else dataset) if g.scored]
    if not games:
        raise ConditionalModelError("no scored games to fit on")
    if int(tc.nodes) < 2:
        raise ConditionalModelError(f"nodes must be >= 2, got {tc.nodes}")
    if int(tc.restarts) < 1:
        raise ConditionalModelError(f"restarts must be >= 1, got {tc.restarts}")
    return games


def fit_from_starts(games, cfg: GridConfig, tc, rng: np.random.Generator, objective):
    """The fit every trait model shares: the moves-only fit of ``objective`` (:func:`traits_objective`'s
    form) from ``tc.restarts`` random starts of the directions (cheap), the most likely kept; then the
    no-timeout prior from there (its chain costs ~20x the move likelihood per evaluation).  Returns
    ``(moves, G, result, start objectives, moves-only objective, thetas with history zeroed, weights, n0)``."""
    from scipy.optimize import minimize  # scipy is heavy to import: loaded only when used
    mv = moves(games, cfg, history=False)
    G = len(games)
    base = fit_conditional(games, cfg, FitConfig(1, tc.ridge), rng)        # deterministic (from zeros)
    fg, thetas, w, n0, nd = objective(mv, G, cfg, tc, prior=False)
    opts = {"maxiter": int(tc.max_iter)}
    res, starts = None, []
    for _ in range(int(tc.restarts)):
        x0 = np.concatenate([base.theta[0].ravel(), tc.start_scale * rng.standard_normal(nd)])
        r = minimize(fg, x0, jac=True, method="L-BFGS-B", options=opts)
        starts.append(round(float(r.fun), 4))
        if res is None or r.fun < res.fun:
            res = r
    moves_objective = float(res.fun)
    if tc.no_timeout > 0:
        fg, thetas, w, n0, nd = objective(mv, G, cfg, tc, prior=True)
        res = minimize(fg, res.x, jac=True, method="L-BFGS-B", options=opts)
    th = thetas(res.x)
    th[:, HISTORY_FEATURES] = 0.0
    return mv, G, res, starts, moves_objective, th, w, n0


def fit_trait(dataset: Dataset | list[GameRecord], cfg: GridConfig | None = None, tc: TraitConfig | None = None,
              rng: np.random.Generator | None = None, *, name: str = "trait") -> ConditionalHumans:
    """Fit the trait model (module doc) on the scored games -> a ConditionalHumans of ``nodes`` types."""
    tc = tc or TraitConfig()
    rng = np.random.default_rng(0) if rng is None else rng
    games = scored_games(dataset, tc)
    cfg = cfg or games[0].cfg
    mv, G, res, starts, _, th, w, n0 = fit_from_starts(games, cfg, tc, rng, _objective)
    z, _ = quadrature(tc.nodes)
    meta = {"fitted_on": {"games": G, "moves": int(mv.n_moves),
                          "behaviors": sorted({g.behavior for g in games if g.behavior})},
            "fit": {"model": "trait", "nodes": int(tc.nodes), "scope": tc.scope, "ridge": tc.ridge,
                    "trait_ridge": tc.trait_ridge, "no_timeout": tc.no_timeout,
                    "probes": list(tc.probes or NO_TIMEOUT_PROBES) if tc.no_timeout else [],
                    "restarts": int(tc.restarts), "start_objectives": starts, "objective": float(res.fun), "iterations": int(res.nit), "converged": bool(res.success),
                    "trait_norm": float(np.linalg.norm(res.x[n0:]))}}
    return ConditionalHumans(cfg, th, w, name=name, meta=meta, type_names=[f"z={v:+.2f}" for v in z])




# the recipe for the validation harness (``narrow-road validate-humans --humans trait``); its settings are
# fixed a priori: 9 Gauss-Hermite nodes, the trait moving every coefficient, ridge 1 on both, the
# no-timeout prior at weight 1 (``study`` is this on 13 nodes), the training games' most likely of 3 random starts
TRAIT_CONFIG = TraitConfig()


def fit_trait_recipe(dataset: Dataset, cfg: GridConfig, rng: np.random.Generator) -> ConditionalHumans:
    return fit_trait(dataset, cfg, TRAIT_CONFIG, rng, name="trait")


register_recipe(Recipe("trait", fit_trait_recipe,
                       "conditional logit with a continuous per-game trait z ~ N(0,1) moving all coefficients "
                       f"along one direction ({TRAIT_CONFIG.nodes} Gauss-Hermite nodes; the most likely of "
                       f"{TRAIT_CONFIG.restarts} random starts), ridge 1, no-timeout prior 1"))

__all__ = ["TraitConfig", "TRAIT_CONFIG", "fit_trait", "fit_trait_recipe", "quadrature", "trait_mask", "SCOPES"]
