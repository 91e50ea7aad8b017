"""The humans SPEC ``study``: the human model that best predicts, by leaving one agent out, what the
study's people did with an agent whose games it never saw.  The toolkit's default humans.

``study`` is read from ``narrow_road/humans/study.json`` (JSON only: coefficients and weights, nothing
that runs code).  Its ``meta.manifest`` records how it was fitted (the recipe, its settings, the export
and its SHA-256, the command that regenerates it: ``python scripts/fit_study_humans.py``) and its
validation numbers (leave-one-agent-out on the four agents as played, and in-sample).
:func:`fit_study` is its recipe: fit on a dataset -> a humans Policy, so a validation harness refits
it per fold.

What the validation showed (leave-one-agent-out on the shared export, each fold fitted on the other
three agents' games and simulated against the held-out agent as played: randomBehavior = a fresh uniform
legal move, the others = their tables; chi-square = sum over agents of ((pred - real)/SE_real)^2,
target < 9.49; collision chi-square binomial at the predicted rate).  Numbers from
``scripts/loao_humans.py`` (10-20k simulated games per agent):

====================================  ==========  ===============  =========  ==========
model                                 chi2 score  chi2 collisions  score MAE  coll. MAE
====================================  ==========  ===============  =========  ==========
Laplace tables (velocity)             58.2        40.1             14.3       11.9 pp
behaviour cloning (logistic)          6.8         14.5             6.8        8.1 pp
conditional logit, 1 type             51.6        9.9              13.4       5.3 pp
  + per-game history features         47.4        8.3              13.2       5.4 pp
  2 types (per-game mixture)          37.7        12.9             12.6       6.3 pp
  3 types                             34.5        12.2             11.4       6.0 pp
1 type + outcome term (weight 1)      60.5        11.4             14.6       5.6 pp
1 type + collision-only term (0.3)    51.6        9.8              13.4       5.3 pp
KL soft response (lam 3 or 10)        -           -                -          -
ensemble 0.5 BC + 0.5 logit-3-types   9.5-10.3    12.5-12.7        8.2-8.5    7.2-7.4 pp
ensemble 0.7 BC + 0.3 logit-3-types   7.8         14.0             8.1        8.0 pp
====================================  ==========  ===============  =========  ==========

``study`` is the 0.5 / 0.5 ensemble.  Its settings (the ensemble weight, three types) were chosen on
these same four folds - a selection among about ten variants, not a nested validation - so its
leave-one-agent-out numbers are slightly optimistic (the manifest has them: the score chi-square at the target's
edge, the collision chi-square above it, 2 of 4 agents inside both predictive intervals; in-sample
1.2 / 3.6, all four inside).  The KL-regularised soft response (the human maximising its own score
minus ``lam`` x KL to a logit anchor, solved exactly against the training agents as played, see
:mod:`narrow_road.humans.soft_response`) was not scored in full: against the held-out semi-careful agent
it timed out in 100% of the games at lam 3 and 10 - a best response to agents that push waits in the
bay, and the semi-careful agent waits too.

With ``narrow-road validate-humans`` (the harness; its random agent as played is the one its logged
moves show, not a fresh uniform draw; 10k games per agent): ``study`` chi-square 12.1 (score) / 7.4
(collisions), MAE 9.9 points / 5.9 pp, the real score inside its 95% predictive interval for 2 of 4
agents, collisions for 4 of 4; ``conditional-k3`` 24.2 / 4.0, MAE 8.8 / 2.9 pp, 3 of 4 / 4 of 4;
``bc`` 13.4 / 14.5, MAE 10.5 / 8.5 pp.  In-sample all three pass (study 3.1 / 2.9).  So the collision
target is met and the score target is not: every model misses the semi-careful agent when it is held
out (``study`` by 12.6 points, SE 5.1).  The manifest holds both validations.

Every conditional model misses the held-out *semi-careful* agent by ~30 points: against it the real
people break the mutual-yield dance quickly (they come up from a bay after ~3 waits where the agent
stands waiting; 36% per step) while the other three agents' games never show an agent that waits for
the human, so every model fitted on them waits in the bay and a third to a half of the simulated games
time out.  The outcome term (matching the training agents' collision rate, mean agent score and
length exactly) does not help that fold and costs likelihood; per-game history features (how long I
have waited, whether I came up before) do not either.  Behaviour cloning, with position one-hots and
no row-specific terms, happens to come up from a bay sooner and gets semi-careful right, but
over-predicts collisions against the semi-aggressive agent.
"""
from __future__ import annotations

import json
from functools import lru_cache
from pathlib import Path

import numpy as np

from narrow_road.data.records import Dataset
from narrow_road.grid.rules import GridConfig
from narrow_road.policy import Policy
from narrow_road.registry import register_humans

STUDY_PATH = Path(__file__).resolve().parent / "study.json"

# the recipe of the shipped model (scripts/fit_study_humans.py writes these into the manifest)
STUDY_RECIPE = {"kind": "ensemble", "members": [
    {"weight": 0.5, "recipe": "bc", "settings": {"kind": "logistic", "l2": 3.0}},
    {"weight": 0.5, "recipe": "conditional", "settings": {"types": 3, "ridge": 1.0, "history": False,
                                                          "outcome_weight": 0.0}}]}


class StudyModelError(ValueError):
    """The shipped ``study`` model is missing or damaged; the message names the file."""


