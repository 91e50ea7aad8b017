"""State representations of the grid game and the study's policy-table key format.

Two representations, as in the paper: *without velocity* ``(agent, human)`` and *with velocity*
``(agent, human, agent_prev, human_prev)``, where a previous cell is ``NONE`` before the first move
(the study writes it ``a-9``).  :func:`state_index` maps cells to a dense integer index (vectorised);
:func:`table_key` / :func:`parse_table_key` convert to and from the study's table keys
``"<blue> <red>,<prev blue> <prev red>"`` (blue = agent, red = human).
"""
from __future__ import annotations

from functools import lru_cache

import numpy as np

from narrow_road.grid.rules import AGENT, HUMAN, N_ACTIONS, NONE, STAY, GridConfig, cell_name, collides, parse_cell


def n_states(cfg: GridConfig, velocity: bool) -> int:
    c = cfg.n_cells
    return c * c * (c + 1) * (c + 1) if velocity else c * c


def state_index(cfg: GridConfig, agent, human, agent_prev=None, human_prev=None, *, velocity: bool):
    """Dense index of a state (works on arrays).  Previous cells are shifted by one so NONE -> 0."""
    c = cfg.n_cells
    base = np.asarray(agent) * c + np.asarray(human)
    if not velocity:
        return base
    return (base * (c + 1) + (np.asarray(agent_prev) + 1)) * (c + 1) + (np.asarray(human_prev) + 1)


def velocity_index_fast(n_cells: int, agent: np.ndarray, human: np.ndarray, agent_prev: np.ndarray,
                        human_prev: np.ndarray) -> np.ndarray:
    """:func:`state_index` with velocity for int64 arrays, computed in place on one new array (the
    engine's hot path: no temporaries)."""
    j = agent * n_cells
    j += human
    j *= n_cells + 1
    j += agent_prev
    j += 1
    j *= n_cells + 1
    j += human_prev
    j += 1
    return j


def decode_index(cfg: GridConfig, idx, *, velocity: bool):
    """Inverse of :func:`state_index`: returns (agent, human) or (agent, human, agent_prev, human_prev)."""
    c = cfg.n_cells
    idx = np.asarray(idx)
    if not velocity:
        return idx // c, idx % c
    hp = idx % (c + 1) - 1
    rest = idx // (c + 1)
    ap = rest % (c + 1) - 1
    base = rest // (c + 1)
    return base // c, base % c, ap, hp


def table_key(cfg: GridConfig, agent: int, human: int, agent_prev: int = NONE, human_prev: int = NONE) -> str:
    n = lambda x: cell_name(cfg, int(x))  # noqa: E731
    return f"{n(agent)} {n(human)},{n(agent_prev)} {n(human_prev)}"


def parse_table_key(cfg: GridConfig, key: str) -> tuple[int, int, int, int]:
    """``"a5 a2,a6 a1"`` -> (agent, human, agent_prev, human_prev); ValueError if malformed."""
    try:
        cur, prev = key.split(",")
        a, h = cur.split()
        ap, hp = prev.split()
    except ValueError:
        raise ValueError(f"malformed table key {key!r} (expected '<blue> <red>,<prev blue> <prev red>')") from None
    return parse_cell(cfg, a), parse_cell(cfg, h), parse_cell(cfg, ap), parse_cell(cfg, hp)


# ---- reachable states -----------------------------------------------------------------------

# boards up to this many velocity states keep the BFS's depths in one dense array (24k entries on the
# study's road); larger ones (up to 1.6e9 states at n = 100) in a dict of the reached states only
_DENSE_STATES = 1 << 23


@lru_cache(maxsize=32)
def _reach(cfg: GridConfig):
    """BFS over velocity states under the rules; returns (idx, depth, parked) of all states where the
    game is not over (parked agent included), sorted by index."""
    c = cfg.with_(max_steps=10**9)
    a0, h0 = c.start
    a_goal, h_goal = c.goal
    start = int(state_index(c, a0, h0, NONE, NONE, velocity=True))
    dense = n_states(c, True) <= _DENSE_STATES
    if dense:
        depth_of = np.full(n_states(c, True), -1, np.int64)
        depth_of[start] = 0
    else:
        seen = {start: 0}
    # every (agent action, human action) pair of every frontier state at once; a parked agent only stays
    aa, ha = np.arange(N_ACTIONS)[:, None], np.arange(N_ACTIONS)[None, :]
    frontier = np.array([start], np.int64)
    depth = 0
    while len(frontier):
        depth += 1
        a, h, _, _ = _decode(c, frontier)
        a, h = a[:, None, None], h[:, None, None]
        a2 = np.where(a == a_goal, np.where(aa == STAY, a, NONE), c.move[AGENT][a, aa])     # (F, 4, 1)
        h2 = c.move[HUMAN][h, ha]                                                           # (F, 1, 4)
        a2, h2 = np.broadcast_arrays(a2, h2)
        ok = (a2 >= 0) & (h2 >= 0)
        ok &= ~collides(c, a, h, np.maximum(a2, 0), np.maximum(h2, 0))
        ok &= h2 != h_goal
        if not ok.any():
            break
        nxt = np.sort(state_index(c, a2[ok], h2[ok], np.broadcast_to(a, ok.shape)[ok],
                                  np.broadcast_to(h, ok.shape)[ok], velocity=True))
        nxt = nxt[np.concatenate(([True], nxt[1:] != nxt[:-1]))]        # sorted, distinct
        if dense:
            frontier = nxt[depth_of[nxt] < 0]
            depth_of[frontier] = depth
        else:
            frontier = np.array([i for i in nxt.tolist() if i not in seen], dtype=np.int64)
            seen.update(dict.fromkeys(frontier.tolist(), depth))
    if dense:
        idx = np.flatnonzero(depth_of >= 0)
        dep = depth_of[idx]
    else:
        idx = np.array(sorted(seen), dtype=np.int64)
        dep = np.array([seen[i] for i in idx.tolist()], dtype=np.int64)
    parked = _decode(c, idx)[0] == a_goal
    return idx, dep, parked


def _decode(cfg, idx):
    return decode_index(cfg, idx, velocity=True)


def reachable_velocity_states(cfg: GridConfig, *, include_parked: bool = False, with_depth: bool = False):
    """States reachable from the start under any legal moves of both where the game is not over:
    (agent, human, agent_prev, human_prev) arrays, sorted by state index.  ``include_parked`` adds
    the states where the agent is parked on its destination (the agent does not choose there).
    ``with_depth`` also returns the fewest moves that reach each state."""
    idx, dep, parked = _reach(GridConfig(n=cfg.n, bays=cfg.bays))
    keep = np.ones(len(idx), bool) if include_parked else ~parked
    out = tuple(np.asarray(x) for x in _decode(cfg, idx[keep]))
    return out + (dep[keep],) if with_depth else out
