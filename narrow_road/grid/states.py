"""State representations of the grid game and the study's policy-table key format.

Two representations, as in the paper: *without velocity* ``(agent, human)`` and *with velocity*
``(agent, human, agent_prev, human_prev)``, where a previous cell is ``NONE`` before the first move
(the study writes it ``a-9``).  :func:`state_index` maps cells to a dense integer index (vectorised);
:func:`table_key` / :func:`parse_table_key` convert to and from the study's table keys
``"<blue> <red>,<prev blue> <prev red>"`` (blue = agent, red = human).
"""
from __future__ import annotations

import numpy as np

from narrow_road.grid.rules import NONE, GridConfig, cell_name, parse_cell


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
