"""The config of ``NarrowRoad-v0`` parsed and checked without highway-env or gymnasium.

:class:`~narrow_road.scenario.env.NarrowRoadEnv` (a highway-env env: ~0.85 s of pandas and matplotlib to
import) and the batched scene of ``drive`` / ``fidelity`` (:mod:`narrow_road.scenario.batched.config`,
which needs no highway-env at all) read a config the same way, here: :func:`default_config` (highway-env's
``AbstractEnv`` defaults, the keys this env does not read left out, with this env's own over them),
:func:`check_config` (unknown keys and the time limit's aliases), :func:`resolve` (the scenario, its
grid, frames per step and the action and observation kinds, with the env's errors).  The env's
``default_config`` is still built from highway-env's; ``tests/test_scenario_env.py`` checks that it
equals :func:`default_config`.
"""
from __future__ import annotations

import copy
from dataclasses import dataclass

import numpy as np

from narrow_road.scenario import DEFAULT_DRIVER
from narrow_road.scenario.road import ScenarioConfig, ScenarioConfigError, preset

# highway-env AbstractEnv keys this env does not read (it drives both cars itself): not accepted
UNUSED_HIGHWAY_KEYS = ("manual_control", "other_vehicles_type", "neighbour_vehicles_connected_lanes")
TIME_LIMIT_ALIASES = ("duration",)   # highway-env's name of the episode length [s]
# highway-env 1.12's AbstractEnv.default_config() without UNUSED_HIGHWAY_KEYS (its values that this env's
# own defaults do not replace: the rendering keys)
_HIGHWAY_DEFAULTS = {"observation": {"type": "Kinematics"}, "action": {"type": "DiscreteMetaAction"},
                     "simulation_frequency": 15, "policy_frequency": 1, "screen_width": 600, "screen_height": 150,
                     "centering_position": [0.3, 0.5], "scaling": 5.5, "show_trajectories": False,
                     "render_agent": True, "offscreen_rendering": None, "real_time_rendering": False}
_OWN_DEFAULTS = {
    "time_limit": None,
    "preset": "passing-place",
    "scenario": {},
    "driver": DEFAULT_DRIVER,
    "driver_params": {},
    "ego_cruise": None,
    "action": {"type": "manoeuvre"},
    "observation": {"type": "flat"},
    "simulation_frequency": 10,
    "policy_frequency": 2,
    "collision_reward": -100.0,
    "arrival_reward": 30.0,
    "step_reward": -1.0,
    "screen_width": 960,
    "screen_height": 160,
    "scaling": None,
    "centering_position": [0.5, 0.5],
    "offscreen_rendering": None,
}


def own_defaults() -> dict:
    """This env's defaults over highway-env's (a fresh copy)."""
    return copy.deepcopy(_OWN_DEFAULTS)


def default_config() -> dict:
    """``NarrowRoadEnv.default_config()``, without importing highway-env (a fresh copy)."""
    c = copy.deepcopy(_HIGHWAY_DEFAULTS)
    c.update(own_defaults())
    return c


def config_keys() -> tuple[str, ...]:
    """The keys a NarrowRoadEnv config accepts (``duration`` is highway-env's name of ``time_limit``)."""
    return tuple(sorted(default_config())) + TIME_LIMIT_ALIASES


def check_config(config: dict) -> dict:
    """``config`` with every key checked (:class:`ScenarioConfigError` naming an unknown key and the
    valid ones) and ``duration`` renamed ``time_limit``."""
    valid = config_keys()
    unknown = sorted((k for k in config if k not in valid), key=str)
    if unknown:
        hint = ""
        if "manual_control" in unknown:
            hint = (" (manual_control is not supported: the ego is driven through step(), the oncoming car by "
                    "config['driver'])")
        raise ScenarioConfigError(f"NarrowRoadEnv config has unknown key(s) {unknown}{hint}; valid: "
                                  f"{', '.join(valid)}")
    out = dict(config)
    given = [k for k in ("time_limit", *TIME_LIMIT_ALIASES) if out.get(k) is not None]
    if len(given) > 1 and len({float(out[k]) if _is_number(out[k]) else repr(out[k]) for k in given}) > 1:
        raise ScenarioConfigError(f"NarrowRoadEnv config keys {given} both set the time limit; give one")
    for alias in TIME_LIMIT_ALIASES:
        if alias in out:
            v = out.pop(alias)
            if v is not None:
                out["time_limit"] = v
    t = out.get("time_limit")
    if t is not None and (not _is_number(t) or not np.isfinite(float(t)) or float(t) <= 0):
        raise ScenarioConfigError(f"NarrowRoadEnv config['time_limit'] must be a positive number of seconds "
                                  f"or None, got {t!r}")
    return out


