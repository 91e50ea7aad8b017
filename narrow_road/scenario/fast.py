"""The scalar fast path of the continuous road: ``NarrowRoad-v0`` for one env in plain Python floats.

:class:`FastRoadEnv` runs the same episode as :class:`~narrow_road.scenario.env.NarrowRoadEnv` from the same
seed, step for step, without highway-env objects: its cars (:class:`FastCar`) are plain float records
stepped by :mod:`narrow_road.scenario.kinematics` (highway-env's bicycle model, lateral controller and
collision test restated in floats), and everything else is the single env's own code - the same
:class:`~narrow_road.scenario.controller.Controller` objects (apply, command, the safety envelope), the same
drivers (:func:`~narrow_road.scenario.drivers.make_driver`: their perception, generators and draws), the same
:class:`~narrow_road.scenario.abstraction.Abstraction` and pilot views.  The env exposes what the drivers,
:class:`~narrow_road.scenario.pilot.GridPilot` and :class:`~narrow_road.rl.narrow_env.PilotDecisionEnv` read of
a NarrowRoadEnv (``cars``, ``controllers``, ``abstraction``, ``scenario``, ``grid``, ``time``,
``step_seconds``, ``scores``, ``decisions``, ``note_decision``, ``action_masks``), so the decision env runs
on it unchanged.

Differences from the single env, all outside the dynamics: no rendering, and a shorter ``info``
(``time``, ``agent_score``, ``human_score``, ``outcome``, ``first``, ``action_mask``, ``executed_action``,
``action_unavailable``, ``crashed``, ``min_gap``: the keys the vector envs give); ``observe=False`` skips
building observations and the info's ``action_mask`` (the decision env reads neither; ``action_masks()``
still answers).  The dynamics are the single env's bit for bit but for one stated difference: a car whose
target speed is 0 and whose speed has decayed below :data:`STOPPED` (1e-6 m/s) stands (speed 0), where the
single env's speed controller keeps shrinking the speed by 5/6 a frame for the rest of the episode and moves
the car by < 1e-6 m.  So positions, headings and speeds agree to 1e-5 (m, rad, m/s), observations to 1e-6,
rewards and scores to 1e-9, and the modes, grid cells, decisions, arrivals, crashes and outcomes exactly, on
every preset x driver x action type tested (``tests/test_scenario_fast.py``).

What is skipped and kept (exact: none of it changes a result):

* a step whose cars are both on the road in mode ROAD (neither mode can change within it) runs its frames
  in one fused two-car loop (``_road_frames``: the ROAD command with its envelope, highway-env's steering
  inlined where its angles are tiny, ``clip_actions``, the bicycle, the impact, the collision test, the
  clock, costs, arrivals and clearance, every state and constant in locals, written back once); so does a
  step in which one of the two is in its bay, standing (:func:`_parked`: its command is (0, 0) each frame)
  or braking to its stop (:func:`_in_bay`: the BAY command's statements inline; neither changes mode within
  the step), and so does a step with a car in a lateral move, holding a return or turning back in (its
  command's statements inline, with ``road_clear``, ``bay_stop_p`` and ``path_gap`` over the other car, the
  mode changes written through at once; :func:`_command` itself for a car back on the road within the
  step); a step with one car left on the road in mode ROAD runs the one-car version (``_solo_frames``); a
  lone car off the road goes through the per-car loop (:func:`_command`, :func:`_move`, ``_car_frames``);
* in such a step, cars too far apart for either envelope to cap a speed or for the collision test to
  start within the step (bounded by ``|v| + max(a_max, b_max) T``, 1 m to spare) skip both, and a car on
  the road whose speed no envelope caps commands without the envelope's statements;
* in the fused loops the tiny-angle identities (``asin``, ``tan``, ``atan`` and ``sin`` of an angle below
  ``kinematics._TINY`` are the angle) replace those calls, a heading that did not change keeps its cos and
  sin (also from one step to the next), and numpy's ``hypot`` of the clearance runs once per step for the
  frames whose ``sqrt(gx^2 + gy^2)`` is within 1e-12 of the smallest (the only ones that can hold the
  minimum);
* a *fixed point* of the frame map - a frame in which neither car moved (speed 0, acceleration 0, steering
  0, no impact) nor changed mode or held return - repeats (cars braking to a stop reach one through
  :data:`STOPPED`): the step's remaining frames run as clock and
  costs only, and so does every frame of the following steps while the decisions change none of the
  controllers' inputs (two cars standing nose to nose, a car waiting in a bay for one standing beyond it);
* the cells, the view cells, the observation's kinematics and one-hot and the ego's action mask are
  memoised on the scene's state (positions, headings, speeds, arrivals; the mask also on the ego's mode);
* the default view's predicted cells (``level``, no lookahead), the ego's mask on the road, the
  abstraction's update and a grid driver's decision record are the same statements without the generic
  helpers; a step that ran only at the fixed point reuses the memo without comparing the scene;
* one driver and one :class:`~narrow_road.scenario.abstraction.Abstraction` serve all the episodes of an
  env (their resets start an episode; a grid player keeps its per-board tables), and a grid player with a
  batch-of-one move from the velocity state index (``act_index``, the default ``study``) moves through it
  without an :class:`~narrow_road.policy.Observation` (:class:`~narrow_road.scenario.pilot.GridPilot`).

Caveat of the memos: they assume the scene changes only through ``step`` and ``reset`` (code that moves a
car by hand between steps must ``reset``).

Speed (2026-12-17, the default config ``grid:study``, the ego advancing; the 2 cores shared with six
other jobs at load 5.6-11, so the per-CPU-second figures are the fair ones): this path and the one at the
start of the session (its ``fast.py`` and ``act_index`` loaded beside today's code, the two envs in
alternating blocks of one process, three runs) 13.9-15.3k against 11.5-12.2k steps per CPU-second, 1.21-1.27x
(per wall-second 1.23-1.29x); fresh processes of the two trees alternating, six pairs: 1.2-1.6x but for one
inverted pair.  ``scripts/bench_scenario.py --fast-only --no-ppo`` (the fast path and the highway-env
single env in alternating blocks), two runs at load 5.6-5.8: 6.6-7.2k steps per wall-second (the target is
20k), 14.8-16.6k per CPU-second, 14-17x the single env (0.9-1.2k per CPU-second).  The session started at
19-20k per CPU-second on a quiet machine (11.9-13.1k per wall-second), so ~24-25k per CPU-second is
expected there; the 20k per wall-second were not measured.  Where the time goes (cProfile, 5,000 steps):
the frames 29% (35% before), the human's decision 20% (its moves' epochs: ``act_index``), observation 10%,
info 10%, cells 5%, the ego's ``apply`` 2%, resets 6%, the step itself 18%.  With scripted or rule
drivers (one pair of fresh processes each, load 10-11, noisy): ``mixed`` 1.27x, ``grid:careful`` 1.16x, ``pusher``
1.23x per CPU-second.  It is the path for one or a few envs; for many envs at once the batched numpy scene
(:mod:`narrow_road.scenario.batched`) is faster.

Later on 2026-12-17 (helper frames, 07:15-08:35 UTC, load 2.2-12): the pilot-epoch env's held steps through
:meth:`FastRoadEnv.manoeuvre_step` (no observation, reward or info per env step), the fused loop for a car
parked or braking in its bay and for a lone car, the steering's clip shortcuts and the unrolled collision
test.  The decision env (``rl.vec.sb3_vec_env(4, driver="mixed")``, random legal manoeuvres, this tree and
d41a375's loaded side by side in one process, alternating blocks, the same rewards): 0.67x d41a375's CPU
per vector step at load 2.4 (with helper driver's changes to the drivers in the same tree), 0.84x main
before these commits (797ea8a).  The one-env row (``grid:study``, the ego advancing: 70% of its steps at
the fixed point) is unchanged by them: 0.95-1.05x in four such runs, 17-21k steps per CPU-second at load 2.4.

Session of 2026-12-17 12:31-14:10 UTC (helper frames4): the step's own overhead - the observation from a one-hot
template kept per cells (a moving step: one copy and the kinematics' pack; standing: one copy of the kept
observation), the kinematics with the cos / sin the fused loop kept, the info in one dict, a fixed-point step's
clock and costs unrolled.  Where one env's time goes (``grid:study``, the ego advancing; py-spy): 29% of its
steps move (~64% of the time), 68% stand at the fixed point (~31%), 4% restart at a fixed point after a
manoeuvre change; the fused frames ~20%, the step's own code (decision records, abstraction, termination) ~13%,
the observation and kinematics ~13%, the info and mask ~9%, the human's decision (``GridPilot`` and
``act_index``) ~13%, resets ~7%.  The pilot-epoch env (4 envs, ``mixed``): ~4 env steps per decision, 92% of
them moving (81 us each); the fused frames ~31% of the env; numpy's scalar trig ~33 calls per decision (0.3-0.6
us each, ~3% of the env): ``math`` differs from numpy's on 9.5% of ``asin`` inputs, 0.5% of ``tan`` and 0.1% of
``atan`` on this machine, so they stay. Measured (load 2.2-2.8): one env 1.05-1.07x per CPU-second against
e5abdf2 (median of 16 alternating blocks of 4,000 steps, the two trees' modules in one process, two runs);
``bench_scenario.py --fast-only --no-ppo`` on main f8410ce (with the session's driver and pilot work): 27.1k and
30.2k steps per wall-second.
"""
from __future__ import annotations

import math
import struct

import gymnasium as gym
import numpy as np

from narrow_road.grid.rules import ACTION_NAMES, ADVANCE, AGENT, HUMAN, NONE, STAY, UP
from narrow_road.scenario.abstraction import Abstraction, cell_map, predicted_cells, stop_cells
from narrow_road.scenario.controller import BAY, ROAD, TO_BAY, TO_ROAD, ControlParams, Controller
from narrow_road.scenario.drivers import GridDriver, make_driver
from narrow_road.scenario.kinematics import (_QUARTER, _SIN_QUARTER_UP, _STEER_FULL, _TINY, DIAGONAL, KP_HEADING,
                                             KP_LATERAL, LENGTH, MAX_SPEED, MAX_STEERING_ANGLE, MIN_SPEED, WIDTH, _atan,
                                             _tan, collide, steering)
from narrow_road.scenario.env import NarrowRoadEnv

_cos, _sin, _sqrt, _floor = math.cos, math.sin, math.sqrt, math.floor
_INF = math.inf
# A car whose target speed is 0 and whose speed has decayed below this [m/s] has stopped: its speed is 0.
# The speed controller (acc = (0 - v) / tau_acc) shrinks v by a factor 5/6 a frame and never reaches 0 in
# floats, so the single env moves a standing car by < 1e-6 m for the rest of the episode; here the car is
# standing, and the frames of two standing cars are a fixed point (skipped).  The one difference from the
# single env: states agree to < 1e-5 m and m/s instead of bit for bit (tests/test_scenario_fast.py).
STOPPED = 1e-6
_HALF = (LENGTH + LENGTH) / 2                   # centre distance of two cars touching bumpers
_W = (WIDTH + WIDTH) / 2
_NEAR = (DIAGONAL + DIAGONAL) / 2
# the bicycle's slip angle at full steering lock (the same numpy functions on the same argument, once)
# above this |steer| the bicycle's slip angle atan(tan(steer) / 2) has both arguments past _TINY (numpy's)
_TINY2 = 2.1e-8
_np_tan, _np_arctan = np.tan, np.arctan
_SATURATED = {s: _atan(1 / 2 * _tan(s)) for s in (MAX_STEERING_ANGLE, -MAX_STEERING_ANGLE)}
# the 14 kinematics features into a float32 observation (the same round-to-nearest cast as numpy's)
_PACK_KIN = struct.Struct("14f").pack_into
# the constants of the fused frame loops, unpacked into their locals at once
_RF_CONSTANTS = (_HALF, -_HALF + 0.5, _NEAR, LENGTH, WIDTH, LENGTH / 2, MAX_SPEED, MIN_SPEED, STOPPED, _INF, _sqrt,
                 _cos, _sin, math.tan, math.atan, np.arctan, np.tan, -KP_LATERAL, KP_HEADING, math.pi, 2 * math.pi,
                 _TINY, _SATURATED, steering, collide, np.arcsin, _SIN_QUARTER_UP, _QUARTER, _STEER_FULL,
                 MAX_STEERING_ANGLE)
