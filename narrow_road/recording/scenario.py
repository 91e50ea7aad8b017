"""Rerun recordings of continuous rollouts of the single-track road scenario.

World frame (that of :mod:`narrow_road.scenario.road`): x along the road [m], y lateral, the bays on
the +y side (drawn below the road: rerun's 2-D y axis points down, like the grid's pull-over row).

Static (``world/``, logged once per file):

* ``world/road/surface`` the road strip and ``world/road/bays`` the bays (Boxes2D, bays labelled);
* ``world/road/markings`` the edge lines (continuous; dashed where a bay opens, as highway-env draws);
* ``world/grid`` the abstraction's cells (Boxes2D labelled ``a1..`` / ``b..`` where a bay is).

Per episode ``k`` (``episode/<k>/``), at every env step on the ``step`` sequence timeline and the
``sim_time`` duration timeline (seconds of simulated time):

* ``scene/vehicles/<name>``   oriented box outline (LineStrips2D) labelled with name and speed;
* ``scene/headings/<name>``   heading arrow (Arrows2D, 1 s of travel at the current speed, >= 2 m);
* ``scene/cells``             the grid cells the abstraction puts the two cars in (Boxes2D overlay);
* ``series/speed/<name>``, ``series/gap/gap``, ``series/ttc/ttc``, ``series/scores/<name>``;
* ``decision/values``         the agent's value of each manoeuvre at a decision (BarChart, SARL etc.);
* ``log/decisions``           one TextLog per decision epoch: manoeuvre, executed, values;
* ``log/outcome``             one TextLog at the end;
* ``frame``                   the rendered rgb frame (rr.Image), only with ``frames=True``.
"""
from __future__ import annotations

from typing import Sequence

import numpy as np
import rerun as rr

from narrow_road.grid.rules import cell_name
from narrow_road.recording.blueprint import WORLD
from narrow_road.recording.grid import AGENT_BLUE, HUMAN_RED

ROAD_GREY = (110, 110, 110)
MARKING_WHITE = (235, 235, 235)
BAY_GREEN = (80, 160, 80)
GRID_CELL = (150, 150, 190, 120)
DASH, GAP = 3.0, 3.0  # dashed marking: metres drawn, metres left out


def box_corners(x: float, y: float, heading: float, length: float, width: float) -> np.ndarray:
    """(5, 2) closed outline of a car centred at (x, y) with ``heading`` [rad] (0 = +x): front-left,
    front-right, rear-right, rear-left, front-left, in world coordinates."""
    c, s = np.cos(heading), np.sin(heading)
    fwd, left = np.array([c, s]) * length / 2, np.array([-s, c]) * width / 2
    ctr = np.array([x, y], float)
    pts = [ctr + fwd + left, ctr + fwd - left, ctr - fwd - left, ctr - fwd + left]
    return np.array(pts + pts[:1])


def dashes(x0: float, x1: float, y: float, dash: float = DASH, gap: float = GAP) -> list[np.ndarray]:
    """Segments of a dashed line along x from x0 to x1 at height y."""
    out, x = [], x0
    while x < x1 - 1e-9:
        out.append(np.array([[x, y], [min(x + dash, x1), y]]))
        x += dash + gap
    return out


def log_road(stream: rr.RecordingStream, cfg) -> None:
    """The static road of a :class:`~narrow_road.scenario.road.ScenarioConfig`: surface, bays,
    edge markings and the abstraction's grid cells."""
    from narrow_road.scenario.road import RoadGeometry

    geom = RoadGeometry(cfg)
    L, hw = float(cfg.road_length), cfg.lane_width / 2
    stream.log(f"{WORLD}/road/surface", rr.Boxes2D(
        mins=[[0.0, -hw]], sizes=[[L, cfg.lane_width]], colors=[ROAD_GREY], labels=["single-track road"],
        show_labels=False, draw_order=1.0), static=True)
    if cfg.bays:
        stream.log(f"{WORLD}/road/bays", rr.Boxes2D(
            mins=[[s, hw] for s, _ in cfg.bays], sizes=[[ln, cfg.bay_width] for _, ln in cfg.bays],
            colors=[BAY_GREEN], labels=[f"bay {k + 1}" for k in range(len(cfg.bays))], show_labels=True,
            draw_order=1.0), static=True)
    # markings: north edge continuous; south edge continuous except where a bay opens (dashed);
    # each bay's outer edge and ends continuous
    strips: list[np.ndarray] = [np.array([[0.0, -hw], [L, -hw]])]
    cuts = sorted({0.0, L, *[s for s, _ in cfg.bays], *[min(L, s + ln) for s, ln in cfg.bays]})
    for x0, x1 in zip(cuts, cuts[1:]):
        if x1 - x0 < 1e-6:
            continue
        if cfg.bay_at((x0 + x1) / 2) >= 0:
            strips += dashes(x0, x1, hw)
        else:
            strips.append(np.array([[x0, hw], [x1, hw]]))
    yb = hw + cfg.bay_width
    for s, ln in cfg.bays:
        strips.append(np.array([[s, hw], [s, yb], [s + ln, yb], [s + ln, hw]]))
    stream.log(f"{WORLD}/road/markings", rr.LineStrips2D(
        strips, colors=[MARKING_WHITE], radii=[0.08], draw_order=2.0), static=True)
    gcfg = cfg.grid_config()
    cells = [c for c in range(gcfg.n_cells) if gcfg.exists[c]]
    polys = [geom.cell_polygon(c) for c in cells]
    stream.log(f"{WORLD}/grid", rr.Boxes2D(
        mins=[p.min(axis=0) for p in polys], sizes=[p.max(axis=0) - p.min(axis=0) for p in polys],
        labels=[cell_name(gcfg, c) for c in cells], colors=[GRID_CELL], radii=[0.04], show_labels=True,
        draw_order=3.0), static=True)


def log_vehicle(stream: rr.RecordingStream, ep: str, name: str, x: float, y: float, heading: float,
                speed: float, length: float, width: float, colour: Sequence[int]) -> None:
    """One car: its oriented outline labelled with name and speed, and its heading arrow."""
    stream.log(f"{ep}/scene/vehicles/{name}", rr.LineStrips2D(
        [box_corners(x, y, heading, length, width)], colors=[colour], radii=[0.15],
        labels=[f"{name} {speed:.1f} m/s"], show_labels=True, draw_order=10.0))
    reach = max(abs(speed) * 1.0, 2.0)
    stream.log(f"{ep}/scene/headings/{name}", rr.Arrows2D(
        origins=[[x, y]], vectors=[[np.cos(heading) * reach, np.sin(heading) * reach]], colors=[colour],
        radii=[0.12], draw_order=11.0))


__all__ = ["log_road", "log_vehicle", "box_corners", "dashes"]
