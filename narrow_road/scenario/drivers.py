"""Human-like drivers for the oncoming car: scripted in continuous terms, or any grid player lifted.

Every driver decides one manoeuvre (the grid's action codes) per env step and hands it to the same
:class:`~narrow_road.scenario.controller.Controller` as the ego.  Scripted drivers see the scene through
:func:`perceive` - bumper gap, closing speed, time to collision, whether the other car is in their path
or pulled over - the other car *delayed by a reaction time* (their own motion is known at once) and
with multiplicative noise on the gap and additive noise on the closing speed.  Their parameters are drawn per episode from a population range (like the
grid populations) unless fixed by the caller:

* ``yielder`` - yields early: once the oncoming car is within ``yield_dist`` metres or ``ttc_yield``
  seconds it heads for the nearest bay between the two cars, pulls in, and returns once the other has
  passed (or after ``patience`` seconds when the other also waits in a bay); with no bay between them it
  stops and waits.
* ``pusher`` - never yields: drives at ``v0`` and only brakes when the car ahead in its path is closer
  than ``ttc_brake`` seconds, or than its stopping distance (reaction + braking at 4 m/s^2 + ``s0``) -
  it stops for a standing car but not for an oncoming one until late, so two pushers end nose to nose,
  or crash when slow to react.
* ``tom`` (theory of mind) - holds a belief that the ego yields, starting at ``prior`` and updated from
  the ego's motion each step (braking, slow, or moving towards a bay: evidence of yielding; cruising
  while closing in: evidence of pushing, step size ``rate``); pushes while the belief exceeds
  ``threshold``, otherwise yields like the yielder.
* ``mixed`` - a population: each episode draws one of yielder / pusher / tom with weights ``w_yielder``,
  ``w_pusher``, ``w_tom``, then that driver's parameters.
* ``grid:SPEC`` - any grid player (``make_humans`` SPEC, ``make_agent`` SPEC, ``table:PATH#NAME``, or a
  scenario policy name) driving through the abstraction and the controller (:class:`GridPilot`).
  The default oncoming driver everywhere a driver is optional (``narrow_road.scenario.DEFAULT_DRIVER``) is ``grid:study``:
  the study's people as the validated humans SPEC ``study`` models them, lifted through the grid pilot.

:func:`make_driver` builds one from a name and params; unknown names and bad params raise
:class:`DriverError` listing the valid ones.
"""
from __future__ import annotations

from collections import deque
import math
from math import cos as _cos, inf as _INF, sin as _sin
from typing import NamedTuple

import numpy as np

from narrow_road.grid.rules import ADVANCE, AGENT, DOWN, HUMAN, STAY, UP, GridConfig
from narrow_road.policy import Policy
from narrow_road.registry import SpecError, make_agent, make_humans, valid_forms
from narrow_road.scenario.controller import BAY, ROAD, TO_BAY, TO_ROAD
from narrow_road.scenario.pilot import GridPilot
from narrow_road.scenario.policies import BayCareful, LOCAL_POLICIES, PushWait, ReadMotion, local_policy


class DriverError(ValueError):
    """An unknown driver name or bad driver parameters; the message lists the valid ones."""


class Perception(NamedTuple):
    """What a driver sees of the other car (from its own side); a named tuple (made and read each step)."""

    present: bool        # the other car is still on the road
    gap: float           # bumper gap along my direction [m] (inf when absent; negative once level)
    ahead: float         # signed centre distance along my direction [m]
    closing: float       # closing speed [m/s] (positive: getting closer)
    ttc: float           # time to collision [s] (inf unless in my path and closing)
    in_path: bool        # laterally overlapping my lane
    passed: bool         # the other is behind me or gone
    pulled: bool         # the other is (mostly) in a bay
    other_speed: float
    other_acc: float     # the other's commanded acceleration (brake lights)
    other_lateral: float  # the other's lateral speed towards the bays [m/s]
    my_speed: float
    my_p: float          # my progress [m]


def _as_perception(fields: tuple) -> Perception:
    """The :class:`Perception` of a plain tuple of its fields (tuple.__new__: no per-field call)."""
    return _tuple_new(Perception, fields)


_tuple_new = tuple.__new__


