"""narrow-road: a toolkit for the single track road problem.

The grid game (:mod:`narrow_road.grid`), the study's data (:mod:`narrow_road.data`), human models
(:mod:`narrow_road.humans`), beta-weighted planning (:mod:`narrow_road.planning`), the paper's agents
and SARL (:mod:`narrow_road.agents`), experiments (:mod:`narrow_road.experiments`), a highway-env
scenario (:mod:`narrow_road.scenario`), rerun recordings (:mod:`narrow_road.recording`) and RL
environments and baselines (:mod:`narrow_road.rl`).

Importing the package registers the gymnasium ids (gymnasium 1.4 loads no entry-point plugins):
``gym.make("narrow_road/GridRoad-v0")`` or ``gym.make("narrow_road:GridRoad-v0")``.
"""
from __future__ import annotations

import importlib
import importlib.util
import sys as _sys

__version__ = "0.1.0"

import os as _os

# The toolkit's linear algebra runs on small matrices, where OpenBLAS threads cost more than they save
# (a conditional-logit fit of the study's games ran 1.6-2x slower with two threads on a 2-core machine);
# parallel work goes through --workers instead. Set OPENBLAS_NUM_THREADS yourself to override (it takes
# effect only if numpy has not been imported before narrow_road).
_os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

# id -> (entry point, registered kwargs).  The preset ids pass ``preset=`` beside the user's ``config``
# (NarrowRoadEnv merges the user's keys over the preset: a user config never silently drops the preset).
PRESET_IDS = {"NarrowRoad-passing-place-v0": "passing-place", "NarrowRoad-shoulder-v0": "shoulder",
              "NarrowRoad-passing-places-v0": "passing-places"}
# Providers: modules that register SPEC names and prefixes (and the planning agents' collected data, the
# sweep's training cells) with the lower-layer registries they need.  A lower layer must never import a
# higher one, so the providers are named here, in the package root, and imported by name on first use
# (:func:`load_providers`, called by :mod:`narrow_road.registry`) - the same way the gymnasium ids below
# name their entry points.  tests/test_layers.py checks that nothing else imports by name.
SPEC_PROVIDERS = (
    "narrow_road.agents.table",        # table: (agents and humans)
    "narrow_road.agents.randomized",   # random, fresh-random
    "narrow_road.agents.rule_based",   # careful, semi-careful, aggressive, semi-aggressive
    "narrow_road.agents.played",       # played:
    "narrow_road.agents.as_human",     # agent: (humans)
    "narrow_road.planning.agents",     # vi, vel-vi, social-vi, sarl, altruist
    "narrow_road.equilibria.theorem",  # theorem-A, theorem-B, theorem-B-yield
    "narrow_road.humans.populations",  # uniform-random, cautious, assertive, mixed, study-fit, pop:
    "narrow_road.humans.study_model",  # study
    "narrow_road.humans.model_files",  # model:, bc:
    "narrow_road.experiments.collect",  # the planning agents' fallback data (games collected by the engine)
    "narrow_road.rl.specs",            # sb3: (agents and humans), the shipped SB3 policies, training sweeps
)
# providers whose import costs start-up (rl.specs: gymnasium and the sweeps' pydantic, ~0.3 s): a SPEC is
# first looked up among the other providers' names and prefixes, and these load only when it is not
# there (``sb3:...``) or when every SPEC is listed (:mod:`narrow_road.registry`)
HEAVY_PROVIDERS = ("narrow_road.rl.specs",)
# The providers that register each SPEC name and prefix (``kind -> name -> providers``), so a look-up imports
# only those: the planners and the equilibria cost a short command's start-up (~0.05 s) that ``evaluate
# --agent careful`` does not need.  A SPEC not named here loads every provider, as before.
# ``tests/test_registry_index.py`` checks that every registered name is here, under the provider that
# registers it.
_TABLE, _POPULATIONS = ("narrow_road.agents.table",), ("narrow_road.humans.populations",)
_PLANNED = ("narrow_road.planning.agents", "narrow_road.experiments.collect")   # + their fallback data
SPEC_INDEX = {
    "agent": {**dict.fromkeys(("random", "fresh-random"), ("narrow_road.agents.randomized",)),
              **dict.fromkeys(("careful", "semi-careful", "aggressive", "semi-aggressive"),
                              ("narrow_road.agents.rule_based",)),
              "table:": _TABLE, "played:": ("narrow_road.agents.played",),
              **dict.fromkeys(("vi", "vel-vi", "social-vi", "sarl", "altruist"), _PLANNED),
              **dict.fromkeys(("theorem-A", "theorem-B", "theorem-B-yield"), ("narrow_road.equilibria.theorem",))},
    "humans": {**dict.fromkeys(("uniform-random", "cautious", "assertive", "mixed", "study-fit", "pop:"), _POPULATIONS),
               "study": ("narrow_road.humans.study_model",),
               **dict.fromkeys(("model:", "bc:"), ("narrow_road.humans.model_files",)),
               "table:": _TABLE, "agent:": ("narrow_road.agents.as_human",)},
}
_loaded = False
_imported: set[str] = set()

