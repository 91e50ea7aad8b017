"""``NarrowVehicle``: the highway-env car of :class:`~narrow_road.scenario.env.NarrowRoadEnv`, driven by a
:class:`~narrow_road.scenario.controller.Controller`.

Its own module because it subclasses highway-env's ``ControlledVehicle`` (highway-env imports pandas and
matplotlib, ~0.85 s): the controller, the batched scene and ``drive`` do not need it.
"""
from __future__ import annotations

from highway_env.vehicle.controller import ControlledVehicle

from narrow_road.grid.rules import AGENT
from narrow_road.scenario.kinematics import bicycle
from narrow_road.scenario.road import road_lane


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
        self.pilot = None         # its Controller (narrow_road.scenario.controller), set by the env
        self.arrived = False
        self.arrival_time: float | None = None
        self.color = (50, 110, 230) if side == AGENT else (220, 60, 60)

    def act(self, action=None) -> None:
        if self.pilot is not None:
            self.action = self.pilot.command(self)

    def follow_road(self) -> None:  # the controller chooses lanes; never merge blindly
        return

    def step(self, dt: float) -> None:
        """highway-env's ``Vehicle.step`` (clip_actions, kinematic bicycle, impact) in floats
        (:func:`~narrow_road.scenario.kinematics.bicycle`)."""
        self.clip_actions()
        pos = self.position
        x, y, self.heading, self.speed = bicycle(float(pos[0]), float(pos[1]), float(self.heading),
                                                 float(self.speed), self.action["acceleration"],
                                                 self.action["steering"], dt)
        pos[0], pos[1] = x, y
        if self.impact is not None:
            self.position += self.impact
            self.crashed = True
            self.impact = None
        self.on_state_update()

    def on_state_update(self) -> None:
        if self.road:
            self.lane_index = self.target_lane_index
            self.lane = self.road.network.get_lane(self.lane_index)


__all__ = ["NarrowVehicle"]
