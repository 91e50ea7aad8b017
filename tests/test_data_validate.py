"""The batched log validator against a plain one-game-at-a-time reference written here."""
from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from narrow_road.data.validate import check_logs
from narrow_road.grid.rules import AGENT, HUMAN, STAY, GridConfig, collides

from test_data_io import random_game


def reference(cfg, ac, hc, aa, ha):
    """Kind of the first problem of a log: None, 'over', 'jump', 'illegal' or 'parked'."""
    pos, home, over = cfg.start, False, False
    for k in range(len(ac)):
        if over:
            return "over"
        if (ac[k], hc[k]) != pos:
            return "jump"
        if not cfg.legal[AGENT, ac[k], aa[k]] or not cfg.legal[HUMAN, hc[k], ha[k]]:
            return "illegal"
        if home and aa[k] != STAY:
            return "parked"
        a2 = ac[k] if home else int(cfg.move[AGENT, ac[k], aa[k]])
        h2 = int(cfg.move[HUMAN, hc[k], ha[k]])
        if collides(cfg, ac[k], hc[k], a2, h2):
            over = True
        else:
            home = home or a2 == cfg.goal[AGENT]
            over = h2 == cfg.goal[HUMAN]
        pos = (a2, h2)
    return None


def kind(reason):
    if reason is None:
        return None
    for word, k in (("after the game was over", "over"), ("does not follow", "jump"), ("not the start", "jump"),
                    ("is parked", "parked"), ("illegal action", "illegal")):
        if word in reason:
            return k
    raise AssertionError(reason)


@settings(max_examples=30, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), n=st.integers(3, 7))
def test_batched_validator_agrees_with_the_reference(seed, n):
    rng = np.random.default_rng(seed)
    cfg = GridConfig(n=n, bays=None if rng.random() < 0.5 else (1, n), max_steps=30)
    logs = []
    for i in range(40):
        g = random_game(cfg, rng)
        ac, hc, aa, ha = (x.copy() for x in (g.agent_cells, g.human_cells, g.agent_actions, g.human_actions))
        k = rng.integers(len(ac))
        what = rng.integers(6)
        if what == 1:
            ac[k] = rng.choice(np.flatnonzero(cfg.exists))
        elif what == 2:
            hc[k] = rng.choice(np.flatnonzero(cfg.exists))
        elif what == 3:
            aa[k] = rng.integers(4)
        elif what == 4:
            ha[k] = rng.integers(4)
        elif what == 5:   # one more move after the end
            ac, hc = np.append(ac, ac[-1]), np.append(hc, hc[-1])
            aa, ha = np.append(aa, STAY), np.append(ha, STAY)
        logs.append((ac, hc, aa, ha))
    _, reasons = check_logs(cfg, logs)
    assert [kind(r) for r in reasons] == [reference(cfg, *log) for log in logs]
