"""The rules of the single track road game on a 2 x n grid: the one place they live.

Coordinates follow the study: road cells ``a1..an`` (row 0), pull-over cells ``b1..bn`` (row 1).
A cell is the integer ``row * n + col`` with ``col`` 0-based; ``NONE`` (-1) stands for "no cell"
(the previous position before the first move).  The *human* (red) starts at ``a1`` and drives right
to ``an``; the *agent* (blue) starts at ``an`` and drives left to ``a1``.

Actions are side-relative: ``ADVANCE`` (towards one's destination: right for the human, left for the
agent), ``STAY``, ``DOWN`` (road -> pull-over, only where the column has a pull-over cell) and ``UP``
(pull-over -> road).  Both players move at once.  They collide when they end in one cell or swap
cells head-on on the road.  Scoring follows the study's web game, which produced the data:

* every step costs the human ``step`` (-1); the human's game ends on arrival (+``arrival``);
* the agent pays ``step`` per move until it arrives; an agent that arrives first stays parked on
  its destination cell (still an obstacle) and pays nothing more;
* when the human arrives first, the agent is credited its remaining shortest path (``step`` per
  column to go, plus one more from the pull-over row) and +``arrival``; the game is over;
* a collision costs both ``collision`` (-100) and ends the game; the step cap ends it as a timeout.

Everything is vectorised over a batch of episodes: :func:`advance` moves many games one step at once.
"""
from __future__ import annotations

from dataclasses import dataclass, field, replace
from functools import cached_property

import numpy as np

AGENT, HUMAN = 0, 1
SIDES = ("agent", "human")
ADVANCE, STAY, DOWN, UP = 0, 1, 2, 3
N_ACTIONS = 4
ACTION_NAMES = ("advance", "stay", "down", "up")
NONE = -1

# outcome codes of a game
RUNNING, ARRIVED, COLLISION, TIMEOUT = 0, 1, 2, 3
OUTCOME_NAMES = ("running", "arrived", "collision", "timeout")
# who passed first (reached their destination first) in a game: neither, the agent, the human, both at once
FIRST_NONE, FIRST_AGENT, FIRST_HUMAN, FIRST_BOTH = 0, 1, 2, 3
FIRST_NAMES = ("none", "agent", "human", "both")


MAX_N = 100            # columns: the velocity state tables have (2n)^2 (2n+1)^2 entries
MAX_STEPS = 10**9      # a game's step cap (10**9 = "no cap" for the solvers; commands limit it further)


class GameConfigError(ValueError):
    """An impossible grid configuration; the message names the field and the value."""


class IllegalActionError(ValueError):
    """A player chose an action that its cell does not allow."""


