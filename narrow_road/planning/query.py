"""Ask any policy or human model for its action distribution on a batch of board states.

Planning and exact evaluation need P(action | state) of a player on many states at once.  This
module turns whatever the caller has into that:

* a :class:`~narrow_road.humans.laplace.LaplaceModel` (or anything with the same
  ``action_probs(agent, human, agent_prev, human_prev)``) - its formula;
* any :class:`~narrow_road.policy.Policy` - reset once for a batch of the queried states, then
  ``action_probs(obs)`` if it gives one, else ``act`` once (a deterministic policy) as a one-hot row.

Observations are built with ``t = 0`` and every game active: a policy whose choice depends on the
step counter or on memory kept across calls is treated as the Markov policy it is on a fresh game.
Rows are restricted to the side's legal actions and renormalised; a row with no mass on a legal
action is an error naming the state.
"""
from __future__ import annotations

import numpy as np

from narrow_road.grid.rules import AGENT, HUMAN, N_ACTIONS, GridConfig, cell_name
from narrow_road.humans.laplace import LaplaceModel
from narrow_road.policy import Observation, Policy


class QueryError(ValueError):
    """A policy gave no usable action distribution on some state."""


def make_obs(cfg: GridConfig, side: int, agent, human, agent_prev, human_prev) -> Observation:
    B = len(agent)
    t = np.zeros(B, np.int64)
    act = np.ones(B, bool)
    if side == AGENT:
        return Observation(cfg, AGENT, agent, human, agent_prev, human_prev, t, act)
    return Observation(cfg, HUMAN, human, agent, human_prev, agent_prev, t, act)


def action_distribution(policy, cfg: GridConfig, side: int, agent, human, agent_prev, human_prev,
                        rng: np.random.Generator | None = None) -> np.ndarray:
    """(B, 4) probability of each action of ``side``'s ``policy`` in the given states."""
    agent, human, agent_prev, human_prev = (np.asarray(x, np.int64) for x in (agent, human, agent_prev, human_prev))
    B = len(agent)
    legal = cfg.legal[side, agent if side == AGENT else human]
    if B == 0:
        return np.zeros((0, N_ACTIONS))
    rng = np.random.default_rng(0) if rng is None else rng
    p = None
    if isinstance(policy, LaplaceModel):
        if side != HUMAN:
            raise QueryError("a LaplaceModel models the human side only")
        policy._check_cfg(cfg)
        p = policy.action_probs(agent, human, agent_prev, human_prev)
    elif isinstance(policy, Policy):
        policy.reset(cfg, side, B, rng)
        obs = make_obs(cfg, side, agent, human, agent_prev, human_prev)
        p = policy.action_probs(obs)
        if p is None:
            a = np.asarray(policy.act(obs, rng), np.int64)
            if a.shape != (B,) or ((a < 0) | (a >= N_ACTIONS)).any():
                raise QueryError(f"{policy!r}.act returned {a.shape} actions (expected ({B},) codes 0..3)")
            p = np.zeros((B, N_ACTIONS))
            p[np.arange(B), a] = 1.0
    elif hasattr(policy, "action_probs"):
        p = policy.action_probs(agent, human, agent_prev, human_prev)
    else:
        raise QueryError(f"{policy!r} is neither a Policy nor a human model with action_probs")
    p = np.asarray(p, np.float64)
    if p.shape != (B, N_ACTIONS):
        raise QueryError(f"{policy!r} gave probabilities of shape {p.shape}, expected {(B, N_ACTIONS)}")
    p = np.where(legal, p, 0.0)
    s = p.sum(axis=1)
    bad = ~(s > 0)
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        who = "agent" if side == AGENT else "human"
        raise QueryError(f"{policy!r} puts no probability on a legal {who} action in state "
                         f"agent={cell_name(cfg, int(agent[i]))} human={cell_name(cfg, int(human[i]))}")
    return p / s[:, None]