def _is_number(v) -> bool:
    return isinstance(v, (int, float, np.integer, np.floating)) and not isinstance(v, (bool, np.bool_))


@dataclass
class Resolved:
    """What a config resolves to (the env's ``scenario``, ``grid``, ``frames``, ``dt``, ``step_seconds``,
    ``_action_kind``, ``_obs_kind``) and the config itself; ``close()`` does nothing (the env's does)."""

    config: dict
    scenario: ScenarioConfig
    grid: object
    frames: int
    dt: float
    step_seconds: float
    action_kind: str
    obs_kind: str

    @property
    def _action_kind(self) -> str:
        return self.action_kind

    @property
    def _obs_kind(self) -> str:
        return self.obs_kind

    def close(self) -> None:
        pass


def resolve_config(c: dict) -> Resolved:
    """The scenario, grid, frames, step and kinds of a merged config ``c`` (the env's ``define_spaces``
    reads them from here), with the env's errors for a bad scenario, frequency or kind."""
    if isinstance(c.get("scenario"), ScenarioConfig):
        scenario = c["scenario"]
    else:
        scen = c.get("scenario") or {}
        if not isinstance(scen, dict):
            raise ScenarioConfigError(
                f"NarrowRoadEnv config['scenario'] must be a dict of ScenarioConfig field overrides or a "
                f"ScenarioConfig, got {scen!r}")
        if c.get("time_limit") is not None and "duration" in scen:
            raise ScenarioConfigError(
                "NarrowRoadEnv config['time_limit'] and config['scenario']['duration'] both set the time "
                "limit; give one")
        scenario = preset(c.get("preset") or "passing-place", **dict(scen))
    if c.get("time_limit") is not None:
        scenario = scenario.with_(duration=float(c["time_limit"]))
    sim, pol = int(c["simulation_frequency"]), float(c["policy_frequency"])
    if sim <= 0 or pol <= 0 or sim < pol:
        raise ScenarioConfigError(
            f"simulation_frequency ({sim}) and policy_frequency ({pol}) must be positive, simulation >= policy")
    frames = max(1, int(sim // pol))
    dt = 1.0 / sim
    action = (c.get("action") or {}).get("type", "manoeuvre")
    if action in ("manoeuvre", "DiscreteMetaAction", "discrete"):
        action = "manoeuvre"
    elif action in ("continuous", "ContinuousAction"):
        action = "continuous"
    else:
        raise ScenarioConfigError(
            f"config['action']['type'] must be 'manoeuvre' or 'continuous', got {action!r}")
    obs = (c.get("observation") or {}).get("type", "flat")
    if obs not in ("flat", "dict"):
        raise ScenarioConfigError(f"config['observation']['type'] must be 'flat' or 'dict', got {obs!r}")
    return Resolved(c, scenario, scenario.grid_config(), frames, dt, frames * dt, action, obs)


def parse(config: dict | None, preset_name: str | None = None) -> Resolved:
    """A user's config as ``NarrowRoadEnv(config=config, preset=preset_name)`` reads it: merged over the
    defaults, checked, resolved (``offscreen_rendering`` as highway-env sets it without a render mode)."""
    merged = {"preset": preset_name} if preset_name is not None else {}
    if config is not None and not isinstance(config, dict):
        raise ScenarioConfigError(f"NarrowRoadEnv config must be a dict, got {type(config).__name__}")
    merged.update(config or {})
    c = default_config()
    if merged:
        c.update(check_config(merged))
    if c["offscreen_rendering"] is None:
        c["offscreen_rendering"] = True
    return resolve_config(c)


__all__ = ["UNUSED_HIGHWAY_KEYS", "TIME_LIMIT_ALIASES", "default_config", "own_defaults", "config_keys",
           "check_config", "resolve_config", "parse", "Resolved"]
