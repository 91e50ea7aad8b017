"""Small grid policies the scenario needs on any road (bays anywhere), batched like every Policy.

They are the grid counterparts of the scripted continuous drivers (:meth:`Driver.grid_proxy`) and a
bay-aware careful agent for roads whose pull-over cells are not everywhere.  Names (usable as
``--agent`` and in ``grid:SPEC``; the toolkit registry's names are tried after these):

* ``bay-careful`` - advance while the other is >= 3 columns away; otherwise pull over if this column
  has a bay, else stay; in a bay, return once the other has passed; drive on while the other is
  pulled over (it yields); when both wait in bays, return with probability 0.3 per decision.  On the paper's grid (a bay in
  every column) this is the paper's careful agent (Theorem agent B) up to tie-breaking.
* ``push`` - always advance (the paper's aggressive agent); stays only where advancing is illegal.
* ``push-wait`` - advance unless the other is in the next cell, then stay (semi-aggressive).
* ``read-motion`` - a grid theory-of-mind proxy: push while the other stood still or pulled over last
  step (it reads that as yielding), otherwise behave like ``bay-careful``.
"""
from __future__ import annotations

import numpy as np

from narrow_road.grid.rules import ADVANCE, DOWN, STAY, UP, GridConfig
from narrow_road.policy import Observation, Policy
from narrow_road.registry import make_agent


def _fallback(obs: Observation, act: np.ndarray) -> np.ndarray:
    legal = obs.legal
    ok = legal[np.arange(len(act)), act]
    return np.where(ok, act, STAY)


class BayCareful(Policy):
    name = "bay-careful"

    def act(self, obs: Observation, rng=None) -> np.ndarray:
        cfg = obs.cfg
        gap = obs.gap()
        row = cfg.row[obs.me]
        bay_here = cfg.bay_mask[cfg.col[obs.me]]
        passed = gap < 0
        a = np.where(gap >= 3, ADVANCE, np.where(bay_here, DOWN, STAY))
        a = np.where(passed | (cfg.row[obs.other] == 1), ADVANCE, a)
        # both pulled over and waiting: return with probability 0.3 per decision (breaks the tie)
        both_wait = (row == 1) & (cfg.row[obs.other] == 1) & (obs.other_prev == obs.other)
        tie = both_wait & (rng.random(len(a)) < 0.3) if rng is not None else both_wait
        a = np.where(row == 1, np.where(passed | tie, UP, STAY), a)
        return _fallback(obs, a.astype(np.int64))


class Push(Policy):
    name = "push"

    def act(self, obs: Observation, rng=None) -> np.ndarray:
        row = obs.cfg.row[obs.me]
        return _fallback(obs, np.where(row == 1, UP, ADVANCE).astype(np.int64))


class PushWait(Policy):
    name = "push-wait"

    def act(self, obs: Observation, rng=None) -> np.ndarray:
        cfg = obs.cfg
        row = cfg.row[obs.me]
        blocked = (obs.gap() == 1) & (cfg.row[obs.other] == 0)
        a = np.where(row == 1, UP, np.where(blocked, STAY, ADVANCE))
        return _fallback(obs, a.astype(np.int64))


class ReadMotion(Policy):
    name = "read-motion"

    def act(self, obs: Observation, rng=None) -> np.ndarray:
        cfg = obs.cfg
        yielding = (obs.other_prev == obs.other) | (cfg.row[obs.other] == 1)
        careful = BayCareful().act(obs)
        push = PushWait().act(obs)
        return np.where(yielding & (obs.t > 0), push, careful).astype(np.int64)


LOCAL_POLICIES = {p.name: p for p in (BayCareful, Push, PushWait, ReadMotion)}


def local_policy(name: str, cfg: GridConfig | None = None) -> Policy | None:
    cls = LOCAL_POLICIES.get(name)
    return cls() if cls else None


def resolve_agent(spec: "str | Policy", grid: GridConfig) -> Policy:
    """An agent SPEC -> grid Policy: a scenario policy name (``bay-careful``, ``push``, ...) or any
    toolkit agent SPEC (:func:`narrow_road.registry.make_agent`)."""
    if isinstance(spec, Policy):
        return spec
    p = local_policy(spec, grid)
    return p if p is not None else make_agent(spec, grid)


__all__ = ["resolve_agent", "BayCareful", "Push", "PushWait", "ReadMotion", "LOCAL_POLICIES", "local_policy"]