def _sense(env, side: int) -> tuple:
    """:func:`perceive`'s fields as a plain tuple (in :class:`Perception`'s order), noise-free: the
    drivers' per-step view without building an object (each car's velocity read once)."""
    cars = env.cars
    me, other = cars[side], cars[1 - side]
    my_speed = float(me.speed)
    if other.arrived or other not in env.road.vehicles:
        return (False, _INF, _INF, 0.0, _INF, False, True, False, 0.0, 0.0, 0.0, my_speed,
                env.controllers[side].progress())
    d = -1.0 if side == AGENT else 1.0
    po, pm = other.position, me.position
    dx = d * float(po[0] - pm[0])
    gap = dx - me.LENGTH
    vm, vo = me.velocity, other.velocity
    closing = d * float(vm[0]) - d * float(vo[0])
    in_path = abs(float(po[1] - pm[1])) < me.WIDTH + 0.5
    ttc = gap / closing if (in_path and closing > 0.05 and dx > 0) else _INF
    return (True, gap, dx, closing, 0.0 if 0.0 > ttc else ttc, in_path,         # (max(ttc, 0.0))
            dx < -me.LENGTH, float(po[1]) > env.scenario.bay_offset / 2, float(other.speed),
            float(other.action.get("acceleration", 0.0)), float(vo[1]), my_speed,
            env.controllers[side].progress())


def perceive(env, side: int) -> Perception:
    """The other car as seen by ``side`` in ``env`` (a NarrowRoadEnv, unwrapped), noise-free."""
    return _as_perception(_sense(env, side))


def _bay_between(env, side: int, per: tuple) -> tuple[int, float]:
    """(bay index, distance to its entry) of the nearest bay ahead of me and before the other car;
    (-1, inf) if none. The entry distance is negative when I am already beside the bay.  ``per``: a
    :class:`Perception` or its plain tuple (read by position)."""
    ctrl = env.controllers[side]
    best, best_d = -1, _INF
    present, my_p = per[0], per[12]
    beyond = my_p + per[2]                      # (the other car's progress: my_p + ahead)
    for k, (p0, _) in enumerate(ctrl._bays_p):
        d_entry = p0 - my_p
        if ctrl.stop_p(k) - my_p < 4.0:      # already past the usable part
            continue
        if present and p0 > beyond:   # beyond the other car
            continue
        if d_entry < best_d:
            best, best_d = k, d_entry
    return best, best_d


_NOISE_BLOCK = 128     # noisy perceptions drawn ahead at a time (two standard normals each; most episodes: one block)