_ZEROS7 = (0.0,) * 7
_MASK_INT8: dict[tuple, np.ndarray] = {}      # an action mask's int8 array, by the mask's 4 bools


def _command(ctrl: Controller, car: "FastCar", other: "FastCar | None") -> tuple[float, float]:
    """:meth:`Controller.command` for a car of the fast path (``other``: the other car while it is on the
    road): the same statements with the envelope's path test inlined; (acceleration, steering)."""
    raw = ctrl.raw
    if raw is not None:
        return float(raw[0]), float(raw[1])
    p = ctrl.p
    y = car.position[1]
    mode = ctrl.mode
    if mode == ROAD:
        # on the road (the common case: no lateral move, no bay end, no held return): the statements
        # below for mode ROAD, in the same order
        man = ctrl.manoeuvre
        v_t = ctrl.cruise if (man == ADVANCE or man == UP) else 0.0
        speed = car.speed
        if speed < 0:
            car.speed = speed = 0.0
        hard = False
        ctrl.braking = False
        if v_t > 0 and other is not None and ctrl.envelope:
            sgn = ctrl.dir
            op = other.position
            dx = sgn * (op[0] - car.position[0])
            if not dx <= -_HALF + 0.5:
                oh, ov = other.heading, other.speed
                yo = op[1]
                w = _W + p.lat_margin
                if abs(yo) < w or abs(yo + 0.5 * (ov * _sin(oh))) < w:
                    gap = dx - _HALF
                    b, room = p.b_comf, gap - p.margin
                    if room <= 0:
                        v_env = 0.0
                    elif 2 * b * room > v_t * (v_t + 2 * abs(ov)) + 1e-6:
                        # then v_env > v_t + 1e-8 whatever the other's heading (|vo| <= its speed; the
                        # rounding of either side is ~1e-13): no cap, as the statements below would find
                        v_env = _INF
                    else:
                        vo = sgn * (ov * _cos(oh))
                        if vo < 0:
                            v_env = -(-vo) + _sqrt(vo * vo + 2 * b * room)
                        else:
                            v_env = _sqrt(vo * vo + 2 * b * room)
                    if v_env < v_t:
                        v_t, ctrl.braking = v_env, True
                        hard = gap < p.margin
        if v_t == 0.0 and 0.0 < speed < STOPPED:
            car.speed = speed = 0.0                       # stopped (see STOPPED)
        acc = (v_t - speed) / p.tau_acc                   # (floats: float() of it is itself)
        b_max = p.b_max
        acc = -b_max if acc < -b_max else (p.a_max if acc > p.a_max else acc)
        if hard:
            acc = -b_max if speed > 0 else 0.0
        if speed <= 0 and acc < 0:
            acc = 0.0
        car.target_speed = v_t
        if speed > 0.05:
            lateral, h = ctrl.dir * (y - 0.0), car.heading
            if lateral == 0.0 and h == ctrl._lane_heading:
                return acc, 0.0                           # steering()'s own first case: on the line, along it
            return acc, steering(speed, h, lateral, ctrl._lane_heading)
        return acc, 0.0
    if mode == TO_BAY:
        if abs(y - ctrl._bay_offset) < p.lateral_tol:
            ctrl.mode = mode = BAY
    elif mode == TO_ROAD and abs(y) < p.lateral_tol:
        ctrl.mode = mode = ROAD
        ctrl.bay = -1
    envelope = ctrl.envelope
    if envelope:
        if ctrl.deferred and (mode == BAY or mode == TO_BAY):
            if ctrl.road_clear():
                ctrl.mode, ctrl.deferred = TO_ROAD, False
        elif (mode == TO_ROAD and y > ctrl._half_off and (ctrl.manoeuvre == UP or ctrl.manoeuvre == ADVANCE)
              and not ctrl.road_clear(0.5)):
            ctrl.mode, ctrl.deferred = TO_BAY, True
        mode = ctrl.mode
    man = ctrl.manoeuvre
    if mode == ROAD:
        v_t = ctrl.cruise if (man == ADVANCE or man == UP) else 0.0
    elif mode == TO_BAY:
        v_t = min(ctrl.cruise, p.v_bay) if man != STAY else min(ctrl.cruise, p.v_bay) * 0.5
    elif mode == BAY:
        v_t = 0.0
    else:
        v_t = min(ctrl.cruise, p.v_bay) if (man == UP or man == ADVANCE) else p.v_creep
    d = _INF
    bay = ctrl.bay
    if mode != ROAD and bay >= 0:
        stop = ctrl.bay_stop_p(bay) if (mode == TO_BAY or mode == BAY) else ctrl.stop_p(bay)
        d = stop - ctrl.progress()
        if mode == TO_ROAD or (mode == TO_BAY and d < 0):
            d += p.exit_margin
            if mode == TO_BAY:
                v_t = min(v_t, p.v_creep)
        if mode == TO_ROAD and y < ctrl._half_off:
            d = _INF
        v_t = min(v_t, _sqrt(2 * p.b_comf * max(d, 0.0)))
    speed = car.speed
    if speed < 0:
        car.speed = speed = 0.0
    hard = False
    ctrl.braking = False
    in_bay = mode == TO_BAY or mode == BAY
    if envelope and mode != BAY and other is not None and v_t > 0:
        # (with v_t <= 0 the envelope cannot lower it: its speed is >= 0, so it is skipped)
        # Controller.path_gap: the other car, if ahead and laterally in the strip I am heading for
        sgn = ctrl.dir
        op = other.position
        dx = sgn * (op[0] - car.position[0])
        if not dx <= -_HALF + 0.5:
            y_ref = ctrl._bay_offset if in_bay else 0.0
            oh, ov = other.heading, other.speed
            yo = op[1]
            if min(abs(yo - y_ref), abs(yo + 0.5 * (ov * _sin(oh)) - y_ref)) < _W + p.lat_margin:
                gap, vo = dx - _HALF, sgn * (ov * _cos(oh))
                b, room = p.b_comf, gap - p.margin                # Controller.envelope_speed
                if room <= 0:
                    v_env = 0.0
                elif vo < 0:
                    v_env = -(-vo) + _sqrt(vo * vo + 2 * b * room)
                else:
                    v_env = _sqrt(vo * vo + 2 * b * room)
                if v_env < v_t:
                    v_t, ctrl.braking = v_env, True
                    if mode == TO_BAY:
                        v_t = max(v_t, p.v_creep) if gap > p.margin / 2 else 0.0
                    hard = gap < p.margin
    if v_t == 0.0 and 0.0 < speed < STOPPED:
        car.speed = speed = 0.0                           # stopped (see STOPPED)
    acc = (v_t - speed) / p.tau_acc
    acc = float(-p.b_max if acc < -p.b_max else (p.a_max if acc > p.a_max else acc))
    if d < 0 or hard:
        acc = -p.b_max if speed > 0 else 0.0
    if speed <= 0 and acc < 0:
        acc = 0.0
    car.target_speed = v_t
    if speed > 0.05:
        y0 = ctrl._bay_offset if in_bay else 0.0
        return acc, steering(speed, car.heading, ctrl.dir * (y - y0), ctrl._lane_heading)
    return acc, 0.0


def _move(car: "FastCar", acc: float, steer: float, dt: float) -> None:
    """``Vehicle.step`` (clip_actions, the bicycle model, the impact) of a car of the fast path."""
    v = car.speed
    if v > MAX_SPEED:
        acc = min(acc, 1.0 * (MAX_SPEED - v))
    elif v < MIN_SPEED:
        acc = max(acc, 1.0 * (MIN_SPEED - v))
    car.acc, car.steer = acc, steer
    imp = car.impact
    if v == 0.0 and acc == 0.0 and steer == 0.0 and imp is None:
        return                     # standing still: x + 0 * cos(h) * dt = x, the heading and speed stay
    h = car.heading
    pos = car.position
    if steer == 0.0:               # tan(0) = atan(0) = 0: the bicycle goes straight
        x = pos[0] + v * _cos(h) * dt
        y = pos[1] + v * _sin(h) * dt
    else:
        beta = _SATURATED.get(steer)
        if beta is None:
            # (where |steer| >= _TINY2 both of _atan's and _tan's arguments are past _TINY: numpy's, chained)
            beta = (_atan(1 / 2 * _tan(steer)) if -_TINY2 < steer < _TINY2
                    else float(_np_arctan(0.5 * float(_np_tan(steer)))))
        hb = h + beta
        x = pos[0] + v * _cos(hb) * dt
        y = pos[1] + v * _sin(hb) * dt
        car.heading = h + v * _sin(beta) / (LENGTH / 2) * dt
    car.speed = v + acc * dt
    if imp is not None:
        x, y = x + imp[0], y + imp[1]
        car.crashed = True
        car.impact = None
    pos[0] = x
    pos[1] = y


def _parked(ctrl: Controller, car: "FastCar") -> bool:
    """Whether ``car`` stands in its bay for the whole of a step: mode BAY, speed 0, no impact pending, no
    raw action, no held return (``deferred`` with the envelope tests the road every frame).  Then
    :func:`_command` gives it (0, 0) every frame whatever the other car does (BAY: target 0, its own speed 0,
    no envelope), :func:`_move` leaves it where it is, and nothing within the step changes its mode."""
    return (ctrl.mode == BAY and car.speed == 0.0 and car.impact is None and ctrl.raw is None
            and not (ctrl.deferred and ctrl.envelope))


def _in_bay(ctrl: Controller) -> bool:
    """Whether the car of ``ctrl`` is in its bay (mode BAY, no raw action) and holds no return: its
    :func:`_command` is then the BAY block alone (target 0, the bay's stop, no envelope, no mode change) in
    every frame of the step; the fused loop states it (``bay_a`` / ``bay_b``)."""
    return ctrl.mode == BAY and ctrl.raw is None and not (ctrl.deferred and ctrl.envelope)


class FastCar:
    """A car of the fast path: what the controller, the drivers and the abstraction read of a
    :class:`~narrow_road.scenario.controller.NarrowVehicle` (``position`` is a [x, y] list)."""

    __slots__ = ("position", "heading", "speed", "side", "name", "road", "pilot", "arrived", "arrival_time",
                 "crashed", "impact", "acc", "steer", "target_lane_index", "target_speed")
    LENGTH, WIDTH = LENGTH, WIDTH
    MAX_STEERING_ANGLE = MAX_STEERING_ANGLE
    PLAIN_FLOATS = True   # speed, heading, position and acc are plain floats (the drivers read them directly)

    def __init__(self, road, x: float, heading: float, speed: float, side: int, name: str):
        self.position = [float(x), 0.0]
        self.heading, self.speed = float(heading), float(speed)
        self.side, self.name, self.road = side, name, road
        self.pilot = None
        self.arrived, self.arrival_time = False, None
        self.crashed, self.impact = False, None
        self.acc = self.steer = 0
        self.target_lane_index = None
        self.target_speed = speed

    @property
    def velocity(self) -> tuple[float, float]:
        h, v = self.heading, self.speed
        return v * _cos(h), v * _sin(h)

    @property
    def action(self) -> dict:
        """The last commanded action after highway-env's clip (what a driver sees as brake lights)."""
        return {"steering": self.steer, "acceleration": self.acc}

    @property
    def diagonal(self) -> float:
        return DIAGONAL


class _Road:
    __slots__ = ("vehicles",)

    def __init__(self):
        self.vehicles: list[FastCar] = []


