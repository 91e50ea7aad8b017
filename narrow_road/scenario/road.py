"""The single-track road of the continuous scenario: its configuration, presets and highway-env road.

World frame: the road runs along ``x`` from 0 to ``road_length``; ``y`` is lateral, the road's centre
line is ``y = 0`` and the pull-over bays lie beside it on the ``+y`` side (drawn *below* the road, like
the grid's pull-over row ``b``).  The *human* (oncoming car) drives east (+x) from the west end, the
*agent* (ego) drives west (-x) from the east end - the grid game's orientation.

The one physical lane is used in both directions: highway-env gets one eastbound and one westbound
:class:`~highway_env.road.lane.StraightLane` on the same strip, with distinct node names per direction
(``E*`` eastbound, ``W*`` westbound; shared names make highway-env route vehicles into U-turns).  Each
bay is a short lane per direction at the bay's lateral offset (``EB<k>`` / ``WB<k>`` nodes).  Only the
eastbound lanes carry line markings, so nothing is drawn twice.

The grid abstraction cuts the road into ``n_cols`` equal segments (the grid's columns); a column has a
pull-over cell when a bay covers at least half of it (:meth:`ScenarioConfig.grid_config`).
"""
from __future__ import annotations

from dataclasses import asdict, dataclass, field, replace
from functools import cached_property

import numpy as np

from narrow_road.grid.rules import GridConfig


class ScenarioConfigError(ValueError):
    """An impossible scenario configuration; the message names the field and the value."""


