"""GridRoad-v0's table path for Markov humans plays exactly the games of the human's own ``act``."""
from __future__ import annotations

import numpy as np
import pytest

from narrow_road.grid.rules import GridConfig
from narrow_road.registry import make_humans
from narrow_road.rl.grid_env import GridRoadEnv, human_table


def _play(env: GridRoadEnv, fast: bool, episodes: int, seed: int) -> list:
    if not fast:
        env._htab = None
    rng = np.random.default_rng(seed)
    log = []
    for ep in range(episodes):
        obs, info = env.reset(seed=seed + ep)
        done = False
        while not done:
            legal = np.flatnonzero(info["action_mask"])
            a = int(rng.choice(legal)) if rng.random() < 0.9 else int(rng.integers(4))  # some illegal picks
            obs, r, term, trunc, info = env.step(a)
            done = term or trunc
            log.append((tuple(obs), r, term, trunc, info["outcome"], info["illegal"], info["human_score"]))
    return log


def _laplace(cfg):
    from narrow_road.agents.planned import default_model
    return default_model(cfg, velocity=True)


@pytest.mark.parametrize("humans", ["agent:careful", "agent:semi-careful", "agent:semi-aggressive",
                                    "agent:random", "laplace"])
@pytest.mark.parametrize("n, bays", [(6, None), (5, (2, 4))])
def test_markov_human_table_path_equals_the_policy_act(humans, n, bays):
    cfg = GridConfig(n=n, bays=bays)
    if humans == "laplace":
        if (n, bays) != (6, None):
            pytest.skip("the default Laplace model is fitted on the study grid")
        make = lambda: _laplace(cfg)  # noqa: E731
    else:
        make = lambda: make_humans(humans, cfg)  # noqa: E731
    fast_env, slow_env = GridRoadEnv(cfg=cfg, humans=make()), GridRoadEnv(cfg=cfg, humans=make())
    assert fast_env._htab is not None
    assert _play(fast_env, True, 150, 7) == _play(slow_env, False, 150, 7)


def test_stochastic_table_is_used_and_populations_are_not_tabulated():
    cfg = GridConfig()
    assert human_table(_laplace(cfg), cfg).deterministic is False
    assert human_table(make_humans("agent:careful", cfg), cfg).deterministic is True
    assert human_table(make_humans("mixed", cfg), cfg) is None
