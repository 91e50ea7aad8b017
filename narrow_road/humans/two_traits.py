"""A conditional logit with two independent continuous per-game traits: each game's participant draws
``z = (z1, z2) ~ N(0, I)`` that shifts their move utilities along two fitted directions.

Participant ``z`` chooses among the legal moves with

    P(a | s, z) = softmax over legal b of (theta0 + z1 D1 + z2 D2)[:, b] . phi(s),

the features ``phi`` and the one-trait model of :mod:`narrow_road.humans.random_effects` otherwise
unchanged (that module is the special case ``D2 = 0``).  With one trait people can differ only in
how far along one line their coefficients sit ("more or less assertive": who pushes more also waits
less, comes up from a bay sooner, ... in fixed proportions); a second independent direction lets two
kinds of difference vary separately (e.g. how hard a person pushes on the road and how long they
wait in a bay).  The likelihood integrates ``z`` out on a tensor Gauss-Hermite grid of
``nodes x nodes`` points, so the fitted model *is* a mixture of ``nodes**2`` types with the grid's
fixed weights and coefficients ``theta0 + z1_q D1 + z2_q D2``: a
:class:`~narrow_road.humans.conditional.ConditionalHumans`, played, saved, loaded and scored by the
outcome chain exactly as the one-trait model.

Identifiability: the distribution of ``theta0 + z1 D1 + z2 D2`` is invariant under any rotation of
``(D1, D2)`` (``z`` is isotropic) and the ridge on the D's is too, so only the plane and the spread
along it - ``D1 D1' + D2 D2'`` - are identified; the tensor grid breaks the rotation invariance only
at the quadrature's order.  What matters is whether the *predictions* are pinned down by a fold's
games: ``scripts/fold_starts_humans.py`` measures that (the docstring table of
:mod:`narrow_road.humans.study_model`).

Fitted the way the one-trait model is (settings fixed a priori): the one-type fit with small random
``(D1, D2)`` as each of ``restarts`` starts, the move likelihood maximised from each (L-BFGS on the
exact numpy gradient), the most likely kept, then the no-timeout prior (weight 1) added from there.

What it scored (issue 8; the numbers in :mod:`narrow_road.humans.study_model`'s docstring): ``trait-2d``
is not identifiable (8 seeded fits of the semi-aggressive fold: 8 maxima, -56 to -74) and overfits (held-out
move log-likelihood -0.620 against the trait's -0.593); ``trait-n13`` and ``trait-laplace`` (registered below)
are pinned and meet every outcome target at 10,000 and 2,000 games for seeds 0-4, but their held-out move
log-likelihood (-0.5933, -0.6134) is not better than the trait's (-0.5929): not adopted.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from narrow_road.data.records import Dataset, GameRecord
from narrow_road.grid.rules import GridConfig
from narrow_road.humans.conditional import (NO_TIMEOUT_PROBES, ConditionalHumans,
                                            ConditionalModelError)
from narrow_road.humans.random_effects import (fit_from_starts, quadrature, scored_games, trait_mask,
                                               traits_objective)
from narrow_road.humans.recipe_registry import Recipe, register_recipe


@dataclass
class TwoTraitConfig:
    """How :func:`fit_two_traits` fits: nodes (Gauss-Hermite nodes per trait: a ``nodes x nodes`` grid),
    traits (how many independent traits: 1 is the one-trait model on this code path, 2 the default),
    ridge on ``theta0``, trait_ridge on each ``D``, no_timeout (the prior's weight), start_scale (s.d. of
    the random start of the D's), max_iter (L-BFGS iterations), restarts (random starts of the D's, the
    fit of highest penalised training likelihood kept)."""

    nodes: int = 4
    traits: int = 2
    ridge: float = 1.0
    trait_ridge: float = 1.0
    no_timeout: float = 1.0
    start_scale: float = 0.3
    max_iter: int = 400
    probes: tuple[str, ...] = ()
    restarts: int = 3
    tail: str = "normal"
    mix_nodes: int = 3


TAILS = ("normal", "laplace")


def line_quadrature(nodes: int, tail: str = "normal", mix_nodes: int = 3) -> tuple[np.ndarray, np.ndarray]:
    """(z, w) of one trait's distribution: ``normal`` = z ~ N(0, 1) by ``nodes`` Gauss-Hermite nodes;
    ``laplace`` = a heavier-tailed trait of unit variance (excess kurtosis 3), written as the scale
    mixture ``z = sqrt(V) x``, ``x ~ N(0, 1)``, ``V ~ Exp(1)``: ``nodes`` Hermite nodes for ``x`` times
    ``mix_nodes`` Gauss-Laguerre nodes for ``V`` (exact for E z^2 and E z^4), the repeated ``z = 0`` merged."""
    if tail not in TAILS:
        raise ConditionalModelError(f"trait tail must be one of {', '.join(TAILS)}, got {tail!r}")
    z, w = quadrature(nodes)
    if tail == "normal":
        return z, w
    v, wv = np.polynomial.laguerre.laggauss(int(mix_nodes))
    Z = (np.sqrt(v)[:, None] * z[None]).ravel()
    W = (wv[:, None] * w[None]).ravel()
    key = np.round(Z, 12)
    u, inv = np.unique(key, return_inverse=True)
    return u, np.bincount(inv.reshape(-1), W) / W.sum()


def grid(nodes: int, traits: int, tail: str = "normal", mix_nodes: int = 3) -> tuple[np.ndarray, np.ndarray]:
    """(Z (Q, traits), w (Q,)): the tensor grid of :func:`line_quadrature` for ``traits`` independent traits."""
    z, w = line_quadrature(nodes, tail, mix_nodes)
    Z = np.stack(np.meshgrid(*([z] * traits), indexing="ij"), axis=-1).reshape(-1, traits)
    W = np.prod(np.stack(np.meshgrid(*([w] * traits), indexing="ij"), axis=-1).reshape(-1, traits), axis=1)
    return Z, W / W.sum()


def _objective(mv, G: int, cfg: GridConfig, tc: TwoTraitConfig, prior: bool = True):
    Z, w = grid(tc.nodes, tc.traits, tc.tail, tc.mix_nodes)
    return traits_objective(mv, G, cfg, Z, w, trait_mask("all"), tc, prior)


def spread(theta: np.ndarray, weights: np.ndarray) -> np.ndarray:
    """The singular values of the types' weighted spread around their mean (a (F*4,) matrix's): how many
    directions the fitted heterogeneity really uses, rotation-free (module doc)."""
    th = theta.reshape(len(weights), -1)
    c = th - weights @ th
    return np.linalg.svd(np.sqrt(weights)[:, None] * c, compute_uv=False)


def fit_two_traits(dataset: Dataset | list[GameRecord], cfg: GridConfig | None = None,
                   tc: TwoTraitConfig | None = None, rng: np.random.Generator | None = None, *,
                   name: str = "trait-2d") -> ConditionalHumans:
    """Fit the two-trait model (module doc) on the scored games -> a ConditionalHumans of nodes**traits types."""
    tc = tc or TwoTraitConfig()
    rng = np.random.default_rng(0) if rng is None else rng
    games = scored_games(dataset, tc)
    if int(tc.traits) < 1:
        raise ConditionalModelError(f"traits must be >= 1, got {tc.traits}")
    cfg = cfg or games[0].cfg
    mv, G, res, starts, moves_objective, th, w, _ = fit_from_starts(games, cfg, tc, rng, _objective)
    Z, _ = grid(tc.nodes, tc.traits, tc.tail, tc.mix_nodes)
    sv = spread(th, w)
    meta = {"fitted_on": {"games": G, "moves": int(mv.n_moves),
                          "behaviors": sorted({g.behavior for g in games if g.behavior})},
            "fit": {"model": "trait-2d", "nodes": int(tc.nodes), "traits": int(tc.traits),
                    "tail": tc.tail, "types": int(len(w)), "ridge": tc.ridge,
                    "trait_ridge": tc.trait_ridge, "no_timeout": tc.no_timeout,
                    "probes": list(tc.probes or NO_TIMEOUT_PROBES) if tc.no_timeout else [],
                    "restarts": int(tc.restarts), "start_objectives": starts, "moves_objective": moves_objective,
                    "objective": float(res.fun), "iterations": int(res.nit), "converged": bool(res.success),
                    "spread": [round(float(v), 4) for v in sv[:3]]}}
    names = ["z=(" + ",".join(f"{v:+.2f}" for v in row) + ")" for row in Z]
    return ConditionalHumans(cfg, th, w, name=name, meta=meta, type_names=names)


# the recipe for the validation harness (``narrow-road validate-humans --humans trait-2d``); its settings
# are fixed a priori: two traits on a 4 x 4 Gauss-Hermite grid (16 types: the budget of the validation's
# 10 fits), each moving every coefficient, ridge 1 on theta0 and on both directions, the no-timeout prior
# at weight 1, the training games' most likely of 3 random starts (all as in ``trait``)
TWO_TRAIT_CONFIG = TwoTraitConfig()


def fit_two_traits_recipe(dataset: Dataset, cfg: GridConfig, rng: np.random.Generator) -> ConditionalHumans:
    return fit_two_traits(dataset, cfg, TWO_TRAIT_CONFIG, rng, name="trait-2d")


register_recipe(Recipe("trait-2d", fit_two_traits_recipe,
                       "conditional logit with two independent per-game traits z1, z2 ~ N(0,1), each moving all "
                       f"coefficients along its own direction ({TWO_TRAIT_CONFIG.nodes} x {TWO_TRAIT_CONFIG.nodes} "
                       f"Gauss-Hermite grid; the most likely of {TWO_TRAIT_CONFIG.restarts} random starts), "
                       "ridge 1, no-timeout prior 1"))

# the next variants of the brief, each with its settings fixed before any fold was scored: one trait on
# 13 Gauss-Hermite nodes (is 9 enough?), and one heavier-tailed (Laplace) trait on 5 x 3 nodes (13 types)
VARIANTS = {
    "trait-n13": (TwoTraitConfig(nodes=13, traits=1),
                  "the trait model (one trait z ~ N(0,1) moving all coefficients) on 13 Gauss-Hermite nodes "
                  "instead of 9; ridge 1, no-timeout prior 1, the most likely of 3 starts"),
    "trait-laplace": (TwoTraitConfig(nodes=5, traits=1, tail="laplace", mix_nodes=3),
                      "one heavier-tailed trait (Laplace, unit variance: a normal scale mixture, 5 Hermite x 3 "
                      "Laguerre nodes = 13 types) moving all coefficients; ridge 1, no-timeout prior 1, best of 3 starts"),
}
for _name, (_tc, _desc) in VARIANTS.items():
    register_recipe(Recipe(_name, lambda ds, cfg, rng, tc=_tc, n=_name: fit_two_traits(ds, cfg, tc, rng, name=n), _desc))

__all__ = ["TwoTraitConfig", "VARIANTS", "line_quadrature", "TAILS", "TWO_TRAIT_CONFIG", "fit_two_traits", "fit_two_traits_recipe", "grid", "spread"]