class FastRoadEnv(gym.Env):
    """``NarrowRoad-v0`` in plain floats (see the module doc).  ``config`` and ``preset`` as
    :class:`~narrow_road.scenario.env.NarrowRoadEnv` (parsed and checked by one, so the spaces and errors
    are its own); ``observe=False``: ``reset`` / ``step`` return ``None`` for the observation."""

    metadata = {"render_modes": []}

    def __init__(self, config: dict | None = None, preset: str | None = None, observe: bool = True,
                 render_mode: str | None = None, reference=None):
        if render_mode is not None:
            raise ValueError("FastRoadEnv does not render; use NarrowRoadEnv (gymnasium.make('narrow_road/"
                             "NarrowRoad-v0', render_mode=...)) to render")
        if reference is None:                 # ``reference``: a NarrowRoadEnv that parsed the config already
            reference = NarrowRoadEnv(config=config, preset=preset)
            reference.define_spaces()
        ref = reference
        self.config = ref.config
        self.scenario, self.grid = ref.scenario, ref.grid
        self.frames, self.dt, self.step_seconds = ref.frames, ref.dt, ref.step_seconds
        self.n_slots = ref.n_slots
        self._action_kind, self._obs_kind = ref._action_kind, ref._obs_kind
        self.action_space, self.observation_space = ref.action_space, ref.observation_space
        self.obs_ranges = ref.obs_ranges
        self.observe = bool(observe)
        self.render_mode = None
        c = self.config
        self._rewards = (float(c["step_reward"]), float(c["arrival_reward"]), float(c["collision_reward"]))
        cfg = self.scenario
        self._cost = self._rewards[0] * self.dt / cfg.grid_step
        self._goal_x = (cfg.goal_x(AGENT), cfg.goal_x(HUMAN))
        self._look = cfg.lookahead > 0 or cfg.view != "cells"
        cmap = cell_map(cfg)
        self._cell = cmap.cell
        self._segment, self._half_off = cmap.segment, cmap.half_off
        r = self.obs_ranges
        self._scale = [(lo, hi - lo) for lo, hi in (r["x"], r["y"], r["vx"], r["vy"])]
        self._scale_flat = tuple(v for pair in self._scale for v in pair)
        self.road = None
        self.cars: list[FastCar] = []
        self._driver = self._abstraction = None
        self._memo_key = None
        self._rf_episode = None            # _road_frames_episode's tuple of the episode (built on first use)
        self._trig = None                  # (ha, cos, sin, hb, cos, sin) of the headings _road_frames wrote last
        self._goal_cells = self.grid.goal
        self._time_limit = cfg.time_limit
        self._flat_zero = np.zeros(14 + 4 * self.n_slots + 1, np.float32)
        self._params = ControlParams()     # (frozen: one for both cars of every episode)
        # the default view ("level", no lookahead, no stop cell) has its own statements (_level_cells)
        self._level = cfg.view == "level" and not cfg.lookahead > 0 and not cfg.stop_cell
        self._n_cols, self._road_length = self.grid.n, float(cfg.road_length)

    # --- reset ------------------------------------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        if options and "config" in options:
            raise ValueError("FastRoadEnv takes its config at construction; build a new env to change it")
        cfg, c = self.scenario, self.config
        self.time = 0.0
        self.steps = 0
        self.done = False
        self._rng = np.random.default_rng(int(self.np_random.integers(2 ** 63)))
        self.road = road = _Road()
        # one driver for all the episodes of this env (its reset draws the episode's parameters; a grid
        # player keeps its per-board tables), as the engine keeps its policies
        if self._driver is None:
            self._driver = make_driver(c["driver"], c.get("driver_params") or {}, self.grid)
            self._grid_source = f"grid:{getattr(self._driver, 'spec', '')}"    # a grid driver's decision record
        self.driver = self._driver
        ego_v = float(c["ego_cruise"] or cfg.speed_limit)
        ego = FastCar(road, cfg.start_x(AGENT), math.pi, ego_v, AGENT, "agent")
        human = FastCar(road, cfg.start_x(HUMAN), 0.0, cfg.speed_limit, HUMAN, "human")
        self.cars = [ego, human]
        road.vehicles = [ego, human]
        params = self._params
        self.controllers = [Controller(ego, cfg, ego_v, params, envelope=cfg.envelope),
                            Controller(human, cfg, None, params)]
        if self._abstraction is None:
            self._abstraction = Abstraction(cfg, self.step_seconds)
        else:
            self._abstraction.reset()
        self.abstraction = self._abstraction
        self._memo_key = None
        self._mask_at = None
        self._mask_arr = None
        self._obs_tmpl = None       # (kinematics, their observation with the cells' one-hot or None) of the last
        self._obs_hot = None        # (cells, the observation's one-hot of them, zeros elsewhere)
        self._still_step = False   # the last step ran its frames at the fixed point only (nothing moved)
        self._rest = None          # the controllers' state at the fixed point the last step ended in, if it did
        now, view = self._scene_cells()
        self.abstraction.update(now[0], now[1], 0.0, view[0], view[1])
        self.driver.reset(self, HUMAN, self._rng)
        self.controllers[HUMAN].envelope = bool(cfg.envelope and getattr(self.driver, "envelope", False))
        v0 = self.driver.cruise
        if v0 is not None:
            self.controllers[HUMAN].cruise = float(v0)
            human.speed = float(v0)
        self.scores = [0.0, 0.0]
        self.outcome = "running"
        self.crashed = False
        self.min_gap = math.inf
        self.first = ""
        self.decisions = {AGENT: None, HUMAN: None}
        self._last_exec = (None, False)
        return (self._observe() if self.observe else None), self._info()

    def _scene_key(self) -> tuple:
        """What the cells, the view cells and the observation's kinematics are a function of."""
        a, h = self.cars
        pa, ph = a.position, h.position
        return (pa[0], pa[1], ph[0], ph[1], a.heading, h.heading, a.speed, h.speed, a.arrived, h.arrived)

    def _scene_cells(self):
        """(cells, view cells) of the scene now, memoised on :meth:`_scene_key` (a step in which neither
        car moved - two cars standing - reuses the last step's)."""
        if self._still_step:                # nothing moved (the frames ran at the fixed point): the memo holds
            return self._memo_cells
        a, h = self.cars
        pa, ph = a.position, h.position
        xa, ya, xh, yh, arr_a, arr_h = pa[0], pa[1], ph[0], ph[1], a.arrived, h.arrived
        key = (xa, ya, xh, yh, a.heading, h.heading, a.speed, h.speed, arr_a, arr_h)
        if key == self._memo_key:
            return self._memo_cells
        # _cells with CellMap.cell's column for a car on the road (y at most half the bay offset) inline
        seg, n, half_off = self._segment, self._n_cols, self._half_off
        if arr_a:
            ca = self._goal_cells[AGENT]
        elif ya > half_off:
            ca = self._cell(xa, ya)
        else:
            ca = _floor(xa / seg)
            ca = 0 if ca < 0 else (n - 1 if ca > n - 1 else ca)
        if arr_h:
            ch = self._goal_cells[HUMAN]
        elif yh > half_off:
            ch = self._cell(xh, yh)
        else:
            ch = _floor(xh / seg)
            ch = 0 if ch < 0 else (n - 1 if ch > n - 1 else ch)
        now = (ca, ch)
        self._memo_key, self._memo_kin = key, None
        if not self._level:
            self._memo_cells = (now, self._view_cells(now))
            return self._memo_cells
        # _level_cells for two cars within the road's ends (a car's cell is its cell now unless the other
        # car is in its column, level with it or past it by a car length): its statements, d = -1 for the ego,
        # +1 for the human; off the ends, _level_cells itself
        L = self._road_length
        if (arr_a or ca >= n or 0.0 <= xa <= L) and (arr_h or ch >= n or 0.0 <= xh <= L):
            pa_, ph_ = ca, ch
            if not (arr_a or arr_h):
                if ca < n and ca == ch % n:
                    dx = -1 * (xh - xa)
                    if abs(dx) >= _HALF:                    # (car.LENGTH + other.LENGTH) / 2
                        c = ca + 1 if dx > 0 else ca - 1     # cj - d / cj + d, cj = ca
                        pa_ = 0 if c < 0 else (n - 1 if c > n - 1 else c)
                if ch < n and ch == ca % n:
                    dx = 1 * (xa - xh)
                    if abs(dx) >= _HALF:
                        c = ch - 1 if dx > 0 else ch + 1
                        ph_ = 0 if c < 0 else (n - 1 if c > n - 1 else c)
            self._memo_cells = (now, ((pa_, ph_), None))
        else:
            self._memo_cells = (now, (self._level_cells(now), None))
        return self._memo_cells

    def _cells(self) -> tuple[int, int]:
        a, h = self.cars
        goal = self._goal_cells
        return (goal[AGENT] if a.arrived else self._cell(a.position[0], a.position[1]),
                goal[HUMAN] if h.arrived else self._cell(h.position[0], h.position[1]))

    def _view_cells(self, now):
        cfg = self.scenario
        if not self._look and not cfg.stop_cell:
            return None, None
        if self._level:
            return self._level_cells(now), None
        pred = predicted_cells(cfg, self.grid, self.cars, now) if self._look else None
        own = stop_cells(cfg, self.grid, self.cars, now, self.controllers[0].p.b_comf) if cfg.stop_cell else None
        return pred, own

    def _level_cells(self, now) -> tuple[int, int]:
        """:func:`~narrow_road.scenario.abstraction.predicted_cells` for ``view="level"`` without a
        lookahead (the default): the same statements for two cars of the fast path (a car's x unmoved,
        so its cell is its cell now unless x is off the road's ends)."""
        n = self._n_cols
        L = self._road_length
        cars = self.cars
        out = [now[0], now[1]]
        for i in (0, 1):
            car = cars[i]
            if car.arrived or now[i] >= n:
                continue
            j = 1 - i
            other = cars[j]
            x = car.position[0]
            if 0.0 <= x <= L:
                c = now[i]                              # cell(x, y) of the unclipped x is now[i]
            else:
                x = 0.0 if x < 0.0 else L
                c = self._cell(x, car.position[1])
            cj = now[j] % n
            ci = now[i] % n
            d = 1 if i == HUMAN else -1
            if not other.arrived and c % n == cj:
                dx = d * (other.position[0] - x)
                if abs(dx) >= _HALF:                    # (car.LENGTH + other.LENGTH) / 2
                    c = cj - d if dx > 0 else cj + d
                    c = 0 if c < 0 else (n - 1 if c > n - 1 else c)
            elif not other.arrived and now[j] < n and d * (cj - ci) > 0 and d * (c - cj) >= 0:
                c = cj - d
            out[i] = c
        return out[0], out[1]

    # --- the env's API for drivers, pilots and recorders ------------------------------------------
    def action_masks(self) -> np.ndarray:
        return np.array(self._mask(), bool)

    def _mask(self) -> list[bool]:
        """The ego's available manoeuvres as 4 bools, computed once per step (nothing changes it in between)."""
        ctrl = self.controllers[AGENT]
        at = (self._memo_key, ctrl.mode, self.done)          # what the ego's mask is a function of
        if self._mask_at != at:
            self._mask_at = at
            if self.cars[AGENT].arrived or self.done:
                self._mask_list = [False, True, False, False]
            elif ctrl.mode == ROAD:               # Controller.available_list on the road
                self._mask_list = [True, True, self._down_reachable(ctrl) >= 0, False]
            else:
                self._mask_list = ctrl.available_list()
            self._mask_arr = None
        return self._mask_list

    def _down_reachable(self, ctrl: Controller) -> int:
        """:meth:`Controller.down_reachable` of a car on the road: its statements (``progress``,
        ``stop_p``, ``bay_stop_p`` over the other car) in locals, ``pull_over_distance`` itself."""
        car = ctrl.v
        x = car.position[0]
        fwd = ctrl.dir > 0
        road_length = ctrl.cfg.road_length
        p = float(x) if fwd else float(road_length - x)
        speed = car.speed
        if 0.0 > speed:
            speed = 0.0                                                # max(car.speed, 0.0)
        need = None
        pp = ctrl.p
        for k, (p0, p1) in enumerate(ctrl._bays_p):
            if p0 - 1.5 <= p:
                if need is None:
                    need = ctrl.pull_over_distance(speed)
                stop = p1 - LENGTH / 2 - pp.exit_margin               # stop_p(k)
                if p + need <= stop:
                    if ctrl.envelope:                                  # bay_stop_p(k): a car in the bay ahead
                        for o in car.road.vehicles:
                            if o is car or float(o.position[1]) <= ctrl._half_off:
                                continue
                            ox = float(o.position[0])
                            po = ox if fwd else float(road_length - ox)
                            if po > p and p0 - LENGTH <= po <= p1 + LENGTH:
                                stop = min(stop, po - (LENGTH + LENGTH) / 2 - pp.margin - pp.exit_margin)
                    if p + need <= stop:
                        return k
        return -1

    # the single env's own record of a side's decision (it reads only ``decisions`` and ``time``)
    note_decision = NarrowRoadEnv.note_decision

    @property
    def unwrapped(self):
        return self

    # --- step -------------------------------------------------------------------------------------
    def step(self, action):
        if self.road is None:
            raise RuntimeError("call reset() before step()")
        scores = self.scores           # (the episode's list: the frames write the scores into it)
        before = scores[AGENT]
        if self._action_kind == "manoeuvre":
            a = action if type(action) is int else (
                int(np.asarray(action).reshape(-1)[0]) if np.ndim(action) else int(action))
            if not 0 <= a < 4:
                raise ValueError(f"NarrowRoadEnv action must be 0..3 (advance, stay, pull over, return), got {action!r}")
            terminated, truncated = self.manoeuvre_step(a)
        else:
            terminated, truncated = self.manoeuvre_step(action, False)
        if self.observe:               # (the scores are floats: their difference is the float reward)
            return self._observe(), scores[AGENT] - before, terminated, truncated, self._info()
        return None, scores[AGENT] - before, terminated, truncated, self._info()

    def manoeuvre_step(self, action, manoeuvre: bool = True) -> tuple[bool, bool]:
        """:meth:`step` with the manoeuvre ``action`` (an int 0..3, not checked; ``manoeuvre=False``: a
        continuous action) without the observation, the reward and the info: (terminated, truncated) - both
        decisions, the frames, the cells and the episode's end.  The pilot-epoch env steps its held
        manoeuvres through it (and reads the scores, ``outcome`` and :meth:`_info` when it wants them)."""
        ego_ctrl, hum_ctrl = self.controllers
        ego, human = self.cars
        if manoeuvre:
            a = action
            if ego.arrived:
                executed, unavailable = 1, False
            elif type(a) is int and ego_ctrl.mode == ROAD and (a == ADVANCE or a == STAY):
                # Controller.apply's first case (on the road, drive on or stop), its statements
                ego_ctrl.deferred = False
                ego_ctrl.manoeuvre = executed = a
                unavailable = False
            else:
                executed, unavailable = ego_ctrl.apply(a)
            d = self.decisions[AGENT]
            if d is None or d["time"] != self.time:
                # note_decision(AGENT, a, True, None, "env") with this step's executed / unavailable
                self.decisions[AGENT] = {"manoeuvre": a, "label": ACTION_NAMES[a], "executed": executed,
                                         "unavailable": unavailable, "epoch": True, "values": None,
                                         "source": "env", "time": self.time}
            else:
                d["executed"], d["unavailable"] = int(executed), bool(unavailable)
        else:
            u = np.clip(np.asarray(action, dtype=float).reshape(2), -1, 1)
            p = ego_ctrl.p
            ego_ctrl.raw = (float(u[0]) * p.a_max if u[0] >= 0 else float(u[0]) * p.b_max,
                            float(u[1]) * MAX_STEERING_ANGLE)
            executed, unavailable = None, False
        if not human.arrived:
            driver = self.driver
            if type(driver).decide is _GRID_DECIDE:
                # GridDriver.decide (its pilot's move, then env.note_decision) with the executed manoeuvre
                # noted at once: the record note_decision and the lines below would leave
                pilot = driver.pilot
                m, epoch = pilot.decide(self, self._rng)
                if type(m) is int and hum_ctrl.mode == ROAD and (m == ADVANCE or m == STAY):
                    hum_ctrl.deferred = False                 # Controller.apply's first case (as the ego's)
                    hum_ctrl.manoeuvre = h_exec = m
                    h_unav = False
                else:
                    h_exec, h_unav = hum_ctrl.apply(m)
                vals = pilot.values
                m = int(m)
                self.decisions[HUMAN] = {
                    "manoeuvre": m, "label": ACTION_NAMES[m], "executed": int(h_exec),
                    "unavailable": bool(h_unav), "epoch": bool(epoch),
                    "values": None if vals is None else np.asarray(vals, dtype=float).tolist(),
                    "source": self._grid_source, "time": float(self.time)}
            else:
                m = driver.decide(self, self._rng)
                if type(m) is int and hum_ctrl.mode == ROAD and (m == ADVANCE or m == STAY):
                    hum_ctrl.deferred = False                 # Controller.apply's first case, as above
                    hum_ctrl.manoeuvre = h_exec = m
                    h_unav = False
                else:
                    h_exec, h_unav = hum_ctrl.apply(m)
                d = self.decisions[HUMAN]
                source = driver.name
                if d is not None and d["time"] == self.time:
                    d["executed"], d["unavailable"] = int(h_exec), bool(h_unav)
                elif source:
                    # note_decision(HUMAN, m, True, None, driver.name, h_exec, h_unav): the record it makes
                    m = int(m)
                    self.decisions[HUMAN] = {"manoeuvre": m, "label": ACTION_NAMES[m], "executed": int(h_exec),
                                             "unavailable": bool(h_unav), "epoch": True, "values": None,
                                             "source": source, "time": float(self.time)}
                else:
                    self.note_decision(HUMAN, m, True, None, source, h_exec, h_unav)
        self._last_exec = (executed, unavailable)
        self._simulate_frames()
        self.steps += 1
        now, view = self._scene_cells()
        if self._level:
            # Abstraction.update with the default view: the cells are ints already (CellMap.cell, the goal
            # cells, _level_cells), so the tuples are appended as they are
            ab = self.abstraction
            ab.history.append(now)
            ab.predicted.append(view[0])
            ab.own.append(now)
            ab.time = float(self.time)
        else:
            self.abstraction.update(now[0], now[1], self.time, view[0], view[1])
        terminated = self.crashed or (ego.arrived and human.arrived)
        truncated = (not terminated) and self.time >= self._time_limit - 1e-9
        if terminated:
            self.outcome = "collision" if self.crashed else "passed"
        elif truncated:
            self.outcome = "deadlock" if not (ego.arrived or human.arrived) else "timeout"
        self.done = terminated or truncated
        return terminated, truncated

    def _simulate_frames(self) -> None:
        """The step's simulation frames: Road.act (both controllers), Road.step (both cars, then the
        pair's collision test), the clock, the costs, arrivals, the clearance and a crash - the single
        env's frame loop, with the clock, scores and clearance in locals: the fused loops where they apply
        (:meth:`_road_frames`, :meth:`_solo_frames`), else the per-car loop (:meth:`_car_frames`)."""
        ego_ctrl, hum_ctrl = self.controllers
        ego, human = self.cars
        a_on, h_on = not ego.arrived, not human.arrived
        t = self.time
        sa, sh = self.scores
        mg = self.min_gap
        frames = self.frames
        f = 0
        self._still_step = False
        rest = self._rest
        if rest is not None:
            self._rest = None
            if rest == (ego_ctrl.mode, ego_ctrl.deferred, ego_ctrl.bay, ego_ctrl.manoeuvre, ego_ctrl.raw, hum_ctrl.mode,
                        hum_ctrl.deferred, hum_ctrl.bay, hum_ctrl.manoeuvre, hum_ctrl.raw, a_on, h_on):
                # the last step ended at a fixed point of the frame map and the decisions since changed none of
                # its inputs (nothing moves between steps): every frame of this step is that fixed point too
                f = frames
                self._rest = rest
                self._still_step = True
                dt, cost = self.dt, self._cost
                if frames == 5:
                    # the loop below unrolled (a + b + b ... adds left to right: the same sums)
                    t = t + dt + dt + dt + dt + dt
                    if a_on:
                        sa = sa + cost + cost + cost + cost + cost
                    if h_on:
                        sh = sh + cost + cost + cost + cost + cost
                else:
                    for _ in range(frames):
                        t += dt
                        if a_on:
                            sa += cost
                        if h_on:
                            sh += cost
        if f < frames and ego_ctrl.p is hum_ctrl.p:
            if a_on and h_on:
                ma, mh = ego_ctrl.mode, hum_ctrl.mode
                if ma == ROAD and mh == ROAD:
                    f, t, sa, sh, mg, a_on, h_on, stop = self._road_frames(f, t, sa, sh, mg)
                else:
                    park_a = ma != ROAD and _parked(ego_ctrl, ego)
                    park_b = mh != ROAD and _parked(hum_ctrl, human)
                    # a car in a lateral move or holding a return goes through _command itself, in the fused loop
                    gen_a = ma != ROAD and not park_a and not _in_bay(ego_ctrl) and ego_ctrl.raw is None
                    gen_b = mh != ROAD and not park_b and not _in_bay(hum_ctrl) and hum_ctrl.raw is None
                    f, t, sa, sh, mg, a_on, h_on, stop = self._road_frames(f, t, sa, sh, mg, park_a, park_b, gen_a,
                                                                           gen_b)
                if stop:
                    f = frames
            elif a_on or h_on:
                if (ego_ctrl if a_on else hum_ctrl).mode == ROAD:
                    f, t, sa, sh, a_on, h_on, stop = self._solo_frames(f, t, sa, sh, a_on)
                    if stop:
                        f = frames
        if f < frames:
            t, sa, sh, mg = self._car_frames(f, t, sa, sh, mg, a_on, h_on)
        self.time = t
        self.scores[0], self.scores[1] = sa, sh
        self.min_gap = mg

    def _car_frames(self, f: int, t: float, sa: float, sh: float, mg: float, a_on: bool, h_on: bool):
        """Frames ``f + 1 ..`` of the step car by car (:func:`_command`, :func:`_move`, the collision test, the
        clock, costs, arrivals, the clearance, a crash); returns ``(t, sa, sh, mg)``."""
        dt = self.dt
        step_r, arrive_r, crash_r = self._rewards
        cost = self._cost
        goal_a, goal_h = self._goal_x
        vs = self.road.vehicles
        ego_ctrl, hum_ctrl = self.controllers
        ego, human = self.cars
        pa, pb = ego.position, human.position                # [x, y] lists, updated in place
        frames = self.frames
        while f < frames:
            f += 1
            if a_on and h_on:
                still = ego.speed == 0.0 and human.speed == 0.0
                if still:
                    modes = (ego_ctrl.mode, ego_ctrl.deferred, hum_ctrl.mode, hum_ctrl.deferred)
                a_acc, a_st = _command(ego_ctrl, ego, human)
                h_acc, h_st = _command(hum_ctrl, human, ego)
                _move(ego, a_acc, a_st, dt)
                _move(human, h_acc, h_st, dt)
                dx, dy = pb[0] - pa[0], pb[1] - pa[1]
                if not _sqrt(dx * dx + dy * dy) > _NEAR + ego.speed * dt:     # collide()'s pre-check
                    inter, will, tr = collide(pa[0], pa[1], ego.heading, ego.speed, pb[0], pb[1], human.heading,
                                              human.speed, dt)
                    if will:
                        ego.impact = (tr[0] / 2, tr[1] / 2)
                        human.impact = (-tr[0] / 2, -tr[1] / 2)
                        still = False
                    if inter:
                        ego.crashed = human.crashed = True
                # a frame in which neither car moved nor changed mode is a fixed point of the frame map
                # (the commands read nothing else that changes within a step): the rest are alike
                if still:
                    still = (a_acc == 0.0 and a_st == 0.0 and h_acc == 0.0 and h_st == 0.0
                             and modes == (ego_ctrl.mode, ego_ctrl.deferred, hum_ctrl.mode, hum_ctrl.deferred))
                t += dt
                sa += cost
                if pa[0] <= goal_a and not ego.crashed:
                    sa += arrive_r
                    a_on = still = False
                    self._arrived(ego, t)
                sh += cost
                if pb[0] >= goal_h and not human.crashed:
                    sh += arrive_r
                    h_on = still = False
                    self._arrived(human, t)
                if a_on and h_on:         # the clearance while both are on the road (env._clearance; dx, dy are now)
                    gx, gy = abs(dx) - LENGTH, abs(dy) - WIDTH
                    if gx <= 0 and gy <= 0:
                        g = 0.0
                    elif gx <= 0 or gy <= 0:  # hypot(a, 0) = a in any implementation
                        g = gx if gy <= 0 else gy
                    elif gx >= mg or gy >= mg:
                        g = _INF              # hypot(gx, gy) >= max(gx, gy): not a new minimum
                    else:
                        g = float(np.hypot(gx, gy))                 # numpy's, as the single env
                    if g < mg:
                        mg = g
                crashed = ego.crashed or human.crashed
            elif a_on or h_on:
                car = ego if a_on else human
                ctrl = car.pilot
                still = car.speed == 0.0
                if still:
                    modes = (ctrl.mode, ctrl.deferred)
                acc, st = _command(ctrl, car, None)
                _move(car, acc, st, dt)
                if still:
                    still = acc == 0.0 and st == 0.0 and modes == (ctrl.mode, ctrl.deferred)
                t += dt
                if a_on:
                    sa += cost
                    if pa[0] <= goal_a and not ego.crashed:
                        sa += arrive_r
                        a_on = still = False
                        self._arrived(ego, t)
                else:
                    sh += cost
                    if pb[0] >= goal_h and not human.crashed:
                        sh += arrive_r
                        h_on = still = False
                        self._arrived(human, t)
                crashed = car.crashed
            else:
                break
            if crashed:
                self.crashed = True
                if a_on:
                    sa += crash_r
                if h_on:
                    sh += crash_r
                break
            if not vs:
                break
            if still:                     # the remaining frames of this step: only the clock and the costs run
                while f < frames:
                    f += 1
                    t += dt
                    if a_on:
                        sa += cost
                    if h_on:
                        sh += cost
                self._rest = (ego_ctrl.mode, ego_ctrl.deferred, ego_ctrl.bay, ego_ctrl.manoeuvre, ego_ctrl.raw,
                              hum_ctrl.mode, hum_ctrl.deferred, hum_ctrl.bay, hum_ctrl.manoeuvre, hum_ctrl.raw,
                              a_on, h_on)
                break
        return t, sa, sh, mg

    def _road_frames_episode(self) -> tuple:
        """What :meth:`_road_frames` reads of the env, its cars and controllers that stays through an episode
        (the controllers, cars, their lane headings and directions, the control limits), in one tuple keyed on
        the episode's ``controllers`` list (a reset makes a new one)."""
        ego_ctrl, hum_ctrl = ctrls = self.controllers
        ego, human = self.cars
        p = ego_ctrl.p
        b_comf = p.b_comf
        return (ctrls, self.frames, self.dt, self._rewards[1], self._rewards[2], self._cost, self._goal_x[0],
                self._goal_x[1], ego_ctrl, hum_ctrl, ego, human, ego.position, human.position, p, b_comf, p.margin,
                p.tau_acc, p.b_max, p.a_max, 2 * b_comf,           # (2 * b * room is (2 * b) * room)
                _W + p.lat_margin, ego_ctrl._lane_heading, hum_ctrl._lane_heading, ego_ctrl.dir, hum_ctrl.dir)

    def _road_frames(self, f: int, t: float, sa: float, sh: float, mg: float, park_a: bool = False,
                     park_b: bool = False, gen_a: bool = False, gen_b: bool = False):
        """The frames of a step in which both cars are on the road in mode ROAD (neither mode can change
        within the step: the ROAD command changes no mode and the decisions come between steps): the
        statements of :func:`_command` (its ROAD block), :func:`~narrow_road.scenario.kinematics.steering`
        where its angles are tiny, :func:`_move`, the collision test, the clock, the costs, the arrivals and
        the clearance of the frame loop below, fused for the two cars with all the state and constants in
        locals, written back once (generated from one car's statements for the ego and the human).  Runs
        frames ``f + 1 ..`` until the step's last, a crash, an arrival (the loop below goes on with the
        other car) or a fixed point (the rest run as clock and costs; ``_rest`` is set); returns ``(f, t,
        sa, sh, mg, a_on, h_on, stop)``, ``stop``: nothing of this step is left to run.  ``park_a`` /
        ``park_b``: that car stands in its bay instead (:func:`_parked`: its command is (0, 0) every frame,
        it does not move unless an impact moves it, and its mode stays)."""
        k = self._rf_episode
        if k is None or k[0] is not self.controllers:
            k = self._rf_episode = self._road_frames_episode()
        (_, frames, dt, arrive_r, crash_r, cost, goal_a, goal_h, ego_ctrl, hum_ctrl, ego, human, pa, pb, p, b_comf,
         margin, tau, b_max, a_max, two_b, w, lh_a, lh_b, dir_a, dir_b) = k
        (half, behind, near, length, width, half_len, max_speed, min_speed, stopped, inf, sqrt, cos, sin, tan, atan,
         np_atan, np_tan, nkp, kph, pi, two_pi, tiny, saturated, steer_fn, collide_, np_asin, sin_q_up, quarter,
         steer_full, max_steer) = _RF_CONSTANTS
        xa, ya, ha, va = pa[0], pa[1], ego.heading, ego.speed
        xb, yb, hb, vb = pb[0], pb[1], human.heading, human.speed
        tr = self._trig                # the trig of the headings the last fused step left (the same objects)
        if tr is not None and tr[0] is ha and tr[3] is hb:
            ca, sna, cb, snb = tr[1], tr[2], tr[4], tr[5]
        else:
            ca, sna, cb, snb = cos(ha), sin(ha), cos(hb), sin(hb)
        ia, ib = ego.impact, human.impact
        cra, crb = ego.crashed, human.crashed
        raw_a, raw_b = ego_ctrl.raw, hum_ctrl.raw
        if raw_a is not None:
            acc_a, st_a = float(raw_a[0]), float(raw_a[1])
        if raw_b is not None:
            acc_b, st_b = float(raw_b[0]), float(raw_b[1])
        m = ego_ctrl.manoeuvre
        vt0_a = ego_ctrl.cruise if (m == ADVANCE or m == UP) else 0.0
        m = hum_ctrl.manoeuvre
        vt0_b = hum_ctrl.cruise if (m == ADVANCE or m == UP) else 0.0
        env_a = vt0_a > 0 and ego_ctrl.envelope
        env_b = vt0_b > 0 and hum_ctrl.envelope
        tgt_a, tgt_b = ego.target_speed, human.target_speed
        brk_a, brk_b = ego_ctrl.braking, hum_ctrl.braking
        cmd_a = raw_a is None and not park_a and ego_ctrl.mode == ROAD
        cmd_b = raw_b is None and not park_b and hum_ctrl.mode == ROAD
        bay_a = raw_a is None and not park_a and not cmd_a and not gen_a   # in its bay, still moving (_in_bay)
        bay_b = raw_b is None and not park_b and not cmd_b and not gen_b
        if gen_a or gen_b:
            command = _command
            road_len, half_off, exit_margin = float(self.scenario.road_length), ego_ctrl._half_off, p.exit_margin
            boff, lat_tol, v_creep, t_out, clear_min = ego_ctrl._bay_offset, p.lateral_tol, p.v_creep, p.t_out, p.clear_min
            c_clear = p.v_bay ** 2 / (2 * b_comf)
            if gen_a:
                env_a = False
                man_a, genv_a, cruise_a, bk_a = ego_ctrl.manoeuvre, ego_ctrl.envelope, ego_ctrl.cruise, ego_ctrl.bay
                man_go_a = man_a == UP or man_a == ADVANCE
                cv_a = min(cruise_a, p.v_bay)
                if bk_a >= 0:
                    gstop0_a = ego_ctrl.stop_p(bk_a)
                    gbp0_a, gbp1_a = ego_ctrl._bays_p[bk_a]
            if gen_b:
                env_b = False
                man_b, genv_b, cruise_b, bk_b = hum_ctrl.manoeuvre, hum_ctrl.envelope, hum_ctrl.cruise, hum_ctrl.bay
                man_go_b = man_b == UP or man_b == ADVANCE
                cv_b = min(cruise_b, p.v_bay)
                if bk_b >= 0:
                    gstop0_b = hum_ctrl.stop_p(bk_b)
                    gbp0_b, gbp1_b = hum_ctrl._bays_p[bk_b]
        if park_a or bay_a:    # a car in its bay: target 0, no envelope (what _command gives it, every frame)
            acc_a = st_a = tgt_a = 0.0
            brk_a = env_a = False
        if park_b or bay_b:
            acc_b = st_b = tgt_b = 0.0
            brk_b = env_b = False
        if bay_a or bay_b:
            road_len, half_off, exit_margin = float(self.scenario.road_length), ego_ctrl._half_off, p.exit_margin
            boff = ego_ctrl._bay_offset
        if bay_a:
            bk_a, benv_a = ego_ctrl.bay, ego_ctrl.envelope
            if bk_a >= 0:
                stop0_a = ego_ctrl.stop_p(bk_a)
                bp0_a, bp1_a = ego_ctrl._bays_p[bk_a]
        if bay_b:
            bk_b, benv_b = hum_ctrl.bay, hum_ctrl.envelope
            if bk_b >= 0:
                stop0_b = hum_ctrl.stop_p(bk_b)
                bp0_b, bp1_b = hum_ctrl._bays_p[bk_b]
        # far apart, no envelope can cap a speed within this step and the collision test cannot start: each
        # car's speed stays within |v| + a T (|acceleration| <= max(a_max, b_max): the controller's clip, a
        # continuous action's scaling), so the gap closes by at most (|va| + |vb| + 2 a T) T over the step's
        # T; then 2 b room stays above v_t (v_t + 2 |v_other|) + 1e-6 (the envelope's own no-cap test) and
        # the centre distance above the collision pre-check's radius, with 1 m (m^2/s^2) to spare
        far = False
        if ia is None and ib is None:
            span = (frames - f) * dt
            a_top = a_max if a_max > b_max else b_max
            va_top, vb_top = abs(va) + a_top * span, abs(vb) + a_top * span
            closing = (va_top + vb_top) * span
            if env_a and two_b * (dir_a * (xb - xa) - half - margin - closing) > vt0_a * (vt0_a + 2 * vb_top) + 1.0:
                env_a = False
            if env_b and two_b * (dir_b * (xa - xb) - half - margin - closing) > vt0_b * (vt0_b + 2 * va_top) + 1.0:
                env_b = False
            far = abs(xb - xa) - closing > near + va_top * dt + 1.0
        if cmd_a and not env_a:
            tgt_a, brk_a = vt0_a, False
        if cmd_b and not env_b:
            tgt_b, brk_b = vt0_b, False
        a_on = h_on = True
        stop = still = False
        hyp, q_min, q_top = [], inf, inf      # the clearance's candidates (numpy's hypot after the frames)
        while f < frames:
            f += 1
            still = va == 0.0 and vb == 0.0
            # --- Road.act: the ego's command, then the human's (which sees the ego's speed as the ego's
            # command left it: a negative or stopped speed is 0) ---
            if cmd_a:
                if not env_a:
                    # no envelope can cap the speed within this step: the target is the manoeuvre's (tgt_a
                    # and brk_a set before the loop), the statements below without the envelope's
                    if va < stopped:
                        if va < 0:
                            va = 0.0
                        elif vt0_a == 0.0 and 0.0 < va:
                            va = 0.0
                    acc_a = (vt0_a - va) / tau
                    acc_a = -b_max if acc_a < -b_max else (a_max if acc_a > a_max else acc_a)
                    if va <= 0 and acc_a < 0:
                        acc_a = 0.0
                else:
                    v_t = vt0_a
                    if va < 0:
                        va = 0.0
                    hard = brk_a = False
                    if env_a:
                        dx = dir_a * (xb - xa)
                        if not dx <= behind:
                            if abs(yb) < w or abs(yb + 0.5 * (vb * snb)) < w:
                                gap = dx - half
                                room = gap - margin
                                if room <= 0:
                                    v_env = 0.0
                                elif two_b * room > v_t * (v_t + 2 * abs(vb)) + 1e-6:
                                    v_env = inf
                                else:
                                    vo = dir_a * (vb * cb)
                                    if vo < 0:
                                        v_env = -(-vo) + sqrt(vo * vo + two_b * room)
                                    else:
                                        v_env = sqrt(vo * vo + two_b * room)
                                if v_env < v_t:
                                    v_t, brk_a = v_env, True
                                    hard = gap < margin
                    if v_t == 0.0 and 0.0 < va < stopped:
                        va = 0.0
                    acc_a = (v_t - va) / tau
                    acc_a = -b_max if acc_a < -b_max else (a_max if acc_a > a_max else acc_a)
                    if hard:
                        acc_a = -b_max if va > 0 else 0.0
                    if va <= 0 and acc_a < 0:
                        acc_a = 0.0
                    tgt_a = v_t
                if va > 0.05:
                    lat = dir_a * ya
                    if lat == 0.0 and ha == lh_a:
                        st_a = 0.0
                    else:
                        # steering() where its angles are tiny (math's functions: pure floats), else steering()
                        # steering()'s statements (speed > 0.05: not_zero is the speed; asin, tan, atan and sin
                        # of a tiny angle are the angle, see kinematics._TINY; numpy's functions otherwise)
                        c = nkp * lat / va
                        if -tiny < c < tiny:
                            href = lh_a + c
                        elif c > sin_q_up:
                            href = lh_a + quarter
                        elif c < -sin_q_up:
                            href = lh_a + -quarter
                        else:
                            c = float(np_asin(c))
                            href = lh_a + (quarter if c > quarter else (-quarter if c < -quarter else c))
                        c = half_len / va * (kph * (((href - ha) + pi) % two_pi - pi))
                        if -tiny < c < tiny:
                            z = 2 * c
                            st_a = z if -tiny < z < tiny else float(np_atan(z))
                        elif c > steer_full:
                            st_a = max_steer
                        elif c < -steer_full:
                            st_a = -max_steer
                        else:
                            c = float(np_atan(2.0 * float(np_tan(float(np_asin(c))))))
                            st_a = max_steer if c > max_steer else (-max_steer if c < -max_steer else c)
                else:
                    st_a = 0.0
            elif bay_a:
                # _command in mode BAY (no held return): target 0 and the bay's stop (bay_stop_p over the
                # other car, progress), the speed rules, the steering towards the bay's centre line
                p_me = xa if dir_a > 0 else road_len - xa
                d = inf
                if bk_a >= 0:
                    stop = stop0_a
                    if benv_a and yb > half_off:
                        po = xb if dir_a > 0 else road_len - xb
                        if po > p_me and bp0_a - length <= po <= bp1_a + length:
                            stop = min(stop, po - (length + length) / 2 - margin - exit_margin)
                    d = stop - p_me
                if va < 0:
                    va = 0.0
                if 0.0 < va < stopped:
                    va = 0.0
                acc_a = (0.0 - va) / tau
                acc_a = -b_max if acc_a < -b_max else (a_max if acc_a > a_max else acc_a)
                if d < 0:
                    acc_a = -b_max if va > 0 else 0.0
                if va <= 0 and acc_a < 0:
                    acc_a = 0.0
                st_a = steer_fn(va, ha, dir_a * (ya - boff), lh_a) if va > 0.05 else 0.0
            elif gen_a:
                mode = ego_ctrl.mode
                if still:
                    modes_a = (mode, ego_ctrl.deferred)
                if mode == ROAD:
                    # (back on the road within this step) _command itself, on the cars' state of this frame
                    pa[0], pa[1], ego.heading, ego.speed = xa, ya, ha, va
                    pb[0], pb[1], human.heading, human.speed = xb, yb, hb, vb
                    acc_a, st_a = command(ego_ctrl, ego, human)
                    va, tgt_a, brk_a = ego.speed, ego.target_speed, ego_ctrl.braking
                else:
                    # _command of a car in a lateral move, in its bay holding a return, or turning back in: its
                    # statements with road_clear, bay_stop_p, progress and path_gap over the other car inline
                    if mode == TO_BAY:
                        if abs(ya - boff) < lat_tol:
                            ego_ctrl.mode = mode = BAY
                    elif mode == TO_ROAD and abs(ya) < lat_tol:
                        ego_ctrl.mode = mode = ROAD
                        ego_ctrl.bay = -1
                    if genv_a:
                        if ego_ctrl.deferred and (mode == BAY or mode == TO_BAY):
                            factor = 1.0
                        elif mode == TO_ROAD and ya > half_off and man_go_a:
                            factor = 0.5
                        else:
                            factor = 0.0
                        if factor:
                            # Controller.road_clear(factor) with the other car
                            dxr = dir_a * (xb - xa)
                            if dxr < -half - 1.0:
                                clear = True                   # it has passed me
                            elif yb > half_off and (hum_ctrl.mode == BAY or hum_ctrl.mode == TO_BAY):
                                clear = True                   # pulled over and staying there
                            elif abs(dxr) < half + 1.0:
                                clear = False                  # level with me
                            else:
                                towards = -dir_a * (vb * cb)
                                vv = 0.0 if 0.0 > towards else towards
                                cdist = vv * t_out + vv * vv / two_b + c_clear + margin
                                clear = not (dxr - half < factor * (clear_min if clear_min > cdist else cdist))
                            if factor == 1.0:
                                if clear:
                                    ego_ctrl.mode, ego_ctrl.deferred = TO_ROAD, False
                            elif not clear:
                                ego_ctrl.mode, ego_ctrl.deferred = TO_BAY, True
                        mode = ego_ctrl.mode
                    if mode == ROAD:
                        v_t = cruise_a if man_go_a else 0.0
                    elif mode == TO_BAY:
                        v_t = cv_a if man_a != STAY else cv_a * 0.5
                    elif mode == BAY:
                        v_t = 0.0
                    else:
                        v_t = cv_a if man_go_a else v_creep
                    d = inf
                    bay = ego_ctrl.bay
                    if mode != ROAD and bay >= 0:
                        p_me = xa if dir_a > 0 else road_len - xa
                        stop = gstop0_a
                        if (mode == TO_BAY or mode == BAY) and genv_a and yb > half_off:
                            po = xb if dir_a > 0 else road_len - xb            # bay_stop_p: a car in the bay ahead
                            if po > p_me and gbp0_a - length <= po <= gbp1_a + length:
                                c2 = po - (length + length) / 2 - margin - exit_margin
                                if c2 < stop:
                                    stop = c2
                        d = stop - p_me
                        if mode == TO_ROAD or (mode == TO_BAY and d < 0):
                            d += exit_margin
                            if mode == TO_BAY:
                                v_t = v_creep if v_creep < v_t else v_t
                        if mode == TO_ROAD and ya < half_off:
                            d = inf
                        c2 = sqrt(two_b * (0.0 if 0.0 > d else d))
                        v_t = c2 if c2 < v_t else v_t
                    if va < 0:
                        va = 0.0
                    hard = brk_a = False
                    in_bay = mode == TO_BAY or mode == BAY
                    if genv_a and mode != BAY and v_t > 0:
                        dx = dir_a * (xb - xa)                        # path_gap
                        if not dx <= behind:
                            y_ref = boff if in_bay else 0.0
                            if abs(yb - y_ref) < w or abs(yb + 0.5 * (vb * snb) - y_ref) < w:
                                gap, vo = dx - half, dir_a * (vb * cb)
                                room = gap - margin
                                if room <= 0:
                                    v_env = 0.0
                                elif vo < 0:
                                    v_env = -(-vo) + sqrt(vo * vo + two_b * room)
                                else:
                                    v_env = sqrt(vo * vo + two_b * room)
                                if v_env < v_t:
                                    v_t, brk_a = v_env, True
                                    if mode == TO_BAY:
                                        v_t = (v_creep if v_creep > v_t else v_t) if gap > margin / 2 else 0.0
                                    hard = gap < margin
                    if v_t == 0.0 and 0.0 < va < stopped:
                        va = 0.0
                    acc_a = (v_t - va) / tau
                    acc_a = -b_max if acc_a < -b_max else (a_max if acc_a > a_max else acc_a)
                    if d < 0 or hard:
                        acc_a = -b_max if va > 0 else 0.0
                    if va <= 0 and acc_a < 0:
                        acc_a = 0.0
                    tgt_a = v_t
                    if va > 0.05:
                        st_a = steer_fn(va, ha, dir_a * (ya - (boff if in_bay else 0.0)), lh_a)
                    else:
                        st_a = 0.0
                if still and modes_a != (ego_ctrl.mode, ego_ctrl.deferred):
                    still = False
            if cmd_b:
                if not env_b:
                    # no envelope can cap the speed within this step: the target is the manoeuvre's (tgt_b
                    # and brk_b set before the loop), the statements below without the envelope's
                    if vb < stopped:
                        if vb < 0:
                            vb = 0.0
                        elif vt0_b == 0.0 and 0.0 < vb:
                            vb = 0.0
                    acc_b = (vt0_b - vb) / tau
                    acc_b = -b_max if acc_b < -b_max else (a_max if acc_b > a_max else acc_b)
                    if vb <= 0 and acc_b < 0:
                        acc_b = 0.0
                else:
                    v_t = vt0_b
                    if vb < 0:
                        vb = 0.0
                    hard = brk_b = False
                    if env_b:
                        dx = dir_b * (xa - xb)
                        if not dx <= behind:
                            if abs(ya) < w or abs(ya + 0.5 * (va * sna)) < w:
                                gap = dx - half
                                room = gap - margin
                                if room <= 0:
                                    v_env = 0.0
                                elif two_b * room > v_t * (v_t + 2 * abs(va)) + 1e-6:
                                    v_env = inf
                                else:
                                    vo = dir_b * (va * ca)
                                    if vo < 0:
                                        v_env = -(-vo) + sqrt(vo * vo + two_b * room)
                                    else:
                                        v_env = sqrt(vo * vo + two_b * room)
                                if v_env < v_t:
                                    v_t, brk_b = v_env, True
                                    hard = gap < margin
                    if v_t == 0.0 and 0.0 < vb < stopped:
                        vb = 0.0
                    acc_b = (v_t - vb) / tau
                    acc_b = -b_max if acc_b < -b_max else (a_max if acc_b > a_max else acc_b)
                    if hard:
                        acc_b = -b_max if vb > 0 else 0.0
                    if vb <= 0 and acc_b < 0:
                        acc_b = 0.0
                    tgt_b = v_t
                if vb > 0.05:
                    lat = dir_b * yb
                    if lat == 0.0 and hb == lh_b:
                        st_b = 0.0
                    else:
                        # steering() where its angles are tiny (math's functions: pure floats), else steering()
                        # steering()'s statements (speed > 0.05: not_zero is the speed; asin, tan, atan and sin
                        # of a tiny angle are the angle, see kinematics._TINY; numpy's functions otherwise)
                        c = nkp * lat / vb
                        if -tiny < c < tiny:
                            href = lh_b + c
                        elif c > sin_q_up:
                            href = lh_b + quarter
                        elif c < -sin_q_up:
                            href = lh_b + -quarter
                        else:
                            c = float(np_asin(c))
                            href = lh_b + (quarter if c > quarter else (-quarter if c < -quarter else c))
                        c = half_len / vb * (kph * (((href - hb) + pi) % two_pi - pi))
                        if -tiny < c < tiny:
                            z = 2 * c
                            st_b = z if -tiny < z < tiny else float(np_atan(z))
                        elif c > steer_full:
                            st_b = max_steer
                        elif c < -steer_full:
                            st_b = -max_steer
                        else:
                            c = float(np_atan(2.0 * float(np_tan(float(np_asin(c))))))
                            st_b = max_steer if c > max_steer else (-max_steer if c < -max_steer else c)
                else:
                    st_b = 0.0
            elif bay_b:
                # _command in mode BAY (no held return): target 0 and the bay's stop (bay_stop_p over the
                # other car, progress), the speed rules, the steering towards the bay's centre line
                p_me = xb if dir_b > 0 else road_len - xb
                d = inf
                if bk_b >= 0:
                    stop = stop0_b
                    if benv_b and ya > half_off:
                        po = xa if dir_b > 0 else road_len - xa
                        if po > p_me and bp0_b - length <= po <= bp1_b + length:
                            stop = min(stop, po - (length + length) / 2 - margin - exit_margin)
                    d = stop - p_me
                if vb < 0:
                    vb = 0.0
                if 0.0 < vb < stopped:
                    vb = 0.0
                acc_b = (0.0 - vb) / tau
                acc_b = -b_max if acc_b < -b_max else (a_max if acc_b > a_max else acc_b)
                if d < 0:
                    acc_b = -b_max if vb > 0 else 0.0
                if vb <= 0 and acc_b < 0:
                    acc_b = 0.0
                st_b = steer_fn(vb, hb, dir_b * (yb - boff), lh_b) if vb > 0.05 else 0.0
            elif gen_b:
                mode = hum_ctrl.mode
                if still:
                    modes_b = (mode, hum_ctrl.deferred)
                if mode == ROAD:
                    # (back on the road within this step) _command itself, on the cars' state of this frame
                    pa[0], pa[1], ego.heading, ego.speed = xa, ya, ha, va
                    pb[0], pb[1], human.heading, human.speed = xb, yb, hb, vb
                    acc_b, st_b = command(hum_ctrl, human, ego)
                    vb, tgt_b, brk_b = human.speed, human.target_speed, hum_ctrl.braking
                else:
                    # _command of a car in a lateral move, in its bay holding a return, or turning back in: its
                    # statements with road_clear, bay_stop_p, progress and path_gap over the other car inline
                    if mode == TO_BAY:
                        if abs(yb - boff) < lat_tol:
                            hum_ctrl.mode = mode = BAY
                    elif mode == TO_ROAD and abs(yb) < lat_tol:
                        hum_ctrl.mode = mode = ROAD
                        hum_ctrl.bay = -1
                    if genv_b:
                        if hum_ctrl.deferred and (mode == BAY or mode == TO_BAY):
                            factor = 1.0
                        elif mode == TO_ROAD and yb > half_off and man_go_b:
                            factor = 0.5
                        else:
                            factor = 0.0
                        if factor:
                            # Controller.road_clear(factor) with the other car
                            dxr = dir_b * (xa - xb)
                            if dxr < -half - 1.0:
                                clear = True                   # it has passed me
                            elif ya > half_off and (ego_ctrl.mode == BAY or ego_ctrl.mode == TO_BAY):
                                clear = True                   # pulled over and staying there
                            elif abs(dxr) < half + 1.0:
                                clear = False                  # level with me
                            else:
                                towards = -dir_b * (va * ca)
                                vv = 0.0 if 0.0 > towards else towards
                                cdist = vv * t_out + vv * vv / two_b + c_clear + margin
                                clear = not (dxr - half < factor * (clear_min if clear_min > cdist else cdist))
                            if factor == 1.0:
                                if clear:
                                    hum_ctrl.mode, hum_ctrl.deferred = TO_ROAD, False
                            elif not clear:
                                hum_ctrl.mode, hum_ctrl.deferred = TO_BAY, True
                        mode = hum_ctrl.mode
                    if mode == ROAD:
                        v_t = cruise_b if man_go_b else 0.0
                    elif mode == TO_BAY:
                        v_t = cv_b if man_b != STAY else cv_b * 0.5
                    elif mode == BAY:
                        v_t = 0.0
                    else:
                        v_t = cv_b if man_go_b else v_creep
                    d = inf
                    bay = hum_ctrl.bay
                    if mode != ROAD and bay >= 0:
                        p_me = xb if dir_b > 0 else road_len - xb
                        stop = gstop0_b
                        if (mode == TO_BAY or mode == BAY) and genv_b and ya > half_off:
                            po = xa if dir_b > 0 else road_len - xa            # bay_stop_p: a car in the bay ahead
                            if po > p_me and gbp0_b - length <= po <= gbp1_b + length:
                                c2 = po - (length + length) / 2 - margin - exit_margin
                                if c2 < stop:
                                    stop = c2
                        d = stop - p_me
                        if mode == TO_ROAD or (mode == TO_BAY and d < 0):
                            d += exit_margin
                            if mode == TO_BAY:
                                v_t = v_creep if v_creep < v_t else v_t
                        if mode == TO_ROAD and yb < half_off:
                            d = inf
                        c2 = sqrt(two_b * (0.0 if 0.0 > d else d))
                        v_t = c2 if c2 < v_t else v_t
                    if vb < 0:
                        vb = 0.0
                    hard = brk_b = False
                    in_bay = mode == TO_BAY or mode == BAY
                    if genv_b and mode != BAY and v_t > 0:
                        dx = dir_b * (xa - xb)                        # path_gap
                        if not dx <= behind:
                            y_ref = boff if in_bay else 0.0
                            if abs(ya - y_ref) < w or abs(ya + 0.5 * (va * sna) - y_ref) < w:
                                gap, vo = dx - half, dir_b * (va * ca)
                                room = gap - margin
                                if room <= 0:
                                    v_env = 0.0
                                elif vo < 0:
                                    v_env = -(-vo) + sqrt(vo * vo + two_b * room)
                                else:
                                    v_env = sqrt(vo * vo + two_b * room)
                                if v_env < v_t:
                                    v_t, brk_b = v_env, True
                                    if mode == TO_BAY:
                                        v_t = (v_creep if v_creep > v_t else v_t) if gap > margin / 2 else 0.0
                                    hard = gap < margin
                    if v_t == 0.0 and 0.0 < vb < stopped:
                        vb = 0.0
                    acc_b = (v_t - vb) / tau
                    acc_b = -b_max if acc_b < -b_max else (a_max if acc_b > a_max else acc_b)
                    if d < 0 or hard:
                        acc_b = -b_max if vb > 0 else 0.0
                    if vb <= 0 and acc_b < 0:
                        acc_b = 0.0
                    tgt_b = v_t
                    if vb > 0.05:
                        st_b = steer_fn(vb, hb, dir_b * (yb - (boff if in_bay else 0.0)), lh_b)
                    else:
                        st_b = 0.0
                if still and modes_b != (hum_ctrl.mode, hum_ctrl.deferred):
                    still = False
            # --- Road.step: both cars (Vehicle.step: clip_actions, the bicycle, the impact) ---
            ka = acc_a                                            # clip_actions
            if va > max_speed:
                ka = min(ka, 1.0 * (max_speed - va))
            elif va < min_speed:
                ka = max(ka, 1.0 * (min_speed - va))
            if not (va == 0.0 and ka == 0.0 and st_a == 0.0 and ia is None):
                if st_a == 0.0:
                    xa += va * ca * dt
                    ya += va * sna * dt
                else:
                    if -tiny < st_a < tiny:
                        beta = 0.5 * st_a                     # atan(0.5 tan(st)); its sin is itself
                        hbeta = ha + beta
                        xa += va * cos(hbeta) * dt
                        ya += va * sin(hbeta) * dt
                        hn = ha + va * beta / half_len * dt
                    else:
                        beta = saturated.get(st_a)
                        if beta is None:
                            beta = (_atan(1 / 2 * _tan(st_a)) if -_TINY2 < st_a < _TINY2
                                    else float(np_atan(0.5 * float(np_tan(st_a)))))
                        hbeta = ha + beta
                        xa += va * cos(hbeta) * dt
                        ya += va * sin(hbeta) * dt
                        hn = ha + va * sin(beta) / half_len * dt
                    if hn != ha or hn == 0.0:       # (the trig of an unchanged heading is kept; -0.0 is not 0.0)
                        ha = hn
                        ca, sna = cos(hn), sin(hn)
                va = va + ka * dt
                if ia is not None:
                    xa, ya = xa + ia[0], ya + ia[1]
                    cra = True
                    ia = None
            kb = acc_b                                            # clip_actions
            if vb > max_speed:
                kb = min(kb, 1.0 * (max_speed - vb))
            elif vb < min_speed:
                kb = max(kb, 1.0 * (min_speed - vb))
            if not (vb == 0.0 and kb == 0.0 and st_b == 0.0 and ib is None):
                if st_b == 0.0:
                    xb += vb * cb * dt
                    yb += vb * snb * dt
                else:
                    if -tiny < st_b < tiny:
                        beta = 0.5 * st_b                     # atan(0.5 tan(st)); its sin is itself
                        hbeta = hb + beta
                        xb += vb * cos(hbeta) * dt
                        yb += vb * sin(hbeta) * dt
                        hn = hb + vb * beta / half_len * dt
                    else:
                        beta = saturated.get(st_b)
                        if beta is None:
                            beta = (_atan(1 / 2 * _tan(st_b)) if -_TINY2 < st_b < _TINY2
                                    else float(np_atan(0.5 * float(np_tan(st_b)))))
                        hbeta = hb + beta
                        xb += vb * cos(hbeta) * dt
                        yb += vb * sin(hbeta) * dt
                        hn = hb + vb * sin(beta) / half_len * dt
                    if hn != hb or hn == 0.0:       # (the trig of an unchanged heading is kept; -0.0 is not 0.0)
                        hb = hn
                        cb, snb = cos(hn), sin(hn)
                vb = vb + kb * dt
                if ib is not None:
                    xb, yb = xb + ib[0], yb + ib[1]
                    crb = True
                    ib = None
            # --- the pair's collision test ---
            dx, dy = xb - xa, yb - ya
            if not far and not sqrt(dx * dx + dy * dy) > near + va * dt:   # collide()'s pre-check
                inter, will, tr = collide_(xa, ya, ha, va, xb, yb, hb, vb, dt)
                if will:
                    ia = (tr[0] / 2, tr[1] / 2)
                    ib = (-tr[0] / 2, -tr[1] / 2)
                    still = False
                if inter:
                    cra = crb = True
            if still:
                still = acc_a == 0.0 and st_a == 0.0 and acc_b == 0.0 and st_b == 0.0
            # --- the clock, the costs, the arrivals, the clearance ---
            t += dt
            sa += cost
            if xa <= goal_a and not cra:
                sa += arrive_r
                a_on = still = False
            sh += cost
            if xb >= goal_h and not crb:
                sh += arrive_r
                h_on = still = False
            if a_on and h_on:
                gy = abs(dy) - width
                if gy <= 0:                           # (the branches of the loop below, the common one first)
                    g = abs(dx) - length
                    if not g > 0:
                        g = 0.0
                else:
                    gx = abs(dx) - length
                    if gx <= 0:
                        g = gy
                    elif gx >= mg or gy >= mg:
                        g = inf
                    else:
                        # numpy's hypot (as the single env) once, after the frames, for the candidates of the
                        # minimum: sqrt(gx^2 + gy^2) is within 1e-15 of it (relative), so only a pair within
                        # 1e-12 of the smallest such root can hold the minimum
                        q = sqrt(gx * gx + gy * gy)
                        g = inf
                        if not 1e-100 < q < 1e100:
                            g = float(np.hypot(gx, gy))     # (where the squares could lose bits: at once)
                        elif q < q_top:
                            hyp.append((q, gx, gy))
                            if q < q_min:
                                q_min, q_top = q, q * (1 + 1e-12)
                if g < mg:
                    mg = g
            if cra or crb or not (a_on and h_on) or still:
                break
        for q, gx, gy in hyp:
            if q <= q_top:
                g = float(np.hypot(gx, gy))
                if g < mg:
                    mg = g
        # write the state back (the last frame's commands, as the objects would hold them)
        pa[0], pa[1], ego.heading, ego.speed = xa, ya, ha, va
        pb[0], pb[1], human.heading, human.speed = xb, yb, hb, vb
        self._trig = (ha, ca, sna, hb, cb, snb)
        ego.acc, ego.steer, human.acc, human.steer = ka, st_a, kb, st_b
        ego.impact, human.impact, ego.crashed, human.crashed = ia, ib, cra, crb
        if raw_a is None:
            ego.target_speed, ego_ctrl.braking = tgt_a, brk_a
        if raw_b is None:
            human.target_speed, hum_ctrl.braking = tgt_b, brk_b
        if not a_on:
            self._arrived(ego, t)
        if not h_on:
            self._arrived(human, t)
        if cra or crb:
            self.crashed = True
            if a_on:
                sa += crash_r
            if h_on:
                sh += crash_r
            return f, t, sa, sh, mg, a_on, h_on, True
        if still:                     # a fixed point: the remaining frames run as the clock and the costs
            while f < frames:
                f += 1
                t += dt
                sa += cost
                sh += cost
            self._rest = (ego_ctrl.mode, ego_ctrl.deferred, ego_ctrl.bay, ego_ctrl.manoeuvre, ego_ctrl.raw,
                          hum_ctrl.mode, hum_ctrl.deferred, hum_ctrl.bay, hum_ctrl.manoeuvre, hum_ctrl.raw,
                          a_on, h_on)
            return f, t, sa, sh, mg, a_on, h_on, True
        return f, t, sa, sh, mg, a_on, h_on, False

    def _solo_frames(self, f: int, t: float, sa: float, sh: float, a_on: bool):
        """The frames of a step with one car on the road, in mode ROAD (the other has arrived): the one-car
        branch of the frame loop (:func:`_command`'s ROAD block without another car, :func:`~narrow_road.
        scenario.kinematics.steering` inlined where its angles are tiny, :func:`_move`, the clock, the car's
        costs and arrival) in locals, as :meth:`_road_frames` does for two; the same end cases (an arrival
        ends the step's frames, as the loop's ``if not vs: break``).  Returns ``(f, t, sa, sh, a_on, h_on,
        stop)``."""
        frames, dt = self.frames, self.dt
        step_r, arrive_r, crash_r = self._rewards
        cost = self._cost
        side = AGENT if a_on else HUMAN
        car, ctrl = self.cars[side], self.controllers[side]
        goal = self._goal_x[side]
        p = ctrl.p
        tau, b_max, a_max = p.tau_acc, p.b_max, p.a_max
        half_len, max_speed, min_speed, stopped = LENGTH / 2, MAX_SPEED, MIN_SPEED, STOPPED
        cos, sin, asin, tan, atan, np_atan, np_tan = _cos, _sin, math.asin, math.tan, math.atan, np.arctan, np.tan
        nkp, kph, pi, two_pi, tiny = -KP_LATERAL, KP_HEADING, math.pi, 2 * math.pi, _TINY
        saturated, steer_fn = _SATURATED, steering
        pos = car.position
        x, y, h, v = pos[0], pos[1], car.heading, car.speed
        ch, sh_ = cos(h), sin(h)
        imp, cr = car.impact, car.crashed
        raw = ctrl.raw
        if raw is not None:
            acc, st = float(raw[0]), float(raw[1])
        m = ctrl.manoeuvre
        vt0 = ctrl.cruise if (m == ADVANCE or m == UP) else 0.0
        lh, d = ctrl._lane_heading, ctrl.dir
        tgt, brk = car.target_speed, ctrl.braking
        ego_side = side == AGENT
        on = True
        still = False
        score = sa if ego_side else sh
        while f < frames:
            f += 1
            still = v == 0.0
            if raw is None:
                v_t = vt0
                if v < 0:
                    v = 0.0
                brk = False
                if v_t == 0.0 and 0.0 < v < stopped:
                    v = 0.0
                acc = (v_t - v) / tau
                acc = -b_max if acc < -b_max else (a_max if acc > a_max else acc)
                if v <= 0 and acc < 0:
                    acc = 0.0
                tgt = v_t
                if v > 0.05:
                    lat = d * y
                    if lat == 0.0 and h == lh:
                        st = 0.0
                    else:
                        c = nkp * lat / v
                        if -tiny < c < tiny:
                            # (asin, tan, atan and sin of a tiny angle are the angle: see kinematics._TINY)
                            c = half_len / v * (kph * (((lh + c) - h + pi) % two_pi - pi))
                            if -tiny < c < tiny:
                                z = 2 * c
                                st = z if -tiny < z < tiny else float(np_atan(z))
                            else:
                                st = steer_fn(v, h, lat, lh)
                        else:
                            st = steer_fn(v, h, lat, lh)
                else:
                    st = 0.0
            k = acc                                               # clip_actions
            if v > max_speed:
                k = min(k, 1.0 * (max_speed - v))
            elif v < min_speed:
                k = max(k, 1.0 * (min_speed - v))
            if not (v == 0.0 and k == 0.0 and st == 0.0 and imp is None):
                if st == 0.0:
                    x += v * ch * dt
                    y += v * sh_ * dt
                else:
                    if -tiny < st < tiny:
                        beta = 0.5 * st                       # atan(0.5 tan(st)); its sin is itself
                        hbeta = h + beta
                        x += v * cos(hbeta) * dt
                        y += v * sin(hbeta) * dt
                        hn = h + v * beta / half_len * dt
                    else:
                        beta = saturated.get(st)
                        if beta is None:
                            beta = (_atan(1 / 2 * _tan(st)) if -_TINY2 < st < _TINY2
                                    else float(np_atan(0.5 * float(np_tan(st)))))
                        hbeta = h + beta
                        x += v * cos(hbeta) * dt
                        y += v * sin(hbeta) * dt
                        hn = h + v * sin(beta) / half_len * dt
                    if hn != h or hn == 0.0:         # (the trig of an unchanged heading is kept; -0.0 is not 0.0)
                        h = hn
                        ch, sh_ = cos(hn), sin(hn)
                v = v + k * dt
                if imp is not None:
                    x, y = x + imp[0], y + imp[1]
                    cr = True
                    imp = None
            if still:
                still = acc == 0.0 and st == 0.0
            t += dt
            score += cost
            if (x <= goal if ego_side else x >= goal) and not cr:
                score += arrive_r
                on = still = False
            if cr or not on or still:
                break
        pos[0], pos[1], car.heading, car.speed = x, y, h, v
        car.acc, car.steer, car.impact, car.crashed = k, st, imp, cr
        if raw is None:
            car.target_speed, ctrl.braking = tgt, brk
        stop = True
        if not on:
            self._arrived(car, t)
        elif cr:
            self.crashed = True
            score += crash_r
        elif still:                   # a fixed point: the remaining frames run as the clock and the costs
            while f < frames:
                f += 1
                t += dt
                score += cost
            ego_ctrl, hum_ctrl = self.controllers
            self._rest = (ego_ctrl.mode, ego_ctrl.deferred, ego_ctrl.bay, ego_ctrl.manoeuvre, ego_ctrl.raw,
                          hum_ctrl.mode, hum_ctrl.deferred, hum_ctrl.bay, hum_ctrl.manoeuvre, hum_ctrl.raw,
                          ego_side, not ego_side)
        else:
            stop = False
        if ego_side:
            return f, t, score, sh, on, False, stop
        return f, t, sa, score, False, on, stop

    def _arrived(self, car: FastCar, time: float) -> None:
        car.arrived = True
        car.arrival_time = time
        self.road.vehicles.remove(car)
        if not self.first:
            self.first = car.name

    # --- observation / info -----------------------------------------------------------------------
    def _kinematics(self) -> list[float]:
        """The 14 kinematics features (both cars, clipped to [-1, 1]) in float64, memoised with the cells."""
        kin = self._memo_kin           # (reset with the cells by _scene_cells, which reset and step call first)
        if kin is not None:
            return kin
        vals = []
        lx, sx, ly, sy, lvx, svx, lvy, svy = self._scale_flat
        tr = self._trig                # the cos / sin the fused loop kept of the headings it wrote (the same objects)
        for i, car in enumerate(self.cars):
            if car.arrived:
                vals += _ZEROS7
                continue
            h, v = car.heading, car.speed
            if tr is not None and tr[3 * i] is h:
                c, s = tr[3 * i + 1], tr[3 * i + 2]
            else:
                c, s = _cos(h), _sin(h)
            pos = car.position
            zx = 2.0 * (pos[0] - lx) / sx - 1.0
            zy = 2.0 * (pos[1] - ly) / sy - 1.0
            zvx = 2.0 * (v * c - lvx) / svx - 1.0
            zvy = 2.0 * (v * s - lvy) / svy - 1.0
            vals += (1.0, -1.0 if zx < -1.0 else (1.0 if zx > 1.0 else zx),
                     -1.0 if zy < -1.0 else (1.0 if zy > 1.0 else zy),
                     -1.0 if zvx < -1.0 else (1.0 if zvx > 1.0 else zvx),
                     -1.0 if zvy < -1.0 else (1.0 if zvy > 1.0 else zvy),
                     -1.0 if c < -1.0 else (1.0 if c > 1.0 else c), -1.0 if s < -1.0 else (1.0 if s > 1.0 else s))
        self._memo_kin = vals
        return vals

    def _observe(self):
        vals = self._kinematics()
        ab = self.abstraction
        hist = ab.history
        a, h = hist[-1]
        ap, hp = hist[0] if len(hist) > ab.lag else (NONE, NONE)
        last = self.n_slots - 1
        t = self.time / self._time_limit
        t = 1.0 if t > 1.0 else t
        if self._obs_kind == "dict":
            slots = [c if c != NONE else last for c in (a, h, ap, hp)]
            return {"kinematics": np.array(vals, np.float32).reshape(2, 7), "cells": np.array(slots, np.int64),
                    "time": np.array([t], dtype=np.float32)}
        at = (a, h, ap, hp)
        hot = self._obs_hot
        if hot is None or hot[0] != at:
            # the cells' one-hot (zeros elsewhere), kept while the cells stay
            n = self.n_slots
            arr = self._flat_zero.copy()
            arr[14 + (a if a != NONE else last)] = 1.0
            arr[14 + n + (h if h != NONE else last)] = 1.0
            arr[14 + 2 * n + (ap if ap != NONE else last)] = 1.0
            arr[14 + 3 * n + (hp if hp != NONE else last)] = 1.0
            hot = self._obs_hot = (at, arr)
            self._obs_tmpl = None
        tmpl = self._obs_tmpl
        if tmpl is not None and tmpl[0] is vals:
            # the same kinematics and cells as the last observation (a step of standing cars): the template of
            # both, built at the second such observation
            base = tmpl[1]
            if base is None:
                base = hot[1].copy()
                _PACK_KIN(base, 0, *vals)
                self._obs_tmpl = (vals, base)
            out = base.copy()
        else:
            out = hot[1].copy()
            _PACK_KIN(out, 0, *vals)
            self._obs_tmpl = (vals, None)
        out[-1] = t
        return out

    def _info(self) -> dict:
        executed, unavailable = self._last_exec
        scores = self.scores
        if not self.observe:        # without observations nobody acts on the mask: action_masks() has it
            return {"time": self.time, "agent_score": scores[0], "human_score": scores[1], "outcome": self.outcome,
                    "first": self.first, "executed_action": executed, "action_unavailable": unavailable,
                    "crashed": self.crashed, "min_gap": self.min_gap}
        self._mask()
        arr = self._mask_arr
        if arr is None:            # (one int8 array per mask, shared by the envs: only its copies leave)
            key = tuple(self._mask_list)
            arr = _MASK_INT8.get(key)
            if arr is None:
                arr = _MASK_INT8[key] = np.array(key, np.int8)
            self._mask_arr = arr
        return {"time": self.time, "agent_score": scores[0], "human_score": scores[1], "outcome": self.outcome,
                "first": self.first, "executed_action": executed, "action_unavailable": unavailable,
                "crashed": self.crashed, "min_gap": self.min_gap, "action_mask": arr.copy()}

    def close(self):
        self.road = None


_GRID_DECIDE = GridDriver.decide

__all__ = ["FastRoadEnv", "FastCar"]