@dataclass(frozen=True)
class ScenarioConfig:
    """Geometry and timing of the road.

    road_length [m]; n_cols: grid columns (road segments); lane_width / bay_width [m];
    speed_limit [m/s] (also the cruise speed of a grid car); bays: ``(start, length)`` pairs in metres
    along x; duration [s]: time limit of an episode (``None``: 2.5x the grid's shortest trip, see
    :attr:`time_limit`); preset: the preset name this came from (informational).

    How grid decisions are lifted (see :mod:`narrow_road.scenario.abstraction` and
    :mod:`narrow_road.scenario.controller`; the old lifting is ``view="cells", lookahead=0,
    envelope=False``): view: how the grid observation a
    :class:`~narrow_road.scenario.pilot.GridPilot` acts on places the *other* car - ``"level"``
    (default) in the road segment it is in, but in the viewer's own column one column before it until
    the two are level and one after once it has passed; ``"gap"`` at the bumper gap to the viewer in
    whole columns; ``"cells"`` in the road segment it is in (the old view);
    lookahead [s]: the other car is first moved this many seconds on at its current velocity (0:
    where it is now, the default - measured, every horizon tried made things worse, see
    :mod:`~narrow_road.scenario.abstraction`); stop_cell: the viewer's own cell is the cell of its
    stopping point (default False, measured worse for SARL); envelope: the controller's safety
    envelope for the ego and grid drivers (brake for a car in the path, hold a return from a bay
    until the road is clear).
    """

    road_length: float = 180.0
    n_cols: int = 6
    lane_width: float = 3.5
    bay_width: float = 3.0
    speed_limit: float = 10.0
    bays: tuple[tuple[float, float], ...] = ((90.0, 30.0),)
    duration: float | None = None
    preset: str = "custom"
    view: str = "level"
    lookahead: float = 0.0
    stop_cell: bool = False
    envelope: bool = True

    def __post_init__(self):
        def bad(name, value, why):
            raise ScenarioConfigError(f"ScenarioConfig.{name} {why}, got {value!r}")

        for name in ("road_length", "lane_width", "bay_width", "speed_limit"):
            v = getattr(self, name)
            if not isinstance(v, (int, float, np.number)) or isinstance(v, bool) or not np.isfinite(v) or v <= 0:
                bad(name, v, "must be a positive finite number")
        if not isinstance(self.n_cols, (int, np.integer)) or isinstance(self.n_cols, bool) or self.n_cols < 3:
            bad("n_cols", self.n_cols, "must be an integer >= 3")
        if self.duration is not None and (not np.isfinite(self.duration) or self.duration <= 0):
            bad("duration", self.duration, "must be a positive number of seconds or None")
        if (not isinstance(self.lookahead, (int, float, np.number)) or isinstance(self.lookahead, bool)
                or not np.isfinite(self.lookahead) or not 0 <= self.lookahead <= 30):
            bad("lookahead", self.lookahead, "must be a number of seconds in 0..30 (0: no lookahead)")
        if self.view not in ("gap", "cells", "level"):
            bad("view", self.view, "must be 'level' (road segment, d = 0 only when level), 'gap' (by its gap "
                "to me in columns) or 'cells' (by its road segment)")
        for name in ("envelope", "stop_cell"):
            if not isinstance(getattr(self, name), (bool, np.bool_)):
                bad(name, getattr(self, name), "must be True or False")
        if self.segment < 10.0:
            raise ScenarioConfigError(
                f"ScenarioConfig.road_length / n_cols must be >= 10 m (two car lengths) per grid column, "
                f"got {self.road_length!r} / {self.n_cols!r} = {self.segment:.2f} m")
        try:
            bays = tuple((float(s), float(ln)) for s, ln in self.bays)
        except (TypeError, ValueError):
            bad("bays", self.bays, "must be a sequence of (start, length) pairs in metres")
        for k, (s, ln) in enumerate(bays):
            if not (np.isfinite(s) and np.isfinite(ln)):
                raise ScenarioConfigError(f"ScenarioConfig.bays[{k}] must be finite, got {(s, ln)!r}")
            if ln <= 0:
                raise ScenarioConfigError(f"ScenarioConfig.bays[{k}] length must be positive, got {ln!r}")
            if s < 0 or s + ln > self.road_length + 1e-9:
                raise ScenarioConfigError(
                    f"ScenarioConfig.bays[{k}] = (start {s!r}, length {ln!r}) is off the road "
                    f"(must lie within 0..road_length={self.road_length!r})")
            if ln < self.segment / 2:
                raise ScenarioConfigError(
                    f"ScenarioConfig.bays[{k}] length {ln!r} is shorter than half a grid column "
                    f"({self.segment / 2:.2f} m), so no grid column gets a pull-over cell")
            if ln < 15.0:
                raise ScenarioConfigError(
                    f"ScenarioConfig.bays[{k}] length {ln!r} is shorter than 15 m, too short to pull in and stop")
        order = sorted(range(len(bays)), key=lambda k: bays[k][0])
        for i, j in zip(order, order[1:]):
            if bays[i][0] + bays[i][1] > bays[j][0] + 1e-9:
                raise ScenarioConfigError(
                    f"ScenarioConfig.bays[{i}] {bays[i]!r} and bays[{j}] {bays[j]!r} overlap "
                    "(join them into one bay)")
        object.__setattr__(self, "bays", tuple(bays[k] for k in order))
        # grid columns of each bay must not collide either (two bays in one column)
        cols = [c for k in range(len(self.bays)) for c in self.bay_columns(k)]
        if len(set(cols)) != len(cols):
            raise ScenarioConfigError(
                f"ScenarioConfig.bays {list(self.bays)!r} put two bays into one grid column "
                f"(columns are {self.segment:.2f} m long)")

    def with_(self, **changes) -> "ScenarioConfig":
        return replace(self, **changes)

    def to_dict(self) -> dict:
        d = asdict(self)
        d["bays"] = [list(b) for b in self.bays]
        return d

    # --- geometry (derived values cached on the frozen instance: read every frame) ---------------
    @cached_property
    def segment(self) -> float:
        """Length of one grid column [m]."""
        return float(self.road_length) / int(self.n_cols)

    @cached_property
    def grid_step(self) -> float:
        """Seconds per grid step: one column at the speed limit (the time-cost unit)."""
        return self.segment / float(self.speed_limit)

    @cached_property
    def time_limit(self) -> float:
        if self.duration is not None:
            return float(self.duration)
        return 2.5 * (self.n_cols - 1) * self.grid_step + 10.0

    @cached_property
    def bay_offset(self) -> float:
        """y of the bays' centre line."""
        return (self.lane_width + self.bay_width) / 2

    @cached_property
    def y_range(self) -> tuple[float, float]:
        """Lateral extent of the drivable area (road + bays), the observation's y normalisation range."""
        return (-self.lane_width / 2, self.bay_offset + self.bay_width / 2)

    def bay_columns(self, k: int) -> list[int]:
        """0-based grid columns covered at least half by bay k."""
        s, ln = self.bays[k]
        seg = self.segment
        out = []
        for c in range(int(self.n_cols)):
            lo, hi = c * seg, (c + 1) * seg
            if min(hi, s + ln) - max(lo, s) >= seg / 2 - 1e-9:
                out.append(c)
        return out

    def grid_config(self, **kw) -> GridConfig:
        """The grid game this road abstracts to; ``bays=None`` when every column has a pull-over cell."""
        cols = sorted({c + 1 for k in range(len(self.bays)) for c in self.bay_columns(k)})
        bays = None if len(cols) == self.n_cols else tuple(cols)
        if not cols:
            bays = ()
        return GridConfig(n=int(self.n_cols), bays=bays, **kw)

    def bay_at(self, x: float) -> int:
        """Index of the bay whose x-interval contains ``x``; -1 if none."""
        for k, (s, ln) in enumerate(self.bays):
            if s <= x <= s + ln:
                return k
        return -1

    def start_x(self, side: int) -> float:
        """x of a side's start: the centre of its first column (agent: east end, human: west end)."""
        half = self.segment / 2
        return self.road_length - half if side == 0 else half

    def goal_x(self, side: int) -> float:
        """x at which a side arrives and is taken off the road: the centre of its goal column."""
        return self.start_x(1 - side)


