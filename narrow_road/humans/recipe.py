"""Recipes: a model class of people as a way to fit it, so a validation can refit it on every fold.

A :class:`Recipe` is ``Recipe(name, fit, description)`` where ``fit(dataset, cfg, rng) -> Policy``
fits the model on the scored games of ``dataset`` (a :class:`narrow_road.data.records.Dataset`, already
restricted to the games the fold may see) for the board ``cfg``, drawing any randomness from ``rng``,
and returns a humans :class:`~narrow_road.policy.Policy` (human side) with exact ``action_probs``.
:func:`narrow_road.humans.validation.validate` calls ``fit`` once per fold (leave one agent out, the
in-sample fit, the k folds of the move likelihood).

A humans SPEC that is not a recipe name (a shipped population such as ``study-fit``, ``pop:PATH``,
``model:PATH``, ``bc:PATH``, ...) is a *fixed* model: :func:`resolve` wraps it in a recipe whose ``fit``
ignores the data, and the validation scores it as is, flagged "not refitted" (a fixed model fitted on
the study's games has seen the held-out agent's games: its leave-one-agent-out rows are not held out).

Move likelihoods (:func:`game_loglik`): a policy whose ``action_probs`` depend on a per-game latent
draw (a population draws a participant per game; a mixture of types) cannot be scored move by move.
Such a policy provides ``game_loglik(games, cfg) -> (G,)`` (natural log per game); populations of
point-parameter components are scored exactly as mixtures per game (:func:`narrow_road.humans.
calibrate.mixture_loglik`); every other policy by its ``action_probs`` move by move.

Registered here (:func:`recipe_names` lists every module's): ``laplace``, ``laplace-vel`` (the paper's
models), ``population`` (the calibrated mixture of player types, EM per fold), ``bc`` (behaviour cloning,
logistic), ``uniform`` (uniform over the legal moves: fits nothing, the floor).  The registry itself
(:class:`Recipe`, :data:`RECIPES`, :func:`register_recipe`, :func:`resolve`, ...) is
:mod:`narrow_road.humans.recipe_registry`, re-exported here: the other modules register theirs there, so
fitting one recipe does not import this module's behaviour cloning and population calibration.
"""
from __future__ import annotations

import numpy as np

from narrow_road.data.records import Dataset, GameRecord
from narrow_road.grid.rules import HUMAN, GridConfig
from narrow_road.humans.bc import fit_bc, game_moves
from narrow_road.humans.calibrate import Component, DEFAULT_TYPES, fit_population, mixture_loglik, trajectories
from narrow_road.humans.laplace import LaplaceModel
from narrow_road.humans.populations import Population
from narrow_road.humans.recipe_registry import (RECIPES, Recipe, RecipeError, fixed, recipe_names,  # noqa: F401
                                                register_recipe, resolve)
from narrow_road.policy import Policy


# ---- move likelihoods -----------------------------------------------------------------------------

def _point_components(pop):
    comps = []
    for c in pop.components:
        if not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in c["params"].values()):
            return None
        comps.append(Component(c["type"], float(c["weight"]), {k: float(v) for k, v in c["params"].items()}))
    return comps


def game_loglik(policy: Policy, games: list[GameRecord], cfg: GridConfig) -> np.ndarray | None:
    """(G,) log-likelihood of each game's human moves under ``policy`` (module doc); None if the policy
    cannot say (a population with parameter distributions, a greedy player)."""
    if not games:
        return np.zeros(0)
    own = getattr(policy, "game_loglik", None)
    if callable(own):
        return np.asarray(own(games, cfg), float)
    if isinstance(policy, Population):
        comps = _point_components(policy)
        if comps is None:
            return None
        return mixture_loglik(comps, trajectories(games, cfg=cfg))
    m = game_moves(games, cfg)
    policy.reset(cfg, HUMAN, len(m.actions), np.random.default_rng(0))
    p = policy.action_probs(m.obs)
    if p is None:
        return None
    lp = np.log(np.maximum(np.asarray(p, float)[np.arange(len(m.actions)), m.actions], 1e-300))
    return np.bincount(m.game, weights=lp, minlength=len(games))


# ---- the registered recipes ---------------------------------------------------------------------------

def _scored(ds: Dataset) -> Dataset:
    return Dataset([g for g in ds.games if g.scored and g.steps > 0], ds.skipped, ds.source)


def _fit_laplace(velocity: bool):
    def fit(ds: Dataset, cfg: GridConfig, rng: np.random.Generator) -> Policy:
        return LaplaceModel.fit(_scored(ds), velocity=velocity, cfg=cfg)
    return fit


def _fit_uniform(ds: Dataset, cfg: GridConfig, rng: np.random.Generator) -> Policy:
    return LaplaceModel.uniform(cfg)


POPULATION_MAX_ITER = 12


def _fit_population(ds: Dataset, cfg: GridConfig, rng: np.random.Generator) -> Policy:
    fit = fit_population(trajectories(_scored(ds).games, cfg=cfg), DEFAULT_TYPES, max_iter=POPULATION_MAX_ITER)
    return fit.population("population", "calibrated by EM on the fold's games (narrow_road.humans.recipe)")


def _fit_bc(ds: Dataset, cfg: GridConfig, rng: np.random.Generator) -> Policy:
    return fit_bc(_scored(ds), cfg, kind="logistic", seed=int(rng.integers(2**31)))


for _r in (
    Recipe("laplace", _fit_laplace(False), "the paper's Laplace model without velocity: (agent, human) counts"),
    Recipe("laplace-vel", _fit_laplace(True), "the paper's Laplace model with velocity (previous positions)"),
    Recipe("population", _fit_population, "a mixture of scripted player types calibrated by EM "
           f"(yielder, pusher, reactive, tom, level-k, uniform; {POPULATION_MAX_ITER} EM iterations)"),
    Recipe("bc", _fit_bc, "behaviour cloning: a logistic model of the human's move on position features"),
    Recipe("uniform", _fit_uniform, "uniform over the legal moves (fits nothing: the floor)"),
):
    register_recipe(_r)

__all__ = ["Recipe", "RecipeError", "RECIPES", "register_recipe", "recipe_names", "resolve", "fixed",
           "game_loglik"]
