"""Recipes (narrow_road.humans.recipe): every registered model class fits on a dataset into a humans
Policy with exact move probabilities; fixed SPECs are flagged; per-game likelihoods agree with the
models' own."""
from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import narrow_road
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


def test_every_recipe_is_indexed_under_the_module_that_registers_it():
    recipe_names()      # loads every module narrow_road.RECIPE_INDEX names
    registered = {n: r.fit.__module__ for n, r in RECIPES.items() if r.fit.__module__.startswith("narrow_road.")}
    index = narrow_road.RECIPE_INDEX
    missing = sorted(set(registered) - set(index))
    assert not missing, f"recipes registered but not in narrow_road.RECIPE_INDEX (add them): {missing}"
    assert not set(index) - set(RECIPES), f"RECIPE_INDEX names recipes nobody registers: {set(index) - set(RECIPES)}"
    assert {n: index[n] for n in registered} == registered


def test_a_spec_or_recipe_loads_only_its_own_modules():
    code = ("import sys\nfrom narrow_road.registry import make_humans\nfrom narrow_road.humans import recipe\n"
            "make_humans('mixed')\nmods = lambda: sorted(m for m in sys.modules if m.startswith('narrow_road.humans.'))\n"
            "print(mods())\nrecipe.resolve('trait-2d'); recipe.resolve('laplace')\nprint(mods())\n")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120,
                       env=dict(os.environ, PYTHONPATH=str(Path(__file__).resolve().parents[1])))
    assert r.returncode == 0, r.stderr
    first, second = (eval(line) for line in r.stdout.splitlines())
    # the recipe module (and its own recipes' bc, calibrate) is imported by the import line, not the models it does not fit
    for mod in ("study_model", "two_traits", "lapse", "adaptive", "random_effects", "conditional"):
        assert f"narrow_road.humans.{mod}" not in first, first
    assert "narrow_road.humans.two_traits" in second and "narrow_road.humans.lapse" not in second, second


def test_every_model_format_module_reads_its_format():
    import importlib

    from narrow_road.humans import ensemble
    for fmt, mod in narrow_road.MODEL_FORMATS.items():
        assert importlib.import_module(mod).FORMAT == fmt
    assert ({ensemble.BC_FORMAT, ensemble.SOFT_FORMAT, ensemble.ADAPTIVE_FORMAT, ensemble.LAPSE_VARIANT}
            == set(narrow_road.MODEL_FORMATS))
    assert narrow_road.model_format_module("narrow-road/nope") is None is narrow_road.model_format_module(None)


def test_the_study_model_loads_without_the_other_formats():
    # playing the shipped study loads no other model's format, and none of the fitting code (the recipes, behaviour
    # cloning, the population calibration, the trait fits): the start-up of `narrow-road evaluate`
    unused = ["narrow_road.humans." + m for m in ("adaptive", "bc", "calibrate", "populations", "players", "laplace",
                                                  "lapse", "random_effects", "two_traits", "soft_response", "recipe",
                                                  "recipe_registry", "study_recipes")] + ["narrow_road.agents.played"]
    code = ("import sys\nfrom narrow_road.registry import make_humans\nfrom narrow_road.grid.rules import GridConfig\n"
            "import numpy as np\nm = make_humans('study')\nm.reset(GridConfig(), 1, 4, np.random.default_rng(0))\n"
            f"print(sorted(m for m in sys.modules if m in {unused!r}))\n")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120,
                       env=dict(os.environ, PYTHONPATH=str(Path(__file__).resolve().parents[1])))
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip() == "[]", r.stdout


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
