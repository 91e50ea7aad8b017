"""The grid game as an explicit graph of its reachable states, built from the rules themselves.

A node is a running game ``(agent, human, agent_prev, human_prev, agent_home)`` (the velocity
state plus whether the agent is parked on its destination); for each pair of actions
(agent, human) the graph stores the next node (or ``-1`` when the game ends: collision or the
human's arrival) and both players' score changes, all computed by
:func:`narrow_road.grid.rules.advance` on one batch, so the graph *is* the web game's scoring
(parked agent, credit on the human's arrival).  The step cap is not part of the graph; solvers
apply it as a horizon.  Used by :mod:`narrow_road.equilibria.best_response`.
"""
from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from narrow_road.grid.rules import (AGENT, HUMAN, N_ACTIONS, RUNNING, GameState, GridConfig, advance,
                                    initial_state)
from narrow_road.grid.states import state_index, table_key
from narrow_road.policy import Observation


@dataclass(frozen=True)
class GameGraph:
    cfg: GridConfig
    agent: np.ndarray        # (S,) cells of each node
    human: np.ndarray
    agent_prev: np.ndarray
    human_prev: np.ndarray
    home: np.ndarray         # (S,) bool agent parked
    nxt: np.ndarray          # (S, 4, 4) next node for (agent action, human action); -1 = game over
    reward: np.ndarray       # (2, S, 4, 4) score change of (agent, human)
    legal: np.ndarray        # (2, S, 4) legal actions of each side

    @property
    def n(self) -> int:
        return len(self.agent)

    @property
    def code(self) -> np.ndarray:
        """(S,) integer code of each node (:func:`node_code`)."""
        return node_code(self.cfg, self.agent, self.human, self.agent_prev, self.human_prev, self.home)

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
        return k + (" parked" if self.home[i] else "")


def node_code(cfg: GridConfig, agent, human, agent_prev, human_prev, home) -> np.ndarray:
    """Velocity state index * 2 + parked.  (An agent on its destination is always parked, so
    ``home`` can be read off an observation as ``agent == cfg.goal[AGENT]``.)"""
    return state_index(cfg, agent, human, agent_prev, human_prev, velocity=True) * 2 + np.asarray(home, np.int64)


def _node_code(cfg: GridConfig, s: GameState) -> np.ndarray:
    return node_code(cfg, s.agent, s.human, s.agent_prev, s.human_prev, s.agent_home)


def _state_of(cfg: GridConfig, a, h, ap, hp, home) -> GameState:
    B = len(a)
    z = np.zeros(B, dtype=np.int64)
    return GameState(agent=np.asarray(a, np.int64), human=np.asarray(h, np.int64),
                     agent_prev=np.asarray(ap, np.int64), human_prev=np.asarray(hp, np.int64), t=z.copy(),
                     agent_score=np.zeros(B), human_score=np.zeros(B), agent_home=np.asarray(home, bool),
                     outcome=z.copy(), agent_home_t=z - 1)


@lru_cache(maxsize=16)
def game_graph(cfg: GridConfig) -> GameGraph:
    """Breadth-first enumeration of every running state reachable from the start."""
    big = cfg.with_(max_steps=10**9)          # the cap is a horizon of the solvers, not of the graph
    s0 = initial_state(cfg, 1)
    cols = {k: [getattr(s0, k).copy()] for k in ("agent", "human", "agent_prev", "human_prev", "agent_home")}
    codes = {int(_node_code(cfg, s0)[0]): 0}
    frontier = s0
    nxt_rows, rew_rows = [], []
    aa = np.repeat(np.arange(N_ACTIONS), N_ACTIONS)   # 16 action pairs, agent-major
    ha = np.tile(np.arange(N_ACTIONS), N_ACTIONS)
    while frontier.batch:
        F = frontier.batch
        rep = _state_of(cfg, *(np.repeat(getattr(frontier, k), 16) for k in
                               ("agent", "human", "agent_prev", "human_prev", "agent_home")))
        a_act, h_act = np.tile(aa, F), np.tile(ha, F)
        out = advance(big, rep, a_act, h_act, illegal="stay")
        ok = cfg.legal[AGENT, rep.agent, a_act] | rep.agent_home      # a parked agent's action is moot
        ok &= cfg.legal[HUMAN, rep.human, h_act]
        running = (out.outcome == RUNNING) & ok
        code = _node_code(cfg, out)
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
        r = np.stack([out.agent_score, out.human_score])           # from zero scores: the step's change
        r = np.where(ok, r, 0.0)
        rew_rows.append(r.reshape(2, F, 4, 4))
        new_rows = np.array(new_rows, dtype=np.int64)
        frontier = _state_of(cfg, out.agent[new_rows], out.human[new_rows], out.agent_prev[new_rows],
                             out.human_prev[new_rows], out.agent_home[new_rows])
        for k in cols:
            cols[k].append(getattr(frontier, k))
    cat = {k: np.concatenate(v) for k, v in cols.items()}
    legal = np.stack([cfg.legal[AGENT, cat["agent"]], cfg.legal[HUMAN, cat["human"]]])
    g = GameGraph(cfg, cat["agent"], cat["human"], cat["agent_prev"], cat["human_prev"], cat["agent_home"],
                  np.concatenate(nxt_rows), np.concatenate(rew_rows, axis=1), legal)
    for arr in (g.agent, g.human, g.agent_prev, g.human_prev, g.home, g.nxt, g.reward, g.legal):
        arr.setflags(write=False)
    return g


__all__ = ["GameGraph", "game_graph", "node_code"]
