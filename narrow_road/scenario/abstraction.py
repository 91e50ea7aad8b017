"""The continuous road -> the grid game: cells, velocity state, the pilot's grid view, grid logs.

* :func:`cells` maps world positions to grid cells: the column is the road segment of the car's centre
  (``n_cols`` equal segments), the row is 1 (pull-over) when the centre is more than half-way across to
  the bay's centre line - only ever in a column that has a pull-over cell (a car in a bay counts in the
  nearest pull-over column of that bay).  A car taken off the road at its destination sits on its goal
  cell, like the grid's parked agent.  In its goal column a car is done with the grid game and drives
  out to the goal point (the column's centre), where it is taken off the road.
* :class:`Abstraction` keeps the cell history of an episode; the *previous* cells (the grid's velocity
  state) are the cells one grid step (``ScenarioConfig.grid_step`` seconds) ago - a car cruising at the
  speed limit has moved one column, a stopped car has the same cell - and ``NONE`` before the first
  grid step, as in the grid.
* :class:`~narrow_road.scenario.pilot.GridPilot` (:mod:`.pilot`) lets any grid Policy drive a car
  unchanged: it asks the policy for a manoeuvre at each *decision epoch* - when the grid state changes (a car can now change
  cell), when its own manoeuvre completes (controller mode change), when the held manoeuvre becomes
  unavailable, and at least once per grid step - and holds it in between.  A lateral move under way
  (pulling in or out) is one grid move, ``down`` or ``up``: the pilot asks again only once it is done
  (asking at the cell boundary made tables like ``careful``, which go up at d = 2 and down again,
  swerve in and out of the bay every half second until the bay ran out).  Where the grid game is
  over for the car (its goal column; for the agent, also once the human has arrived - the grid ends
  the game there and credits the agent its remaining path) the pilot drives it out without asking
  the policy, which has never seen such states (SARL, for one, would stay put until the time limit).
* :func:`grid_log` turns an episode's cell sequence into a grid-game log (for dataset records).
* What the pilot shows the policy of the *other* car (:func:`predicted_cells`,
  ``ScenarioConfig.view``): by default (``"level"``) the road segment it is in, except in the
  viewer's own column, where it is one column short (d = 1) until the two cars are level, then d = 0,
  and d = -1 once it has passed; ``"gap"`` places it at the bumper gap in whole columns; ``"cells"`` is
  the old mapping.  Optional, off by default: ``lookahead`` seconds of constant-velocity prediction of
  the other car first, and ``stop_cell`` (the viewer's own cell at its stopping point).  The
  controller's safety envelope (``ScenarioConfig.envelope``, :mod:`~narrow_road.scenario.controller`)
  brakes for a car in the path and holds a return from a bay until the road is clear
  (``info["deferred"]``).

The fidelity experiment (grid-predicted vs continuous outcomes) and the measurements behind the
default lifting are in :mod:`narrow_road.scenario.fidelity`.
"""
from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

import numpy as np

from narrow_road.grid.rules import AGENT, HUMAN, NONE, OUTCOME_NAMES, RUNNING, STAY, GridConfig, advance, initial_state
from narrow_road.policy import Observation
from narrow_road.scenario.road import ScenarioConfig


def _bay_column_table(cfg: ScenarioConfig, grid: GridConfig) -> list[list[int]]:
    return [cfg.bay_columns(k) for k in range(len(cfg.bays))]


def cells(cfg: ScenarioConfig, x, y, grid: GridConfig | None = None) -> np.ndarray:
    """Grid cells (``row * n + col``) of cars at world positions ``x``, ``y`` (arrays or scalars)."""
    grid = grid or cfg.grid_config()
    x = np.atleast_1d(np.asarray(x, dtype=float))
    y = np.atleast_1d(np.asarray(y, dtype=float))
    n = int(cfg.n_cols)
    col = np.clip(np.floor(x / cfg.segment), 0, n - 1).astype(np.int64)
    out = col.copy()
    pulled = y > cfg.bay_offset / 2
    if pulled.any():
        table = _bay_column_table(cfg, grid)
        for i in np.flatnonzero(pulled):
            k = _nearest_bay(cfg, x[i])
            if k < 0 or not table[k]:
                continue
            bc = np.asarray(table[k])
            c = int(bc[np.argmin(np.abs(bc - col[i]))])
            out[i] = n + c
    return out


_floor = math.floor


