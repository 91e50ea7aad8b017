"""The grid game as an explicit graph of its reachable states, built from the rules themselves.

A node is a running game ``(agent, human, agent_prev, human_prev, agent_home, human_done)`` (the
velocity state plus who has finished); for each pair of actions (agent, human) the graph stores
the next node (or ``-1`` when the game ends) and both players' score changes.  Two rule sets:

``semantics="web"`` (default) - the study's web game, which produced the data, computed by
  :func:`narrow_road.grid.rules.advance` itself: the agent that arrives first stays parked on
  ``a1`` (still an obstacle), the human's arrival ends the game and credits the agent its
  remaining shortest path.  ``human_done`` is always False.
``semantics="paper"`` - the paper's game description: "the game ends only for the agent that has
  reached its destination ... the second agent continues to play until it reaches its
  destination".  A finished player leaves the board (no obstacle, no more cost: its cell is its
  destination, its action is moot); the other pays -1 per step until it arrives; the game ends
  when both have arrived or on a collision.  Nobody is credited.

The step cap is not part of the graph; solvers apply it as a horizon.  Used by
:mod:`narrow_road.equilibria.best_response`.
"""
from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from narrow_road.grid.rules import (AGENT, HUMAN, N_ACTIONS, RUNNING, STAY, GameState, GridConfig, advance,
                                    collides, initial_state)
from narrow_road.grid.states import state_index, table_key
from narrow_road.policy import Observation


@dataclass(frozen=True)
class GameGraph:
    cfg: GridConfig
    agent: np.ndarray        # (S,) cells of each node
    human: np.ndarray
    agent_prev: np.ndarray
    human_prev: np.ndarray
    home: np.ndarray         # (S,) bool agent parked / finished
    nxt: np.ndarray          # (S, 4, 4) next node for (agent action, human action); -1 = game over
    reward: np.ndarray       # (2, S, 4, 4) score change of (agent, human)
    legal: np.ndarray        # (2, S, 4) legal actions of each side (a finished side: stay only)
    human_done: np.ndarray = None   # (S,) bool human finished (paper semantics only)
    semantics: str = "web"

    def done(self, side: int) -> np.ndarray:
        """(S,) bool: ``side`` has finished (its action is moot)."""
        return self.home if side == AGENT else self.human_done

    @property
    def n(self) -> int:
        return len(self.agent)

    @property
    def code(self) -> np.ndarray:
        """(S,) integer code of each node (:func:`node_code`)."""
        return node_code(self.cfg, self.agent, self.human, self.agent_prev, self.human_prev, self.home,
                         self.human_done)

    def observation(self, side: int) -> Observation:
        """Every node as one batch, seen from ``side`` (t = 0: policies here must be stationary)."""
        a, h, ap, hp = self.agent, self.human, self.agent_prev, self.human_prev
        t = np.zeros(self.n, dtype=np.int64)
        act = np.ones(self.n, dtype=bool)
        if side == AGENT:
            return Observation(self.cfg, AGENT, a, h, ap, hp, t, act)
        return Observation(self.cfg, HUMAN, h, a, hp, ap, t, act)

    def key(self, i: int) -> str:
        """The study table key of node ``i`` (plus `` parked`` when the agent is parked)."""
        k = table_key(self.cfg, self.agent[i], self.human[i], self.agent_prev[i], self.human_prev[i])
        if self.home[i]:
            k += " parked" if self.semantics == "web" else " agent-done"
        if self.human_done[i]:
            k += " human-done"
        return k


def node_code(cfg: GridConfig, agent, human, agent_prev, human_prev, home, human_done=False) -> np.ndarray:
    """Velocity state index * 4 + agent finished + 2 * human finished.  (A player on its
    destination has always finished, so both flags can be read off an observation as
    ``agent == cfg.goal[AGENT]`` and ``human == cfg.goal[HUMAN]``.)"""
    idx = state_index(cfg, agent, human, agent_prev, human_prev, velocity=True)
    return idx * 4 + np.asarray(home, np.int64) + 2 * np.asarray(human_done, np.int64)


_FIELDS = ("agent", "human", "agent_prev", "human_prev", "home", "hdone")


def _web_step(cfg, big, st, a_act, h_act):
    """The web game's step, by rules.advance.  Returns next fields, rewards, running, legal."""
    a, h, ap, hp, home, hdone = st
    B = len(a)
    z = np.zeros(B, dtype=np.int64)
    gs = GameState(agent=a, human=h, agent_prev=ap, human_prev=hp, t=z.copy(), agent_score=np.zeros(B),
                   human_score=np.zeros(B), agent_home=home, outcome=z.copy(), agent_home_t=z - 1)
    out = advance(big, gs, a_act, h_act, illegal="stay")
    ok = (cfg.legal[AGENT, a, a_act] | home) & cfg.legal[HUMAN, h, h_act]   # a parked agent's action is moot
    running = (out.outcome == RUNNING) & ok
    nxt = (out.agent, out.human, out.agent_prev, out.human_prev, out.agent_home, np.zeros(B, bool))
    return nxt, out.agent_score, out.human_score, running, ok


