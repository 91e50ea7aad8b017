"""The low-level controller: a grid manoeuvre -> highway-env targets (lane, speed) for one car.

Manoeuvres are the grid's action codes (:mod:`narrow_road.grid.rules`): ``ADVANCE`` (drive on at the
cruise speed), ``STAY`` (stop where you are), ``DOWN`` (pull over into the bay beside you), ``UP``
(return to the road).  The controller keeps a *mode* per car - ``ROAD``, ``TO_BAY`` (lateral move into a
bay), ``BAY``, ``TO_ROAD`` - and handles the pitfalls of doing this with highway-env's kinematics:

* pull over only when the bay is reachable: the car is beside the bay and can finish the lateral move
  and stop before the bay's end at its current speed (:meth:`Controller.down_reachable`) - with the
  envelope, also well short of a car already standing in the bay ahead (:meth:`Controller.bay_stop_p`);
* slow down for the lateral move (``v_bay``) and stop once in the bay;
* never leave the bay on its own: a car in a bay only returns on ``UP`` (the policy's "return");
  a car still on its way out (``TO_ROAD``) turns back in on ``DOWN`` - a stopped car that has
  left the bay cannot pull in again at the same spot (too little room before the bay end), so a
  grid policy's "up, then down again next step" would otherwise leave it standing on the road;
* stop before the bay end (with room to get back onto the road), so highway-env never merges a car
  back blindly at the end of a lane (its ``follow_road`` is switched off in :class:`~narrow_road.scenario.vehicle.NarrowVehicle`);
* never stop half-way through a lateral move (a standing car steers no more, and one left at an
  angle with its nose in the road is hit by the passing car): a move into the bay that reaches the
  planned stop point finishes at ``v_creep`` within the exit margin, "stay" while pulling out
  finishes the move onto the road (or, still in the bay's half, turns back in), and once a car
  leaving the bay is past the bay's half the bay end no longer limits it.

Each frame :meth:`Controller.command` turns the mode and manoeuvre into steering (highway-env's
lateral/heading cascade of :class:`ControlledVehicle`) and acceleration (a clipped proportional speed
controller with the stop-before-point constraint ``v <= sqrt(2 b d)``).

**Safety envelope** (``Controller.envelope``; on for the ego and for grid drivers, off for the scripted
human-like drivers, whose own perception, reaction time and noise decide when they brake - see
:class:`~narrow_road.scenario.drivers.Driver`; ``ScenarioConfig.envelope = False`` turns it off for
all, the old behaviour):

* *brake for a car in my path* (:meth:`Controller.path_gap`): the nearest car ahead whose body
  overlaps laterally (now, or 0.5 s on at its lateral speed) the lane I am heading for, whichever way
  it drives.  The speed is capped so that braking at ``b_comf`` stops me with ``margin`` metres left
  while the other keeps its speed: ``v^2 / 2b + v_o v / b <= gap - margin`` for an oncoming car at
  ``v_o`` (the gap also closes by its travel while I stop), ``(v^2 - v_o^2) / 2b <= gap - margin`` for
  one ahead going my way; under ``margin`` it brakes at ``b_max``.  Not while pulling *into* a bay
  (the lateral move takes the car out of the path; a standing car steers no more) - there only a car
  standing in the bay ahead counts.
* *return only onto a clear road* (:meth:`Controller.road_clear`): ``UP`` from a bay (or ``ADVANCE``
  aborting a pull-over) starts only when no car on the road that has not yet passed me is within
  ``max(v_o t_out + v_o^2 / 2b + v_bay^2 / 2b + margin, clear_min)`` (it covers ``v_o t_out`` while I
  pull out, then both must be able to stop; ``clear_min`` = 60 m, two columns: a car standing on the
  road ahead with no bay between us would leave both stuck nose to nose - held, the drivers come on
  past the pulled-over car).  Until then the manoeuvre is *held and deferred* (``Controller.deferred``,
  ``info["deferred"]``): the car stays (or keeps pulling) in the bay and starts the return by itself
  the first frame the road is clear.  A car already pulling out that is still in the bay's half turns
  back in (deferred again) if a car comes within half that distance.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from narrow_road.grid.rules import ADVANCE, AGENT, DOWN, STAY, UP
from narrow_road.scenario.kinematics import steering
from narrow_road.scenario.road import ScenarioConfig, bay_lane, road_lane

_INF = math.inf

ROAD, TO_BAY, BAY, TO_ROAD = 0, 1, 2, 3
MODE_NAMES = ("road", "to-bay", "bay", "to-road")
MANOEUVRES = ("advance", "stay", "pull over", "return")


@dataclass(frozen=True)
class ControlParams:
    """Limits of the speed controller [m/s, m/s^2, m]."""

    a_max: float = 3.0          # strongest acceleration
    b_comf: float = 3.0         # deceleration used to plan stops (bay end)
    b_max: float = 7.0          # strongest braking ("stay" brakes up to this)
    v_bay: float = 6.0          # speed of the lateral move into / out of a bay
    lateral_tol: float = 0.35   # |y error| at which a lateral move counts as done
    exit_margin: float = 6.0    # room kept before the bay end to get back onto the road
    v_creep: float = 1.5        # speed that finishes a lateral move the car must not stop in
    tau_acc: float = 0.6        # speed controller time constant
    margin: float = 4.0         # envelope: bumper gap left after a stop for a car in the path
    t_out: float = 3.0          # envelope: time from standing in a bay to driving on the road
    clear_min: float = 60.0     # envelope: a car on the road ahead this close keeps a return deferred
    lat_margin: float = 0.5     # envelope: lateral slack of "in my path" (body overlap + this)


class Controller:
    """Mode machine + targets of one car; ``apply(manoeuvre)`` at decisions, ``command`` each frame."""

    def __init__(self, vehicle, cfg: ScenarioConfig, cruise: float | None = None,
                 params: ControlParams | None = None, envelope: bool = False):
        self.v, self.cfg = vehicle, cfg
        self.envelope = bool(envelope)
        self.deferred = False      # a return (UP) held until the road is clear
        self.braking = False       # the envelope capped the speed in the last frame
        self.p = params or ControlParams()
        self.side = vehicle.side
        self.dir = -1.0 if self.side == AGENT else 1.0
        self.cruise = float(cfg.speed_limit if cruise is None else min(cruise, cfg.speed_limit * 1.2))
        self.mode = ROAD
        self.bay = -1
        self.manoeuvre = ADVANCE
        self.raw: tuple[float, float] | None = None   # continuous (acceleration, steering) override
        self._road_index = road_lane(self.side)
        self._bay_index = [bay_lane(self.side, k) for k in range(len(cfg.bays))]
        self._lane_heading = 0.0 if self.dir > 0 else math.pi    # StraightLane.heading_at of my lanes
        self._bay_offset = cfg.bay_offset
        self._half_off = self._bay_offset / 2
        # bay intervals in progress coordinates (metres travelled along my direction)
        L = float(cfg.road_length)
        self._bays_p = [((s, s + ln) if self.dir > 0 else (L - s - ln, L - s)) for s, ln in cfg.bays]
        vehicle.pilot = self

    # --- geometry helpers ---------------------------------------------------------------------
    def progress(self, x: float | None = None) -> float:
        x = self.v.position[0] if x is None else x
        return float(x) if self.dir > 0 else float(self.cfg.road_length - x)

    def stop_p(self, k: int) -> float:
        """Progress at which a car in bay k must have stopped (bay end, less room to leave)."""
        return self._bays_p[k][1] - self.v.LENGTH / 2 - self.p.exit_margin

    def bay_stop_p(self, k: int) -> float:
        """Where a car pulling into bay k must have stopped: :meth:`stop_p`, and with the envelope
        also ``margin + exit_margin`` short of a car already in the bay ahead of me (room for either
        to pull out again without clipping the other)."""
        stop = self.stop_p(k)
        if not self.envelope:
            return stop
        me = self.v
        p_me = self.progress()
        p0, p1 = self._bays_p[k]
        for o in self._others():
            if float(o.position[1]) <= self._half_off:
                continue
            po = self.progress(float(o.position[0]))
            if po > p_me and p0 - o.LENGTH <= po <= p1 + o.LENGTH:
                stop = min(stop, po - (me.LENGTH + o.LENGTH) / 2 - self.p.margin - self.p.exit_margin)
        return stop

    def pull_over_distance(self, speed: float) -> float:
        """Distance a car needs from starting the lateral move to standing in the bay (measured for
        highway-env's lateral controller: ~1.3 s of lateral move at <= v_bay, then a comfortable stop)."""
        v_in = min(max(speed, 0.0), self.p.v_bay)
        slow = max(speed - self.p.v_bay, 0.0) * (speed + self.p.v_bay) / 2 / self.p.b_max
        return slow + max(v_in, 2.5) * 1.3 + v_in ** 2 / (2 * self.p.b_comf)

    def down_reachable(self) -> int:
        """Index of the bay this car can pull into now, -1 if none."""
        if self.mode != ROAD:
            return -1
        p, speed = self.progress(), max(self.v.speed, 0.0)
        need = None
        for k, (p0, _) in enumerate(self._bays_p):
            if p0 - 1.5 <= p:
                if need is None:
                    need = self.pull_over_distance(speed)
                # bay_stop_p(k) <= stop_p(k): the cheap bound first (a bay passed fails it)
                if p + need <= self.stop_p(k) and p + need <= self.bay_stop_p(k):
                    return k
        return -1

    def available(self) -> np.ndarray:
        """(4,) bool: which manoeuvres make sense now (the action mask)."""
        return np.array(self.available_list(), dtype=bool)

    def available_list(self) -> list[bool]:
        """:meth:`available` as a list of 4 Python bools (advance, stay, down, up)."""
        mode = self.mode
        if mode == ROAD:
            return [True, True, self.down_reachable() >= 0, False]
        # keep pulling in / stay pulled over / turn back into the bay; return
        return [mode != BAY, True, True, True]

    def can(self, manoeuvre: int) -> bool:
        """Whether ``manoeuvre`` is available now (one entry of :meth:`available`)."""
        mode = self.mode
        if manoeuvre == STAY:
            return True
        if manoeuvre == ADVANCE:
            return mode != BAY
        if manoeuvre == UP:
            return mode != ROAD
        return self.down_reachable() >= 0 if mode == ROAD else True

    # --- safety envelope ----------------------------------------------------------------------
    def _others(self):
        me = self.v
        road = me.road
        return [o for o in road.vehicles if o is not me] if road is not None else []

    def path_gap(self, y_ref: float | None = None) -> tuple[float, float]:
        """(bumper gap [m], its velocity along my direction [m/s]) of the nearest car ahead whose body
        overlaps laterally (now or 0.5 s on) the strip at ``y_ref`` (default: my target lane's y);
        ``(inf, 0)`` if none."""
        me = self.v
        if y_ref is None:
            y_ref = self.cfg.bay_offset if self.mode in (TO_BAY, BAY) else 0.0
        best, vo_best = _INF, 0.0
        for o in self._others():
            dx = self.dir * float(o.position[0] - me.position[0])
            half = (me.LENGTH + o.LENGTH) / 2
            if dx <= -half + 0.5:
                continue                              # behind me
            w = (me.WIDTH + o.WIDTH) / 2 + self.p.lat_margin
            y, vy = float(o.position[1]), float(o.velocity[1])
            if min(abs(y - y_ref), abs(y + 0.5 * vy - y_ref)) >= w:
                continue                              # not in the strip I am driving on
            gap = dx - half
            if gap < best:
                best, vo_best = gap, self.dir * float(o.velocity[0])
        return best, vo_best

    def envelope_speed(self, gap: float, vo: float) -> float:
        """Highest speed from which braking at ``b_comf`` leaves ``margin`` to a car ``gap`` ahead
        moving at ``vo`` along my direction (negative: oncoming, it keeps coming while I stop)."""
        b, room = self.p.b_comf, gap - self.p.margin
        if room <= 0:
            return 0.0
        if vo < 0:
            return float(-(-vo) + math.sqrt(vo * vo + 2 * b * room))
        return float(math.sqrt(vo * vo + 2 * b * room))

    def clear_distance(self, vo_towards: float) -> float:
        """Gap a car coming towards me at ``vo_towards`` must keep for me to pull out of a bay."""
        p = self.p
        v = max(vo_towards, 0.0)
        return max(v * p.t_out + v * v / (2 * p.b_comf) + p.v_bay ** 2 / (2 * p.b_comf) + p.margin,
                   p.clear_min)

    def road_clear(self, factor: float = 1.0) -> bool:
        """Whether the road is clear for me to pull out of a bay: no car on the road (not standing or
        pulling into a bay) that has not passed me is within ``factor * clear_distance``."""
        me = self.v
        half_off = self._half_off
        for o in self._others():
            dx = self.dir * float(o.position[0] - me.position[0])
            half = (me.LENGTH + o.LENGTH) / 2
            if dx < -half - 1.0:
                continue                               # it has passed me
            other_ctrl = getattr(o, "pilot", None)
            in_bay = float(o.position[1]) > half_off
            if in_bay and (other_ctrl is None or other_ctrl.mode in (BAY, TO_BAY)):
                continue                               # pulled over and staying there
            if abs(dx) < half + 1.0:
                return False                           # level with me
            towards = -self.dir * float(o.velocity[0])
            if dx - half < factor * self.clear_distance(towards):
                return False
        return True

    # --- decisions ----------------------------------------------------------------------------
    def apply(self, manoeuvre: int) -> tuple[int, bool]:
        """Set the manoeuvre; an unavailable one is executed as STAY. Returns (executed, unavailable).
        With the envelope a return onto a road that is not clear is held (``deferred``), not changed."""
        manoeuvre = int(manoeuvre)
        if self.mode == ROAD and (manoeuvre == ADVANCE or manoeuvre == STAY):
            # on the road, drive on or stop: always available, nothing held, no mode change (the statements
            # below give exactly this)
            self.deferred = False
            self.manoeuvre = manoeuvre
            return manoeuvre, False
        if not self.can(manoeuvre):
            self.manoeuvre = STAY
            self.deferred = False
            return STAY, True
        leaving = ((manoeuvre == UP and self.mode in (TO_BAY, BAY))
                   or (manoeuvre == ADVANCE and self.mode == TO_BAY))
        self.deferred = False
        if leaving and self.envelope and not self.road_clear():
            self.deferred = True      # held: stay (or keep pulling) in the bay until the road is clear
        elif manoeuvre == DOWN and self.mode == ROAD:
            self.bay = self.down_reachable()
            self.mode = TO_BAY
        elif manoeuvre == UP and self.mode in (TO_BAY, BAY):
            self.mode = TO_ROAD
        elif manoeuvre == DOWN and self.mode == TO_ROAD:
            self.mode = TO_BAY    # not out of the bay yet: turn back in (the grid's "up, then down again")
        elif manoeuvre == STAY and self.mode == TO_ROAD and self.v.position[1] > self._half_off:
            self.mode = TO_BAY    # still in the bay's cell: staying means staying pulled over
        elif manoeuvre == ADVANCE and self.mode == TO_BAY:
            self.mode = TO_ROAD   # abort the pull-over before reaching the bay
        self.manoeuvre = manoeuvre
        return manoeuvre, False

    def target_lane(self):
        return self._bay_index[self.bay] if self.mode in (TO_BAY, BAY) else self._road_index

    # --- per frame ----------------------------------------------------------------------------
    def command(self, vehicle) -> dict:
        if self.raw is not None:
            return {"acceleration": float(self.raw[0]), "steering": float(self.raw[1])}
        p = self.p
        y = vehicle.position[1]
        mode = self.mode
        if mode == TO_BAY and abs(y - self._bay_offset) < p.lateral_tol:
            self.mode = mode = BAY
        elif mode == TO_ROAD and abs(y) < p.lateral_tol:
            self.mode = mode = ROAD
            self.bay = -1
        if self.envelope:
            if self.deferred and mode in (BAY, TO_BAY) and self.road_clear():
                self.mode, self.deferred = TO_ROAD, False          # the held return starts now
            elif (mode == TO_ROAD and y > self._half_off and self.manoeuvre in (UP, ADVANCE)
                  and not self.road_clear(0.5)):
                self.mode, self.deferred = TO_BAY, True           # a car came: back into the bay
        man, mode = self.manoeuvre, self.mode
        if mode == ROAD:
            v_t = self.cruise if man in (ADVANCE, UP) else 0.0
        elif mode == TO_BAY:
            v_t = min(self.cruise, p.v_bay) if man != STAY else min(self.cruise, p.v_bay) * 0.5
        elif mode == BAY:
            v_t = 0.0
        else:  # TO_ROAD; "stay" finishes the move onto the road at a creep, then stops there
            v_t = min(self.cruise, p.v_bay) if man in (UP, ADVANCE) else p.v_creep
        d = _INF
        if mode != ROAD and self.bay >= 0:
            # stop before the bay end; leaving the bay may use the exit margin, and so may a lateral
            # move into the bay that is not done yet (at a creep: never stop half-way, nose in the road)
            stop = self.bay_stop_p(self.bay) if mode in (TO_BAY, BAY) else self.stop_p(self.bay)
            d = stop - self.progress()
            if mode == TO_ROAD or (mode == TO_BAY and d < 0):
                d += p.exit_margin
                if mode == TO_BAY:
                    v_t = min(v_t, p.v_creep)
            if mode == TO_ROAD and vehicle.position[1] < self._half_off:
                d = _INF          # out of the bay's half already: the road goes on
            v_t = min(v_t, math.sqrt(2 * p.b_comf * max(d, 0.0)))
        speed = vehicle.speed
        if speed < 0:               # never reverse
            vehicle.speed = speed = 0.0
        hard = False
        self.braking = False
        if self.envelope and mode != BAY:
            # in TO_BAY only a car standing in the bay ahead counts; on / towards the road any car in it
            gap, vo = self.path_gap()
            if gap != _INF:
                v_env = self.envelope_speed(gap, vo)
                if v_env < v_t:
                    v_t, self.braking = v_env, True
                    if mode == TO_BAY:
                        v_t = max(v_t, p.v_creep) if gap > p.margin / 2 else 0.0
                    hard = gap < p.margin
        acc = (v_t - speed) / p.tau_acc
        acc = float(-p.b_max if acc < -p.b_max else (p.a_max if acc > p.a_max else acc))
        if d < 0 or hard:
            acc = -p.b_max if speed > 0 else 0.0
        if speed <= 0 and acc < 0:
            acc = 0.0
        in_bay = mode == TO_BAY or mode == BAY
        vehicle.target_lane_index = self._bay_index[self.bay] if in_bay else self._road_index
        vehicle.target_speed = v_t
        if speed > 0.05:
            # highway-env's steering_control towards my lane (straight, along x: the lateral coordinate
            # in the lane's frame is my direction times the offset from the lane's centre line)
            y0 = self._bay_offset if in_bay else 0.0
            steer = steering(speed, vehicle.heading, self.dir * (y - y0), self._lane_heading)
        else:
            steer = 0.0
        return {"acceleration": acc, "steering": steer}

    def state(self) -> dict:
        return {"mode": MODE_NAMES[self.mode], "bay": self.bay, "manoeuvre": MANOEUVRES[self.manoeuvre],
                "cruise": self.cruise, "deferred": self.deferred, "braking": self.braking}


__all__ = ["Controller", "ControlParams", "ROAD", "TO_BAY", "BAY", "TO_ROAD",
           "MODE_NAMES", "MANOEUVRES"]