class CellMap:
    """:func:`cells` for one car in plain floats (``cell(x, y) -> int``), the bay column table computed
    once per scenario."""

    def __init__(self, cfg: ScenarioConfig):
        self.cfg = cfg
        self.n = int(cfg.n_cols)
        self._last = self.n - 1
        self.segment = cfg.segment
        self.half_off = cfg.bay_offset / 2
        self.table = [list(cfg.bay_columns(k)) for k in range(len(cfg.bays))]
        self.bays = [(float(s), float(ln)) for s, ln in cfg.bays]
        # the pull-over cell of a car in bay k whose centre is in column col: the bay's first nearest column
        # (as np.argmin), a table per bay
        self._pulled = [[self.n + min(bc, key=lambda b: abs(b - col)) for col in range(self.n)] if bc else []
                        for bc in self.table]

    def cell(self, x: float, y: float) -> int:
        col = _floor(x / self.segment)
        last = self._last
        if col < 0:
            col = 0
        elif col > last:
            col = last
        if y > self.half_off:
            best, dist = -1, math.inf
            for k, (s, ln) in enumerate(self.bays):
                d = max(s - x, 0.0, x - s - ln)
                if d < dist:
                    best, dist = k, d
            if best >= 0 and dist <= 5.0 and self.table[best]:
                return self._pulled[best][col]
        return col


_CELLMAPS: dict[int, tuple[ScenarioConfig, CellMap]] = {}


def cell_map(cfg: ScenarioConfig) -> CellMap:
    """The :class:`CellMap` of ``cfg`` (cached per config object)."""
    hit = _CELLMAPS.get(id(cfg))
    if hit is None or hit[0] is not cfg:
        if len(_CELLMAPS) > 64:
            _CELLMAPS.clear()
        hit = _CELLMAPS[id(cfg)] = (cfg, CellMap(cfg))
    return hit[1]


def _nearest_bay(cfg: ScenarioConfig, x: float) -> int:
    best, dist = -1, np.inf
    for k, (s, ln) in enumerate(cfg.bays):
        d = max(s - x, 0.0, x - s - ln)
        if d < dist:
            best, dist = k, d
    return best if dist <= 5.0 else -1      # a car length past a bay end still counts as in it


def predicted_cells(cfg: ScenarioConfig, grid: GridConfig, cars, now: tuple[int, int],
                    horizon: float | None = None, view: str | None = None) -> tuple[int, int]:
    """Each car's cell as the *other* car's pilot sees it (``view`` / ``horizon`` default to
    ``cfg.view`` / ``cfg.lookahead``).

    The car is first moved ``horizon`` seconds on along x at its current velocity.  Then, for a car on
    the road (row a) while the other has not arrived:

    * ``view="gap"``: its column is the viewer's column plus the bumper gap between them in whole
      columns, rounded up - ``d = ceil(gap / segment)`` - so d = 1 means "within one column length of
      me", d = 0 "level with me" (bodies overlapping along x) and d < 0 "passed me" (by more than a
      car length), clipped to the board.  This is the grid's d in the grid's own time: a car one
      column away reaches me within one grid step at the speed limit, wherever in our segments we are;
    * ``view="level"`` (the default): the road segment its centre is in (the cell of :func:`cells`),
      except in the viewer's own column: there it is one column short of the viewer (d = 1) until the
      two are level (bodies overlapping along x, d = 0) and one column past it (d = -1) once it has
      passed - the grid's "directly above" is "level with me", not "somewhere in my 30 m";
    * ``view="cells"``: the road segment its centre is in, except that (with a lookahead) a car coming
      towards the other, which is on the road too, is never placed in or beyond the other's column
      (one column short: two cars in one road column is a collision on the grid).

    A car in a bay keeps the cell it is in (the pull-over row exists only beside bays).  An arrived car
    keeps its goal cell."""
    h = float(cfg.lookahead if horizon is None else horizon)
    view = cfg.view if view is None else view
    if h <= 0 and view == "cells":
        return now
    n = grid.n
    cell = cell_map(cfg).cell
    L = float(cfg.road_length)
    out = list(now)
    for i, car in enumerate(cars):
        j = 1 - i
        other = cars[j]
        if car.arrived or now[i] >= n:
            continue
        x = float(car.position[0])
        if h != 0.0:                             # (x + vx * 0.0 is x: the velocity only with a lookahead)
            x = float(x + float(car.velocity[0]) * h)
        x = 0.0 if x < 0.0 else (L if x > L else x)
        cj = now[j] % n
        if view == "gap":
            if other.arrived:
                out[i] = cell(x, car.position[1])
                continue
            dj = 1 if j == HUMAN else -1             # the viewer's direction in columns (human east)
            dx = dj * (x - float(other.position[0]))
            half = (car.LENGTH + other.LENGTH) / 2
            if abs(dx) < half:
                c = cj
            else:
                k = max(1, math.ceil((abs(dx) - half) / cfg.segment))
                c = cj + dj * k if dx > 0 else cj - dj * k
            out[i] = 0 if c < 0 else (n - 1 if c > n - 1 else c)
            continue
        c = cell(x, car.position[1])
        ci = now[i] % n
        d = 1 if i == HUMAN else -1             # the human drives east (+col), the agent west
        if view == "level" and not other.arrived and c % n == cj:
            # in the viewer's column: d = 0 only once level with it, before that d = 1, after d = -1
            dx = d * (float(other.position[0]) - x)          # > 0: still coming towards the viewer
            half = (car.LENGTH + other.LENGTH) / 2
            if abs(dx) >= half:
                c = cj - d if dx > 0 else cj + d
                c = 0 if c < 0 else (n - 1 if c > n - 1 else c)
        elif not other.arrived and now[j] < n and d * (cj - ci) > 0 and d * (c - cj) >= 0:
            c = cj - d                          # coming on in my road lane: one column short of me
        out[i] = c
    return out[0], out[1]