def _paper_step(cfg, st, a_act, h_act):
    """The paper's game: a finished player leaves the board; the other plays on; no credit."""
    a, h, ap, hp, adone, hdone = st
    ok = (cfg.legal[AGENT, a, a_act] | adone) & (cfg.legal[HUMAN, h, h_act] | hdone)
    aa = np.where(adone | ~ok, STAY, a_act)
    ha = np.where(hdone | ~ok, STAY, h_act)
    a2, h2 = cfg.move[AGENT, a, aa], cfg.move[HUMAN, h, ha]
    ra = np.where(adone, 0.0, cfg.step)
    rh = np.where(hdone, 0.0, cfg.step)
    crash = ~adone & ~hdone & collides(cfg, a, h, a2, h2)
    ra, rh = ra + cfg.collision * crash, rh + cfg.collision * crash
    ga, gh = cfg.goal
    a_arr = ~adone & ~crash & (a2 == ga)
    h_arr = ~hdone & ~crash & (h2 == gh)
    ra, rh = ra + cfg.arrival * a_arr, rh + cfg.arrival * h_arr
    adone2, hdone2 = adone | a_arr, hdone | h_arr
    running = ok & ~crash & ~(adone2 & hdone2)
    return (a2, h2, a, h, adone2, hdone2), ra, rh, running, ok


@lru_cache(maxsize=16)
def game_graph(cfg: GridConfig, semantics: str = "web") -> GameGraph:
    """Breadth-first enumeration of every running state reachable from the start."""
    if semantics not in ("web", "paper"):
        raise ValueError(f"unknown game semantics {semantics!r}; valid: web, paper")
    big = cfg.with_(max_steps=10**9)          # the cap is a horizon of the solvers, not of the graph
    s0 = initial_state(cfg, 1)
    start = (s0.agent, s0.human, s0.agent_prev, s0.human_prev, s0.agent_home, np.zeros(1, bool))
    cols = [[x.copy()] for x in start]
    codes = {int(node_code(cfg, *start)[0]): 0}
    frontier = start
    nxt_rows, rew_rows = [], []
    aa = np.repeat(np.arange(N_ACTIONS), N_ACTIONS)   # 16 action pairs, agent-major
    ha = np.tile(np.arange(N_ACTIONS), N_ACTIONS)
    while len(frontier[0]):
        F = len(frontier[0])
        rep = tuple(np.repeat(x, 16) for x in frontier)
        a_act, h_act = np.tile(aa, F), np.tile(ha, F)
        if semantics == "web":
            out, ra, rh, running, ok = _web_step(cfg, big, rep, a_act, h_act)
        else:
            out, ra, rh, running, ok = _paper_step(cfg, rep, a_act, h_act)
        code = node_code(cfg, *out)
        nxt = np.full(F * 16, -1, dtype=np.int64)
        new_rows = []
        for j in np.flatnonzero(running):
            c = int(code[j])
            idx = codes.get(c)
            if idx is None:
                idx = len(codes)
                codes[c] = idx
                new_rows.append(j)
            nxt[j] = idx
        nxt_rows.append(nxt.reshape(F, 4, 4))
        r = np.where(ok, np.stack([ra, rh]), 0.0)
        rew_rows.append(r.reshape(2, F, 4, 4))
        new_rows = np.array(new_rows, dtype=np.int64)
        frontier = tuple(x[new_rows] for x in out)
        for c, x in zip(cols, frontier):
            c.append(x)
    a, h, ap, hp, home, hdone = (np.concatenate(c) for c in cols)
    legal = np.stack([cfg.legal[AGENT, a], cfg.legal[HUMAN, h]])
    stay_only = np.arange(N_ACTIONS) == STAY
    legal[AGENT][home] = stay_only
    legal[HUMAN][hdone] = stay_only
    g = GameGraph(cfg, a, h, ap, hp, home.astype(bool), np.concatenate(nxt_rows), np.concatenate(rew_rows, axis=1),
                  legal, hdone.astype(bool), semantics)
    for arr in (g.agent, g.human, g.agent_prev, g.human_prev, g.home, g.nxt, g.reward, g.legal, g.human_done):
        arr.setflags(write=False)
    return g


__all__ = ["GameGraph", "game_graph", "node_code"]
