"""Checking a logged game against the rules: the one validator every reader uses.

A log is the positions *before* each move plus the actions taken (see
:class:`narrow_road.data.records.GameRecord`).  :func:`check_log` replays it through
:func:`narrow_road.grid.rules.advance` and says what is wrong with it, if anything: a first position
that is not the start, an illegal action, a position that does not follow from the previous move,
or moves logged after the game was already over.  Readers turn a non-``None`` reason into a
:class:`~narrow_road.data.records.Skipped` entry instead of crashing.
"""
from __future__ import annotations

import numpy as np

from narrow_road.grid.rules import (
    ACTION_NAMES, AGENT, HUMAN, OUTCOME_NAMES, RUNNING, GameState, GridConfig, advance, cell_name,
    initial_state,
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
    cfg = uncapped(cfg)
    ac, hc = np.asarray(agent_cells, np.int64), np.asarray(human_cells, np.int64)
    aa, ha = np.asarray(agent_actions, np.int64), np.asarray(human_actions, np.int64)
    if not (len(ac) == len(hc) == len(aa) == len(ha)):
        return initial_state(cfg, 1), (
            f"log arrays differ in length (agent cells {len(ac)}, human cells {len(hc)}, "
            f"agent actions {len(aa)}, human actions {len(ha)})")
    s = initial_state(cfg, 1)
    name = lambda c: cell_name(cfg, int(c))  # noqa: E731
    for k in range(len(ac)):
        move = k + 1
        if s.outcome[0] != RUNNING:
            return s, (f"move {move}: logged after the game was over "
                       f"({OUTCOME_NAMES[s.outcome[0]]} at move {int(s.t[0])})")
        if ac[k] != s.agent[0] or hc[k] != s.human[0]:
            where = "is not the start" if k == 0 else "does not follow from the previous move"
            return s, (f"move {move}: position blue {name(ac[k])} red {name(hc[k])} {where} "
                       f"(expected blue {name(s.agent[0])} red {name(s.human[0])})")
        for side, cells, acts in ((AGENT, ac, aa), (HUMAN, hc, ha)):
            a = int(acts[k])
            if not 0 <= a < len(ACTION_NAMES) or not cfg.legal[side, cells[k], a]:
                who = "blue (agent)" if side == AGENT else "red (human)"
                what = ACTION_NAMES[a] if 0 <= a < len(ACTION_NAMES) else f"action code {a}"
                return s, f"move {move}: illegal action: {who} cannot {what} from {name(cells[k])}"
        if s.agent_home[0] and aa[k] != 1:  # STAY
            return s, (f"move {move}: illegal action: the agent is parked on {name(ac[k])} "
                       f"but the log has it {ACTION_NAMES[aa[k]]}")
        s = advance(cfg, s, aa[k:k + 1], ha[k:k + 1])
    return s, None