@dataclass(frozen=True)
class GridConfig:
    """A 2 x n single track road.

    n: number of columns (>= 3).  bays: study column numbers (1..n) that have a pull-over cell;
    ``None`` means every column (the paper's grid).  collision / arrival / step: the game's rewards.
    max_steps: the step cap of a simulated game (a game that reaches it is a timeout).
    """

    n: int = 6
    bays: tuple[int, ...] | None = None
    collision: float = -100.0
    arrival: float = 30.0
    step: float = -1.0
    max_steps: int = 50

    def __post_init__(self):
        if not isinstance(self.n, (int, np.integer)) or isinstance(self.n, bool) or self.n < 3:
            raise GameConfigError(f"GridConfig.n must be an integer >= 3, got {self.n!r}")
        if self.n > MAX_N:
            raise GameConfigError(f"GridConfig.n = {self.n} is larger than {MAX_N} columns (the state tables "
                                  f"grow as n^4; the study's road has 6)")
        if self.bays is not None:
            if isinstance(self.bays, (str, bytes)) or not all(
                    isinstance(b, (int, np.integer)) and not isinstance(b, bool) for b in self.bays):
                raise GameConfigError(f"GridConfig.bays must be integer column numbers, got {self.bays!r}")
            bays = tuple(int(b) for b in self.bays)
            bad = [b for b in bays if not 1 <= b <= self.n]
            if bad:
                raise GameConfigError(
                    f"GridConfig.bays must be study column numbers in 1..{self.n}, got {bad}")
            if len(set(bays)) != len(bays):
                raise GameConfigError(f"GridConfig.bays has repeated columns: {list(bays)}")
            object.__setattr__(self, "bays", tuple(sorted(bays)))
        if (not isinstance(self.max_steps, (int, np.integer)) or isinstance(self.max_steps, bool)
                or not 1 <= self.max_steps <= MAX_STEPS):
            raise GameConfigError(f"GridConfig.max_steps must be an integer in 1..{MAX_STEPS}, got "
                                  f"{self.max_steps!r}")
        for name in ("collision", "arrival", "step"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float, np.number)) or not np.isfinite(v):
                raise GameConfigError(f"GridConfig.{name} must be a finite number, got {v!r}")

    def with_(self, **changes) -> "GridConfig":
        return replace(self, **changes)

    # --- geometry -------------------------------------------------------------------------
    @property
    def n_cells(self) -> int:
        return 2 * self.n

    @cached_property
    def bay_mask(self) -> np.ndarray:
        """(n,) bool: column (0-based) has a pull-over cell."""
        m = np.zeros(self.n, dtype=bool)
        if self.bays is None:
            m[:] = True
        else:
            m[[b - 1 for b in self.bays]] = True
        return m

    @cached_property
    def col(self) -> np.ndarray:
        return np.arange(self.n_cells) % self.n

    @cached_property
    def row(self) -> np.ndarray:
        return np.arange(self.n_cells) // self.n

    @cached_property
    def exists(self) -> np.ndarray:
        """(n_cells,) bool: the cell exists (every road cell; pull-over cells where a bay is)."""
        return np.concatenate([np.ones(self.n, bool), self.bay_mask])

    @property
    def start(self) -> tuple[int, int]:
        """(agent, human) start cells: an and a1."""
        return (self.n - 1, 0)

    @property
    def goal(self) -> tuple[int, int]:
        """(agent, human) destination cells: a1 and an."""
        return (0, self.n - 1)

    def cell(self, col: int, row: int = 0) -> int:
        return row * self.n + col

    # --- move tables ----------------------------------------------------------------------
    @cached_property
    def move(self) -> np.ndarray:
        """(2, n_cells, 4) int: next cell of side s in cell c taking action a; NONE if illegal."""
        n = self.n
        t = np.full((2, self.n_cells, N_ACTIONS), NONE, dtype=np.int64)
        for side, d in ((AGENT, -1), (HUMAN, +1)):
            for c in range(self.n_cells):
                if not self.exists[c]:
                    continue
                col, row = c % n, c // n
                t[side, c, STAY] = c
                if row == 0:
                    if 0 <= col + d < n:
                        t[side, c, ADVANCE] = c + d
                    if self.bay_mask[col]:
                        t[side, c, DOWN] = c + n
                else:
                    t[side, c, UP] = c - n
        t.setflags(write=False)
        return t

    @cached_property
    def legal(self) -> np.ndarray:
        """(2, n_cells, 4) bool legal-action mask."""
        m = self.move >= 0
        m.setflags(write=False)
        return m

    @cached_property
    def remaining(self) -> np.ndarray:
        """(2, n_cells) int: shortest remaining path (columns to go, plus one from the pull-over row)."""
        col, row = self.col, self.row
        r = np.stack([col + row, (self.n - 1 - col) + row]).astype(np.int64)
        r.setflags(write=False)
        return r

    def progress(self, side: int, cells: np.ndarray) -> np.ndarray:
        """Columns travelled from the side's start (0 at start, n-1 at destination)."""
        c = self.col[np.asarray(cells)]
        return (self.n - 1 - c) if side == AGENT else c

    def legal_actions(self, side: int, cell: int) -> list[int]:
        return [a for a in range(N_ACTIONS) if self.legal[side, cell, a]]


# ---- batched game state -------------------------------------------------------------------

@dataclass
class GameState:
    """A batch of B games at one moment. Cells are ints (see module doc); prev cells are NONE
    before the first move.  ``agent_home`` marks an agent parked on its destination."""

    agent: np.ndarray
    human: np.ndarray
    agent_prev: np.ndarray
    human_prev: np.ndarray
    t: np.ndarray
    agent_score: np.ndarray
    human_score: np.ndarray
    agent_home: np.ndarray
    outcome: np.ndarray
    agent_home_t: np.ndarray = field(default=None)  # step at which the agent arrived (-1: not)

    @property
    def done(self) -> np.ndarray:
        return self.outcome != RUNNING

    @property
    def batch(self) -> int:
        return len(self.agent)

    def copy(self) -> "GameState":
        return GameState(**{k: v.copy() for k, v in self.__dict__.items()})


def initial_state(cfg: GridConfig, batch: int = 1) -> GameState:
    a0, h0 = cfg.start
    z = np.zeros(batch, dtype=np.int64)
    return GameState(
        agent=z + a0, human=z + h0, agent_prev=z + NONE, human_prev=z + NONE, t=z.copy(),
        agent_score=np.zeros(batch), human_score=np.zeros(batch),
        agent_home=np.zeros(batch, dtype=bool), outcome=z.copy(), agent_home_t=z + NONE)