class Driver:
    """Base of the drivers; subclasses define PARAMS (population ranges) and ``_decide``."""

    name = "driver"
    envelope = False   # scripted drivers brake by their own (delayed, noisy) perception, no envelope
    PARAMS: dict[str, tuple[float, float]] = {}
    COMMON = {"reaction": (0.3, 0.9), "noise": (0.0, 0.15)}
    _cars = None       # the cars :meth:`_bind` looked up the episode's view for (None: not yet)

    def __init__(self, params: dict | None = None):
        self.ranges = {**self.COMMON, **self.PARAMS}
        self.fixed: dict[str, float] = {}
        for k, v in (params or {}).items():
            if k not in self.ranges:
                raise DriverError(f"driver {self.name!r} has no parameter {k!r}; valid: "
                                  f"{', '.join(sorted(self.ranges))}")
            if isinstance(v, (list, tuple)) and len(v) == 2:
                lo, hi = float(v[0]), float(v[1])
                if not (np.isfinite(lo) and np.isfinite(hi) and 0 <= lo <= hi):
                    raise DriverError(f"driver {self.name!r} parameter {k!r}: range must be 0 <= lo <= hi, got {v!r}")
                self.ranges[k] = (lo, hi)
            else:
                try:
                    f = float(v)
                except (TypeError, ValueError):
                    raise DriverError(f"driver {self.name!r} parameter {k!r} must be a number or a "
                                      f"[lo, hi] range, got {v!r}") from None
                if not np.isfinite(f) or f < 0:
                    raise DriverError(f"driver {self.name!r} parameter {k!r} must be a finite number >= 0, got {v!r}")
                self.fixed[k] = f
        self.values: dict[str, float] = {}

    @property
    def cruise(self) -> float | None:
        return self.values.get("v0")

    def _draw_values(self, rng: np.random.Generator) -> dict[str, float]:
        """This episode's parameters: the fixed ones, the others uniform in their ranges.  Every parameter
        draws, fixed or not, in the ranges' order: ``rng.uniform(lo, hi)`` each, which is numpy's
        ``lo + (hi - lo) * u`` of one ``rng.random()`` - here one ``rng.random(n)`` for all (the same numbers)."""
        ranges, fixed = self.ranges, self.fixed
        if not ranges:
            return {}
        drawn = rng.random(len(ranges)).tolist()
        return {k: fixed.get(k, lo + (hi - lo) * u) for (k, (lo, hi)), u in zip(ranges.items(), drawn)}

    def reset(self, env, side: int, rng: np.random.Generator) -> None:
        self.side = side
        self.values = self._draw_values(rng)
        self._delay = max(0, int(round(self.values["reaction"] / env.step_seconds)))
        self._memory: deque[tuple | None] = deque(maxlen=self._delay + 1)     # (see :meth:`_perceived`)
        self._wait = 0.0
        # the perception noise: the two normals a noisy perception draws (gap, then closing speed) are drawn
        # ahead in blocks from the generator ``perceived`` is given - the same numbers in the same order,
        # as nothing else draws from the episode's driver generator between its perceptions - and kept as
        # the gap's factor and the closing speed's offset (numpy's exp, as one draw at a time had it)
        self._noise = self.values["noise"]
        self._z_rng = None          # (the block is drawn at the first noisy perception)
        self._z_gap: list[float] = []
        self._z_closing: list[float] = []
        self._z_at = 0
        self._cars = None           # (:meth:`_bind` at the first perception)

    def _draw_noise(self, rng: np.random.Generator) -> None:
        """The next block of the perception noise from ``rng``: for each of the next noisy perceptions the gap's
        factor ``exp(rng.normal(0, noise))`` and the closing speed's offset ``rng.normal(0, 2 * noise)``, from
        one call's standard normals (``rng.normal(0, s)`` is ``0.0 + s * standard_normal``: the same floats)."""
        noise = self._noise
        z = rng.standard_normal(2 * _NOISE_BLOCK).reshape(-1, 2)
        self._z_gap = np.exp(0.0 + noise * np.ascontiguousarray(z[:, 0])).tolist()
        self._z_closing = (0.0 + (2 * noise) * z[:, 1]).tolist()
        self._z_rng, self._z_at = rng, 0

    def perceived(self, env, rng: np.random.Generator) -> Perception:
        return _as_perception(self._perceived(env, rng))

    def _bind(self, env) -> None:
        """What :meth:`_perceived` and the rules read of ``env`` in this episode, looked up once (at the first
        perception after a reset, or of another env's cars): the two cars, my controller, the road, the
        scene's constants, and the episode's parameters with their defaults (``values`` is the episode's
        parameters from :meth:`reset` on)."""
        cars = env.cars
        side = self.side
        me, other = cars[side], cars[1 - side]
        ctrl = env.controllers[side]
        self._cars, self._me, self._other, self._ctrl, self._road = cars, me, other, ctrl, env.road
        # a fast-path car (plain floats: ``speed``, ``heading``, its last ``acc``) is read without its
        # ``velocity`` / ``action`` properties - their own statements (v cos h, v sin h; the acceleration)
        self._plain = getattr(type(me), "PLAIN_FLOATS", False) and getattr(type(other), "PLAIN_FLOATS", False)
        self._dir = -1.0 if side == AGENT else 1.0
        self._length = me.LENGTH
        self._lane_w = me.WIDTH + 0.5
        self._pulled_y = env.scenario.bay_offset / 2
        self._fwd, self._road_length = ctrl.dir > 0, ctrl.cfg.road_length       # Controller.progress
        self._step_s = env.step_seconds
        v = self.values
        self._s0 = v.get("s0", 3.0)
        self._react_step = v["reaction"] + env.step_seconds
        self._ttc_brake = v.get("ttc_brake", 1.5)
        self._yield_dist = v.get("yield_dist", 60.0)
        self._ttc_yield = v.get("ttc_yield", 5.0)
        self._patience = v.get("patience", 4.0)
        self._speed_limit = env.scenario.speed_limit
        # what _perceived reads each step, in one tuple (one load and unpack instead of an attribute each)
        self._seen_by = (me, other, self._plain, self._fwd, self._road_length, self._dir, self._lane_w,
                         self._pulled_y, self._length, self._memory)

    def _perceived(self, env, rng: np.random.Generator) -> tuple:
        """:meth:`perceived` as a :func:`_sense` tuple: :func:`_sense`'s statements on the bound cars, the
        noise, then the reaction delay."""
        if env.cars is not self._cars:
            self._bind(env)
        me, other, plain, fwd, road_length, d, lane_w, pulled_y, length, mem = self._seen_by
        pm = me.position
        x = pm[0]
        if plain:               # :func:`_sense`'s statements where every value read is a float already
            my_speed = me.speed
            my_p = x if fwd else road_length - x                                    # Controller.progress()
            present = not (other.arrived or other not in self._road.vehicles)
            if present:
                po = other.position
                dx = d * (po[0] - x)
                so, ho = other.speed, other.heading
                vo1 = so * _sin(ho)
                closing = d * (my_speed * _cos(me.heading)) - d * (so * _cos(ho))
                in_path = abs(po[1] - pm[1]) < lane_w
                pulled, other_speed, o_acc = po[1] > pulled_y, so, float(other.acc)
        else:
            my_speed = float(me.speed)
            my_p = float(x) if fwd else float(road_length - x)
            present = not (other.arrived or other not in self._road.vehicles)
            if present:
                po = other.position
                dx = d * float(po[0] - x)
                vm, vo = me.velocity, other.velocity
                vo1 = float(vo[1])
                closing = d * float(vm[0]) - d * float(vo[0])
                in_path = abs(float(po[1] - pm[1])) < lane_w
                pulled, other_speed = float(po[1]) > pulled_y, float(other.speed)
                o_acc = float(other.action.get("acceleration", 0.0))
        # the memory keeps what the delayed view reads of each perception (None: the other car absent):
        # (gap, ahead, closing, in_path, pulled, other_speed, other_acc, other_lateral, my_speed, my_p), noise applied
        if not present:
            mem.append(None)
            old = mem[0]
            if old is None:
                return (False, _INF, _INF, 0.0, _INF, False, True, False, 0.0, 0.0, 0.0, my_speed, my_p)
        else:
            gap = seen_gap = dx - length
            seen_closing = closing
            if self._noise > 0:
                i = self._z_at
                if rng is not self._z_rng or i >= _NOISE_BLOCK:      # (a block used up, or another generator)
                    self._draw_noise(rng)
                    i = 0
                self._z_at = i + 1
                seen_gap = gap * self._z_gap[i]
                seen_closing = closing + self._z_closing[i]
            seen = (seen_gap, dx, seen_closing, in_path, pulled, other_speed, o_acc, vo1, my_speed, my_p)
            mem.append(seen)
            old = mem[0]
            if old is seen or old is None:      # no delay (yet), or the other car absent then: seen as it is now
                ttc = gap / closing if (in_path and closing > 0.05 and dx > 0) else _INF
                if ttc < 0.0:
                    ttc = 0.0                                                        # (max(ttc, 0.0))
                if self._noise > 0 and in_path and seen_closing > 0.05 and dx > 0:
                    ttc = max(seen_gap, 0.0) / seen_closing
                return (True, seen_gap, dx, seen_closing, ttc, in_path, dx < -length, pulled, other_speed,
                        o_acc, vo1, my_speed, my_p)
        # the other car is seen with the reaction delay, my own motion is known now
        moved = my_p - old[9]
        gap, ahead = old[0] - moved, old[1] - moved
        closing = old[2] + (my_speed - old[8])
        in_path = old[3]
        ttc = max(gap, 0.0) / closing if (in_path and closing > 0.05 and ahead > 0) else _INF
        return (True, gap, ahead, closing, ttc, in_path, ahead < -length, old[4], old[5], old[6], old[7],
                my_speed, my_p)

    def decide(self, env, rng: np.random.Generator) -> int:
        return int(self._decide(env, _tuple_new(Perception, self._perceived(env, rng)), rng))

    def _decide(self, env, per: Perception, rng) -> int:  # pragma: no cover
        raise NotImplementedError

    # shared behaviours (``per``: a Perception, or its plain tuple)
    def _push(self, env, per: tuple) -> int:
        if env.cars is not self._cars:      # (called without a perception of this episode first)
            self._bind(env)
        mode = self._ctrl.mode
        if mode == BAY or mode == TO_BAY:
            return UP
        (present, gap, ahead, closing, ttc, in_path, passed, pulled, other_speed, other_acc, other_lateral,
         my_speed, my_p) = per
        if passed or not in_path:
            return ADVANCE
        if my_speed < 0.3 and other_speed < 0.3 and gap < 15.0:
            return STAY              # do not creep up on a standing car
        v = my_speed if my_speed > 3.0 else 3.0   # a standing car creeps on only with room for a creep speed
        stop_dist = self._s0 + v * self._react_step + v * v / (2 * 4.0)
        if ttc < self._ttc_brake or gap < stop_dist:
            return STAY
        return ADVANCE

    def _yield(self, env, per: tuple) -> int:
        if env.cars is not self._cars:
            self._bind(env)
        ctrl = self._ctrl
        mode = ctrl.mode
        (present, gap, ahead, closing, ttc, in_path, passed, pulled, other_speed, other_acc, other_lateral,
         my_speed, my_p) = per
        if mode == BAY or mode == TO_BAY:
            if passed:
                return UP
            if pulled and other_speed < 0.3:
                self._wait += self._step_s
                if self._wait > self._patience:
                    return UP
            else:
                self._wait = 0.0
            return DOWN if mode == TO_BAY else STAY
        if mode == TO_ROAD:
            return UP if (passed or pulled or gap > 25) else DOWN
        if passed or pulled:
            return ADVANCE
        if not (gap < self._yield_dist or ttc < self._ttc_yield):
            return ADVANCE
        if ctrl.down_reachable() >= 0:
            return DOWN
        k, d_entry = _bay_between(env, self.side, per)
        if k >= 0 and d_entry > -2.0:
            # approach the bay; brake in time when it is close so that pulling in stays possible
            v = my_speed
            if d_entry < v * v / (2 * 3.0) + 2.0 and v > 5.0:
                return STAY
            return ADVANCE if gap > 2 * d_entry + 8 else STAY
        if k >= 0:   # beside the bay but too fast: stop, then pull in
            return STAY
        return STAY if gap < self._yield_dist else ADVANCE

    def grid_proxy(self, grid: GridConfig) -> Policy:  # pragma: no cover - overridden
        raise NotImplementedError

    def describe(self) -> dict:
        return {"driver": self.name, **{k: round(v, 4) for k, v in self.values.items()}}


