"""The continuous scenario (NarrowRoad-v0) as a PettingZoo ``ParallelEnv``: both cars are learnable.

:class:`NarrowRoadParallelEnv` wraps one :class:`~narrow_road.scenario.env.NarrowRoadEnv` whose oncoming
car is driven by an :class:`ExternalDriver` - a :class:`~narrow_road.scenario.drivers.Driver` whose
``decide`` returns the manoeuvre the parallel env set for it.  No highway-env ``MultiAgentAction`` is
involved: the scenario env already drives *both* cars through the same
:class:`~narrow_road.scenario.controller.Controller` with manoeuvre actions, so the second learner only
replaces the scripted driver.

Agents ``"agent"`` (the ego, blue, starts at the east end and drives west) and ``"human"`` (the
oncoming car, red, drives east).

* **Clock**: a common clock.  Every ``step`` both live cars choose one manoeuvre, then the road is
  simulated for one env step (``1 / policy_frequency`` s, 0.5 s by default, ``simulation_frequency``
  frames).  A grid pilot decides only at decision epochs (abstraction cell changes); here a learner is
  asked every env step and can repeat its manoeuvre in between - an AEC env with per-car epochs would
  give the two cars unequal step counts for no gain in what they can express.
* **Action**: ``Discrete(4)`` for each car, the grid's codes - 0 advance, 1 stay, 2 pull over (down),
  3 return (up).  ``infos[a]["action_mask"]`` (and :meth:`action_mask`) hold the manoeuvres that make
  sense now (:meth:`Controller.available`); an unavailable one is executed as stay and flagged in
  ``infos[a]["action_unavailable"]`` (``infos[a]["executed_action"]`` is what ran), as in the single env.
* **Observation**: the single env's observation (``observation: "flat"`` (default) or ``"dict"``, see
  :class:`NarrowRoadEnv`), for the ego exactly as the single env returns it; for the human *mirrored*
  so that it sees itself first: its kinematics row first, then the ego's, and the cell slots as (my
  cell, the other's cell, my previous, the other's previous).  Coordinates stay the road's (x east,
  y towards the bays), not reflected: each car is its own agent with its own (constant) side.
  :meth:`state` is the ego-ordered observation (the whole scene), for centralised critics.
* **Rewards** (the game's units, as the single env computes them for both cars in
  ``NarrowRoadEnv.scores``): -1 per grid step of elapsed time (``scenario.grid_step`` s: one column at
  the speed limit) until the car arrives, +30 on arrival, -100 to each car still on the road at a
  collision.  The per-step reward is the change of the car's own score.
* **Episode end**: a car that arrives (its goal: the centre of its last column) is terminated and leaves
  ``agents``; the other drives on alone.  A collision terminates both; the time limit
  (``time_limit``, default the scenario's) truncates whoever is still driving.
* **Safety envelope**: both learners drive through the controller's envelope (brake for a car in the
  path, hold a return onto a busy road) when ``scenario.envelope`` is on (the default) - the same as the
  single env gives the ego and grid drivers; ``config={"scenario": {"envelope": False}}`` turns it off
  for both (then two cars that both advance collide).

Config (a dict, validated; unknown keys raise :class:`ScenarioParallelConfigError` listing the valid
ones): ``preset`` (``passing-place`` | ``shoulder`` | ``passing-places``), ``scenario`` (ScenarioConfig
field overrides), ``time_limit`` [s] (or highway-env's ``duration``, as :class:`NarrowRoadEnv`), ``observation`` (``"flat"`` | ``"dict"``, or ``{"type": ...}``),
``simulation_frequency``, ``policy_frequency``, ``screen_width``, ``screen_height``.  ``render_mode``
``"rgb_array"`` renders headless through the single env's renderer.

Construct directly (nothing is registered in gymnasium): ``parallel_env(preset="passing-place",
time_limit=20.0)`` or ``NarrowRoadParallelEnv({"preset": "shoulder"})``.
"""
from __future__ import annotations

import functools
import math

import numpy as np
from gymnasium import spaces
from pettingzoo import ParallelEnv

