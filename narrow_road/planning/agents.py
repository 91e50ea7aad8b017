"""The paper's planning agents: value iteration on the agent's MDP with a fitted human model inside.

=============  ==========  ======================================================
name           velocity    beta (weight of the agent's own outcome)
=============  ==========  ======================================================
``vi``         no          1 (the paper's "Non-Velocity VI")
``vel-vi``     yes         1 ("Velocity VI")
``social-vi``  yes         0.5 ("Equal Social VI")
``sarl``       yes         from the data: (1 - corr(R_agent, R_human)) / 2 on the scored games
``altruist``   yes         0 (the paper's beta = 0 remark)
=============  ==========  ======================================================

Every factory takes ``beta=``, ``model=``, ``gamma=`` and ``reward=`` ("paper" | "seed") to override
the defaults.  ``model`` is a :class:`~narrow_road.humans.LaplaceModel`, a path to a model JSON
(``narrow-road fit``) or any human-side Policy.  The default human model is the paper's Laplace
model fitted on the scored games of the study export when one is found
(:func:`narrow_road.data.study.default_export_path`, grid n = 6 with every bay); otherwise on a
dataset collected by the engine from the data-gathering agents against the ``study-fit`` population
(``mixed`` if that is missing); if even that is impossible, a uniform model.  The same source gives
sarl's beta.  The paper reports beta = 0.13; the study export gives about 0.0005 (its agent and
human scores correlate at 0.999 because collisions dominate both), and that is what ``sarl`` uses
unless ``beta=`` says otherwise.

Built on :func:`~narrow_road.planning.build_agent_mdp`, :func:`~narrow_road.planning.solve`
and :class:`~narrow_road.planning.SolvedPolicy`.  Models, beta and solved policies are cached in
memory (per grid and parameters), so asking for the same agent twice solves once.

Why these agents live in ``planning`` and not in :mod:`narrow_road.agents`: an agent that plans puts a
model of people inside its MDP, so it sits above :mod:`narrow_road.humans`, while the humans are fitted
and validated against the fixed agents the study's people met (rules, tables, the agents as played), so
:mod:`narrow_road.agents` sits below them.  The floor reads ``agents -> humans -> planning``
(``tests/test_layers.py``).  This module registers its names itself (it is one of
:data:`narrow_road.SPEC_PROVIDERS`).
"""
from __future__ import annotations

import copy
from pathlib import Path

from narrow_road import load_providers
from narrow_road.data.study import default_export_path, read_export
from narrow_road.grid.rules import GridConfig
from narrow_road.humans.laplace import LaplaceModel
from narrow_road.planning import SEED_SOLVE, SolvedPolicy, beta_from_scores, build_agent_mdp, check_beta, solve
from narrow_road.planning.shipped import clear_cache as _clear_shipped, shipped_policy
from narrow_road.registry import register_agent

PLANNED = {
    # name: (velocity, beta or None for "from the data", help)
    "vi": (False, 1.0, "value iteration without velocity, beta=1 (the paper's Non-Velocity VI)"),
    "vel-vi": (True, 1.0, "value iteration with velocity, beta=1 (Velocity VI)"),
    "social-vi": (True, 0.5, "value iteration with velocity, beta=0.5 (Equal Social VI)"),
    "sarl": (True, None, "SARL: value iteration with velocity, beta from the data's score correlation"),
    "altruist": (True, 0.0, "value iteration with velocity, beta=0 (only the human's outcome)"),
}

_MODELS: dict = {}
_DATA: dict = {}
_SOLVED: dict = {}
_COLLECT_EPISODES = 250
# Sources of the default data after the study export, tried in order: callables cfg -> (Dataset, source) or
# None.  narrow_road.experiments.collect adds the games the engine collects from the data-gathering agents
# against the calibrated population (the engine is a layer above the agents, so it registers itself here;
# it is one of narrow_road.SPEC_PROVIDERS).
FALLBACK_DATA: list = []


def _study_grid(cfg: GridConfig) -> bool:
    return cfg.n == 6 and cfg.bays is None


def default_dataset(cfg: GridConfig):
    """(dataset, source) the default human model and beta come from (see module doc); None if none."""
    key = (cfg.n, cfg.bays)
    if key in _DATA:
        return _DATA[key]
    out = None
    if _study_grid(cfg):
        path = default_export_path()
        if path is not None:
            out = (read_export(path, cfg).dataset.scored(), f"study export {path}")
    if out is None:
        load_providers()            # the providers add their FALLBACK_DATA
        for source in FALLBACK_DATA:
            out = source(cfg)
            if out is not None:
                break
    _DATA[key] = out
    return out


def default_model(cfg: GridConfig, velocity: bool = True):
    """The default Laplace human model for ``cfg`` (cached); uniform if there is no data."""
    key = (cfg.n, cfg.bays, velocity)
    if key not in _MODELS:
        data = default_dataset(cfg)
        if data is None or len(data[0]) == 0:
            _MODELS[key] = LaplaceModel.uniform(cfg, velocity)
        else:
            _MODELS[key] = LaplaceModel.fit(data[0], velocity=velocity, cfg=cfg)
    return _MODELS[key]