def _preset_table() -> dict[str, ScenarioConfig]:
    return {
        # one passing place midway (study column 4 of 6)
        "passing-place": ScenarioConfig(preset="passing-place"),
        # a pull-over lane the whole length: the paper's 2 x 6 grid
        "shoulder": ScenarioConfig(bays=((0.0, 180.0),), preset="shoulder"),
        # a longer road with three passing places (study columns 3, 6 and 9 of 10)
        "passing-places": ScenarioConfig(road_length=300.0, n_cols=10,
                                         bays=((60.0, 30.0), (150.0, 30.0), (240.0, 30.0)),
                                         preset="passing-places"),
    }


PRESETS: tuple[str, ...] = tuple(_preset_table())
DEFAULT_PRESET = "passing-place"


def preset(name: str = DEFAULT_PRESET, **overrides) -> ScenarioConfig:
    """A named preset, optionally with fields overridden; unknown names list the valid ones."""
    table = _preset_table()
    if name not in table:
        raise ScenarioConfigError(f"unknown scenario preset {name!r}; valid presets: {', '.join(PRESETS)}")
    cfg = table[name]
    if overrides:
        valid = set(ScenarioConfig.__dataclass_fields__)
        unknown = sorted(set(overrides) - valid)
        if unknown:
            raise ScenarioConfigError(
                f"unknown ScenarioConfig field(s) {unknown}; valid fields: {', '.join(sorted(valid))}")
        cfg = replace(cfg, **overrides)
    return cfg


# ---- geometry for rendering / recording -------------------------------------------------------

@dataclass
class RoadGeometry:
    """Polygons of the drivable area, in world coordinates (x, y) [m]: what a recorder draws."""

    cfg: ScenarioConfig
    lanes: dict = field(default_factory=dict)   # lane index -> ((x0, y0), (x1, y1), width)

    @cached_property
    def road_polygon(self) -> np.ndarray:
        L, w = self.cfg.road_length, self.cfg.lane_width / 2
        return np.array([[0, -w], [L, -w], [L, w], [0, w]], float)

    @cached_property
    def bay_polygons(self) -> list[np.ndarray]:
        y0, y1 = self.cfg.lane_width / 2, self.cfg.lane_width / 2 + self.cfg.bay_width
        return [np.array([[s, y0], [s + ln, y0], [s + ln, y1], [s, y1]], float) for s, ln in self.cfg.bays]

    @cached_property
    def column_edges(self) -> np.ndarray:
        """x of the grid column boundaries, (n_cols + 1,)."""
        return np.linspace(0.0, self.cfg.road_length, self.cfg.n_cols + 1)

    def cell_polygon(self, cell: int) -> np.ndarray:
        """Rectangle of a grid cell (row 0: the road strip of the column, row 1: the bay strip)."""
        n = self.cfg.n_cols
        col, row = cell % n, cell // n
        x0, x1 = self.column_edges[col], self.column_edges[col + 1]
        if row == 0:
            y0, y1 = -self.cfg.lane_width / 2, self.cfg.lane_width / 2
        else:
            y0, y1 = self.cfg.lane_width / 2, self.cfg.lane_width / 2 + self.cfg.bay_width
        return np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]], float)

    def on_drivable(self, x: float, y: float, tol: float = 0.0) -> bool:
        """Whether the point lies on the road strip or in a bay (with ``tol`` metres of slack)."""
        cfg = self.cfg
        if -tol <= x <= cfg.road_length + tol and abs(y) <= cfg.lane_width / 2 + tol:
            return True
        y_lo, y_hi = cfg.lane_width / 2 - tol, cfg.lane_width / 2 + cfg.bay_width + tol
        if y_lo <= y <= y_hi:
            return any(s - tol <= x <= s + ln + tol for s, ln in cfg.bays)
        return False