# The modules that register the recipes of models of people (:mod:`narrow_road.humans.recipe`: a model class
# as a way to fit it; the registry is :mod:`narrow_road.humans.recipe_registry`), by recipe name, imported by
# name on first use (:func:`load_recipes`) like the SPEC providers: a recipe's fitting code (the trait models,
# the adaptive people, behaviour cloning, ...) costs a command that only plays a shipped model its start-up.
# A module that registers a recipe adds its names here; tests/test_humans_recipe.py checks that every
# registered recipe is here under the module that registers it, and nothing stale.
RECIPE_INDEX = {
    **dict.fromkeys(("laplace", "laplace-vel", "population", "bc", "uniform"), "narrow_road.humans.recipe"),
    **dict.fromkeys(("study", "conditional-k1", "conditional-k2", "conditional-k3", "conditional-outcomes",
                     "conditional-k3-nt", "soft-response"), "narrow_road.humans.study_recipes"),
    "trait": "narrow_road.humans.random_effects",
    **dict.fromkeys(("trait-2d", "trait-n13", "trait-laplace"), "narrow_road.humans.two_traits"),
    **dict.fromkeys(("adaptive", "adaptive-inner"), "narrow_road.humans.adaptive"),
    **dict.fromkeys(("trait-lapse", "trait-pulled"), "narrow_road.humans.lapse"),
}


# The human model file formats whose modules the model loader (:func:`narrow_road.humans.ensemble.
# model_from_json`: ``model:PATH``, an ensemble's members) imports by name when it reads one: a file of the
# shipped ``study`` (conditional members) needs none of the behaviour cloning, the soft response, the
# adaptive people or the lapse.  ``...+lapse`` is a variant, not a file's ``format``: a conditional model file
# with a ``lapse`` or ``agent_move_features`` field, read by the lapse module (whose fitting code - the trait
# model's - a plain conditional file does not need).  tests/test_humans_recipe.py checks each module's
# FORMAT is its key.
MODEL_FORMATS = {"narrow-road/bc-player": "narrow_road.humans.bc",
                 "narrow-road/soft-response-humans": "narrow_road.humans.soft_response",
                 "narrow-road/adaptive-humans": "narrow_road.humans.adaptive",
                 "narrow-road/conditional-humans+lapse": "narrow_road.humans.lapse"}


def model_format_module(fmt: str):
    """The module of human model file format ``fmt`` (:data:`MODEL_FORMATS`, imported on first use), or None."""
    mod = MODEL_FORMATS.get(fmt) if isinstance(fmt, str) else None
    return importlib.import_module(mod) if mod else None


def load_recipes(name: str | None = None) -> None:
    """Import the module :data:`RECIPE_INDEX` names for recipe ``name`` (nothing if it names none), or
    every recipe module (``name=None``); each registers its recipes on import."""
    mods = set(RECIPE_INDEX.values()) if name is None else {RECIPE_INDEX[name]} if name in RECIPE_INDEX else ()
    for mod in sorted(mods):
        if mod not in _sys.modules:
            importlib.import_module(mod)


