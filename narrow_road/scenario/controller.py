"""The low-level controller: a grid manoeuvre -> highway-env targets (lane, speed) for one car.

Manoeuvres are the grid's action codes (:mod:`narrow_road.grid.rules`): ``ADVANCE`` (drive on at the
cruise speed), ``STAY`` (stop where you are), ``DOWN`` (pull over into the bay beside you), ``UP``
(return to the road).  The controller keeps a *mode* per car - ``ROAD``, ``TO_BAY`` (lateral move into a
bay), ``BAY``, ``TO_ROAD`` - and handles the pitfalls of doing this with highway-env's kinematics:

* pull over only when the bay is reachable: the car is beside the bay and can finish the lateral move
  and stop before the bay's end at its current speed (:meth:`Controller.down_reachable`);
* slow down for the lateral move (``v_bay``) and stop once in the bay;
* never leave the bay on its own: a car in a bay only returns on ``UP`` (the policy's "return");
  a car still on its way out (``TO_ROAD``) turns back in on ``DOWN`` - a stopped car that has
  left the bay cannot pull in again at the same spot (too little room before the bay end), so a
  grid policy's "up, then down again next step" would otherwise leave it standing on the road;
* stop before the bay end (with room to get back onto the road), so highway-env never merges a car
  back blindly at the end of a lane (its ``follow_road`` is switched off in :class:`NarrowVehicle`);
* never stop half-way through a lateral move (a standing car steers no more, and one left at an
  angle with its nose in the road is hit by the passing car): a move into the bay that reaches the
  planned stop point finishes at ``v_creep`` within the exit margin, "stay" while pulling out
  finishes the move onto the road (or, still in the bay's half, turns back in), and once a car
  leaving the bay is past the bay's half the bay end no longer limits it.

Each frame :meth:`Controller.command` turns the mode and manoeuvre into steering (highway-env's
lateral/heading cascade of :class:`ControlledVehicle`) and acceleration (a clipped proportional speed
controller with the stop-before-point constraint ``v <= sqrt(2 b d)``).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from highway_env.vehicle.controller import ControlledVehicle

from narrow_road.grid.rules import ADVANCE, AGENT, DOWN, STAY, UP
from narrow_road.scenario.road import ScenarioConfig, bay_lane, road_lane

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


class NarrowVehicle(ControlledVehicle):
    """A highway-env car driven by a :class:`Controller` (set as ``pilot``).

    ``side`` is the grid side (AGENT drives west, HUMAN east).  highway-env's automatic lane
    following at the end of a lane is off, and the per-frame closest-lane search is replaced by the
    controller's lane (a large part of highway-env's cost per frame).
    """

    def __init__(self, road, position, heading: float, speed: float, side: int, name: str = ""):
        super().__init__(road, position, heading=heading, speed=speed,
                         target_lane_index=road_lane(side), target_speed=speed)
        self.side = side
        self.name = name or ("agent" if side == AGENT else "human")
        self.pilot: Controller | None = None
        self.arrived = False
        self.arrival_time: float | None = None
        self.color = (50, 110, 230) if side == AGENT else (220, 60, 60)

    def act(self, action=None) -> None:
        if self.pilot is not None:
            self.action = self.pilot.command(self)

    def follow_road(self) -> None:  # the controller chooses lanes; never merge blindly
        return

    def on_state_update(self) -> None:
        if self.road:
            self.lane_index = self.target_lane_index
            self.lane = self.road.network.get_lane(self.lane_index)


class Controller:
    """Mode machine + targets of one car; ``apply(manoeuvre)`` at decisions, ``command`` each frame."""

    def __init__(self, vehicle: NarrowVehicle, cfg: ScenarioConfig, cruise: float | None = None,
                 params: ControlParams | None = None):
        self.v, self.cfg = vehicle, cfg
        self.p = params or ControlParams()
        self.side = vehicle.side
        self.dir = -1.0 if self.side == AGENT else 1.0
        self.cruise = float(cfg.speed_limit if cruise is None else min(cruise, cfg.speed_limit * 1.2))
        self.mode = ROAD
        self.bay = -1
        self.manoeuvre = ADVANCE
        self.raw: tuple[float, float] | None = None   # continuous (acceleration, steering) override
        net = vehicle.road.network
        self._road_index = road_lane(self.side)
        self._bay_index = [bay_lane(self.side, k) for k in range(len(cfg.bays))]
        self._lanes = {i: net.get_lane(i) for i in [self._road_index, *self._bay_index]}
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
        need = self.pull_over_distance(speed)
        for k, (p0, _) in enumerate(self._bays_p):
            if p0 - 1.5 <= p and p + need <= self.stop_p(k):
                return k
        return -1

    def available(self) -> np.ndarray:
        """(4,) bool: which manoeuvres make sense now (the action mask)."""
        m = np.zeros(4, dtype=bool)
        m[STAY] = True
        if self.mode in (ROAD, TO_ROAD, TO_BAY):
            m[ADVANCE] = True
        if self.mode == ROAD:
            m[DOWN] = self.down_reachable() >= 0
        if self.mode in (TO_BAY, BAY, TO_ROAD):
            m[UP] = True
        if self.mode in (TO_BAY, BAY, TO_ROAD):
            m[DOWN] = True   # keep pulling in / stay pulled over / turn back into the bay
        return m

    # --- decisions ----------------------------------------------------------------------------
    def apply(self, manoeuvre: int) -> tuple[int, bool]:
        """Set the manoeuvre; an unavailable one is executed as STAY. Returns (executed, unavailable)."""
        manoeuvre = int(manoeuvre)
        if not self.available()[manoeuvre]:
            self.manoeuvre = STAY
            return STAY, True
        if manoeuvre == DOWN and self.mode == ROAD:
            self.bay = self.down_reachable()
            self.mode = TO_BAY
        elif manoeuvre == UP and self.mode in (TO_BAY, BAY):
            self.mode = TO_ROAD
        elif manoeuvre == DOWN and self.mode == TO_ROAD:
            self.mode = TO_BAY    # not out of the bay yet: turn back in (the grid's "up, then down again")
        elif manoeuvre == STAY and self.mode == TO_ROAD and self.v.position[1] > self.cfg.bay_offset / 2:
            self.mode = TO_BAY    # still in the bay's cell: staying means staying pulled over
        elif manoeuvre == ADVANCE and self.mode == TO_BAY:
            self.mode = TO_ROAD   # abort the pull-over before reaching the bay
        self.manoeuvre = manoeuvre
        return manoeuvre, False

    def target_lane(self):
        return self._bay_index[self.bay] if self.mode in (TO_BAY, BAY) else self._road_index

    # --- per frame ----------------------------------------------------------------------------
    def command(self, vehicle: NarrowVehicle) -> dict:
        if self.raw is not None:
            return {"acceleration": float(self.raw[0]), "steering": float(self.raw[1])}
        p = self.p
        y = vehicle.position[1]
        if self.mode == TO_BAY and abs(y - self.cfg.bay_offset) < p.lateral_tol:
            self.mode = BAY
        elif self.mode == TO_ROAD and abs(y) < p.lateral_tol:
            self.mode = ROAD
            self.bay = -1
        man, mode = self.manoeuvre, self.mode
        if mode == ROAD:
            v_t = self.cruise if man in (ADVANCE, UP) else 0.0
        elif mode == TO_BAY:
            v_t = min(self.cruise, p.v_bay) if man != STAY else min(self.cruise, p.v_bay) * 0.5
        elif mode == BAY:
            v_t = 0.0
        else:  # TO_ROAD; "stay" finishes the move onto the road at a creep, then stops there
            v_t = min(self.cruise, p.v_bay) if man in (UP, ADVANCE) else p.v_creep
        d = np.inf
        if mode != ROAD and self.bay >= 0:
            # stop before the bay end; leaving the bay may use the exit margin, and so may a lateral
            # move into the bay that is not done yet (at a creep: never stop half-way, nose in the road)
            d = self.stop_p(self.bay) - self.progress()
            if mode == TO_ROAD or (mode == TO_BAY and d < 0):
                d += p.exit_margin
                if mode == TO_BAY:
                    v_t = min(v_t, p.v_creep)
            if mode == TO_ROAD and vehicle.position[1] < self.cfg.bay_offset / 2:
                d = np.inf        # out of the bay's half already: the road goes on
            v_t = min(v_t, float(np.sqrt(2 * p.b_comf * max(d, 0.0))))
        speed = vehicle.speed
        if speed < 0:               # never reverse
            vehicle.speed = speed = 0.0
        acc = float(np.clip((v_t - speed) / p.tau_acc, -p.b_max, p.a_max))
        if d < 0:
            acc = -p.b_max if speed > 0 else 0.0
        if speed <= 0 and acc < 0:
            acc = 0.0
        lane_index = self.target_lane()
        vehicle.target_lane_index = lane_index
        vehicle.target_speed = v_t
        steering = vehicle.steering_control(lane_index) if speed > 0.05 else 0.0
        return {"acceleration": acc, "steering": steering}

    def state(self) -> dict:
        return {"mode": MODE_NAMES[self.mode], "bay": self.bay, "manoeuvre": MANOEUVRES[self.manoeuvre],
                "cruise": self.cruise}


__all__ = ["Controller", "ControlParams", "NarrowVehicle", "ROAD", "TO_BAY", "BAY", "TO_ROAD",
           "MODE_NAMES", "MANOEUVRES"]
