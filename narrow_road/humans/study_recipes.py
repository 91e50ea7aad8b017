"""The recipes of the study's models of people: :func:`fit_study` (the recipe of the shipped ``study``,
:data:`narrow_road.humans.study_model.STUDY_RECIPE`), :func:`fit_recipe` / :func:`fit_member` (a recipe
description of that form: an ensemble of members, each a recipe with settings), and the conditional logits'
and the soft response's recipes for the validation harness (``narrow-road validate-humans``).

Kept apart from :mod:`narrow_road.humans.study_model`, which loads the shipped model: playing it needs none
of this fitting code (behaviour cloning, the trait models' fits, the soft response, the lapse).  Its recipe
names are in :data:`narrow_road.RECIPE_INDEX`.
"""
from __future__ import annotations

import numpy as np

from narrow_road.data.records import Dataset
from narrow_road.grid.rules import GridConfig
from narrow_road.humans.bc import fit_bc
from narrow_road.humans.conditional import FitConfig, fit_conditional
from narrow_road.humans.ensemble import HumansEnsemble
from narrow_road.humans.lapse import fit_lapse
from narrow_road.humans.random_effects import TraitConfig, fit_trait
from narrow_road.humans.recipe_registry import Recipe, register_recipe
from narrow_road.humans.soft_response import fit_soft_response
from narrow_road.humans.study_model import STUDY_RECIPE, StudyModelError
from narrow_road.humans.two_traits import TwoTraitConfig, fit_two_traits
from narrow_road.policy import Policy


def fit_member(recipe: str, settings: dict, dataset: Dataset, cfg: GridConfig, rng: np.random.Generator) -> Policy:
    if recipe == "bc":
        return fit_bc(dataset, cfg, kind=settings.get("kind", "logistic"), l2=float(settings.get("l2", 3.0)))
    if recipe == "conditional":
        fc = FitConfig(types=int(settings.get("types", 1)), ridge=float(settings.get("ridge", 1.0)),
                       outcome_weight=float(settings.get("outcome_weight", 0.0)),
                       history=bool(settings.get("history", False)),
                       no_timeout=float(settings.get("no_timeout", 0.0)))
        return fit_conditional(dataset, cfg, fc, rng, name=f"conditional-k{fc.types}")
    if recipe == "trait":
        known = set(TraitConfig.__dataclass_fields__)
        if set(settings) - known:
            raise StudyModelError(f"trait settings {sorted(set(settings) - known)} unknown (known: {sorted(known)})")
        return fit_trait(dataset, cfg, TraitConfig(**settings), rng, name="trait")
    if recipe == "trait-lapse":     # the trait model with a lapse and / or the pulled-over reading (humans.lapse)
        extra = {"features", "lapse"}
        known = set(TraitConfig.__dataclass_fields__) | extra
        if set(settings) - known:
            raise StudyModelError(f"trait-lapse settings {sorted(set(settings) - known)} unknown (known: {sorted(known)})")
        tc = TraitConfig(**{k: v for k, v in settings.items() if k not in extra})
        lapse = settings.get("lapse")
        return fit_lapse(dataset, cfg, tc, rng, features=settings.get("features", "base"),
                         lapse=None if lapse is None else float(lapse), name="trait-lapse")
    if recipe == "traits":
        known = set(TwoTraitConfig.__dataclass_fields__)
        if set(settings) - known:
            raise StudyModelError(f"traits settings {sorted(set(settings) - known)} unknown (known: {sorted(known)})")
        return fit_two_traits(dataset, cfg, TwoTraitConfig(**settings), rng, name="traits")
    raise StudyModelError(f"unknown member recipe {recipe!r}")


def fit_recipe(spec: dict, dataset: Dataset, cfg: GridConfig, rng: np.random.Generator) -> Policy:
    """Fit a recipe description (``STUDY_RECIPE``'s form) on a dataset."""
    if spec.get("kind") == "ensemble":
        members = [fit_member(m["recipe"], m.get("settings", {}), dataset, cfg, rng) for m in spec["members"]]
        return HumansEnsemble(members, [m["weight"] for m in spec["members"]], name="study")
    return fit_member(spec["recipe"], spec.get("settings", {}), dataset, cfg, rng)


def fit_study(dataset: Dataset, cfg: GridConfig, rng: np.random.Generator) -> Policy:
    """The recipe of ``study``: fit on ``dataset`` (its scored games) -> a humans Policy."""
    return fit_recipe(STUDY_RECIPE, dataset, cfg, rng)


def _register_recipes():
    """The recipes of this module's models for the validation harness (``narrow-road validate-humans``)."""
    register_recipe(Recipe("study", fit_study, "the shipped default: " + describe_recipe(STUDY_RECIPE)))
    for k in (1, 2, 3):
        register_recipe(Recipe(f"conditional-k{k}", lambda ds, cfg, rng, k=k: fit_conditional(
            ds, cfg, FitConfig(types=k), rng, name=f"conditional-k{k}"),
            f"multinomial logit on relative features, {k} per-game type(s), ridge 1"))
    register_recipe(Recipe("conditional-outcomes", lambda ds, cfg, rng: fit_conditional(
        ds, cfg, FitConfig(types=1, outcome_weight=1.0), rng, name="conditional-outcomes"),
        "one-type logit + the exact outcome term (collision rate, agent score, steps per training agent; weight 1)"))
    register_recipe(Recipe("conditional-k3-nt", lambda ds, cfg, rng: fit_conditional(
        ds, cfg, FitConfig(types=3, no_timeout=1.0), rng, name="conditional-k3-nt"),
        "three-type logit + the no-timeout prior (weight 1: the likelihood of no timed-out game against the "
        "probe agents careful, theorem-B, theorem-B-yield)"))
    register_recipe(Recipe("soft-response", lambda ds, cfg, rng: fit_soft_response(ds, cfg, 10.0, rng),
                           "KL-regularised soft best response (lam 10) to the training agents, anchor a logit"))


def describe_recipe(spec: dict) -> str:
    if spec.get("kind") == "ensemble":
        return "ensemble of " + " + ".join(f"{m['weight']:g} x {m['recipe']} {m.get('settings', {})}" for m in spec["members"])
    return f"{spec['recipe']} {spec.get('settings', {})}"


_register_recipes()

__all__ = ["fit_member", "fit_recipe", "fit_study", "describe_recipe"]
