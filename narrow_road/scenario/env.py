"""``NarrowRoadEnv``: the single track road in continuous kinematics (highway-env), ego vs oncoming car.

Also the API for recorders and evaluators (the RECORDING team reads this):

* ``env.unwrapped.cars`` - ``[agent, human]`` :class:`NarrowVehicle` objects (kept after they leave the
  road; ``car.arrived`` / ``car.arrival_time``; ``car.position``, ``car.heading``, ``car.speed``,
  ``car.LENGTH``, ``car.WIDTH``, ``car.polygon()``); ``env.unwrapped.road.vehicles`` holds those still on
  the road; ``env.unwrapped.vehicles`` is the same as ``cars``.
* ``env.unwrapped.geometry`` - :class:`~narrow_road.scenario.road.RoadGeometry`: ``road_polygon``,
  ``bay_polygons``, ``column_edges``, ``cell_polygon(cell)``, ``lanes`` (index -> start, end, width).
* ``env.unwrapped.scenario`` (:class:`ScenarioConfig`), ``env.unwrapped.grid`` (its GridConfig).
* ``env.unwrapped.abstraction.state()`` - the current grid cells (agent, human, their previous cells, t);
  ``info["cells"]`` has them as study names.
* ``env.unwrapped.decisions[side]`` - the last decision of each side: ``{"manoeuvre", "executed",
  "unavailable", "epoch", "values" (Policy.action_values or None), "source", "time"}``; a grid pilot
  driving the ego should call ``env.unwrapped.note_decision(AGENT, ...)`` (``evaluate.run_episode`` does).
* ``info``: ``agent_score``, ``human_score``, ``outcome``, ``time``, ``gap``, ``ttc``, ``min_gap``,
  ``speeds``, ``modes``, ``action_mask``, ``executed_action``, ``action_unavailable``, ``driver``,
  ``deferred`` (per car: a return held by the safety envelope until the road is clear), ``braking``
  (per car: the envelope capped its speed for a car in its path).
* ``env.unwrapped.time`` (simulated seconds), ``env.unwrapped.step_seconds`` (seconds per env step).
"""
from __future__ import annotations

import numpy as np
from gymnasium import spaces
from highway_env.envs.common.abstract import AbstractEnv

from narrow_road.grid.rules import ACTION_NAMES, AGENT, HUMAN, NONE, cell_name
from narrow_road.policy import as_action
from narrow_road.scenario.abstraction import Abstraction, cell_map, predicted_cells, stop_cells
from narrow_road.scenario.controller import MODE_NAMES, ControlParams, Controller
from narrow_road.scenario.drivers import make_driver
from narrow_road.scenario.env_config import (TIME_LIMIT_ALIASES, UNUSED_HIGHWAY_KEYS, check_config,  # noqa: F401
                                             config_keys, own_defaults, resolve_config)
from narrow_road.scenario.road import ScenarioConfigError, build_road
from narrow_road.scenario.vehicle import NarrowVehicle

N_KIN = 7
KIN_FEATURES = ("present", "x", "y", "vx", "vy", "cos_h", "sin_h")
OUTCOMES = ("passed", "collision", "deadlock", "timeout")
_NO_RECORD: dict = {}       # (read only) the previous record of a side that has none


