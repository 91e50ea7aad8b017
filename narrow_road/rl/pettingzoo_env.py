"""The two-player grid game as a PettingZoo ``ParallelEnv``: both the agent and the human are learnable.

Agents ``"agent"`` (blue, drives left) and ``"human"`` (red, drives right) act at once every step under
:mod:`narrow_road.grid.rules` (through the same tabulated ``advance`` as :class:`GridRoadEnv`).

* Observation of each side, side-relative: ``MultiDiscrete([2n, 2n, 2n+1, 2n+1])`` = (my cell, the other's
  cell, my previous cell + 1, the other's previous cell + 1); previous 0 = none yet.
* Action: ``Discrete(4)`` side-relative (advance, stay, down, up); an illegal one is executed as stay
  and flagged in ``infos[side]["illegal"]``; ``infos[side]["action_mask"]`` holds the legal actions
  (also :meth:`action_mask`).
* Reward: per-step change of ``beta_side * own score + (1 - beta_side) * other's score``
  (``agent_beta`` and ``human_beta``, both 1 = selfish by default).
* An agent that arrives first is parked (terminated) and leaves ``agents``; the human plays on alone.
  A collision or the human's arrival terminates both; the step cap truncates both (timeout).
* :meth:`state` (``state_space``): the whole position for centralised critics, the agent-ordered
  ``[agent cell, human cell, agent previous + 1, human previous + 1]`` (the agent's own observation).
* ``render_mode="rgb_array"``: a ``(64, 32 n, 3)`` uint8 frame (as ``GridRoad-v0`` renders); ``"ansi"``: text.

The continuous scenario's ParallelEnv is :mod:`narrow_road.rl.pettingzoo_scenario` (see :data:`CONTINUOUS_NOTE`).
"""
from __future__ import annotations

import functools

import numpy as np
from gymnasium import spaces
from pettingzoo import ParallelEnv

from narrow_road.grid import rules
from narrow_road.grid.rules import AGENT, HUMAN, N_ACTIONS, NONE, STAY, GridConfig
from narrow_road.policy import as_action
from narrow_road.rl.grid_env import GridEnvConfigError, check_beta, grid_rgb, step_table

SIDE_NAMES = ("agent", "human")

CONTINUOUS_NOTE = """\
The continuous scenario (NarrowRoad-v0) with both cars learnable is
:class:`narrow_road.rl.pettingzoo_scenario.NarrowRoadParallelEnv` (``pettingzoo_scenario.parallel_env(**config)``).
It does not use highway-env's multi-agent support (``controlled_vehicles: 2`` with ``MultiAgentAction`` /
``MultiAgentObservation``, whose reward, termination and truncation stay single scalars for the first
vehicle): the scenario env already drives both cars through the same manoeuvre Controller and computes
both cars' scores, so the oncoming car's scripted driver is replaced by an ExternalDriver whose manoeuvre
the ParallelEnv sets each step (a common clock: both cars choose every env step), and the env maps the
two sides to {"agent", "human"} dicts with per-car rewards, terminations (arrival, collision) and
truncation (time limit)."""


