"""HumanSide-v0's native vector env: the same episodes as single envs from the same seeds, gymnasium's
autoreset, and the SyncVectorEnv path for what it cannot play from tables."""
from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from _vector_env_play import _step_both, gappy_seeds

from narrow_road.grid.rules import GridConfig
from narrow_road.policy import Observation, Policy, sample_legal
from narrow_road.rl import grid_vector
from narrow_road.rl.human_vector import HumanSideVectorEnv, IntBlocks

HS = "narrow_road/HumanSide-v0"


@pytest.mark.parametrize("fused", [True, False])
@pytest.mark.parametrize("agents, beta, mode", [
    (None, 1.0, "mixture"),                       # the default: the study's four, one drawn per episode
    ("careful,aggressive,random", 0.3, "mixture"),
    ("semi-careful", 0.5, "table"),
])
def test_native_vector_env_equals_sync_vector_env_of_single_envs(monkeypatch, fused, agents, beta, mode):
    if not fused:
        monkeypatch.setattr(grid_vector, "FUSED_MAX", 0)
    n, kw = 10, dict(agents=agents, beta=beta, max_steps=14)
    ref = gym.make_vec(HS, num_envs=n, vectorization_mode="sync", **kw)
    own = gym.make_vec(HS, num_envs=n, vectorization_mode="vector_entry_point", **kw)
    assert isinstance(own, HumanSideVectorEnv) and own._mode == mode and own._mv.fused is fused
    assert own.observation_space == ref.observation_space and own.action_space == ref.action_space
    assert own.metadata["autoreset_mode"] == ref.metadata["autoreset_mode"]
    assert _step_both(ref, own, 50, resets={30: gappy_seeds(n), 40: None}) > 25
    ref.close()
    own.close()


class AgentSideLaplace(Policy):
    """A stochastic Markov agent: a Laplace model's move probabilities read with the sides swapped."""

    markov = True

    def __init__(self, model):
        self.model, self.name = model, "laplace-as-agent"

    def action_probs(self, obs):
        return self.model.action_probs(Observation(obs.cfg, 1 - obs.side, obs.me, obs.other, obs.me_prev,
                                                   obs.other_prev, obs.t, obs.active))

    def act(self, obs, rng):
        return sample_legal(obs.legal, self.action_probs(obs), rng)


def test_a_stochastic_table_agent_draws_from_each_env_s_generator():
    """A Markov agent with move probabilities: one uniform per move from each env's generator, as the
    single env's ``act`` draws it (given as a Policy object; config= reaches the vector env)."""
    from narrow_road.planning.agents import default_model

    agent = AgentSideLaplace(default_model(GridConfig(), velocity=True))
    n, config = 6, {"agents": agent, "beta": 0.5, "max_steps": 12}
    ref = gym.vector.SyncVectorEnv([lambda: gym.make(HS, config=config) for _ in range(n)])
    own = HumanSideVectorEnv(n, config=config)
    assert own._mode == "table" and not own._atab.deterministic
    assert _step_both(ref, own, 60, seed=3, resets={30: gappy_seeds(n)}) > 15


def test_what_it_cannot_tabulate_is_a_sync_vector_env_of_single_envs():
    kw = dict(agents="fresh-random")            # draws a new uniform move every step: not a table
    with pytest.raises(Exception, match="cannot play"):
        HumanSideVectorEnv(2, **kw)
    own = gym.make_vec(HS, num_envs=3, vectorization_mode="vector_entry_point", **kw)
    assert isinstance(own, gym.vector.SyncVectorEnv)
    ref = gym.vector.SyncVectorEnv([lambda: gym.make(HS, **kw) for _ in range(3)])
    assert _step_both(ref, own, 20) >= 0


def test_actions_are_checked():
    env = HumanSideVectorEnv(3)
    env.reset(seed=[4, 5, 6])
    with pytest.raises(ValueError, match="0..3"):
        env.step(np.array([0, 7, 1]))
    with pytest.raises(ValueError, match="expected 3 actions"):
        env.step(np.array([0, 1]))
    with pytest.raises(Exception, match="num_envs"):
        HumanSideVectorEnv(0)


def test_int_blocks_draw_what_the_generators_would():
    gens = [np.random.default_rng(s) for s in (1, 2)]
    twins = [np.random.default_rng(s) for s in (1, 2)]
    ib = IntBlocks(gens, 4, K=5)
    got = [[], []]
    for step in range(23):
        rows = np.array([0, 1]) if step % 3 else np.array([1])
        for r, v in zip(rows.tolist(), ib.take(rows).tolist()):
            got[r].append(v)
    for r in (0, 1):
        assert got[r] == [int(twins[r].integers(4, size=1)[0]) for _ in got[r]]