from narrow_road.grid.rules import AGENT, HUMAN, N_ACTIONS, STAY
from narrow_road.rl.pettingzoo_env import SIDE_NAMES
from narrow_road.scenario.drivers import Driver, DriverError
from narrow_road.scenario.env import N_KIN, NarrowRoadEnv
from narrow_road.scenario.road import PRESETS, ScenarioConfigError


class ScenarioParallelConfigError(ValueError):
    """A bad :class:`NarrowRoadParallelEnv` config; the message names the key and the valid values."""


class ExternalDriver(Driver):
    """Drives the oncoming car with the manoeuvre set from outside (``driver.action``) - the parallel
    env's second learner.  No parameters, no perception, no randomness; it drives through the safety
    envelope like the ego (``envelope = True``; ``scenario.envelope`` still decides) at the speed limit."""

    name = "external"
    envelope = True
    PARAMS: dict = {}
    COMMON: dict = {}

    def __init__(self):
        super().__init__(None)
        self.action = STAY

    def reset(self, env, side, rng) -> None:
        self.side = side
        self.values = {}
        self.action = STAY

    def decide(self, env, rng) -> int:
        return int(self.action)

    def describe(self) -> dict:
        return {"driver": self.name}

    def grid_proxy(self, grid):
        raise DriverError("driver 'external' is set from outside (a learner); it has no grid counterpart")


CONFIG_KEYS = ("preset", "scenario", "time_limit", "duration", "observation", "simulation_frequency",
               "policy_frequency", "screen_width", "screen_height")
RENDER_MODES = ("rgb_array",)


def _bad(key, value, why) -> ScenarioParallelConfigError:
    return ScenarioParallelConfigError(f"NarrowRoadParallelEnv config[{key!r}] {why}, got {value!r}")


def _positive_int(key, value) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value <= 0:
        raise _bad(key, value, "must be a positive integer")
    return int(value)


def check_config(config: dict | None) -> dict:
    """The validated config as keyword arguments of :class:`NarrowRoadEnv`'s config (plus nothing else)."""
    if config is None:
        config = {}
    if not isinstance(config, dict):
        raise ScenarioParallelConfigError(f"NarrowRoadParallelEnv config must be a dict, got {config!r}")
    unknown = sorted(set(config) - set(CONFIG_KEYS))
    if unknown:
        hint = ""
        if {"driver", "driver_params"} & set(unknown):
            hint = " (the oncoming car is the 'human' learner here; scripted drivers: NarrowRoadEnv)"
        raise ScenarioParallelConfigError(
            f"NarrowRoadParallelEnv config has unknown key(s) {unknown}{hint}; valid: {', '.join(CONFIG_KEYS)}")
    if "duration" in config:        # highway-env's name of the time limit [s], as NarrowRoadEnv accepts it
        if "time_limit" in config:
            raise _bad("duration", config["duration"], "and config['time_limit'] both set the time limit; give one")
        config = {("time_limit" if k == "duration" else k): v for k, v in config.items()}
    out: dict = {}
    name = config.get("preset", "passing-place")
    if name not in PRESETS:
        raise _bad("preset", name, f"must be one of {', '.join(PRESETS)}")
    out["preset"] = name
    scen = config.get("scenario") or {}
    if not isinstance(scen, dict):
        raise _bad("scenario", scen, "must be a dict of ScenarioConfig field overrides")
    scen = dict(scen)
    if "time_limit" in config:
        t = config["time_limit"]
        if isinstance(t, bool) or not isinstance(t, (int, float, np.integer, np.floating)) \
                or not math.isfinite(float(t)) or float(t) <= 0:
            raise _bad("time_limit", t, "must be a positive finite number of seconds")
        if "duration" in scen:
            raise _bad("time_limit", t, "and config['scenario']['duration'] both set the time limit; give one")
        scen["duration"] = float(t)
    out["scenario"] = scen
    obs = config.get("observation", "flat")
    kind = obs.get("type") if isinstance(obs, dict) else obs
    if kind not in ("flat", "dict"):
        raise _bad("observation", obs, "must be 'flat' or 'dict' (or {'type': ...})")
    out["observation"] = {"type": kind}
    for key in ("simulation_frequency", "policy_frequency", "screen_width", "screen_height"):
        if key in config:
            out[key] = _positive_int(key, config[key])
    sim = out.get("simulation_frequency", 10)
    pol = out.get("policy_frequency", 2)
    if sim < pol:
        raise _bad("simulation_frequency", sim, f"must be >= policy_frequency ({pol})")
    return out


