"""A plain per-episode Python loop over the game rules: the reference the vectorised engine is checked
and benchmarked against.

One game at a time, scalars and lists only (no numpy), written directly from the rules as the module
doc of :mod:`narrow_road.grid.rules` states them.  Players are plain callables
``choose(me, other, me_prev, other_prev, t, rng) -> action`` (cells and actions as in the rules; ``rng``
is a ``random.Random`` or a numpy Generator, whatever the callable wants).  :func:`policy_chooser`
wraps any batched :class:`~narrow_road.policy.Policy` as such a callable by calling it on a batch of
one (slow, but the same player).
"""
from __future__ import annotations

from dataclasses import dataclass

from narrow_road.grid.rules import AGENT, HUMAN, GridConfig
from narrow_road.policy import Observation

ADVANCE, STAY, DOWN, UP = 0, 1, 2, 3


@dataclass
class PlainGame:
    agent_cells: list
    human_cells: list
    agent_actions: list
    human_actions: list
    agent_score: float
    human_score: float
    outcome: str            # arrived | collision | timeout
    agent_home_t: int       # -1 if the agent never arrived

    @property
    def steps(self) -> int:
        return len(self.agent_actions)


class PlainRules:
    """The grid's move tables as Python lists, built from the rules' words."""

    def __init__(self, cfg: GridConfig):
        n = cfg.n
        bays = set(range(1, n + 1)) if cfg.bays is None else set(cfg.bays)
        self.n, self.cfg = n, cfg
        self.move = [[[-1] * 4 for _ in range(2 * n)] for _ in (AGENT, HUMAN)]
        for side, d in ((AGENT, -1), (HUMAN, 1)):
            for col in range(n):
                road, bay = col, n + col
                m = self.move[side][road]
                m[STAY] = road
                if 0 <= col + d < n:
                    m[ADVANCE] = road + d
                if col + 1 in bays:
                    m[DOWN] = bay
                    mb = self.move[side][bay]
                    mb[STAY], mb[UP] = bay, road
        self.agent_goal, self.human_goal = 0, n - 1

    def agent_remaining(self, cell: int) -> int:
        return cell % self.n + cell // self.n

    def play(self, agent_choose, human_choose, rng_agent, rng_human) -> PlainGame:
        cfg, n = self.cfg, self.n
        a, h, ap, hp = n - 1, 0, -1, -1
        a_score = h_score = 0.0
        home, home_t = False, -1
        cells_a, cells_h, acts_a, acts_h = [], [], [], []
        outcome = "timeout"
        for t in range(cfg.max_steps):
            x = STAY if home else agent_choose(a, h, ap, hp, t, rng_agent)
            y = human_choose(h, a, hp, ap, t, rng_human)
            cells_a.append(a)
            cells_h.append(h)
            acts_a.append(x)
            acts_h.append(y)
            a2, h2 = self.move[AGENT][a][x], self.move[HUMAN][h][y]
            if a2 < 0 or h2 < 0:
                raise ValueError(f"illegal action at step {t}: agent {x} from {a}, human {y} from {h}")
            h_score += cfg.step
            if not home:
                a_score += cfg.step
            crash = a2 == h2 or (a2 == h and h2 == a and a < n and h < n)
            ap, hp, a, h = a, h, a2, h2
            if crash:
                a_score += cfg.collision
                h_score += cfg.collision
                outcome = "collision"
                break
            if not home and a == self.agent_goal:
                home, home_t = True, t + 1
                a_score += cfg.arrival
            if h == self.human_goal:
                h_score += cfg.arrival
                if not home:
                    a_score += cfg.step * self.agent_remaining(a) + cfg.arrival
                outcome = "arrived"
                break
        return PlainGame(cells_a, cells_h, acts_a, acts_h, a_score, h_score, outcome, home_t)


def policy_chooser(policy, cfg: GridConfig, side: int):
    """A batched Policy as a plain per-game callable (reset must have been called with batch 1)."""
    import numpy as np  # numpy is heavy to import: loaded only when used


    def choose(me, other, me_prev, other_prev, t, rng):
        o = Observation(cfg, side, np.array([me]), np.array([other]), np.array([me_prev]),
                        np.array([other_prev]), np.array([t]), np.array([True]))
        return int(policy.act(o, rng)[0])
    return choose


__all__ = ["PlainRules", "PlainGame", "policy_chooser"]
