"""GridRoad-v0: checkers, masks, the tabulated step against rules.advance, beta weighting, vector envs."""
from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

import narrow_road  # noqa: F401  (registers the ids)
from narrow_road.grid import rules
from narrow_road.grid.rules import ADVANCE, AGENT, DOWN, STAY, UP, GridConfig
from narrow_road.policy import Policy, sample_legal
from narrow_road.rl.grid_env import GridEnvConfigError, GridRoadEnv


class RecordingHuman(Policy):
    """Uniform over legal actions (through the generic Policy path) and remembers what it played."""

    name = "recording"

    def reset(self, cfg, side, batch, rng):
        super().reset(cfg, side, batch, rng)
        self.played = []

    def act(self, obs, rng):
        a = sample_legal(obs.legal, None, rng)
        self.played.append(int(a[0]))
        return a


class FixedHuman(Policy):
    def __init__(self, action):
        self.action = action

    def act(self, obs, rng):
        return np.where(obs.legal[:, self.action], self.action, STAY)


def test_gymnasium_and_sb3_checkers_pass():
    from gymnasium.utils.env_checker import check_env
    from stable_baselines3.common.env_checker import check_env as sb3_check_env
    for obs_type in ("cells", "index"):
        check_env(gym.make("narrow_road/GridRoad-v0", obs_type=obs_type).unwrapped)
        sb3_check_env(GridRoadEnv(obs_type=obs_type), warn=True)
    check_env(GridRoadEnv(n=7, bays=(2, 5), beta=0.3), skip_render_check=True)


def test_masks_forbid_exactly_the_illegal_actions():
    cfg = GridConfig(n=6, bays=(2, 4))
    env = GridRoadEnv(cfg=cfg, humans=FixedHuman(STAY))
    for cell in range(cfg.n_cells):
        if not cfg.exists[cell]:
            continue
        for a in range(4):
            env.reset(seed=0)
            env.agent, env.human = cell, (0 if cell != 0 else 2)  # the human waits out of the way
            mask = env.action_masks()
            assert mask.dtype == bool and mask.tolist() == cfg.legal[AGENT, cell].tolist()
            before = env.agent
            _, _, _, _, info = env.step(a)
            assert info["illegal"] == (not mask[a])
            if not mask[a]:  # executed as stay
                assert env.agent == before
            else:
                assert env.agent == cfg.move[AGENT, cell, a]


def test_render_modes():
    env = GridRoadEnv(render_mode="ansi", humans=FixedHuman(STAY))
    env.reset(seed=0)
    assert env.render().splitlines()[0] == "H . . . . A"
    env = GridRoadEnv(render_mode="rgb_array", n=4)
    env.reset(seed=0)
    img = env.render()
    assert img.shape == (64, 128, 3) and tuple(img[16, 3 * 32 + 16]) == (40, 80, 220)


def test_hand_worked_first_moves():
    env = GridRoadEnv(humans=FixedHuman(STAY))
    obs, info = env.reset(seed=1)
    assert obs.tolist() == [5, 0, 0, 0] and info["action_mask"].tolist() == [1, 1, 1, 0]
    obs, r, term, trunc, info = env.step(ADVANCE)  # a6 -> a5, human stays at a1
    assert obs.tolist() == [4, 0, 6, 1] and r == -1.0 and not term and not trunc
    obs, r, *_ = env.step(DOWN)  # a5 -> b5
    assert obs[0] == 10 and r == -1.0
    _, _, _, _, info = env.step(DOWN)  # cannot go down from a pull-over cell
    assert info["illegal"] and env.agent == 10
    obs, r, *_ = env.step(UP)
    assert obs[0] == 4


def test_head_on_collision_terminates_with_minus_100():
    cfg = GridConfig(n=3)
    env = GridRoadEnv(cfg=cfg, humans=FixedHuman(ADVANCE))
    env.reset(seed=0)
    obs, r, term, trunc, info = env.step(ADVANCE)  # a3->a2 and a1->a2: same cell
    assert term and not trunc and info["outcome"] == "collision" and r == -1.0 - 100.0