class GridRoadParallelEnv(ParallelEnv):
    """Two-player grid game; see the module docstring for spaces, rewards and episode ends."""

    metadata = {"name": "narrow_road_grid_v0", "render_modes": ["ansi", "rgb_array"], "is_parallelizable": True,
                "render_fps": 4}

    def __init__(self, n: int = 6, bays=None, max_steps: int = 50, agent_beta: float = 1.0,
                 human_beta: float = 1.0, cfg: GridConfig | None = None, render_mode: str | None = None):
        self.cfg = cfg if cfg is not None else GridConfig(
            n=n, bays=tuple(bays) if bays is not None else None, max_steps=max_steps)
        self.betas = (check_beta(agent_beta), check_beta(human_beta))
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise GridEnvConfigError(f"GridRoadParallelEnv render_mode must be None or one of "
                                     f"{', '.join(self.metadata['render_modes'])}, got {render_mode!r}")
        self.render_mode = render_mode
        self.possible_agents = list(SIDE_NAMES)
        self.agents: list[str] = []
        self._table = step_table(self.cfg)
        c = self.cfg.n_cells
        self._spaces = {a: (spaces.MultiDiscrete([c, c, c + 1, c + 1]), spaces.Discrete(N_ACTIONS))
                        for a in self.possible_agents}
        self._stay_only = np.array([0, 1, 0, 0], dtype=np.int8)
        self.state_space = spaces.MultiDiscrete([c, c, c + 1, c + 1])
        self._reset_state()

    @functools.lru_cache(maxsize=None)
    def observation_space(self, agent):
        return self._spaces[agent][0]

    @functools.lru_cache(maxsize=None)
    def action_space(self, agent):
        return self._spaces[agent][1]

    def _reset_state(self):
        self.cells = list(self.cfg.start)          # [agent, human]
        self.prev = [NONE, NONE]
        self.scores = [0.0, 0.0]
        self.t, self.home, self.outcome = 0, False, rules.RUNNING

    def action_mask(self, agent: str) -> np.ndarray:
        side = SIDE_NAMES.index(agent)
        if self.outcome != rules.RUNNING or (side == AGENT and self.home):
            return self._stay_only.copy()
        return self.cfg.legal[side, self.cells[side]].astype(np.int8)

    def _obs(self, side):
        o = 1 - side
        return np.array([self.cells[side], self.cells[o], self.prev[side] + 1, self.prev[o] + 1], dtype=np.int64)

    def state(self) -> np.ndarray:
        """The whole position (agent-ordered; in ``state_space``), for centralised critics."""
        return self._obs(AGENT)

    def _info(self, side, illegal=False):
        return {"action_mask": self.action_mask(SIDE_NAMES[side]), "illegal": illegal,
                "outcome": rules.OUTCOME_NAMES[self.outcome], "score": self.scores[side], "t": self.t}

    def reset(self, seed=None, options=None):
        if seed is not None:
            for i, a in enumerate(self.possible_agents):
                self.action_space(a).seed(seed + i)
        self._reset_state()
        self.agents = list(self.possible_agents)
        return ({a: self._obs(i) for i, a in enumerate(SIDE_NAMES)},
                {a: self._info(i) for i, a in enumerate(SIDE_NAMES)})

    def step(self, actions):
        if not self.agents:
            raise RuntimeError("GridRoadParallelEnv.step called after the episode ended; call reset()")
        acts = []
        for side, name in enumerate(SIDE_NAMES):
            if name in self.agents:
                if name not in actions:   # a live agent without an action is an error, not "stay"
                    raise ValueError(f"no action for live agent {name!r}; step takes one action per agent in "
                                     f"env.agents ({', '.join(self.agents)})")
                a = as_action(actions[name], N_ACTIONS, f"{name} action")
            else:
                a = STAY
            acts.append(a)
        live = list(self.agents)
        illegal = [bool(not self.cfg.legal[s, self.cells[s], acts[s]]) and not (s == AGENT and self.home)
                   for s in (AGENT, HUMAN)]
        tb = self._table
        last = 1 if self.t + 1 >= self.cfg.max_steps else 0
        k = tb.key(self.cells[AGENT], self.cells[HUMAN], int(self.home), acts[AGENT], acts[HUMAN], last)
        self.prev = list(self.cells)
        self.cells = [tb.a_to[k], tb.h_to[k]]
        self.t += 1
        d = (tb.d_agent[k], tb.d_human[k])
        self.scores = [self.scores[0] + d[0], self.scores[1] + d[1]]
        self.outcome, was_home, self.home = tb.outcome[k], self.home, tb.home[k]
        rewards, terms, truncs, obs, infos = {}, {}, {}, {}, {}
        over = self.outcome in (rules.ARRIVED, rules.COLLISION)
        timeout = self.outcome == rules.TIMEOUT
        for side, name in enumerate(SIDE_NAMES):
            if name not in live:
                continue
            b = self.betas[side]
            rewards[name] = float(b * d[side] + (1 - b) * d[1 - side])
            terms[name] = bool(over or (side == AGENT and self.home and not was_home))
            truncs[name] = bool(timeout)
            obs[name] = self._obs(side)
            infos[name] = self._info(side, illegal[side])
        self.agents = [a for a in live if not (terms[a] or truncs[a])]
        return obs, rewards, terms, truncs, infos

    def render(self):
        if self.render_mode == "rgb_array":
            return grid_rgb(self.cfg, self.cells[AGENT], self.cells[HUMAN])
        if self.render_mode != "ansi":
            return None
        n = self.cfg.n
        rows = []
        for row in (0, 1):
            rows.append(" ".join(
                "A" if c == self.cells[AGENT] else "H" if c == self.cells[HUMAN]
                else ("." if self.cfg.exists[c] else "#") for c in range(row * n, (row + 1) * n)))
        return "\n".join(rows) + "\n"

    def close(self):
        pass


def parallel_env(**kwargs) -> GridRoadParallelEnv:
    """PettingZoo-style constructor."""
    return GridRoadParallelEnv(**kwargs)


__all__ = ["GridRoadParallelEnv", "parallel_env", "SIDE_NAMES", "CONTINUOUS_NOTE"]
