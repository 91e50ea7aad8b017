"""The conditional logit with a continuous per-game trait (narrow_road.humans.random_effects): the
quadrature is the normal expectation, the objective's gradient is exact (with the no-timeout prior),
a fit separates assertive from yielding participants and plays as a mixture on one line, the recipe is
registered and bad settings get a clear error."""
from __future__ import annotations

import numpy as np
import pytest

from narrow_road.data.records import Dataset
from narrow_road.experiments.engine import run_episodes
from narrow_road.grid.rules import ADVANCE, DOWN, GridConfig
from narrow_road.humans.conditional import ConditionalHumans, ConditionalModelError, FitConfig, fit_conditional, moves
from narrow_road.humans.features import FEATURES
from narrow_road.humans.random_effects import TraitConfig, _objective, fit_trait, quadrature, trait_mask
from narrow_road.humans.recipe import resolve
from narrow_road.registry import make_agent

I = {f: j for j, f in enumerate(FEATURES)}


def test_quadrature_is_the_normal_expectation():
    for q in (2, 7, 9):
        z, w = quadrature(q)
        assert w.sum() == pytest.approx(1.0) and (w > 0).all()
        assert z @ w == pytest.approx(0.0, abs=1e-12) and (z ** 2) @ w == pytest.approx(1.0)
        assert np.allclose(z, -z[::-1])
    z, w = quadrature(9)
    assert (z ** 4) @ w == pytest.approx(3.0) and (z ** 6) @ w == pytest.approx(15.0)


def _trait_truth(cfg, nodes=9, size=2.0):
    """Participants whose pushing (advance with the agent in the way) vs yielding (pull over) is one
    trait: theta(z) = theta0 + z D."""
    th0 = np.zeros((len(FEATURES), 4))
    th0[I["bias"], ADVANCE] = 1.0
    th0[I["clear"], ADVANCE] = 2.0
    th0[I["way1"], DOWN] = th0[I["way2"], DOWN] = 1.0
    D = np.zeros_like(th0)
    D[I["way1"], ADVANCE] = D[I["way2"], ADVANCE] = size
    D[I["way1"], DOWN] = D[I["way2"], DOWN] = -size
    z, w = quadrature(nodes)
    return ConditionalHumans(cfg, th0[None] + z[:, None, None] * D[None], w), D


def _games(cfg, model, episodes, agents=("fresh-random", "aggressive")):
    games = []
    for k, spec in enumerate(agents):
        r = run_episodes(cfg, make_agent(spec, cfg), model, episodes, 11 + k, record=True)
        for g in r.dataset.games:
            g.behavior = spec
        games += r.dataset.games
    return games


def test_objective_gradient_is_exact_with_the_prior():
    cfg = GridConfig(max_steps=12)
    truth, _ = _trait_truth(cfg, nodes=5)
    games = _games(cfg, truth, 15)
    tc = TraitConfig(nodes=5, scope="push", ridge=0.5, trait_ridge=2.0, no_timeout=1.0, probes=("careful",))
    fg, thetas, w, n0, nd = _objective(moves(games, cfg, history=False), len(games), cfg, tc)
    assert nd == int(trait_mask("push").sum()) and np.allclose(w, quadrature(5)[1])
    rng = np.random.default_rng(2)
    x = 0.3 * rng.standard_normal(n0 + nd)
    _, g = fg(x)
    d = rng.standard_normal(len(x))
    eps = 1e-5
    fd = (fg(x + eps * d)[0] - fg(x - eps * d)[0]) / (2 * eps)
    assert g @ d == pytest.approx(fd, rel=1e-5)
    # the nodes lie on one line: theta_q - theta_0 = (z_q - z_0) D
    th = thetas(x)
    z = quadrature(5)[0]
    D = (th[-1] - th[0]) / (z[-1] - z[0])
    assert np.allclose(th, th[0][None] + (z - z[0])[:, None, None] * D[None])
    assert not D[:, [1, 2]].any()       # scope push: only the advance and up columns move


def test_fit_finds_the_spread_of_assertiveness():
    """On games of people who differ in one trait, the trait fit is more likely than one type and its
    participants differ where the truth's do: with the agent in the way one cell ahead, how likely each
    pushes on varies across them (one type: not at all), and a fit plays as a mixture of its nodes with
    the quadrature's weights."""
    cfg = GridConfig()
    truth, _ = _trait_truth(cfg)
    ds = Dataset(_games(cfg, truth, 80))
    m = fit_trait(ds, cfg, TraitConfig(nodes=5, no_timeout=0.0, restarts=2), np.random.default_rng(0))
    one = fit_conditional(ds, cfg, FitConfig(types=1))
    assert m.game_loglik(ds.games).sum() > one.game_loglik(ds.games).sum() + 10
    assert m.k == 5 and np.allclose(np.sort(m.weights), np.sort(quadrature(5)[1]))
    mv = moves(ds.games, cfg, history=False)
    at = mv.X[:, I["way1"]] > 0                       # the agent in the way, one cell ahead

    def spread(model):                                # s.d. over participants of P(advance), per state
        p = model.type_probs(mv.X[at], mv.legal[at])[:, :, ADVANCE]           # (K, moves)
        mean = model.weights @ p
        return np.sqrt(model.weights @ (p - mean) ** 2).mean()
    assert spread(one) == 0 and spread(m) > 0.4 * spread(truth)
    fit = m.meta["fit"]
    assert fit["model"] == "trait" and fit["nodes"] == 5 and len(fit["start_objectives"]) == 2


def test_recipe_and_bad_settings():
    r = resolve("trait")
    assert r.refitted and "trait" in r.description
    with pytest.raises(ConditionalModelError, match="nodes must be >= 2"):
        fit_trait(_games(GridConfig(), _trait_truth(GridConfig())[0], 2), GridConfig(), TraitConfig(nodes=1))
    with pytest.raises(ConditionalModelError, match="scope"):
        trait_mask("everything")
    with pytest.raises(ConditionalModelError, match="no scored games"):
        fit_trait([], GridConfig())