# ---- the highway-env road -------------------------------------------------------------------

def road_lane(side: int) -> tuple[str, str, int]:
    """Lane index of the road lane a side drives on (agent westbound, human eastbound)."""
    return ("W0", "W1", 0) if side == 0 else ("E0", "E1", 0)


def bay_lane(side: int, k: int) -> tuple[str, str, int]:
    return (f"WB{k}a", f"WB{k}b", 0) if side == 0 else (f"EB{k}a", f"EB{k}b", 0)


def build_road(cfg: ScenarioConfig, np_random=None, record_history: bool = False):
    """The highway-env :class:`Road` of ``cfg`` and its :class:`RoadGeometry`.

    Control lanes: ``E0->E1`` (eastbound, whole length) and ``W0->W1`` (westbound) on one strip, plus
    one lane per bay and direction.  Marking-only eastbound segments ``Em*`` split the road at the bay
    ends, so the bay side of the road is striped where a bay opens and continuous elsewhere.
    """
    from highway_env.road.lane import LineType, StraightLane  # highway-env is heavy to import: loaded only when used
    from highway_env.road.road import Road, RoadNetwork  # highway-env is heavy to import: loaded only when used

    L, w = float(cfg.road_length), float(cfg.lane_width)
    N, C, S = LineType.NONE, LineType.CONTINUOUS_LINE, LineType.STRIPED
    net = RoadNetwork()
    geom = RoadGeometry(cfg)

    def add(a, b, start, end, width, lines):
        lane = StraightLane(start, end, width=width, line_types=lines, speed_limit=cfg.speed_limit)
        net.add_lane(a, b, lane)
        geom.lanes[(a, b, 0)] = (tuple(start), tuple(end), width)
        return lane

    # control lanes (no markings)
    add("E0", "E1", [0.0, 0.0], [L, 0.0], w, (N, N))
    add("W0", "W1", [L, 0.0], [0.0, 0.0], w, (N, N))
    yb = cfg.bay_offset
    for k, (s, ln) in enumerate(cfg.bays):
        # eastbound bay lane draws the bay's outer edge; its road side is the road's striped edge
        add(f"EB{k}a", f"EB{k}b", [s, yb], [s + ln, yb], cfg.bay_width, (N, C))
        add(f"WB{k}a", f"WB{k}b", [s + ln, yb], [s, yb], cfg.bay_width, (N, N))
    # marking segments: the road's north edge continuous, south edge striped along bays
    cuts = sorted({0.0, L, *[s for s, _ in cfg.bays], *[min(L, s + ln) for s, ln in cfg.bays]})
    for i, (x0, x1) in enumerate(zip(cuts, cuts[1:])):
        if x1 - x0 < 1e-6:
            continue
        south = S if cfg.bay_at((x0 + x1) / 2) >= 0 else C
        add(f"Em{i}a", f"Em{i}b", [x0, 0.0], [x1, 0.0], w, (C, south))
    road = Road(network=net, np_random=np_random, record_history=record_history)
    return road, geom


__all__ = ["ScenarioConfig", "ScenarioConfigError", "PRESETS", "DEFAULT_PRESET", "preset",
           "RoadGeometry", "build_road", "road_lane", "bay_lane"]