class Pusher(Driver):
    name = "pusher"
    PARAMS = {"v0": (9.0, 10.0), "ttc_brake": (1.0, 2.0), "s0": (2.0, 4.0)}

    def decide(self, env, rng):
        return self._push(env, self._perceived(env, rng))

    def _decide(self, env, per, rng):
        return self._push(env, per)

    def grid_proxy(self, grid):
        return PushWait()


class Yielder(Driver):
    name = "yielder"
    PARAMS = {"v0": (7.0, 10.0), "yield_dist": (40.0, 80.0), "ttc_yield": (3.0, 6.0), "patience": (3.0, 6.0)}

    def decide(self, env, rng):
        return self._yield(env, self._perceived(env, rng))

    def _decide(self, env, per, rng):
        return self._yield(env, per)

    def grid_proxy(self, grid):
        return BayCareful()


class TheoryOfMind(Driver):
    """Belief b = P(the ego yields), a logit updated from the ego's observed motion each step."""

    name = "tom"
    PARAMS = {"v0": (8.0, 10.0), "prior": (0.2, 0.8), "rate": (0.2, 0.8), "threshold": (0.4, 0.6),
              "yield_dist": (40.0, 70.0), "ttc_yield": (3.0, 5.0), "ttc_brake": (1.0, 2.0),
              "s0": (2.0, 4.0), "patience": (3.0, 6.0)}

    # the belief is compared with the threshold in logit space where the logit is this far from the threshold's
    # logit (sigmoid is increasing, with slope >= 3e-4 for |logit| <= 8: 1e-9 apart in logit is >= 3e-13
    # apart in belief, far above the float error of either side); closer, the belief itself
    _LOGIT_MARGIN = 1e-9

    def reset(self, env, side, rng):
        super().reset(env, side, rng)
        prior = self.values["prior"]
        p = 1e-3 if prior < 1e-3 else (1 - 1e-3 if prior > 1 - 1e-3 else prior)     # np.clip for a float
        self.logit = float(np.log(p / (1 - p)))
        self.pushing = None
        self._belief_at = None      # the logit self._belief was computed for (the belief changes with it only)
        t = self._threshold = self.values["threshold"]
        self._rate = self.values["rate"]
        # (a threshold outside (0, 1): every comparison on the belief itself)
        self._t_logit = math.log(t / (1 - t)) if 0.0 < t < 1.0 else None

    def _believes_push(self) -> bool:
        """``self.belief > threshold``: in logit space unless the logit is within ``_LOGIT_MARGIN`` of the
        threshold's (then on the belief itself)."""
        tl, logit = self._t_logit, self.logit
        if tl is not None:
            if logit > tl + self._LOGIT_MARGIN:
                return True
            if logit < tl - self._LOGIT_MARGIN:
                return False
        return self.belief > self._threshold

    @property
    def belief(self) -> float:
        if self._belief_at != self.logit:
            self._belief, self._belief_at = float(1 / (1 + np.exp(-self.logit))), self.logit
        return self._belief

    def decide(self, env, rng):
        return self._decide(env, self._perceived(env, rng), rng)

    def _decide(self, env, per, rng):
        if env.cars is not self._cars:      # (called without a perception of this episode first)
            self._bind(env)
        (present, gap, ahead, closing, ttc, in_path, passed, pulled, other_speed, other_acc, other_lateral,
         my_speed, my_p) = per
        if present and not passed:
            lim = self._speed_limit
            evidence = 0.0
            if pulled or other_lateral > 0.5:
                evidence += 2.0
            if other_acc < -1.0 or other_speed < 0.4 * lim:
                evidence += 1.0
            if other_speed > 0.8 * lim and other_acc >= -0.2 and gap < 80:
                evidence -= 1.0
            if evidence:            # (+ 0.0 keeps the logit; np.clip(x, -8, 8) is min(max(x, -8), 8) for a float)
                logit = self.logit + self._rate * evidence
                self.logit = -8.0 if logit < -8.0 else (8.0 if logit > 8.0 else logit)
        # keep a decision once committed to a manoeuvre that is under way
        if self._ctrl.mode != ROAD:
            return self._yield(env, per)
        push = self.pushing = self._believes_push()
        return self._push(env, per) if push else self._yield(env, per)

    def describe(self):
        return {**super().describe(), "belief": round(self.belief, 4)}

    def grid_proxy(self, grid):
        return ReadMotion()