def stop_cells(cfg: ScenarioConfig, grid: GridConfig, cars, now: tuple[int, int],
               decel: float = 3.0) -> tuple[int, int]:
    """Each car's cell at the point where it can still stop (braking at ``decel`` m/s^2 from its
    current speed) - its own cell in its pilot's grid view with ``ScenarioConfig.stop_cell``.  As in
    :func:`predicted_cells`, a car on the road coming towards the other (on the road too) stops one
    column short of it."""
    n = grid.n
    cell = cell_map(cfg).cell
    L = float(cfg.road_length)
    out = list(now)
    for i, car in enumerate(cars):
        vx = float(car.velocity[0])
        if car.arrived or abs(vx) < 1e-3 or now[i] >= n:
            continue
        x = float(car.position[0] + (1.0 if vx > 0 else -1.0) * vx * vx / (2 * decel))
        x = 0.0 if x < 0.0 else (L if x > L else x)
        c = cell(x, 0.0)
        j = 1 - i
        d = 1 if i == HUMAN else -1
        ci, cj = now[i] % n, now[j] % n
        if not cars[j].arrived and now[j] < n and d * (cj - ci) > 0 and d * (c - cj) >= 0:
            c = cj - d
        out[i] = c
    return out[0], out[1]


@dataclass
class CellState:
    """The grid state of the continuous scene at one moment (absolute cells, NONE = none)."""

    agent: int
    human: int
    agent_prev: int
    human_prev: int
    t: int            # whole grid steps elapsed

    def as_tuple(self) -> tuple:
        return (self.agent, self.human, self.agent_prev, self.human_prev)