def data_beta(cfg: GridConfig | None = None) -> float:
    """sarl's beta: (1 - corr(R_agent, R_human)) / 2 on the default dataset's scored games (0.5 if none)."""
    cfg = cfg or GridConfig()
    data = default_dataset(cfg)
    if data is None or len(data[0]) < 2:
        return 0.5
    return float(beta_from_scores(*data[0].scores()))


def _resolve_model(model, cfg: GridConfig, velocity: bool):
    if model is None:
        return default_model(cfg, velocity), ("default", cfg.n, cfg.bays, velocity)
    if isinstance(model, (str, Path)):
        p = Path(model)
        if not p.is_file():
            raise FileNotFoundError(f"human model file {str(p)!r} not found")
        key = ("path", str(p.resolve()), p.stat().st_mtime_ns)
        if key not in _MODELS:
            _MODELS[key] = LaplaceModel.load(p)
        return _MODELS[key], key
    return model, ("object", id(model))


def _default_entry(velocity: bool, beta) -> str | None:
    """The PLANNED name whose defaults are (velocity, beta) (beta None: sarl's 'from the data')."""
    for name, (vel, b0, _) in PLANNED.items():
        if vel == bool(velocity) and ((beta is None) == (b0 is None)) and (beta is None or float(beta) == b0):
            return name
    return None


def solve_defaults(cfg: GridConfig | None = None) -> dict:
    """Every PLANNED agent with its default options, solved now the normal way (what
    :mod:`narrow_road.planning.shipped` stores)."""
    cfg = cfg or GridConfig()
    return {name: planned_agent(cfg, velocity=vel, beta=b0, name=name, use_shipped=False)
            for name, (vel, b0, _) in PLANNED.items()}


def planned_agent(cfg: GridConfig | None = None, *, velocity: bool = True, beta: float | None = 1.0,
                  model=None, gamma: float | None = None, reward: str = "paper", name: str = "planned",
                  use_shipped: bool = True):
    """A SolvedPolicy for the agent side (cached; each call returns its own shallow copy).  With the
    default model and options on the study's board, the solution shipped in the package when it was
    computed from the very export found now and this code (:mod:`narrow_road.planning.shipped`)."""
    cfg = cfg or GridConfig()
    # the shipped solution, unless a default model or dataset of this board is already in memory (fitted
    # or put there: then it is what the agent is solved against)
    entry = (_default_entry(velocity, beta) if model is None and use_shipped and (cfg.n, cfg.bays) not in _DATA
             and (cfg.n, cfg.bays, bool(velocity)) not in _MODELS else None)
    if entry is not None:
        b0 = PLANNED[entry][1]

        def rebuild(cfg=cfg):
            m = default_model(cfg, velocity)
            b = data_beta(cfg) if b0 is None else b0
            mdp = build_agent_mdp(cfg, m, beta=b, velocity=velocity, reward=reward, gamma=gamma)
            return mdp, solve(mdp, "exact")

        pre = shipped_policy(cfg, entry, velocity, gamma, reward, rebuild)
        if pre is not None:
            out = copy.copy(pre)
            out.name = name
            return out
    beta = data_beta(cfg) if beta is None else check_beta(beta)
    m, mkey = _resolve_model(model, cfg, velocity)
    key = (cfg, bool(velocity), float(beta), gamma, reward, mkey)
    hit = _SOLVED.get(key)
    if hit is None or hit[1] is not m:
        mdp = build_agent_mdp(cfg, m, beta=beta, velocity=velocity, reward=reward, gamma=gamma)
        if reward == "seed":
            sol = solve(mdp, **SEED_SOLVE)
        else:
            sol = solve(mdp, "exact")
        pol = SolvedPolicy(mdp, sol, name=name)
        pol.beta = beta
        _SOLVED[key] = (pol, m)        # keep the model alive: its id is part of the key
        hit = _SOLVED[key]
    out = copy.copy(hit[0])
    out.name = name
    return out


def _factory(name: str):
    velocity, beta0, _ = PLANNED[name]

    def make(cfg=None, *, beta=None, model=None, gamma=None, reward="paper", **kw):
        if kw:
            raise TypeError(f"{name} takes beta=, model=, gamma=, reward=; got {sorted(kw)}")
        b = beta if beta is not None else beta0
        return planned_agent(cfg, velocity=velocity, beta=b, model=model, gamma=gamma, reward=reward, name=name)

    make.__name__ = f"make_{name.replace('-', '_')}"
    return make


def clear_cache() -> None:
    _MODELS.clear()
    _DATA.clear()
    _SOLVED.clear()
    _clear_shipped()


def _register():
    for n, (_, _, h) in PLANNED.items():
        register_agent(n, h)(_factory(n))


_register()

__all__ = ["PLANNED", "planned_agent", "solve_defaults", "default_model", "default_dataset", "data_beta", "clear_cache"]
