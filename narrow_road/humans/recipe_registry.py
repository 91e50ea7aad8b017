"""The registry of recipes (a model class of people as a way to fit it): :class:`Recipe`, the registered
:data:`RECIPES` and their look-up, without any recipe's fitting code.

A module that registers recipes (:mod:`narrow_road.humans.random_effects`, :mod:`.two_traits`, :mod:`.lapse`,
:mod:`.adaptive`, :mod:`.study_recipes`, the paper's models in :mod:`.recipe`) imports this small module, not
the fitting code of the others: looking up one recipe loads only the module :data:`narrow_road.RECIPE_INDEX`
names for it (and a command that only plays a shipped model loads none).  What a recipe is, and how a
validation uses it, is :mod:`narrow_road.humans.recipe`'s doc; that module re-exports these names.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np

from narrow_road import load_recipes
from narrow_road.data.records import Dataset
from narrow_road.grid.rules import GridConfig
from narrow_road.policy import Policy
from narrow_road.registry import SpecError, make_humans


class RecipeError(ValueError):
    """A recipe or SPEC that cannot be fitted or scored; the message says which and why."""


@dataclass(frozen=True)
class Recipe:
    name: str
    fit: Callable[[Dataset, GridConfig, np.random.Generator], Policy]
    description: str
    refitted: bool = True        # False: a fixed SPEC, scored as is ("not refitted")


# The recipes registered so far, by name: those of the modules imported so far.  The modules that register
# recipes are named in :data:`narrow_road.RECIPE_INDEX` (the package root imports them by name), loaded on
# first use: :func:`resolve` imports a name's module, :func:`recipe_names` every one (after it the registry
# is complete); a command that only plays a shipped model loads none.
RECIPES: dict[str, Recipe] = {}


def register_recipe(recipe: Recipe) -> Recipe:
    """Add ``recipe`` to the registry (a later one of the same name replaces it)."""
    if not isinstance(recipe, Recipe):
        raise TypeError(f"register_recipe takes a Recipe, got {type(recipe).__name__}")
    RECIPES[recipe.name] = recipe
    return recipe


def recipe_names() -> list[str]:
    """Every recipe's name (loads every module that registers recipes)."""
    load_recipes()
    return sorted(RECIPES)


def fixed(spec: str, cfg: GridConfig | None = None) -> Recipe:
    """A fixed humans SPEC as a recipe that ignores the data (checked now: a bad SPEC raises here)."""
    try:
        make_humans(spec, cfg or GridConfig())
    except SpecError:
        raise
    except (ValueError, OSError, KeyError, TypeError) as e:
        raise RecipeError(f"humans SPEC {spec!r}: {e}") from None
    return Recipe(spec, lambda ds, c, rng: make_humans(spec, c), f"fixed SPEC {spec} (not refitted)", False)


def resolve(spec: str, cfg: GridConfig | None = None) -> Recipe:
    """A recipe name (or ``recipe:NAME``) -> that recipe; any other humans SPEC -> :func:`fixed`."""
    spec = spec.strip()
    name = spec[len("recipe:"):] if spec.startswith("recipe:") else spec
    load_recipes(name)
    if name in RECIPES:
        return RECIPES[name]
    if spec.startswith("recipe:"):
        raise RecipeError(f"no recipe {name!r}; recipes: {', '.join(recipe_names())}")
    return fixed(spec, cfg)


__all__ = ["Recipe", "RecipeError", "RECIPES", "register_recipe", "recipe_names", "resolve", "fixed"]