def test_timeout_truncates():
    env = GridRoadEnv(max_steps=5, humans=FixedHuman(STAY))
    env.reset(seed=0)
    for k in range(5):
        _, _, term, trunc, info = env.step(STAY)
    assert trunc and not term and info["outcome"] == "timeout" and info["t"] == 5


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 10_000), beta=st.floats(0, 1), n=st.integers(3, 8),
       bays=st.one_of(st.none(), st.sets(st.integers(1, 8), min_size=1, max_size=4)),
       max_steps=st.integers(3, 30))
def test_tabulated_step_matches_rules_advance(seed, beta, n, bays, max_steps):
    """Replaying the env's moves through rules.advance gives the same cells, scores, outcome; the return
    is the beta-weighted final score."""
    bays = tuple(b for b in bays if b <= n) or None if bays is not None else None
    cfg = GridConfig(n=n, bays=bays, max_steps=max_steps)
    human = RecordingHuman()
    env = GridRoadEnv(cfg=cfg, humans=human, beta=beta)
    rng = np.random.default_rng(seed)
    obs, _ = env.reset(seed=seed)
    agent_moves, ret, done = [], 0.0, False
    while not done:
        a = int(rng.integers(4))  # illegal ones included
        obs, r, term, trunc, info = env.step(a)
        agent_moves.append(a)
        ret += r
        done = term or trunc
    s = rules.initial_state(cfg, 1)
    hi = 0
    for a in agent_moves:
        s = rules.advance(cfg, s, a, human.played[hi], illegal="stay")
        hi += 1
        while s.agent_home[0] and not s.done[0]:
            s = rules.advance(cfg, s, STAY, human.played[hi], illegal="stay")
            hi += 1
    assert hi == len(human.played) and s.done[0]
    assert (env.agent, env.human, env.agent_prev, env.human_prev) == (
        s.agent[0], s.human[0], s.agent_prev[0], s.human_prev[0])
    assert info["agent_score"] == pytest.approx(s.agent_score[0])
    assert info["human_score"] == pytest.approx(s.human_score[0])
    assert info["outcome"] == rules.OUTCOME_NAMES[s.outcome[0]]
    assert ret == pytest.approx(beta * s.agent_score[0] + (1 - beta) * s.human_score[0])


def test_same_seed_same_episode():
    def play(seed):
        env = GridRoadEnv(humans=RecordingHuman())
        obs, _ = env.reset(seed=seed)
        out = [obs.tolist()]
        done = False
        while not done:
            obs, r, term, trunc, _ = env.step(int(env.np_random.integers(4)))
            out.append((obs.tolist(), r))
            done = term or trunc
        return out
    assert play(3) == play(3)


@pytest.mark.parametrize("beta", [-0.1, 1.5, float("nan"), "x"])
def test_bad_beta_is_a_clear_error(beta):
    with pytest.raises(GridEnvConfigError, match="beta must be"):
        GridRoadEnv(beta=beta)


def test_bad_obs_type_and_humans_spec():
    from narrow_road.registry import SpecError
    with pytest.raises(GridEnvConfigError, match="cells, index"):
        GridRoadEnv(obs_type="pixels")
    with pytest.raises(SpecError, match="Valid:"):
        GridRoadEnv(humans="no-such-population")


def test_make_vec_and_sb3_dummy_vec_env():
    from stable_baselines3.common.env_util import make_vec_env
    for mode in ("sync", "async"):
        v = gym.make_vec("narrow_road/GridRoad-v0", num_envs=3, vectorization_mode=mode)
        obs, info = v.reset(seed=0)
        assert obs.shape == (3, 4) and (obs[:, 0] == 5).all()
        obs, r, term, trunc, info = v.step(np.zeros(3, dtype=np.int64))
        assert (obs[:, 0] == 4).all() and info["action_mask"].shape == (3, 4)
        v.close()
    venv = make_vec_env("narrow_road/GridRoad-v0", n_envs=2, seed=0)
    assert venv.reset().shape == (2, 4)
    masks = venv.env_method("action_masks")
    assert [m.tolist() for m in masks] == [[True, True, True, False]] * 2