def collides(cfg: GridConfig, a_from, h_from, a_to, h_to) -> np.ndarray:
    """Both end in one cell, or they swap cells head-on on the road.  A swap between a road cell
    and the pull-over cell below it (one goes down as the other comes up) is not a collision:
    the study's web game let them pass that way (e.g. game-0162 of the export)."""
    a_from, h_from, a_to, h_to = map(np.asarray, (a_from, h_from, a_to, h_to))
    head_on = (a_to == h_from) & (h_to == a_from) & (cfg.row[a_from] == 0) & (cfg.row[h_from] == 0)
    return (a_to == h_to) | head_on


def advance(cfg: GridConfig, s: GameState, agent_act, human_act, *, illegal: str = "raise") -> GameState:
    """Move every running game of ``s`` one step; finished games are left as they are.

    ``illegal``: ``"raise"`` (IllegalActionError naming the episode) or ``"stay"`` (an illegal
    action is executed as stay).  A parked agent stays whatever it chose.  Returns a new state
    (``s`` is untouched); :func:`advance_inplace` is the same step without the copy.
    """
    return advance_inplace(cfg, s.copy(), agent_act, human_act, illegal=illegal)


# ---- study notation -----------------------------------------------------------------------

def cell_name(cfg: GridConfig, cell: int) -> str:
    """'a3' style name of a cell (study coordinates); NONE is 'a-9', the study's placeholder."""
    if cell == NONE:
        return "a-9"
    return f"{'ab'[cell // cfg.n]}{cell % cfg.n + 1}"


def parse_cell(cfg: GridConfig, name: str) -> int:
    """Inverse of :func:`cell_name`; raises ValueError on a malformed or off-board name."""
    name = name.strip()
    if name == "a-9":
        return NONE
    if len(name) < 2 or name[0] not in "ab" or not (name[1:].isascii() and name[1:].isdigit()) or len(name) > 8:
        raise ValueError(f"malformed cell {name!r} (expected a1..a{cfg.n} or b1..b{cfg.n})")
    col, row = int(name[1:]) - 1, "ab".index(name[0])
    if not 0 <= col < cfg.n:
        raise ValueError(f"cell {name!r} is off a board of {cfg.n} columns")
    c = row * cfg.n + col
    if not cfg.exists[c]:
        raise ValueError(f"cell {name!r} has no pull-over cell in this configuration")
    return c


# study action labels per side; index = action code
STUDY_ACTIONS = (("left", "stay", "down", "up"), ("right", "stay", "down", "up"))


def action_label(side: int, action: int) -> str:
    return STUDY_ACTIONS[side][action]


def parse_action(side: int, label: str) -> int:
    label = label.strip()
    try:
        return STUDY_ACTIONS[side].index(label)
    except ValueError:
        raise ValueError(
            f"unknown {SIDES[side]} action {label!r} (expected one of {', '.join(STUDY_ACTIONS[side])})"
        ) from None


# ---- fast in-place stepping (the evaluation engine's hot loop) -----------------------------

_JOINT_CACHE: dict = {}


def joint_tables(cfg: GridConfig):
    """Joint move tables over ``j = ((agent * C + human) * 4 + agent_act) * 4 + human_act``:
    (agent's next cell, human's next cell, collision) built from :attr:`GridConfig.move` and
    :func:`collides`, so :func:`advance_inplace` follows exactly the rules of :func:`advance`."""
    key = cfg
    if key not in _JOINT_CACHE:
        C = cfg.n_cells
        a, h, x, y = np.meshgrid(np.arange(C), np.arange(C), np.arange(N_ACTIONS), np.arange(N_ACTIONS),
                                 indexing="ij")
        a, h, x, y = (v.ravel() for v in (a, h, x, y))
        a_to, h_to = cfg.move[AGENT, a, x], cfg.move[HUMAN, h, y]
        crash = collides(cfg, a, h, np.where(a_to < 0, a, a_to), np.where(h_to < 0, h, h_to))
        crash &= (a_to >= 0) & (h_to >= 0)
        for v in (a_to, h_to, crash):
            v.setflags(write=False)
        _JOINT_CACHE[key] = (a_to, h_to, crash)
    return _JOINT_CACHE[key]


