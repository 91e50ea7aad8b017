"""The agent policy of a solved MDP: greedy in the optimal Q values, playable in any game.

:class:`SolvedPolicy` looks each observed state up among the MDP's running states (dense index,
``searchsorted``) and plays the action of highest Q (ties to the lowest action code: advance, stay,
down, up).  ``action_values`` gives those Q values (-inf for illegal actions).

Fallback for states outside the MDP (documented rule):
  * the agent on its destination (parked): stay;
  * otherwise, the state's position pair ``(agent, human)`` with any previous cells: the mean Q over
    the MDP's states with that position pair (a velocity state the rules reach from no modelled
    history); if the MDP has no state with that pair either (e.g. the human already arrived under the
    ``paper`` reward, where the game is over): stay.  ``action_values`` gives the sibling mean, or 0 for
    stay and -inf elsewhere in the last case, consistently with ``act``.
"""
from __future__ import annotations

import numpy as np

from narrow_road.grid.rules import AGENT, N_ACTIONS, STAY, GridConfig
from narrow_road.grid.states import state_index
from narrow_road.planning.mdp import Solution, TabularMDP, solve
from narrow_road.policy import Observation, Policy


class SolvedPolicy(Policy):
    """Agent-side policy of a solved agent MDP (see module doc)."""

    def __init__(self, mdp: TabularMDP, solution: Solution | None = None, name: str = "solved"):
        if mdp.info.get("kind") != "agent":
            raise ValueError("SolvedPolicy needs an MDP from build_agent_mdp")
        solution = solution or solve(mdp)
        self.mdp, self.solution, self.name = mdp, solution, name
        K = mdp.info["n_running"]
        self._tables(mdp.info["cfg"], mdp.info["velocity"], mdp.info["keys"], solution.Q[:K], solution.V[:K],
                     mdp.info["cells"])

    @classmethod
    def from_tables(cls, cfg: GridConfig, velocity: bool, keys, Q, V, cells, *, start_value: float, rebuild,
                    name: str = "solved") -> "SolvedPolicy":
        """The policy of an MDP solved earlier (:mod:`narrow_road.planning.shipped`): its running states'
        ``keys``, ``Q``, ``V`` and ``cells`` as :meth:`__init__` takes them from the MDP and solution;
        ``rebuild()`` -> (mdp, solution) builds those two on first use of ``.mdp`` / ``.solution``."""
        self = cls.__new__(cls)
        self.name = name
        self._rebuild = rebuild
        self._start_value = float(start_value)
        self._tables(cfg, velocity, keys, Q, V, cells)
        return self

    def __getattr__(self, attr):      # only for attributes not set: .mdp / .solution of from_tables
        if attr in ("mdp", "solution") and "_rebuild" in self.__dict__:
            self.mdp, self.solution = self.__dict__.pop("_rebuild")()
            return self.__dict__[attr]
        raise AttributeError(f"{type(self).__name__!r} object has no attribute {attr!r}")

    def _tables(self, cfg: GridConfig, velocity: bool, keys, Q, V, cells) -> None:
        self.grid: GridConfig = cfg
        self.velocity: bool = velocity
        self.keys = keys
        self.Q = Q
        self.V = V
        # position-pair fallback: mean Q of the states sharing (agent, human)
        a, h = cells[:2]
        C = self.grid.n_cells
        pair = a * C + h
        sums = np.zeros((C * C, N_ACTIONS))
        Qf = np.where(np.isfinite(self.Q), self.Q, 0.0)
        np.add.at(sums, pair, Qf)
        cnt = np.bincount(pair, minlength=C * C)
        self._pair_q = np.full((C * C, N_ACTIONS), -np.inf)
        has = cnt > 0
        self._pair_q[has] = sums[has] / cnt[has, None]
        self._pair_q = np.where(self.grid.legal[AGENT][np.arange(C * C) // C], self._pair_q, -np.inf)
        self._pair_has = has

    @property
    def start_value(self) -> float:
        if "_start_value" in self.__dict__:
            return self._start_value
        return float(self.solution.V[self.mdp.start])

    def _check(self, cfg):
        g = self.grid
        if cfg.n != g.n or cfg.bays != g.bays:
            raise ValueError(f"policy solved for n={g.n} bays={g.bays}, asked to play n={cfg.n} bays={cfg.bays}")

    def reset(self, cfg, side, batch, rng):
        if side != AGENT:
            raise ValueError("a SolvedPolicy plays the agent side")
        self._check(cfg)
        super().reset(cfg, side, batch, rng)

    def q_of(self, agent, human, agent_prev, human_prev) -> np.ndarray:
        """(B, 4) Q values (with the fallback rule) for cell arrays."""
        agent, human = np.asarray(agent, np.int64), np.asarray(human, np.int64)
        g = self.grid
        if self.velocity:
            idx = state_index(g, agent, human, agent_prev, human_prev, velocity=True)
        else:
            idx = state_index(g, agent, human, velocity=False)
        pos = np.minimum(np.searchsorted(self.keys, idx), len(self.keys) - 1)
        hit = self.keys[pos] == idx
        out = np.empty((len(agent), N_ACTIONS))
        out[hit] = self.Q[pos[hit]]
        miss = ~hit
        if miss.any():
            pair = agent[miss] * g.n_cells + human[miss]
            fb = self._pair_q[pair].copy()
            none = ~self._pair_has[pair] | (agent[miss] == g.goal[0])
            stay_only = np.full(N_ACTIONS, -np.inf)
            stay_only[STAY] = 0.0
            fb[none] = stay_only
            out[miss] = fb
        return out

    def action_values(self, obs: Observation) -> np.ndarray:
        return self.q_of(obs.agent, obs.human, obs.agent_prev, obs.human_prev)

    def act(self, obs: Observation, rng=None) -> np.ndarray:
        return np.argmax(self.action_values(obs), axis=1)