class Mixed(Driver):
    """A population of scripted drivers: one member drawn per episode."""

    name = "mixed"
    PARAMS = {"w_yielder": (1.0, 1.0), "w_pusher": (1.0, 1.0), "w_tom": (1.0, 1.0)}
    MEMBERS = (Yielder, Pusher, TheoryOfMind)

    def __init__(self, params: dict | None = None):
        super().__init__(params)
        self._cdfs: dict[tuple, tuple] = {}     # the member draw's cumulative distribution per weights
        self._members: dict[type, Driver] = {}  # one driver per member class, reset for each episode it is drawn

    def reset(self, env, side, rng):
        super().reset(env, side, rng)
        weights = (self.values["w_yielder"], self.values["w_pusher"], self.values["w_tom"])
        cdf = self._cdfs.get(weights)
        if cdf is None:
            w = np.array(weights)
            if w.sum() <= 0:
                raise DriverError("driver 'mixed' needs a positive weight (w_yielder, w_pusher, w_tom)")
            # rng.choice(3, p=w / w.sum())'s own cumulative distribution (cumsum, then divided by its last)
            c = (w / w.sum()).cumsum()
            c /= c[-1]
            if len(self._cdfs) > 64:
                self._cdfs.clear()
            cdf = self._cdfs[weights] = tuple(c.tolist())
        # rng.choice(3, p=...): one uniform, the first member whose cumulative probability exceeds it
        u = rng.random()
        cls = self.MEMBERS[0 if u < cdf[0] else (1 if u < cdf[1] else 2)]
        member = self._members.get(cls)
        if member is None:          # (a member has no parameters of its own: its reset draws all it keeps)
            member = self._members[cls] = cls()
        self.member = member
        member.reset(env, side, rng)
        self.decide = self.member.decide        # (an instance attribute: the member decides, no call between)
        self.values = {**self.values, **self.member.values}

    @property
    def cruise(self):
        return self.member.cruise

    def decide(self, env, rng):               # (before the first reset; a reset puts the member's in its place)
        return self.member.decide(env, rng)

    def describe(self):
        return {**self.member.describe(), "population": "mixed"}

    def grid_proxy(self, grid):
        w = np.array([self.fixed.get(k, np.mean(self.ranges[k])) for k in ("w_yielder", "w_pusher", "w_tom")])
        return _MixturePolicy([BayCareful(), PushWait(), ReadMotion()], w / w.sum())


