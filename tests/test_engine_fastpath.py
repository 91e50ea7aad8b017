"""rules.advance_inplace (the engine's hot loop) follows exactly the rules of rules.advance."""
from __future__ import annotations

import numpy as np
import pytest

from narrow_road.grid.rules import GridConfig, IllegalActionError, advance, advance_inplace, initial_state
from narrow_road.policy import sample_legal

FIELDS = ("agent", "human", "agent_prev", "human_prev", "t", "agent_score", "human_score", "agent_home",
          "outcome", "agent_home_t")


@pytest.mark.parametrize("cfg", [GridConfig(), GridConfig(n=5, bays=(2, 4), max_steps=12), GridConfig(n=3, max_steps=6)])
@pytest.mark.parametrize("mode", ["legal", "stay"])
def test_inplace_equals_advance_on_random_play(cfg, mode):
    rng = np.random.default_rng(0)
    B = 4000
    s1, s2 = initial_state(cfg, B), initial_state(cfg, B)
    for _ in range(cfg.max_steps):
        if mode == "legal":
            aa = sample_legal(cfg.legal[0, s1.agent], None, rng)
            ha = sample_legal(cfg.legal[1, s1.human], None, rng)
        else:  # any action, illegal ones executed as stay
            aa, ha = rng.integers(0, 4, B), rng.integers(0, 4, B)
        s1 = advance(cfg, s1, aa, ha, illegal="stay")
        s2 = advance_inplace(cfg, s2, aa, ha, illegal="stay")
        for f in FIELDS:
            np.testing.assert_array_equal(getattr(s1, f), getattr(s2, f), err_msg=f)
    assert s1.done.all()


def test_inplace_raises_like_advance():
    cfg = GridConfig()
    s = initial_state(cfg, 3)
    with pytest.raises(IllegalActionError, match="episode 1: human cannot up from a1"):
        advance_inplace(cfg, s, [0, 0, 0], [0, 3, 0])
    with pytest.raises(IllegalActionError, match="out of range"):
        advance_inplace(cfg, initial_state(cfg, 2), [0, 7], [0, 0])