class NarrowRoadParallelEnv(ParallelEnv):
    """Two learnable cars on the narrow road; see the module docstring for clock, spaces, rewards, ends."""

    metadata = {"name": "narrow_road_scenario_v0", "render_modes": list(RENDER_MODES), "is_parallelizable": True,
                "render_fps": 4}

    def __init__(self, config: dict | None = None, render_mode: str | None = None):
        if render_mode is not None and render_mode not in RENDER_MODES:
            raise ScenarioParallelConfigError(
                f"NarrowRoadParallelEnv render_mode must be None or one of {', '.join(RENDER_MODES)}, "
                f"got {render_mode!r}")
        self.config = check_config(config)
        self.render_mode = render_mode
        self.driver = ExternalDriver()
        try:
            self.env = NarrowRoadEnv(config={**self.config, "driver": self.driver, "driver_params": {}},
                                     render_mode=render_mode)
        except ScenarioConfigError as e:
            raise ScenarioParallelConfigError(f"NarrowRoadParallelEnv config: {e}") from None
        self.possible_agents = list(SIDE_NAMES)
        self.agents: list[str] = []
        self.state_space = self.env.observation_space
        self._obs_space = self.env.observation_space
        self._act_spaces = {a: spaces.Discrete(N_ACTIONS) for a in self.possible_agents}
        self._kind = self.config["observation"]["type"]
        self._before = np.zeros(2)
        self._infos: dict = {}

    # --- spaces -------------------------------------------------------------------------------
    @functools.lru_cache(maxsize=None)
    def observation_space(self, agent):
        self._check_agent(agent)
        return self._obs_space

    @functools.lru_cache(maxsize=None)
    def action_space(self, agent):
        self._check_agent(agent)
        return self._act_spaces[agent]

    def _check_agent(self, agent) -> int:
        if agent not in SIDE_NAMES:
            raise KeyError(f"unknown agent {agent!r}; agents: {', '.join(SIDE_NAMES)}")
        return SIDE_NAMES.index(agent)

    @property
    def scenario(self):
        return self.env.scenario

    @property
    def scores(self) -> list[float]:
        return [float(s) for s in self.env.scores]

    # --- observations / masks -----------------------------------------------------------------
    def _mirror(self, obs):
        """The ego-ordered observation seen from the human: its own kinematics and cells first."""
        order = [1, 0, 3, 2]
        if self._kind == "dict":
            return {"kinematics": obs["kinematics"][::-1].copy(), "cells": obs["cells"][order].copy(),
                    "time": obs["time"].copy()}
        s = self.env.n_slots
        kin = obs[:2 * N_KIN].reshape(2, N_KIN)[::-1]
        cells = obs[2 * N_KIN:2 * N_KIN + 4 * s].reshape(4, s)[order]
        return np.concatenate([kin.reshape(-1), cells.reshape(-1), obs[2 * N_KIN + 4 * s:]]).astype(np.float32)

    def _observations(self) -> dict:
        obs = self.env._observe()
        return {"agent": obs, "human": self._mirror(obs)}

    def state(self):
        """The ego-ordered observation: the whole scene (for centralised critics)."""
        return self.env._observe()

    def action_mask(self, agent: str) -> np.ndarray:
        """(4,) int8: the manoeuvres available to ``agent`` now (stay only once it is done)."""
        side = self._check_agent(agent)
        env = self.env
        if env.road is None or env.done or env.cars[side].arrived:
            m = np.zeros(N_ACTIONS, dtype=np.int8)
            m[STAY] = 1
            return m
        return env.controllers[side].available().astype(np.int8)

    def _info(self, side: int) -> dict:
        env = self.env
        d = env.decisions.get(side) or {}
        ctrl = env.controllers[side]
        return {"action_mask": self.action_mask(SIDE_NAMES[side]),
                "executed_action": d.get("executed"), "action_unavailable": bool(d.get("unavailable", False)),
                "score": float(env.scores[side]), "other_score": float(env.scores[1 - side]),
                "arrived": bool(env.cars[side].arrived), "outcome": env.outcome, "first": env.first,
                "time": float(env.time), "speed": float(env.cars[side].speed),
                "mode": ctrl.state()["mode"], "deferred": bool(ctrl.deferred), "braking": bool(ctrl.braking),
                "crashed": bool(env.crashed)}

    # --- reset / step -------------------------------------------------------------------------
    def reset(self, seed: int | None = None, options: dict | None = None):
        """Start an episode (``options`` is unused; configure at construction)."""
        if seed is not None:
            for i, a in enumerate(self.possible_agents):
                self.action_space(a).seed(int(seed) + i)
        self.driver.action = STAY
        self.env.reset(seed=seed)
        self.agents = list(self.possible_agents)
        infos = {a: self._info(i) for i, a in enumerate(SIDE_NAMES)}
        return self._observations(), infos

    def _action(self, name, a) -> int:
        arr = np.asarray(a)
        if arr.size != 1 or not np.issubdtype(arr.dtype, np.integer) and not (
                np.issubdtype(arr.dtype, np.floating) and float(arr.reshape(-1)[0]).is_integer()):
            raise ValueError(f"NarrowRoadParallelEnv action of {name!r} must be one integer 0..3 "
                             f"(advance, stay, pull over, return), got {a!r}")
        v = int(arr.reshape(-1)[0])
        if not 0 <= v < N_ACTIONS:
            raise ValueError(f"NarrowRoadParallelEnv action of {name!r} must be in 0..3 "
                             f"(advance, stay, pull over, return), got {a!r}")
        return v

    def step(self, actions: dict):
        if not self.agents:
            raise RuntimeError("NarrowRoadParallelEnv.step called with no live agents; call reset()")
        if not isinstance(actions, dict):
            raise TypeError(f"NarrowRoadParallelEnv.step takes a dict agent -> action, got {actions!r}")
        unknown = sorted(set(actions) - set(SIDE_NAMES), key=str)
        if unknown:
            raise KeyError(f"NarrowRoadParallelEnv.step: unknown agent(s) {unknown}; agents: {', '.join(SIDE_NAMES)}")
        missing = [a for a in self.agents if a not in actions]
        if missing:
            raise KeyError(f"NarrowRoadParallelEnv.step: no action for live agent(s) {missing}")
        live = list(self.agents)
        acts = [self._action(n, actions[n]) if n in live else STAY for n in SIDE_NAMES]
        env = self.env
        before = env.scores.copy()
        self.driver.action = acts[HUMAN]
        _, _, terminated, truncated, _ = env.step(acts[AGENT])
        obs_all = self._observations()
        obs, rewards, terms, truncs, infos = {}, {}, {}, {}, {}
        for side, name in enumerate(SIDE_NAMES):
            if name not in live:
                continue
            rewards[name] = float(env.scores[side] - before[side])
            terms[name] = bool(env.crashed or env.cars[side].arrived)
            truncs[name] = bool(truncated and not terms[name])
            obs[name] = obs_all[name]
            infos[name] = self._info(side)
        self.agents = [a for a in live if not (terms[a] or truncs[a])]
        return obs, rewards, terms, truncs, infos

    def render(self):
        """An ``rgb_array`` frame of the road (the single env's renderer); None without a render mode."""
        if self.render_mode is None:
            return None
        return self.env.render()

    def close(self):
        self.env.close()


def parallel_env(render_mode: str | None = None, **config) -> NarrowRoadParallelEnv:
    """PettingZoo-style constructor: ``parallel_env(preset="shoulder", time_limit=20.0)``."""
    return NarrowRoadParallelEnv(config, render_mode=render_mode)


__all__ = ["NarrowRoadParallelEnv", "ExternalDriver", "ScenarioParallelConfigError", "parallel_env",
           "check_config", "CONFIG_KEYS"]