class Abstraction:
    """Cell history of one episode; ``update`` once per env step, ``state`` for the grid view."""

    def __init__(self, cfg: ScenarioConfig, step_seconds: float):
        self.cfg = cfg
        self.grid = cfg.grid_config()
        self.step_seconds = float(step_seconds)
        self.lag = max(1, int(round(cfg.grid_step / self.step_seconds)))
        self._grid_step = cfg.grid_step
        self.col = self.grid.col.tolist()          # column of each cell (plain ints, read per step)
        self.reset()

    def reset(self) -> None:
        self.history: deque[tuple[int, int]] = deque(maxlen=self.lag + 1)
        self.predicted: deque[tuple[int, int]] = deque(maxlen=self.lag + 1)
        self.own: deque[tuple[int, int]] = deque(maxlen=self.lag + 1)
        self.steps = 0
        self.time = 0.0

    def update(self, agent_cell: int, human_cell: int, time: float,
               predicted: tuple[int, int] | None = None, own: tuple[int, int] | None = None) -> None:
        """Append the cells of this moment; ``predicted`` = each car's lookahead cell as the other
        sees it (:func:`predicted_cells`), ``own`` = each car's cell as its own pilot sees it
        (:func:`stop_cells`); both default to the cells themselves."""
        now = (int(agent_cell), int(human_cell))
        self.history.append(now)
        self.predicted.append(now if predicted is None else (int(predicted[0]), int(predicted[1])))
        self.own.append(now if own is None else (int(own[0]), int(own[1])))
        self.time = float(time)

    def state(self, predicted: bool = False, own: bool = False) -> CellState:
        """The grid state now; ``predicted=True``: both cars at their lookahead cells (current and
        one grid step ago) - what each side's pilot sees of the *other* car; ``own=True``: at their
        stop cells - what each side's pilot sees of itself."""
        hist = self.predicted if predicted else (self.own if own else self.history)
        a, h = hist[-1]
        if len(hist) > self.lag:
            ap, hp = hist[0]
        else:
            ap = hp = NONE
        return CellState(a, h, ap, hp, int(self.time // self._grid_step + 1e-9))

    def _cells_tuple(self, hist) -> tuple:
        a, h = hist[-1]
        if len(hist) > self.lag:
            ap, hp = hist[0]
        else:
            ap = hp = NONE
        return (a, h, ap, hp)

    def key(self, predicted: bool = False, own: bool = False) -> tuple:
        """``(state().as_tuple(), state(predicted=True).as_tuple() or None, state(own=True).as_tuple() or
        None)`` without building the states (the pilot compares it every step)."""
        return (self._cells_tuple(self.history), self._cells_tuple(self.predicted) if predicted else None,
                self._cells_tuple(self.own) if own else None)

    def observation(self, side: int, lookahead: bool = False, own: bool = False) -> Observation:
        """The grid :class:`Observation` (batch of one) a grid policy playing ``side`` sees; with
        ``lookahead`` the other car's cells (now and previous) are its predicted ones; with ``own``
        ``side``'s cells are its stop cells, else where it is."""
        s = self.state(own=True) if own else self.state()
        o = self.state(predicted=True) if lookahead else self.state()
        arr = lambda v: np.array([v], dtype=np.int64)  # noqa: E731
        if side == AGENT:
            me, me_p, other, other_p = s.agent, s.agent_prev, o.human, o.human_prev
        else:
            me, me_p, other, other_p = s.human, s.human_prev, o.agent, o.agent_prev
        return Observation(self.grid, side, arr(me), arr(other), arr(me_p), arr(other_p), arr(s.t),
                           np.array([True]))


# ---- grid log of a continuous episode ------------------------------------------------------------

def _path(grid: GridConfig, side: int, c0: int, c1: int) -> list[int]:
    """Shortest action sequence moving ``side`` from cell c0 to c1 (BFS over the move table)."""
    if c0 == c1:
        return []
    frontier, seen = [(c0, [])], {c0}
    while frontier:
        nxt = []
        for c, acts in frontier:
            for a in range(4):
                d = int(grid.move[side, c, a])
                if d < 0 or d in seen:
                    continue
                if d == c1:
                    return acts + [a]
                seen.add(d)
                nxt.append((d, acts + [a]))
        frontier = nxt
    raise ValueError(f"no grid path for side {side} from {c0} to {c1}")


def grid_log(grid: GridConfig, states: list[tuple[int, int]]):
    """The grid game's log of a sequence of (agent cell, human cell) states of a continuous episode.

    Every change of state becomes one move (a car whose cell did not change stays; a change that
    needs several grid moves, e.g. ``b4 -> a3``, is split, the other car staying).  The log ends where
    the grid game would end (a collision by the grid's rules, the human's arrival).  Returns
    ``(agent_cells, human_cells, agent_actions, human_actions, grid_outcome)`` with the cells *before*
    each move, as :class:`~narrow_road.data.records.GameRecord` wants them."""
    big = grid.with_(max_steps=10 ** 6)
    s = initial_state(big, 1)
    s.agent[:], s.human[:] = states[0]
    ac, hc, aa, ha = [], [], [], []
    prev = states[0]
    for st in states[1:]:
        if st == prev:
            continue
        pa, ph = _path(grid, AGENT, int(prev[0]), int(st[0])), _path(grid, HUMAN, int(prev[1]), int(st[1]))
        for k in range(max(len(pa), len(ph))):
            a = pa[k] if k < len(pa) else STAY
            h = ph[k] if k < len(ph) else STAY
            if s.agent_home[0]:
                a = STAY
            ac.append(int(s.agent[0]))
            hc.append(int(s.human[0]))
            aa.append(a)
            ha.append(h)
            s = advance(big, s, a, h)
            if s.outcome[0] != RUNNING:
                return (np.array(ac), np.array(hc), np.array(aa), np.array(ha), OUTCOME_NAMES[int(s.outcome[0])])
        prev = st
    return np.array(ac), np.array(hc), np.array(aa), np.array(ha), "running"


__all__ = ["cells", "CellMap", "cell_map", "predicted_cells", "stop_cells", "CellState", "Abstraction", "grid_log"]
