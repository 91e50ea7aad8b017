"""GridRoad-v0's table path for Markov humans plays exactly the games of the human's own ``act``."""
from __future__ import annotations

import numpy as np
import pytest

from narrow_road.grid.rules import GridConfig
from narrow_road.registry import make_humans
from narrow_road.rl.grid_env import GridRoadEnv, human_table
from _grid_env_play import random_play_log


def _play(env: GridRoadEnv, fast: bool, episodes: int, seed: int) -> list:
    if not fast:
        env._htab = None
    return random_play_log(env, seed, episodes)


def _laplace(cfg):
    from narrow_road.planning.agents import default_model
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


def _same_infos(a: dict, b: dict):
    assert sorted(a) == sorted(b)
    for k in a:
        if isinstance(a[k], dict):        # nested info (participant): batched the same way
            _same_infos(a[k], b[k])
            continue
        assert a[k].dtype == b[k].dtype and a[k].shape == b[k].shape, k
        assert (a[k] == b[k]).all(), k


@pytest.mark.parametrize("humans, obs_type", [("mixed", "cells"), ("agent:semi-careful", "index"),
                                              ("uniform-random", "cells")])
def test_own_vector_env_equals_make_vec_sync(humans, obs_type):
    import gymnasium as gym

    from narrow_road.rl.grid_vector import GridRoadVectorEnv
    kw = dict(humans=humans, obs_type=obs_type, beta=0.5)
    ref = gym.make_vec("narrow_road/GridRoad-v0", num_envs=3, vectorization_mode="sync", **kw)
    own = GridRoadVectorEnv(3, **kw)
    assert own.observation_space == ref.observation_space and own.action_space == ref.action_space
    (o1, i1), (o2, i2) = ref.reset(seed=11), own.reset(seed=11)
    assert (o1 == o2).all() and o1.dtype == o2.dtype
    _same_infos(i1, i2)
    rng = np.random.default_rng(0)
    ends = 0
    for _ in range(300):
        a = rng.integers(0, 4, size=3)
        r1, r2 = ref.step(a), own.step(a)
        for x, y in zip(r1[:4], r2[:4]):
            assert x.dtype == y.dtype and (x == y).all()
        _same_infos(r1[4], r2[4])
        assert (own.action_masks() == r2[4]["action_mask"].astype(bool)).all()
        ends += int((r1[2] | r1[3]).sum())
    assert ends > 20          # the comparison went through many autoresets
    ref.close()
    own.close()


def test_make_vec_uses_the_registered_vector_form_for_both_ids():
    import gymnasium as gym
    from narrow_road.rl.grid_vector import GridRoadVectorEnv
    for env_id in ("narrow_road/GridRoad-v0", "GridRoad-v0"):
        env = gym.make_vec(env_id, num_envs=2, vectorization_mode="vector_entry_point", humans="agent:careful")
        assert isinstance(env, GridRoadVectorEnv) and env.num_envs == 2
        env.close()