class _MixturePolicy(Policy):
    """Per-episode mixture of grid policies (the grid counterpart of ``mixed``)."""

    name = "mixture"

    def __init__(self, members, weights):
        self.members, self.weights = members, np.asarray(weights, float)

    def reset(self, cfg, side, batch, rng):
        super().reset(cfg, side, batch, rng)
        self.pick = rng.choice(len(self.members), size=batch, p=self.weights)
        for m in self.members:
            m.reset(cfg, side, batch, rng)

    def act(self, obs, rng):
        acts = np.stack([np.asarray(m.act(obs, rng)) for m in self.members])
        return acts[self.pick, np.arange(acts.shape[1])]


class GridDriver(Driver):
    """Any grid Policy driving the oncoming car through the abstraction (decision epochs) and the
    controller, at the speed limit."""

    name = "grid"
    envelope = True    # a grid player drives through the controller's safety envelope, like the ego
    PARAMS: dict = {}
    COMMON: dict = {}

    def __init__(self, spec: str, grid: GridConfig | None = None, params: dict | None = None):
        super().__init__(params)
        self.spec = spec
        self.grid = grid
        self.policy = resolve_grid_player(spec, grid or GridConfig())

    def reset(self, env, side, rng):
        self.side = side
        self.values = self._draw_values(rng)
        if self.grid is not env.grid and self.grid != env.grid:
            self.grid = env.grid
            self.policy = resolve_grid_player(self.spec, env.grid)
        self.pilot = GridPilot(self.policy, side, self.spec)
        self.pilot.reset(env.grid, rng)

    def decide(self, env, rng):
        a, epoch = self.pilot.decide(env, rng)
        env.note_decision(self.side, a, epoch, self.pilot.values, source=f"grid:{self.spec}")
        return a

    def describe(self):
        return {"driver": f"grid:{self.spec}", **self.values}

    def grid_proxy(self, grid):
        return resolve_grid_player(self.spec, grid)