def spec_providers(kind: str, spec: str) -> tuple[str, ...]:
    """The providers :data:`SPEC_INDEX` names for an agent (``kind="agent"``) or humans SPEC, or ()."""
    index = SPEC_INDEX.get(kind, {})
    spec = spec.strip()
    if spec in index:
        return index[spec]
    prefix, colon, _ = spec.partition(":")
    return index.get(prefix + ":", ()) if colon else ()


def load_providers(heavy: bool = True, only: tuple[str, ...] | None = None) -> None:
    """Import every SPEC provider once (each registers itself on import); ``heavy=False``: all but
    :data:`HEAVY_PROVIDERS`; ``only``: just these (:func:`spec_providers`)."""
    global _loaded
    if only is not None:
        for mod in only:
            if mod not in _imported:
                importlib.import_module(mod)
                _imported.add(mod)
        return
    if not _loaded:
        for mod in SPEC_PROVIDERS:
            if heavy or mod not in HEAVY_PROVIDERS:
                importlib.import_module(mod)
                _imported.add(mod)
        _loaded = heavy

_ENVS = {
    "GridRoad-v0": ("narrow_road.rl.grid_env:GridRoadEnv", {}),  # vector form: grid_vector.GridRoadVectorEnv
    "HumanSide-v0": ("narrow_road.rl.human_env:HumanSideEnv", {}),  # the grid game from the human's side (vector
    # form: human_vector.HumanSideVectorEnv)
    "NarrowRoad-v0": ("narrow_road.scenario.env:NarrowRoadEnv", {}),
    **{k: ("narrow_road.scenario.env:NarrowRoadEnv", {"preset": v}) for k, v in PRESET_IDS.items()},
    # the continuous road at the grid pilot's decision epochs (what ppo-narrowroad was trained on)
    "NarrowRoadDecision-v0": ("narrow_road.rl.narrow_env:PilotDecisionEnv", {}),
}

# envs with their own vectorised form: gym.make_vec(id, n, vectorization_mode="vector_entry_point")
_VECTOR = {"GridRoad-v0": "narrow_road.rl.grid_vector:GridRoadVectorEnv",
           "HumanSide-v0": "narrow_road.rl.human_vector:human_side_vector_env",   # tables, else SyncVectorEnv
           # the batched continuous road (rl/narrow_vector.py on scenario/batched): numpy arrays over all N envs
           **{k: "narrow_road.rl.narrow_vector:NarrowRoadVectorEnv"
              for k in ("NarrowRoad-v0", "NarrowRoad-passing-place-v0", "NarrowRoad-shoulder-v0",
                        "NarrowRoad-passing-places-v0")}}


def _register_envs() -> None:
    import gymnasium as gym  # a runtime dependency; imported here so the registration is one function
    for env_id, (entry, kwargs) in _ENVS.items():
        for full in (f"narrow_road/{env_id}", env_id):
            if full not in gym.registry:
                vec = _VECTOR.get(env_id)
                gym.register(id=full, entry_point=entry, kwargs=dict(kwargs),
                             **({"vector_entry_point": vec} if vec else {}))


class _RegisterWhenGymnasiumLoads:   # a meta path finder (importlib.abc would import importlib.resources)
    """Registers the ids the moment gymnasium finishes importing (``import narrow_road`` then ``import
    gymnasium`` in either order gives the registered ids), so importing narrow_road - the command line's
    start-up - does not pay gymnasium's ~0.5 s import when nothing uses it."""

    def find_spec(self, name, path=None, target=None):
        if name != "gymnasium":
            return None
        _sys.meta_path.remove(self)
        spec = importlib.util.find_spec(name)
        if spec is not None and spec.loader is not None and hasattr(spec.loader, "exec_module"):
            run = spec.loader.exec_module

            def exec_module(module, _run=run):
                _run(module)
                _register_envs()
            spec.loader.exec_module = exec_module
        return spec


if "gymnasium" in _sys.modules:
    _register_envs()
elif not any(isinstance(f, _RegisterWhenGymnasiumLoads) for f in _sys.meta_path):
    _sys.meta_path.insert(0, _RegisterWhenGymnasiumLoads())
