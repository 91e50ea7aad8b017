"""Recipes (narrow_road.humans.recipe): every registered model class fits on a dataset into a humans
Policy with exact move probabilities; fixed SPECs are flagged; per-game likelihoods agree with the
models' own."""
from __future__ import annotations

import numpy as np
import pytest

from narrow_road.data.records import Dataset
from narrow_road.experiments.collect import collect
from narrow_road.grid.rules import HUMAN, GridConfig
from narrow_road.humans.bc import game_moves
from narrow_road.humans.recipe import RECIPES, Recipe, RecipeError, game_loglik, recipe_names, register_recipe, resolve
from narrow_road.registry import SpecError

CFG = GridConfig()


@pytest.fixture(scope="module")
def data():
    return collect(CFG, humans="mixed", episodes_per_agent=25, seed=3)


def test_the_existing_models_are_recipes():
    assert {"laplace", "laplace-vel", "population", "bc", "uniform"} <= set(recipe_names())
    assert all(RECIPES[n].refitted for n in ("laplace", "laplace-vel", "population", "bc"))


@pytest.mark.parametrize("name", ["laplace", "laplace-vel", "bc", "uniform"])
def test_recipe_fits_a_policy_with_exact_probabilities(data, name):
    pol = RECIPES[name].fit(data, CFG, np.random.default_rng(0))
    m = game_moves(data.games, CFG)
    pol.reset(CFG, HUMAN, len(m.actions), np.random.default_rng(0))
    p = np.asarray(pol.action_probs(m.obs))
    np.testing.assert_allclose(p.sum(axis=1), 1.0)
    assert not (p[~m.obs.legal] > 0).any()
    ll = game_loglik(pol, data.games, CFG)
    want = np.bincount(m.game, weights=np.log(p[np.arange(len(m.actions)), m.actions]), minlength=len(data.games))
    np.testing.assert_allclose(ll, want)


def test_laplace_recipe_is_the_papers_model(data):
    from narrow_road.humans.laplace import LaplaceModel
    pol = RECIPES["laplace-vel"].fit(data, CFG, np.random.default_rng(0))
    ref = LaplaceModel.fit(data, velocity=True)
    assert np.isclose(game_loglik(pol, data.games, CFG).sum(), ref.log_likelihood(data).total)


def test_population_likelihood_is_the_mixture_per_game(data):
    from narrow_road.humans.calibrate import fit_population, trajectories
    from narrow_road.humans.populations import Population
    small = Dataset(data.games[:30])
    fit = fit_population(trajectories(small.games), ("yielder", "pusher", "uniform"), max_iter=3)
    pop = fit.population("p")
    assert isinstance(pop, Population)
    np.testing.assert_allclose(game_loglik(pop, small.games, CFG), fit.game_loglik(trajectories(small.games)))
    # a population with parameter distributions cannot be scored exactly: None, not a wrong number
    assert game_loglik(resolve("mixed").fit(small, CFG, None), small.games, CFG) is None


def test_fixed_specs_and_bad_specs():
    r = resolve("study-fit")
    assert not r.refitted and "not refitted" in r.description
    assert r.fit(Dataset([]), CFG, np.random.default_rng(0)).name == "study-fit"
    with pytest.raises(RecipeError, match="no recipe"):
        resolve("recipe:nope")
    with pytest.raises(SpecError):
        resolve("no-such-humans")
    with pytest.raises((RecipeError, SpecError)):
        resolve("model:/nonexistent/model.json")


def test_register_recipe():
    r = register_recipe(Recipe("test-uniform", RECIPES["uniform"].fit, "test"))
    try:
        assert resolve("test-uniform") is r and resolve("recipe:test-uniform") is r
    finally:
        RECIPES.pop("test-uniform")
    with pytest.raises(TypeError):
        register_recipe("laplace")