def fit_member(recipe: str, settings: dict, dataset: Dataset, cfg: GridConfig, rng: np.random.Generator) -> Policy:
    if recipe == "bc":
        from narrow_road.humans.bc import fit_bc
        return fit_bc(dataset, cfg, kind=settings.get("kind", "logistic"), l2=float(settings.get("l2", 3.0)))
    if recipe == "conditional":
        from narrow_road.humans.conditional import FitConfig, fit_conditional
        fc = FitConfig(types=int(settings.get("types", 1)), ridge=float(settings.get("ridge", 1.0)),
                       outcome_weight=float(settings.get("outcome_weight", 0.0)),
                       history=bool(settings.get("history", False)))
        return fit_conditional(dataset, cfg, fc, rng, name=f"conditional-k{fc.types}")
    raise StudyModelError(f"unknown member recipe {recipe!r}")


def fit_recipe(spec: dict, dataset: Dataset, cfg: GridConfig, rng: np.random.Generator) -> Policy:
    """Fit a recipe description (``STUDY_RECIPE``'s form) on a dataset."""
    if spec.get("kind") == "ensemble":
        from narrow_road.humans.ensemble import HumansEnsemble
        members = [fit_member(m["recipe"], m.get("settings", {}), dataset, cfg, rng) for m in spec["members"]]
        return HumansEnsemble(members, [m["weight"] for m in spec["members"]], name="study")
    return fit_member(spec["recipe"], spec.get("settings", {}), dataset, cfg, rng)


def fit_study(dataset: Dataset, cfg: GridConfig, rng: np.random.Generator) -> Policy:
    """The recipe of ``study``: fit on ``dataset`` (its scored games) -> a humans Policy."""
    return fit_recipe(STUDY_RECIPE, dataset, cfg, rng)


@lru_cache(maxsize=4)
def _study_json() -> str:
    try:
        return STUDY_PATH.read_text()
    except FileNotFoundError:
        raise StudyModelError(f"the shipped model {STUDY_PATH} is missing (regenerate it with "
                              "`python scripts/fit_study_humans.py`)") from None


def load_study(cfg: GridConfig | None = None) -> Policy:
    """A fresh instance of the shipped ``study`` humans (each call its own per-game state)."""
    from narrow_road.humans.ensemble import EnsembleError, model_from_json
    try:
        d = json.loads(_study_json())
    except json.JSONDecodeError as e:
        raise StudyModelError(f"{STUDY_PATH}: not valid JSON ({e})") from None
    try:
        m = model_from_json(d, str(STUDY_PATH), cfg)
    except (EnsembleError, ValueError) as e:
        raise StudyModelError(str(e)) from None
    m.name = "study"
    m.spec = "study"
    return m


def manifest() -> dict:
    """The shipped model's manifest (how it was fitted, its validation numbers)."""
    return dict((json.loads(_study_json()).get("meta") or {}).get("manifest") or {})


def default_humans(cfg: GridConfig | None = None) -> tuple[Policy, str]:
    """(Policy, name) of the default humans for a board: ``study`` (fitted on the study's 2 x 6 board; its
    conditional members play any board through their relative features), else - when it cannot play
    the board at all - the ``mixed`` population."""
    cfg = cfg or GridConfig()
    from narrow_road.grid.rules import HUMAN
    from narrow_road.registry import make_humans
    m = load_study(cfg)
    try:
        m.reset(cfg, HUMAN, 1, np.random.default_rng(0))
        return m, "study"
    except ValueError:
        return make_humans("mixed", cfg), "mixed"


@register_humans("study", "the default: fitted on the study's games, validated by leaving one agent out "
                          "(narrow_road/humans/study.json)")
def _study_humans(cfg=None, **kw):
    if kw:
        raise TypeError(f"study takes no options, got {sorted(kw)}")
    return load_study(cfg)


def _register_recipes():
    """The recipes of this module's models for the validation harness (``narrow-road validate-humans``)."""
    try:
        from narrow_road.humans.recipe import Recipe, register_recipe
    except ImportError:   # the harness is not in this version
        return
    from narrow_road.humans.conditional import FitConfig, fit_conditional
    from narrow_road.humans.soft_response import fit_soft_response
    register_recipe(Recipe("study", fit_study, "the shipped default: " + describe_recipe(STUDY_RECIPE)))
    for k in (1, 2, 3):
        register_recipe(Recipe(f"conditional-k{k}", lambda ds, cfg, rng, k=k: fit_conditional(
            ds, cfg, FitConfig(types=k), rng, name=f"conditional-k{k}"),
            f"multinomial logit on relative features, {k} per-game type(s), ridge 1"))
    register_recipe(Recipe("conditional-outcomes", lambda ds, cfg, rng: fit_conditional(
        ds, cfg, FitConfig(types=1, outcome_weight=1.0), rng, name="conditional-outcomes"),
        "one-type logit + the exact outcome term (collision rate, agent score, steps per training agent; weight 1)"))
    register_recipe(Recipe("soft-response", lambda ds, cfg, rng: fit_soft_response(ds, cfg, 10.0, rng),
                           "KL-regularised soft best response (lam 10) to the training agents, anchor a logit"))


def describe_recipe(spec: dict) -> str:
    if spec.get("kind") == "ensemble":
        return "ensemble of " + " + ".join(f"{m['weight']:g} x {m['recipe']} {m.get('settings', {})}" for m in spec["members"])
    return f"{spec['recipe']} {spec.get('settings', {})}"


_register_recipes()

__all__ = ["default_humans", "STUDY_PATH", "STUDY_RECIPE", "fit_study", "fit_recipe", "load_study", "manifest", "StudyModelError"]
