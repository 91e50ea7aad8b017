"""Two independent per-game traits (narrow_road.humans.two_traits): the tensor grid and the heavier-tailed
line are the expectations they claim, the objective's gradient is exact (with the no-timeout prior), one
trait on this code path is the trait model of random_effects, the nodes span a plane, a fit plays as a
mixture of its grid, and the recipes
are registered with clear errors for bad settings."""
from __future__ import annotations

import numpy as np
import pytest

from narrow_road.grid.rules import GridConfig
from narrow_road.humans.conditional import ConditionalModelError, FitConfig, fit_conditional, moves
from narrow_road.humans.random_effects import TraitConfig, quadrature
from narrow_road.humans.random_effects import _objective as trait_objective
from narrow_road.humans.recipe import resolve
from narrow_road.humans.two_traits import (TwoTraitConfig, _objective, fit_two_traits, grid, line_quadrature,
                                           spread)
from tests.test_humans_trait import _games, _trait_truth


def test_grid_is_the_expectation_over_independent_normals():
    Z, w = grid(4, 2)
    assert Z.shape == (16, 2) and w.sum() == pytest.approx(1.0) and (w > 0).all()
    assert np.allclose(w @ Z, 0) and np.allclose((Z * w[:, None]).T @ Z, np.eye(2))     # mean 0, covariance I
    assert w @ (Z[:, 0] ** 2 * Z[:, 1] ** 2) == pytest.approx(1.0)                      # independent
    assert w @ Z[:, 0] ** 4 == pytest.approx(3.0)
    z1, w1 = grid(9, 1)
    assert np.allclose(z1[:, 0], quadrature(9)[0]) and np.allclose(w1, quadrature(9)[1])


def test_laplace_line_has_unit_variance_and_heavier_tails():
    z, w = line_quadrature(5, "laplace", 3)
    assert len(z) == 13 and len(np.unique(z)) == 13 and w.sum() == pytest.approx(1.0)
    assert w @ z == pytest.approx(0.0, abs=1e-12) and w @ z ** 2 == pytest.approx(1.0)
    assert w @ z ** 4 == pytest.approx(6.0)          # Laplace: kurtosis 6 (the normal's: 3)
    with pytest.raises(ConditionalModelError, match="tail"):
        line_quadrature(5, "cauchy")


def test_objective_gradient_is_exact_and_one_trait_is_the_trait_model():
    """The objective's gradient is exact (with the no-timeout prior); the nodes of two traits span a
    plane; with one trait the objective is random_effects' trait objective at the same point."""
    cfg = GridConfig(max_steps=12)
    truth, _ = _trait_truth(cfg, nodes=5)
    games = _games(cfg, truth, 8)
    mv = moves(games, cfg, history=False)
    tc = TwoTraitConfig(nodes=3, traits=2, ridge=0.5, trait_ridge=2.0, no_timeout=1.0, probes=("careful",))
    fg, thetas, w, n0, nd = _objective(mv, len(games), cfg, tc)
    rng = np.random.default_rng(3)
    x = 0.3 * rng.standard_normal(n0 + nd)
    _, g = fg(x)
    d = rng.standard_normal(len(x))
    eps = 1e-5
    fd = (fg(x + eps * d)[0] - fg(x - eps * d)[0]) / (2 * eps)
    assert g @ d == pytest.approx(fd, rel=1e-5)
    th = thetas(x)
    assert th.shape[0] == 9
    sv = spread(th, w)
    assert sv[1] > 1e-3 and sv[2] < 1e-9 * sv[0]      # the nine nodes span a plane, not a line or more
    one = dict(nodes=5, ridge=0.5, trait_ridge=2.0, no_timeout=1.0, probes=("careful",))
    fg1, *_ , n1, nd1 = _objective(mv, len(games), cfg, TwoTraitConfig(traits=1, **one))
    fgt, *_ = trait_objective(mv, len(games), cfg, TraitConfig(scope="all", **one))
    x1 = x[:n1 + nd1]
    (l1, g1), (lt, gt) = fg1(x1), fgt(x1)
    assert l1 == pytest.approx(lt, rel=1e-12) and np.allclose(g1, gt, rtol=1e-9, atol=1e-9)


def test_fit_two_traits_plays_as_a_mixture_on_a_plane():
    cfg = GridConfig()
    truth, _ = _trait_truth(cfg)
    games = _games(cfg, truth, 20)
    m = fit_two_traits(games, cfg, TwoTraitConfig(nodes=2, traits=2, no_timeout=0.0, restarts=1),
                       np.random.default_rng(4))
    one = fit_conditional(games, cfg, FitConfig(types=1))
    assert m.k == 4 and np.allclose(m.weights, 0.25) and m.meta["fit"]["types"] == 4
    assert m.game_loglik(games).sum() > one.game_loglik(games).sum()
    assert len(m.meta["fit"]["start_objectives"]) == 1 and m.meta["fit"]["objective"] <= m.meta["fit"]["moves_objective"] + 1e-9


def test_recipes_and_bad_settings():
    for name in ("trait-2d", "trait-n13", "trait-laplace"):
        assert resolve(name).refitted
    assert "two independent" in resolve("trait-2d").description
    games = _games(GridConfig(), _trait_truth(GridConfig())[0], 2)
    for bad, msg in ((dict(nodes=1), "nodes must be >= 2"), (dict(traits=0), "traits must be >= 1"),
                     (dict(restarts=0), "restarts must be >= 1")):
        with pytest.raises(ConditionalModelError, match=msg):
            fit_two_traits(games, GridConfig(), TwoTraitConfig(**bad))
    with pytest.raises(ConditionalModelError, match="no scored games"):
        fit_two_traits([], GridConfig())
    # the study recipe's member form (study_model.STUDY_RECIPE) names its settings; an unknown one is an error
    from narrow_road.humans.study_model import StudyModelError
    from narrow_road.humans.study_recipes import fit_member
    with pytest.raises(StudyModelError, match="traits settings"):
        fit_member("traits", {"nodse": 4}, games, GridConfig(), np.random.default_rng(0))
