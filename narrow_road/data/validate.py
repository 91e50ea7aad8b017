"""Checking a logged game against the rules: the one validator every reader uses.

A log is the positions *before* each move plus the actions taken (see
:class:`narrow_road.data.records.GameRecord`).  :func:`check_log` (one game) and :func:`check_logs` (many at once, batched) replay it through
:func:`narrow_road.grid.rules.advance` and says what is wrong with it, if anything: a first position
that is not the start, an illegal action, a position that does not follow from the previous move,
or moves logged after the game was already over.  Readers turn a non-``None`` reason into a
:class:`~narrow_road.data.records.Skipped` entry instead of crashing.
"""
from __future__ import annotations

import numpy as np

from narrow_road.grid.rules import (
    ACTION_NAMES, AGENT, HUMAN, OUTCOME_NAMES, RUNNING, STAY, GameState, GridConfig, advance,
    cell_name, initial_state,
)

#: a step cap no logged game reaches: validation must never end a game as a timeout
NO_CAP = 10**9


def uncapped(cfg: GridConfig) -> GridConfig:
    return cfg.with_(max_steps=NO_CAP)


def check_log(cfg: GridConfig, agent_cells, human_cells, agent_actions, human_actions
              ) -> tuple[GameState, str | None]:
    """Replay one log; returns (state after the last valid move, reason or None).

    Moves are numbered from 1 as in the study's log.  The returned state is the replayed game
    (scores, outcome) when the reason is None.
    """
    logs = [(agent_cells, human_cells, agent_actions, human_actions)]
    states, reasons = check_logs(cfg, logs)
    return states, reasons[0]


def check_logs(cfg: GridConfig, logs) -> tuple[GameState, list[str | None]]:
    """:func:`check_log` for many logs of one board at once (one batched rules step per move).

    ``logs``: a sequence of (agent_cells, human_cells, agent_actions, human_actions).  Returns the
    batch state (a failed game is frozen just before its first bad move) and one reason per log.
    """
    cfg = uncapped(cfg)
    B = len(logs)
    reasons: list[str | None] = [None] * B
    lens = np.zeros(B, np.int64)
    for b, (ac, hc, aa, ha) in enumerate(logs):
        ls = (len(ac), len(hc), len(aa), len(ha))
        if len(set(ls)) != 1:
            reasons[b] = (f"log arrays differ in length (agent cells {ls[0]}, human cells {ls[1]}, "
                          f"agent actions {ls[2]}, human actions {ls[3]})")
        else:
            lens[b] = ls[0]
    T = int(lens.max()) if B else 0
    AC, HC = np.zeros((B, T), np.int64), np.zeros((B, T), np.int64)
    AA, HA = np.full((B, T), STAY, np.int64), np.full((B, T), STAY, np.int64)
    for b, (ac, hc, aa, ha) in enumerate(logs):
        k = lens[b]
        if k:
            AC[b, :k], HC[b, :k], AA[b, :k], HA[b, :k] = ac, hc, aa, ha
    bad = np.array([r is not None for r in reasons], bool)
    s = initial_state(cfg, B)
    name = lambda c: cell_name(cfg, int(c))  # noqa: E731
    nact = len(ACTION_NAMES)
    for t in range(T):
        live = (lens > t) & ~bad
        if not live.any():
            break
        over = live & (s.outcome != RUNNING)
        jump = live & ~over & ((AC[:, t] != s.agent) | (HC[:, t] != s.human))
        ok_a = (AA[:, t] >= 0) & (AA[:, t] < nact)
        ok_h = (HA[:, t] >= 0) & (HA[:, t] < nact)
        ill_a = ~ok_a | ~cfg.legal[AGENT, np.clip(AC[:, t], 0, cfg.n_cells - 1), np.clip(AA[:, t], 0, nact - 1)]
        ill_h = ~ok_h | ~cfg.legal[HUMAN, np.clip(HC[:, t], 0, cfg.n_cells - 1), np.clip(HA[:, t], 0, nact - 1)]
        parked = s.agent_home & (AA[:, t] != STAY)
        fail = live & (over | jump | ill_a | ill_h | parked)
        move = t + 1
        for b in np.flatnonzero(fail).tolist():
            if over[b]:
                r = (f"move {move}: logged after the game was over "
                     f"({OUTCOME_NAMES[s.outcome[b]]} at move {int(s.t[b])})")
            elif jump[b]:
                where = "is not the start" if t == 0 else "does not follow from the previous move"
                r = (f"move {move}: position blue {name(AC[b, t])} red {name(HC[b, t])} {where} "
                     f"(expected blue {name(s.agent[b])} red {name(s.human[b])})")
            elif ill_a[b] or ill_h[b]:
                side_a = bool(ill_a[b])
                who = "blue (agent)" if side_a else "red (human)"
                a = int(AA[b, t] if side_a else HA[b, t])
                what = ACTION_NAMES[a] if 0 <= a < nact else f"action code {a}"
                cell = AC[b, t] if side_a else HC[b, t]
                r = f"move {move}: illegal action: {who} cannot {what} from {name(cell)}"
            else:
                r = (f"move {move}: illegal action: the agent is parked on {name(AC[b, t])} "
                     f"but the log has it {ACTION_NAMES[AA[b, t]]}")
            reasons[b] = r
        bad |= fail
        step = live & ~fail
        hold = s.outcome.copy()
        s.outcome = np.where(step, s.outcome, -1)      # freeze the rest
        s = advance(cfg, s, AA[:, t], HA[:, t], illegal="stay")
        s.outcome = np.where(step, s.outcome, hold)
    return s, reasons