class NarrowRoadEnv(AbstractEnv):
    """A straight single-track road used in both directions with pull-over bays beside it.

    The ego (the grid's *agent*, blue) starts at the east end and drives west; the oncoming car (the
    *human*, red) starts at the west end and is driven by ``config["driver"]``
    (:func:`~narrow_road.scenario.drivers.make_driver`: ``grid:study`` (default: the validated humans
    ``study`` through the grid pilot), ``pusher``, ``yielder``, ``tom``, ``mixed`` or ``grid:SPEC``;
    parameters in ``config["driver_params"]``).

    ## Action space
    ``config["action"]["type"] == "manoeuvre"`` (default): ``Discrete(4)``, the grid's codes -
    0 advance, 1 stay, 2 pull over (down), 3 return (up).  ``action_masks()`` / ``info["action_mask"]``
    say which make sense now; an unavailable manoeuvre is executed as stay and flagged in
    ``info["action_unavailable"]``.  ``"continuous"``: ``Box(-1, 1, (2,))`` = (acceleration / a_max,
    steering / max steering angle).

    ## Observation space
    ``config["observation"]["type"] == "flat"`` (default): ``Box(float32)`` of
    ``2 * 7 + 4 * (2 n + 1) + 1`` values:

    * per car (agent, then human): present, x, y, vx, vy, cos(heading), sin(heading) scaled to [-1, 1]
      with the ranges in ``env.unwrapped.obs_ranges``: x in [0, road_length], y in
      [-lane_width / 2, bay_offset + bay_width / 2] (the bays included), speeds in +-1.5 x speed limit;
      a car that has left the road is all zeros;
    * one-hot grid cells of the abstraction (agent, human, agent previous, human previous), ``2 n + 1``
      slots each (cell index, last slot = none);
    * elapsed time / time limit, in [0, 1].

    ``"dict"``: ``Dict(kinematics=Box(-1, 1, (2, 7)), cells=MultiDiscrete([2n + 1] * 4), time=Box(0, 1, (1,)))``
    (cell ``2 n`` = none).

    ## Rewards (the game's units, as the grid)
    The ego's reward is the change of its score: -1 per grid step of elapsed time (``scenario.grid_step``
    seconds: one column at the speed limit) until it arrives, +30 on arrival, -100 for a collision
    (to both).  The human's score follows the same rule (``info["human_score"]``).  Unlike the grid's
    web-game rule the ego is not credited its remaining path when the human arrives first: it drives it.

    ## Episode end
    Terminated when both cars have passed (each reached its goal, the centre of its last column, and was
    taken off the road) or on a collision (highway-env's own); truncated at the time limit
    (``scenario.time_limit``) - ``info["outcome"]`` is then ``deadlock`` when neither has passed, else
    ``timeout``.

    ## Config
    ``preset`` (``passing-place`` | ``shoulder`` | ``passing-places``), ``scenario`` (ScenarioConfig field
    overrides), ``time_limit`` [s] (None: the scenario's; highway-env's name ``duration`` [s] is accepted
    and means the same; the PettingZoo :class:`~narrow_road.rl.pettingzoo_scenario.NarrowRoadParallelEnv`
    takes the same ``time_limit``), ``driver``, ``driver_params``, ``ego_cruise`` [m/s], ``action``,
    ``observation``, ``simulation_frequency`` (10 Hz), ``policy_frequency`` (2 Hz), rendering as
    highway-env (``screen_width``, ``screen_height``, ``scaling``, ``centering_position``,
    ``show_trajectories``, ``render_agent``, ``offscreen_rendering``, ``real_time_rendering``).
    Unknown keys raise :class:`~narrow_road.scenario.road.ScenarioConfigError` naming the key and the
    valid ones (highway-env keys this env does not use, such as ``manual_control``, included).
    The preset ids (``NarrowRoad-shoulder-v0``, ...) merge the user's ``config`` over the preset:
    ``gym.make("narrow_road/NarrowRoad-shoulder-v0", config={"driver": "yielder"})`` is the shoulder road
    with the yielder.  Renders ``rgb_array`` headless (leave ``SDL_VIDEODRIVER`` unset or ``offscreen``;
    ``dummy`` gives black frames).
    """

    metadata = {"render_modes": ["rgb_array", "human"], "render_fps": 4}

    def __init__(self, config: dict | None = None, render_mode: str | None = None, preset: str | None = None):
        # ``preset`` comes from a preset id's registration; the user's config keys win over it
        merged = {"preset": preset} if preset is not None else {}
        if config is not None and not isinstance(config, dict):
            raise ScenarioConfigError(f"NarrowRoadEnv config must be a dict, got {type(config).__name__}")
        merged.update(config or {})
        super().__init__(config=merged, render_mode=render_mode)
        self._was_reset = False       # highway-env resets once while constructing; the user has not yet

    @classmethod
    def default_config(cls) -> dict:
        config = super().default_config()
        for unused in UNUSED_HIGHWAY_KEYS:   # highway-env keys this env never reads: rejected if given
            config.pop(unused, None)
        config.update(own_defaults())     # (narrow_road.scenario.env_config: the same without highway-env)
        return config

    def configure(self, config: dict | None) -> None:
        """Update the config (validated: unknown keys raise, naming the key and the valid ones); takes
        effect at the next ``reset()``.  ``duration`` (highway-env's name) is stored as ``time_limit``."""
        if config:
            if not isinstance(config, dict):
                raise ScenarioConfigError(f"NarrowRoadEnv config must be a dict, got {type(config).__name__}")
            config = check_config(config)
        super().configure(config)

    # --- spaces -----------------------------------------------------------------------------------
    def define_spaces(self) -> None:
        r = resolve_config(self.config)     # the scenario, grid, frames and kinds (and their errors)
        self.scenario, self.grid, self.frames, self.dt = r.scenario, r.grid, r.frames, r.dt
        self.step_seconds = r.step_seconds
        n = self.grid.n
        self.n_slots = 2 * n + 1
        self._action_kind = r.action_kind
        if self._action_kind == "manoeuvre":
            self.action_space = spaces.Discrete(4)
        else:
            self.action_space = spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float32)
        self._obs_kind = r.obs_kind
        if self._obs_kind == "flat":
            low = np.concatenate([-np.ones(2 * N_KIN), np.zeros(4 * self.n_slots + 1)]).astype(np.float32)
            self.observation_space = spaces.Box(low, np.ones_like(low), dtype=np.float32)
        else:
            self.observation_space = spaces.Dict({
                "kinematics": spaces.Box(-1.0, 1.0, shape=(2, N_KIN), dtype=np.float32),
                "cells": spaces.MultiDiscrete([self.n_slots] * 4),
                "time": spaces.Box(0.0, 1.0, shape=(1,), dtype=np.float32),
            })
        vmax = 1.5 * self.scenario.speed_limit
        self.obs_ranges = {"x": (0.0, float(self.scenario.road_length)), "y": self.scenario.y_range,
                           "vx": (-vmax, vmax), "vy": (-vmax, vmax), "cos_h": (-1.0, 1.0), "sin_h": (-1.0, 1.0)}
        self.observation_type = None
        self.action_type = None

    # --- reset / step -----------------------------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict | None = None):
        import gymnasium as gym  # gymnasium is heavy to import: loaded only when used
        gym.Env.reset(self, seed=seed)
        if options and "config" in options:
            self.configure(options["config"])
        self.define_spaces()
        self.time = 0.0
        self.steps = 0
        self.done = False
        self._was_reset = True
        self._reset()
        obs = self._observe()
        info = self._info(obs, None)
        if self.render_mode == "human":
            self.render()
        return obs, info

    def _reset(self) -> None:
        cfg = self.scenario
        self._rng = np.random.default_rng(int(self.np_random.integers(2 ** 63)))
        self.road, self.geometry = build_road(cfg, np_random=self.np_random,
                                              record_history=self.config["show_trajectories"])
        self.driver = make_driver(self.config["driver"], self.config.get("driver_params") or {}, self.grid)
        # cars: the driver's cruise speed is drawn at driver reset, which needs the env's cars
        ego_v = float(self.config["ego_cruise"] or cfg.speed_limit)
        ego = NarrowVehicle(self.road, [cfg.start_x(AGENT), 0.0], np.pi, ego_v, AGENT, "agent")
        human = NarrowVehicle(self.road, [cfg.start_x(HUMAN), 0.0], 0.0, cfg.speed_limit, HUMAN, "human")
        self.cars = [ego, human]
        self.road.vehicles = [ego, human]
        self.controlled_vehicles = [ego]
        params = ControlParams()
        self.controllers = [Controller(ego, cfg, ego_v, params, envelope=cfg.envelope),
                            Controller(human, cfg, None, params)]
        self.abstraction = Abstraction(cfg, self.step_seconds)
        self._cell = cell_map(cfg).cell
        now = self._cells()
        self.abstraction.update(*now, 0.0, *self._view_cells(now))
        self.driver.reset(self, HUMAN, self._rng)
        # grid drivers get the envelope like the ego; scripted drivers brake by their own perception
        self.controllers[HUMAN].envelope = bool(cfg.envelope and getattr(self.driver, "envelope", False))
        v0 = self.driver.cruise
        if v0 is not None:
            self.controllers[HUMAN].cruise = float(v0)
            human.speed = float(v0)
        self.scores = np.zeros(2)
        self.outcome = "running"
        self.crashed = False
        self.min_gap = np.inf
        self.first = ""
        self.decisions = {AGENT: None, HUMAN: None}
        self._last_exec = (None, False)

    def _cells(self) -> tuple[int, int]:
        a, h = self.cars
        goal = self.grid.goal
        return (goal[AGENT] if a.arrived else self._cell(float(a.position[0]), float(a.position[1])),
                goal[HUMAN] if h.arrived else self._cell(float(h.position[0]), float(h.position[1])))

    def _view_cells(self, now=None):
        """(predicted, own): each car's cell as the *other* car's grid policy sees it (``scenario.view``,
        ``scenario.lookahead`` (:func:`~narrow_road.scenario.abstraction.predicted_cells`),
        and, with ``scenario.stop_cell``, its cell at its stopping point as its own policy sees it
        (:func:`~narrow_road.scenario.abstraction.stop_cells`); None when off."""
        cfg = self.scenario
        look = cfg.lookahead > 0 or cfg.view != "cells"
        if not look and not cfg.stop_cell:
            return None, None
        now = self._cells() if now is None else now
        pred = predicted_cells(cfg, self.grid, self.cars, now) if look else None
        own = stop_cells(cfg, self.grid, self.cars, now, self.controllers[0].p.b_comf) if cfg.stop_cell else None
        return pred, own

    def action_masks(self) -> np.ndarray:
        """(4,) bool mask of the ego's available manoeuvres (sb3-contrib MaskablePPO reads this)."""
        if self.cars[AGENT].arrived or self.done:
            m = np.zeros(4, dtype=bool)
            m[1] = True
            return m
        return self.controllers[AGENT].available()

    def note_decision(self, side: int, manoeuvre: int, epoch: bool = True, values=None, source: str = "",
                      executed: int | None = None, unavailable: bool = False) -> None:
        """Record a side's decision (for recorders); ``executed`` and ``source`` default to the side's
        previous record's."""
        m = int(manoeuvre)
        if executed is None or not source:
            prev = self.decisions.get(side) or _NO_RECORD
            executed = prev.get("executed") if executed is None else int(executed)
            source = source or prev.get("source", "")
        else:
            executed = int(executed)
        self.decisions[side] = {
            "manoeuvre": m, "label": ACTION_NAMES[m], "executed": executed,
            "unavailable": bool(unavailable), "epoch": bool(epoch),
            "values": None if values is None else np.asarray(values, dtype=float).tolist(),
            "source": source, "time": float(self.time)}

    def step(self, action):
        if self.road is None or not getattr(self, "_was_reset", False):
            raise RuntimeError("NarrowRoadEnv.step called before reset(); call reset() first")
        if self.done:
            raise RuntimeError("NarrowRoadEnv.step called after the episode ended (terminated or truncated); "
                               "call reset()")
        cfg = self.scenario
        ego_ctrl, hum_ctrl = self.controllers
        # ego
        if self._action_kind == "manoeuvre":
            a = as_action(action, 4, "NarrowRoadEnv action (advance, stay, pull over, return)")
            executed, unavailable = ego_ctrl.apply(a) if not self.cars[AGENT].arrived else (1, False)
            d = self.decisions.get(AGENT)
            if d is None or d.get("time") != self.time:
                self.note_decision(AGENT, a, True, None, "env")
            self.decisions[AGENT].update(executed=int(executed), unavailable=bool(unavailable))
        else:
            u = np.clip(np.asarray(action, dtype=float).reshape(2), -1, 1)
            ego_ctrl.raw = (float(u[0]) * ego_ctrl.p.a_max if u[0] >= 0 else float(u[0]) * ego_ctrl.p.b_max,
                            float(u[1]) * NarrowVehicle.MAX_STEERING_ANGLE)
            executed, unavailable = None, False
        # oncoming driver
        if not self.cars[HUMAN].arrived:
            m = self.driver.decide(self, self._rng)
            h_exec, h_unav = hum_ctrl.apply(m)
            d = self.decisions.get(HUMAN)
            if d is None or d.get("time") != self.time:
                self.note_decision(HUMAN, m, True, None, self.driver.name)
            self.decisions[HUMAN].update(executed=int(h_exec), unavailable=bool(h_unav))
        self._last_exec = (executed, unavailable)
        before = self.scores.copy()
        self._simulate_frames()
        self.steps += 1
        now = self._cells()
        self.abstraction.update(*now, self.time, *self._view_cells(now))
        terminated = self.crashed or all(c.arrived for c in self.cars)
        truncated = (not terminated) and self.time >= cfg.time_limit - 1e-9
        if terminated:
            self.outcome = "collision" if self.crashed else "passed"
        elif truncated:
            self.outcome = "deadlock" if not any(c.arrived for c in self.cars) else "timeout"
        self.done = terminated or truncated
        obs = self._observe()
        reward = float(self.scores[AGENT] - before[AGENT])
        info = self._info(obs, action)
        if self.render_mode == "human":
            self.render()
        return obs, reward, terminated, truncated, info

    def _simulate_frames(self) -> None:
        cfg, dt = self.scenario, self.dt
        cost = float(self.config["step_reward"]) * dt / cfg.grid_step
        goal = (cfg.goal_x(AGENT), cfg.goal_x(HUMAN))
        road = self.road
        for _ in range(self.frames):
            road.act()
            road.step(dt)
            self.time += dt
            for side, car in enumerate(self.cars):
                if car.arrived:
                    continue
                self.scores[side] += cost
                reached = car.position[0] <= goal[AGENT] if side == AGENT else car.position[0] >= goal[HUMAN]
                if reached and not car.crashed:
                    car.arrived = True
                    car.arrival_time = self.time
                    self.scores[side] += float(self.config["arrival_reward"])
                    road.vehicles.remove(car)
                    if not self.first:
                        self.first = car.name
            if len(road.vehicles) == 2:
                self.min_gap = min(self.min_gap, self._clearance())
            if any(c.crashed for c in self.cars):
                self.crashed = True
                for side, car in enumerate(self.cars):
                    if not car.arrived:
                        self.scores[side] += float(self.config["collision_reward"])
                break
            if not road.vehicles:
                break

    def _clearance(self) -> float:
        a, h = self.cars
        dx = abs(a.position[0] - h.position[0]) - a.LENGTH
        dy = abs(a.position[1] - h.position[1]) - a.WIDTH
        if dx <= 0 and dy <= 0:
            return 0.0
        return float(np.hypot(max(dx, 0.0), max(dy, 0.0)))

    def gap_ttc(self) -> tuple[float, float]:
        """(clearance between the cars [m], time to collision [s]; inf when not closing or passed)."""
        a, h = self.cars
        if a.arrived or h.arrived:
            return np.inf, np.inf
        gap = self._clearance()
        dx = a.position[0] - h.position[0]          # > 0 while the agent is still east of the human
        closing = float(h.velocity[0] - a.velocity[0])
        in_path = abs(a.position[1] - h.position[1]) < a.WIDTH + 0.5
        ttc = (dx - a.LENGTH) / closing if (dx > 0 and in_path and closing > 0.05) else np.inf
        return gap, max(float(ttc), 0.0)

    # --- observation / info -----------------------------------------------------------------------
    def _kinematics(self) -> np.ndarray:
        k = np.zeros((2, N_KIN), dtype=np.float32)
        r = self.obs_ranges
        for i, car in enumerate(self.cars):
            if car.arrived:
                continue
            x, y = car.position
            vx, vy = car.velocity
            vals = (x, y, vx, vy)
            rng = (r["x"], r["y"], r["vx"], r["vy"])
            k[i, 0] = 1.0
            for j, (v, (lo, hi)) in enumerate(zip(vals, rng)):
                k[i, 1 + j] = 2.0 * (v - lo) / (hi - lo) - 1.0
            k[i, 5], k[i, 6] = np.cos(car.heading), np.sin(car.heading)
        return np.clip(k, -1.0, 1.0)

    def _cell_slots(self) -> np.ndarray:
        s = self.abstraction.state()
        return np.array([c if c != NONE else self.n_slots - 1 for c in (s.agent, s.human, s.agent_prev, s.human_prev)],
                        dtype=np.int64)

    def _observe(self):
        kin = self._kinematics()
        slots = self._cell_slots()
        t = np.float32(min(self.time / self.scenario.time_limit, 1.0))
        if self._obs_kind == "dict":
            return {"kinematics": kin, "cells": slots, "time": np.array([t], dtype=np.float32)}
        onehot = np.zeros((4, self.n_slots), dtype=np.float32)
        onehot[np.arange(4), slots] = 1.0
        return np.concatenate([kin.reshape(-1), onehot.reshape(-1), [t]]).astype(np.float32)

    def _info(self, obs, action=None) -> dict:
        s = self.abstraction.state()
        gap, ttc = self.gap_ttc()
        executed, unavailable = self._last_exec
        return {
            "time": float(self.time),
            "agent_score": float(self.scores[AGENT]), "human_score": float(self.scores[HUMAN]),
            "outcome": self.outcome, "first": self.first,
            "arrived": {"agent": self.cars[AGENT].arrived, "human": self.cars[HUMAN].arrived},
            "cells": {"agent": cell_name(self.grid, s.agent), "human": cell_name(self.grid, s.human),
                      "agent_prev": cell_name(self.grid, s.agent_prev), "human_prev": cell_name(self.grid, s.human_prev)},
            "gap": float(gap), "ttc": float(ttc), "min_gap": float(self.min_gap),
            "speeds": {"agent": float(self.cars[AGENT].speed), "human": float(self.cars[HUMAN].speed)},
            "modes": {"agent": MODE_NAMES[self.controllers[AGENT].mode], "human": MODE_NAMES[self.controllers[HUMAN].mode]},
            "deferred": {"agent": bool(self.controllers[AGENT].deferred),
                         "human": bool(self.controllers[HUMAN].deferred)},
            "braking": {"agent": bool(self.controllers[AGENT].braking),
                        "human": bool(self.controllers[HUMAN].braking)},
            "action_mask": self.action_masks().astype(np.int8),
            "action": None if action is None else np.asarray(action).tolist(),
            "executed_action": executed, "action_unavailable": bool(unavailable),
            "crashed": bool(self.crashed),
            "driver": self.driver.describe(),
        }

    # --- rendering --------------------------------------------------------------------------------
    def render(self):
        if self.render_mode is not None and self.viewer is None:
            from highway_env.envs.common.graphics import EnvViewer  # highway-env is heavy to import: loaded only when used
            if self.config.get("scaling") is None:
                self.config["scaling"] = 0.95 * self.config["screen_width"] / float(self.scenario.road_length)
            self.viewer = EnvViewer(self)
            self.viewer.observer_vehicle = _Anchor(np.array([self.scenario.road_length / 2,
                                                             self.scenario.bay_offset / 2]))
        return super().render()

    @property
    def vehicles(self) -> list:
        return self.cars


class _Anchor:
    """A fixed point the viewer centres on (the whole road stays in view)."""

    def __init__(self, position):
        self.position = position


__all__ = ["NarrowRoadEnv", "KIN_FEATURES", "OUTCOMES", "check_config", "config_keys"]
