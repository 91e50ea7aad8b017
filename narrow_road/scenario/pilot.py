"""``GridPilot``: any grid :class:`~narrow_road.policy.Policy` at the wheel of a car of the continuous scene.

It asks the policy for a manoeuvre at each *decision epoch* - when the grid state changes (a car can now
change cell), when its own manoeuvre completes (controller mode change), when the held manoeuvre becomes
unavailable, and at least once per grid step - and holds it in between; a lateral move under way is one
grid move; in the goal column (and, for the agent, once the human has arrived) it drives the car out
without asking.  See :mod:`narrow_road.scenario.abstraction` for the grid view it hands the policy.

Its own module so that both the env's drivers (``grid:SPEC``) and the evaluation import it without a
loop: it reads the env it is given (``env.abstraction``, ``env.controllers``, ``env.cars``) and imports
only the controller's mode codes.
"""
from __future__ import annotations

import numpy as np

from narrow_road.grid.rules import ADVANCE, AGENT, HUMAN, NONE, UP, GridConfig
from narrow_road.policy import Policy
from narrow_road.scenario.controller import TO_BAY, TO_ROAD


class GridPilot:
    """Drives one car with a grid Policy: decides at decision epochs, holds the manoeuvre in between."""

    def __init__(self, policy: Policy, side: int, name: str = ""):
        self.policy, self.side = policy, side
        self.name = name or getattr(policy, "name", type(policy).__name__)

    def reset(self, grid: GridConfig, rng: np.random.Generator) -> None:
        self.policy.reset(grid, self.side, 1, rng)
        # a humans model with a batch-1 move from the velocity state index (``act_index``: the same
        # probabilities and the same single draw as ``act`` on that batch of one, as GridRoad-v0 and the
        # batched road play it) moves without building an Observation; fetched after every reset (a
        # population's is its participant's own); only for a policy without action values to record
        p = self.policy
        self._act_index = (getattr(p, "act_index", None) if self.side == HUMAN
                           and type(p).action_values is Policy.action_values else None)
        # a policy that decides from the four cells alone (``act_cells(me, other, me_prev, other_prev, rng)``,
        # e.g. the learner of the pilot-epoch env) gets them without an Observation either
        self._act_cells = getattr(p, "act_cells", None) if self._act_index is None else None
        self._n1 = grid.n_cells + 1
        self._scen = self._hist = self._ctrls = None     # (see _bind)
        self._key = None
        self._last_time = -np.inf
        self.action = None
        self.values = None
        self.epochs = 0

    def _bind(self, env) -> None:
        """What :meth:`decide` reads of ``env`` in this episode, looked up once (at the first decision after a
        reset - the env's controllers and the abstraction's histories are new then - or in another env): the
        abstraction and its histories, my controller, the other car, and what the scenario's view asks for."""
        ab = env.abstraction
        side = self.side
        scen = env.scenario
        self._hist, self._ctrls, self._scen = ab.history, env.controllers, scen
        # (the agent's grid game also ends when the human has arrived: see decide)
        human_car = env.cars[HUMAN] if side == AGENT else None
        # what decide reads each step, in one tuple (one load and unpack instead of an attribute each): the
        # scenario's view (lookahead or a view other than the cells, own cells, the goal column, the
        # decision timer), the human's car, the abstraction's columns, lag and histories, my controller
        self._bound = (side, scen.lookahead > 0 or scen.view != "cells", bool(scen.stop_cell),
                       ab.col[ab.grid.goal[side]], scen.grid_step - 1e-9, human_car, ab.col,
                       env.controllers[side], ab.lag, ab.predicted, ab.own)

    def decide(self, env, rng: np.random.Generator) -> tuple[int, bool]:
        """(manoeuvre, epoch) for this env step; ``env`` is a NarrowRoadEnv (unwrapped)."""
        ab = env.abstraction
        hist = ab.history
        if hist is not self._hist or env.controllers is not self._ctrls:     # (new in every episode)
            self._bind(env)
        side, look, own, goal_col, every, hc, col, ctrl, lag, pred, mine = self._bound
        me = hist[-1][side]                              # = ab.state().agent / .human
        if col[me] == goal_col or (hc is not None and hc.arrived):
            # the grid game is over for this car - it is in its goal column, or it is the agent and
            # the human has arrived (the grid credits it its remaining path): drive out to the end
            self.action = ADVANCE if ab.grid.row[me] == 0 else UP
            return self.action, False
        mode = ctrl.mode
        action = self.action
        held_ok = action is not None and ctrl.can(action)
        if held_ok and (mode == TO_BAY or mode == TO_ROAD):
            # a lateral move under way is one grid move (down / up): no new decision until it is done
            return action, False
        # what ab.key(look, own) tells apart, without building its cell tuples: the newest and the lagged cells
        # of each history in use (the cells are never NONE, so "no lagged cells yet" is None here; the three
        # histories grow together, so one length says whether the lagged cells exist)
        full = len(hist) > lag
        if look:
            if own:
                key = (hist[-1], hist[0] if full else None, mode, pred[-1], pred[0] if full else None,
                       mine[-1], mine[0] if full else None)
            else:
                key = (hist[-1], hist[0] if full else None, mode, pred[-1], pred[0] if full else None)
        elif own:
            key = (hist[-1], hist[0] if full else None, mode, mine[-1], mine[0] if full else None)
        else:
            key = (hist[-1], hist[0] if full else None, mode)
        epoch = key != self._key or not held_ok or env.time - self._last_time >= every
        if epoch and (self._act_index is not None or self._act_cells is not None):
            # ab.observation(side, look, own)'s cells: me = my own (stop) cells, other = the other's
            # (predicted) cells, each with its previous one (NONE before the first grid step)
            mine = mine if own else hist
            seen = pred if look else hist
            o = 1 - side
            me, me_p = mine[-1][side], (mine[0][side] if full else NONE)
            other, other_p = seen[-1][o], (seen[0][o] if full else NONE)
            if self._act_index is not None:         # the human's velocity state index
                n1 = self._n1
                j = (((other * (n1 - 1) + me) * n1 + other_p + 1) * n1) + me_p + 1
                self.action = int(self._act_index(j, int(ab.time // ab._grid_step + 1e-9), rng))
            else:
                self.action = int(self._act_cells(me, other, me_p, other_p, rng))
            self.values = None
            self._key, self._last_time = key, env.time
            self.epochs += 1
        elif epoch:
            obs = ab.observation(self.side, lookahead=look, own=own)
            self.action = int(np.asarray(self.policy.act(obs, rng))[0])
            vals = self.policy.action_values(obs)
            self.values = None if vals is None else np.asarray(vals, dtype=float)[0]
            self._key, self._last_time = key, env.time
            self.epochs += 1
        return self.action, epoch


__all__ = ["GridPilot"]