def resolve_grid_player(spec: str, grid: GridConfig) -> Policy:
    """A grid player for the human side: a scenario policy name, a humans SPEC, or an agent SPEC."""
    p = local_policy(spec, grid)
    if p is not None:
        return p
    try:
        return make_humans(spec, grid)
    except SpecError as e:
        humans_error = e
    try:
        return make_agent(spec, grid)
    except SpecError:
        prefix = spec.split(":", 1)[0] if ":" in spec else None
        if prefix is not None and f"{prefix}:" in valid_forms("humans"):
            # a known humans SPEC form whose content is bad (a missing file, another grid): say that
            raise DriverError(f"grid player 'grid:{spec}': {humans_error}") from None
        raise DriverError(
            f"unknown grid player {spec!r} in 'grid:{spec}'. Valid: {', '.join(sorted(LOCAL_POLICIES))}, "
            f"humans SPECs ({valid_forms('humans')}), agent SPECs ({valid_forms('agent')})") from None


DRIVERS: dict[str, type[Driver]] = {"yielder": Yielder, "pusher": Pusher, "tom": TheoryOfMind,
                                    "theory-of-mind": TheoryOfMind, "mixed": Mixed}


def driver_names() -> list[str]:
    return sorted(DRIVERS) + ["grid:SPEC"]


def make_driver(name_or_spec: str | Driver, params: dict | None = None, grid: GridConfig | None = None) -> Driver:
    """A driver by name (``yielder``, ``pusher``, ``tom``, ``mixed``) or ``grid:SPEC``; ``params`` fix
    parameters (a number) or set their population range (``[lo, hi]``)."""
    if isinstance(name_or_spec, Driver):
        return name_or_spec
    if not isinstance(name_or_spec, str) or not name_or_spec.strip():
        raise DriverError(f"driver must be a name, got {name_or_spec!r}; valid: {', '.join(driver_names())}")
    name = name_or_spec.strip()
    if params is not None and not isinstance(params, dict):
        raise DriverError(f"driver params must be a dict of name -> value, got {params!r}")
    if name.startswith("grid:"):
        return GridDriver(name[5:], grid, params)
    if name not in DRIVERS:
        raise DriverError(f"unknown driver {name!r}; valid: {', '.join(driver_names())}")
    return DRIVERS[name](params)


__all__ = ["Driver", "DriverError", "Perception", "perceive", "Pusher", "Yielder", "TheoryOfMind", "Mixed",
           "GridDriver", "DRIVERS", "driver_names", "make_driver", "resolve_grid_player", "HUMAN"]
