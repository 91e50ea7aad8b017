"""The reachable velocity states (narrow_road.grid.states._reach): the vectorised BFS against a plain one,
state by state, on several boards, in both of its bookkeepings (a dense depth array, a dict for huge boards)."""
from __future__ import annotations

import numpy as np
import pytest

from narrow_road.grid import states
from narrow_road.grid.rules import AGENT, HUMAN, N_ACTIONS, NONE, STAY, GridConfig, collides

BOARDS = [GridConfig(), GridConfig(n=3), GridConfig(n=4, bays=(2,)), GridConfig(n=7, bays=(2, 5)),
          GridConfig(n=5, bays=())]


def _plain_bfs(cfg: GridConfig):
    """One state and one pair of moves at a time, in plain Python."""
    a_goal, h_goal = cfg.goal
    a0, h0 = cfg.start
    idx = lambda a, h, ap, hp: int(states.state_index(cfg, a, h, ap, hp, velocity=True))  # noqa: E731
    depth = {idx(a0, h0, NONE, NONE): 0}
    frontier = [(a0, h0)]
    d = 0
    while frontier:
        d += 1
        nxt = []
        for a, h in frontier:
            for aa in range(N_ACTIONS):
                a2 = (a if aa == STAY else NONE) if a == a_goal else int(cfg.move[AGENT, a, aa])
                for ha in range(N_ACTIONS):
                    h2 = int(cfg.move[HUMAN, h, ha])
                    if a2 < 0 or h2 < 0 or h2 == h_goal or bool(collides(cfg, a, h, a2, h2)):
                        continue
                    j = idx(a2, h2, a, h)
                    if j not in depth:
                        depth[j] = d
                        nxt.append((a2, h2))
        frontier = nxt
    keys = sorted(depth)
    return (np.array(keys), np.array([depth[k] for k in keys]),
            states.decode_index(cfg, np.array(keys), velocity=True)[0] == a_goal)


@pytest.mark.parametrize("dense", [True, False])
@pytest.mark.parametrize("cfg", BOARDS, ids=lambda c: f"n{c.n}-{c.bays}")
def test_the_bfs_reaches_exactly_the_plain_bfs_states_at_their_depths(cfg, dense, monkeypatch):
    monkeypatch.setattr(states, "_DENSE_STATES", 1 << 23 if dense else 0)
    got = states._reach.__wrapped__(cfg)
    want = _plain_bfs(cfg)
    for g, w in zip(got, want):
        assert np.array_equal(g, w)
    assert got[0].dtype == got[1].dtype == np.int64
    if cfg == GridConfig():
        assert len(got[0]) == 530