def advance_inplace(cfg: GridConfig, s: GameState, agent_act, human_act, *, illegal: str = "raise") -> GameState:
    """The game's step (see the module doc), overwriting and returning ``s``.  The moves and the
    collision test come from :func:`joint_tables`, built from :attr:`GridConfig.move` and
    :func:`collides`; it skips work when every game is running."""
    if illegal not in ("raise", "stay"):
        raise ValueError(f"illegal must be 'raise' or 'stay', got {illegal!r}")
    agent_act = np.asarray(agent_act, dtype=np.int64)
    human_act = np.asarray(human_act, dtype=np.int64)
    if agent_act.shape != s.agent.shape:
        agent_act = np.broadcast_to(agent_act, s.agent.shape)
    if human_act.shape != s.human.shape:
        human_act = np.broadcast_to(human_act, s.human.shape)
    run = s.outcome == RUNNING
    all_run = bool(run.all())
    home_any = bool(s.agent_home.any())
    a_act = np.where(s.agent_home, STAY, agent_act) if home_any else agent_act
    lo = min(int(a_act.min(initial=0)), int(human_act.min(initial=0)))
    hi = max(int(a_act.max(initial=0)), int(human_act.max(initial=0)))
    if lo < 0 or hi >= N_ACTIONS:
        bad = ((a_act < 0) | (a_act >= N_ACTIONS) | (human_act < 0) | (human_act >= N_ACTIONS)) & run
        if bad.any():
            raise IllegalActionError(f"action out of range 0..3 in episode(s) {np.flatnonzero(bad)[:10].tolist()}")
        a_act, human_act = np.clip(a_act, 0, 3), np.clip(human_act, 0, 3)
    J_a, J_h, J_c = joint_tables(cfg)
    C = cfg.n_cells
    j = s.agent * (C * 16)
    j += s.human * 16
    j += a_act * 4
    j += human_act
    a_to, h_to, crash = J_a[j], J_h[j], J_c[j]
    bad_a, bad_h = a_to < 0, h_to < 0
    if not all_run:
        bad_a &= run
        bad_h &= run
    if bad_a.any() or bad_h.any():
        if illegal == "raise":
            i = int(np.flatnonzero(bad_a | bad_h)[0])
            who = "agent" if bad_a[i] else "human"
            cell = (s.agent if bad_a[i] else s.human)[i]
            act = (a_act if bad_a[i] else human_act)[i]
            raise IllegalActionError(
                f"episode {i}: {who} cannot {ACTION_NAMES[act]} from {cell_name(cfg, int(cell))}")
        # an illegal move is a stay: recompute moves and collisions from the legal replacement
        a_act = np.where(bad_a, STAY, a_act)
        h_act = np.where(bad_h, STAY, human_act)
        j = ((s.agent * C + s.human) * 4 + a_act) * 4 + h_act
        a_to, h_to, crash = J_a[j], J_h[j], J_c[j]
    if not all_run:
        a_to = np.where(run, a_to, s.agent)
        h_to = np.where(run, h_to, s.human)
        crash &= run
        s.agent_prev = np.where(run, s.agent, s.agent_prev)
        s.human_prev = np.where(run, s.human, s.human_prev)
        s.t += run
        s.human_score += cfg.step * run
    else:
        s.agent_prev, s.human_prev = s.agent, s.human
        s.t += 1
        s.human_score += cfg.step
    paying = ~s.agent_home
    if not all_run:
        paying &= run
    s.agent_score += cfg.step * paying
    s.agent, s.human = a_to, h_to
    if crash.any():
        s.agent_score += cfg.collision * crash
        s.human_score += cfg.collision * crash
        s.outcome[crash] = COLLISION
        ok = ~crash
        if not all_run:
            ok &= run
    else:
        ok = run
    a_goal, h_goal = cfg.goal
    a_arr = ok & paying & (a_to == a_goal)
    if a_arr.any():
        s.agent_score += cfg.arrival * a_arr
        s.agent_home = s.agent_home | a_arr
        s.agent_home_t = np.where(a_arr, s.t, s.agent_home_t)
    h_arr = ok & (h_to == h_goal)
    if h_arr.any():
        credit = h_arr & ~s.agent_home
        s.human_score += cfg.arrival * h_arr
        s.agent_score += credit * (cfg.step * cfg.remaining[AGENT, a_to] + cfg.arrival)
        s.outcome[h_arr] = ARRIVED
    if int(s.t.max(initial=0)) >= cfg.max_steps:
        timeout = (s.outcome == RUNNING) & (s.t >= cfg.max_steps)
        s.outcome[timeout] = TIMEOUT
    return s
