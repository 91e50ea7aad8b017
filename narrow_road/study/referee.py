"""The server as referee: one game's state in and out of its database row, the agent's move, the step.

The page only *asks* for a move; :func:`play_move` decides it with :func:`narrow_road.grid.rules.advance`
(the one rules module).  The agent's move comes from its SPEC's :class:`~narrow_road.policy.Policy`,
reset with the game's own seed at the first move.  :class:`AgentPool` keeps one copy of the policy per
running game in this worker; when another worker played the previous move (or the server restarted) the
copy is rebuilt by replaying the game's logged positions through ``act`` with the same seed, so every
worker asks the agent exactly what one uninterrupted game would have (same draws for a random agent),
and a replayed agent move that differs from the logged one is reported, not hidden.
"""
from __future__ import annotations

import copy
import threading
from collections import OrderedDict
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from narrow_road.grid.rules import (
    AGENT, HUMAN, NONE, OUTCOME_NAMES, RUNNING, STAY, GameState, GridConfig, action_label, advance,
    cell_name, initial_state,
)
from narrow_road.policy import Observation, Policy


class AgentError(RuntimeError):
    """The agent SPEC misbehaved (an illegal move, or a replay that disagrees with its log)."""


def state_from_row(g) -> GameState:
    """Batch-of-one GameState from a ``games`` row (mapping)."""
    one = lambda v, dt=np.int64: np.array([v], dtype=dt)  # noqa: E731
    return GameState(
        agent=one(g["agent_cell"]), human=one(g["human_cell"]), agent_prev=one(g["agent_prev"]),
        human_prev=one(g["human_prev"]), t=one(g["steps"]), agent_score=one(g["agent_score"], float),
        human_score=one(g["human_score"], float), agent_home=one(g["agent_home"], bool),
        outcome=one(g["outcome"]), agent_home_t=one(g["agent_home_t"]))


def row_from_state(s: GameState) -> dict:
    return {"agent_cell": int(s.agent[0]), "human_cell": int(s.human[0]), "agent_prev": int(s.agent_prev[0]),
            "human_prev": int(s.human_prev[0]), "steps": int(s.t[0]), "agent_score": float(s.agent_score[0]),
            "human_score": float(s.human_score[0]), "agent_home": bool(s.agent_home[0]),
            "agent_home_t": int(s.agent_home_t[0]), "outcome": int(s.outcome[0])}


def start_row(cfg: GridConfig) -> dict:
    return row_from_state(initial_state(cfg, 1))


def _obs(cfg: GridConfig, agent: int, human: int, agent_prev: int, human_prev: int, t: int) -> Observation:
    a = lambda v: np.array([v], np.int64)  # noqa: E731
    return Observation(cfg, AGENT, a(agent), a(human), a(agent_prev), a(human_prev), a(t), np.ones(1, bool))


@dataclass
class _Live:
    policy: Policy
    rng: np.random.Generator
    t: int                 # the step whose observation it will be asked about next
    lock: threading.Lock


class AgentPool:
    """The study's agents (built once per worker) and one live copy per running game."""

    def __init__(self, cfg: GridConfig, policies: dict[str, Policy], *, max_live: int = 5000):
        self.cfg = cfg
        self.policies = policies
        self.max_live = max_live
        self._live: OrderedDict[int, _Live] = OrderedDict()
        self._lock = threading.Lock()
        self.rebuilds = 0

    def _fresh(self, spec: str, seed: int) -> _Live:
        pol = copy.copy(self.policies[spec])          # shares read-only tables; own per-episode fields
        rng = np.random.default_rng(seed)
        pol.reset(self.cfg, AGENT, 1, rng)
        return _Live(pol, rng, 0, threading.Lock())

    def _act(self, live: _Live, obs: Observation) -> int:
        a = int(np.asarray(live.policy.act(obs, live.rng)).reshape(-1)[0])
        live.t += 1
        return a

    def action(self, game_id: int, spec: str, seed: int, history, now: dict) -> int:
        """The agent's action at the game's current position ``now`` (a games row).  ``history``: the earlier
        moves ``(agent_cell, human_cell, agent_action)`` in order, a list or a zero-argument callable
        returning one; read only when this worker has no live copy at this step."""
        t = int(now["steps"])
        with self._lock:
            live = self._live.get(game_id)
            if live is not None:
                self._live.move_to_end(game_id)
        if live is None or live.t != t:
            live = self._rebuild(spec, seed, history() if callable(history) else history)
            with self._lock:
                self._live[game_id] = live
                while len(self._live) > self.max_live:
                    self._live.popitem(last=False)
        with live.lock:
            obs = _obs(self.cfg, now["agent_cell"], now["human_cell"], now["agent_prev"], now["human_prev"], t)
            if bool(now["agent_home"]):
                self._act(live, obs)     # a parked agent is still asked (same draws); it stays
                return STAY
            a = self._act(live, obs)
        if not (0 <= a < 4 and self.cfg.legal[AGENT, int(now["agent_cell"]), a]):
            raise AgentError(f"agent {spec!r} chose an illegal action {a} in "
                             f"{cell_name(self.cfg, int(now['agent_cell']))}")
        return a

    def _rebuild(self, spec: str, seed: int, history: list) -> _Live:
        self.rebuilds += 1
        live = self._fresh(spec, seed)
        ap = hp = NONE
        goal = self.cfg.goal[AGENT]
        for k, (ac, hc, aa) in enumerate(history):
            a = self._act(live, _obs(self.cfg, ac, hc, ap, hp, k))
            if ac != goal and a != aa:        # on its goal the agent is parked: it stays, whatever it says
                raise AgentError(f"agent {spec!r} replayed move {k + 1} as {action_label(AGENT, a)}, "
                                 f"logged {action_label(AGENT, aa)} (is the agent deterministic given its seed?)")
            ap, hp = ac, hc
        return live

    def finish(self, game_id: int) -> None:
        with self._lock:
            self._live.pop(game_id, None)


STATE_FIELDS = ("agent_cell", "human_cell", "agent_prev", "human_prev", "steps", "agent_score", "human_score",
                "agent_home", "agent_home_t", "outcome")


def play_move(cfg: GridConfig, now: dict, agent_action: int, human_action: int) -> dict:
    """The game row after both moves (rules.advance; raises IllegalActionError for a bad move).
    A pure function of the position and the two actions, so it is memoised: many games pass through
    the same positions, and a batch-of-one numpy step costs more than the rest of a move."""
    key = tuple(now[f] for f in STATE_FIELDS)
    return dict(_step(cfg, key, int(agent_action), int(human_action)))


@lru_cache(maxsize=1 << 16)
def _step(cfg: GridConfig, key: tuple, agent_action: int, human_action: int) -> dict:
    s = advance(cfg, state_from_row(dict(zip(STATE_FIELDS, key))), agent_action, human_action, illegal="raise")
    return row_from_state(s)


def legal_labels(cfg: GridConfig, cell: int) -> list[str]:
    return [action_label(HUMAN, a) for a in cfg.legal_actions(HUMAN, cell)]


def outcome_name(code: int) -> str:
    return OUTCOME_NAMES[int(code)]


def is_running(row) -> bool:
    return int(row["outcome"]) == RUNNING
