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


def _games(res):
    return [(g.agent_actions.tolist(), g.human_actions.tolist(), g.agent_score, g.human_score) for g in res.dataset]


def test_tabulated_policies_play_the_same_games():
    from _engine_policies import Participants, UniformRandom
    from narrow_road.experiments.engine import run_episodes
    from narrow_road.experiments.tabulate import Tabulated, is_markov
    from narrow_road.humans.laplace import LaplaceModel
    from narrow_road.registry import make_agent

    cfg = GridConfig()
    train = run_episodes(cfg, UniformRandom(), Participants(), 300, seed=0).dataset
    model = LaplaceModel.fit(train, velocity=True)
    agent = make_agent("semi-aggressive", cfg)
    assert is_markov(model) and is_markov(agent) and not is_markov(Participants())
    slow = run_episodes(cfg, agent, model, 3000, seed=5, tabulate=False)
    fast = run_episodes(cfg, agent, model, 3000, seed=5, tabulate=True)
    assert fast.meta["tabulated"] == [True, True] and slow.meta["tabulated"] == [False, False]
    assert _games(slow) == _games(fast)
    t = Tabulated(model, cfg, 1)
    assert not t.deterministic and Tabulated(agent, cfg, 0).deterministic
    with pytest.raises(ValueError, match="side"):
        t.reset(cfg, 0, 3, np.random.default_rng(0))
