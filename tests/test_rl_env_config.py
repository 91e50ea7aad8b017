"""The envs keep their word: preset ids merge the user's config, unknown keys raise, one time-limit name,
GridRoad-v0 configured like NarrowRoad-v0, the drawn participant in info, every trained-on env registered,
and the grid ParallelEnv's state() and rgb_array."""
from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import narrow_road
from narrow_road.grid.rules import STAY
from narrow_road.rl.grid_env import GridEnvConfigError
from narrow_road.scenario.road import ScenarioConfigError

PRESET_IDS = sorted(narrow_road.PRESET_IDS.items())


@pytest.mark.parametrize("env_id, preset", PRESET_IDS)
def test_preset_id_merges_the_users_config_over_the_preset(env_id, preset):
    env = gym.make(f"narrow_road/{env_id}", config={"driver": "yielder", "time_limit": 12.0})
    u = env.unwrapped
    assert u.scenario.preset == preset
    assert u.config["driver"] == "yielder"
    assert u.scenario.time_limit == 12.0
    _, info = env.reset(seed=0)
    assert info["driver"]["driver"] == "yielder"
    plain = gym.make(f"narrow_road/{env_id}").unwrapped
    # the default oncoming driver is the validated study humans through the grid pilot (issue 8 §3)
    assert plain.scenario.preset == preset and plain.config["driver"] == "grid:study"


def test_preset_id_user_preset_key_wins():
    env = gym.make("narrow_road/NarrowRoad-shoulder-v0", config={"preset": "passing-places"})
    assert env.unwrapped.scenario.preset == "passing-places"


@pytest.mark.parametrize("bad", [{"drivr": "yielder"}, {"manual_control": True}, {"other_vehicles_type": "x"}])
def test_unknown_config_keys_raise_naming_the_key_and_the_valid_ones(bad):
    key = next(iter(bad))
    with pytest.raises(ScenarioConfigError) as e:
        gym.make("narrow_road/NarrowRoad-v0", config=bad)
    msg = str(e.value)
    assert repr(key) in msg and "valid:" in msg and "driver" in msg and "time_limit" in msg


def test_configure_later_is_validated_too():
    env = gym.make("narrow_road/NarrowRoad-v0").unwrapped
    with pytest.raises(ScenarioConfigError, match="drivr"):
        env.configure({"drivr": "yielder"})


def _drive_staying(env, seed=0):
    env.reset(seed=seed)
    done, info = False, {}
    while not done:
        _, _, term, trunc, info = env.step(STAY)
        done = term or trunc
    return info, trunc


@pytest.mark.parametrize("key", ["duration", "time_limit"])
def test_duration_is_highway_envs_name_of_the_time_limit(key):
    env = gym.make("narrow_road/NarrowRoad-v0", config={key: 5.0, "driver": "yielder"})
    assert env.unwrapped.scenario.time_limit == 5.0
    info, truncated = _drive_staying(env)     # the ego never moves: only the time limit ends it
    assert truncated and info["outcome"] in ("deadlock", "timeout")
    assert 5.0 - 1e-9 <= info["time"] <= 5.0 + env.unwrapped.step_seconds


def test_two_different_time_limits_raise():
    with pytest.raises(ScenarioConfigError, match="time limit"):
        gym.make("narrow_road/NarrowRoad-v0", config={"duration": 5.0, "time_limit": 7.0})
    with pytest.raises(ScenarioConfigError, match="time limit"):
        gym.make("narrow_road/NarrowRoad-v0", config={"time_limit": 7.0, "scenario": {"duration": 9.0}})
    with pytest.raises(ScenarioConfigError, match="positive"):
        gym.make("narrow_road/NarrowRoad-v0", config={"time_limit": -1})


def test_parallel_env_takes_the_same_time_limit_names():
    from narrow_road.rl.pettingzoo_scenario import ScenarioParallelConfigError, parallel_env
    assert parallel_env(time_limit=6.0).scenario.time_limit == 6.0
    assert parallel_env(duration=6.0).scenario.time_limit == 6.0
    with pytest.raises(ScenarioParallelConfigError):
        parallel_env(duration=6.0, time_limit=7.0)


# --- GridRoad-v0 ---------------------------------------------------------------------------------------
def test_gridroad_takes_config_and_configure_like_narrowroad():
    env = gym.make("narrow_road/GridRoad-v0", config={"n": 5, "humans": "cautious", "beta": 0.5})
    u = env.unwrapped
    assert (u.cfg.n, u.humans_spec, u.beta) == (5, "cautious", 0.5)
    assert env.observation_space == gym.spaces.MultiDiscrete([10, 10, 11, 11])
    u.configure({"n": 7, "obs_type": "index"})
    assert u.cfg.n == 7 and u.obs_type == "index" and u.humans_spec == "cautious"
    obs, _ = env.reset(seed=0)
    assert u.observation_space.contains(obs)
    # kwargs are kept, config keys win over them
    assert gym.make("narrow_road/GridRoad-v0", n=4).unwrapped.cfg.n == 4
    assert gym.make("narrow_road/GridRoad-v0", n=4, config={"n": 8}).unwrapped.cfg.n == 8


def test_gridroad_unknown_config_key_raises():
    with pytest.raises(GridEnvConfigError, match=r"'humnas'.*valid: n, bays"):
        gym.make("narrow_road/GridRoad-v0", config={"humnas": "mixed"})


def test_gridroad_info_has_the_drawn_participant():
    env = gym.make("narrow_road/GridRoad-v0", config={"humans": "mixed"})
    seen = []
    for seed in range(12):
        _, info = env.reset(seed=seed)
        p = info["participant"]
        assert isinstance(p["type"], str) and "component" in p
        _, _, _, _, info2 = env.step(1)
        assert info2["participant"] == p          # the same participant for the whole game
        seen.append(p["type"])
    assert len(set(seen)) >= 2                    # a population draws different types
    # the parameters are those the population drew for this game
    pol = env.unwrapped.human_policy
    assert pol.participant_types()[0] == info["participant"]


def test_gridroad_fixed_human_participant_is_its_spec():
    _, info = gym.make("narrow_road/GridRoad-v0", humans="agent:careful").reset(seed=0)
    assert info["participant"] == {"type": "agent:careful"}


def test_vector_gridroad_batches_the_participant():
    venv = gym.make_vec("narrow_road/GridRoad-v0", num_envs=3, vectorization_mode="vector_entry_point",
                        config={"humans": "mixed"})
    _, info = venv.reset(seed=3)
    assert info["participant"]["type"].shape == (3,) and info["_participant"].all()


# --- registered ids of the envs shipped policies were trained on ----------------------------------------
def test_humanside_and_decision_envs_are_registered_and_configurable():
    hs = gym.make("narrow_road/HumanSide-v0", config={"agents": "careful", "n": 5})
    assert hs.unwrapped.cfg.n == 5 and hs.unwrapped.agents_spec == "careful"
    with pytest.raises(GridEnvConfigError, match="valid"):
        gym.make("narrow_road/HumanSide-v0", config={"agnets": "careful"})
    dec = gym.make("narrow_road/NarrowRoadDecision-v0", config={"preset": "shoulder", "driver": "yielder"})
    obs, info = dec.reset(seed=0)
    assert dec.observation_space.contains(obs) and dec.unwrapped.env.scenario.preset == "shoulder"
    assert info["action_mask"].shape == (4,)


# --- grid ParallelEnv -----------------------------------------------------------------------------------
def test_grid_parallel_env_state_and_rgb_array():
    from narrow_road.rl.pettingzoo_env import parallel_env
    env = parallel_env(render_mode="rgb_array")
    obs, _ = env.reset(seed=0)
    s = env.state()
    assert env.state_space.contains(s) and (s == obs["agent"]).all()
    obs, *_ = env.step({"agent": 0, "human": 0})
    assert (env.state() == obs["agent"]).all()
    img = env.render()
    n = env.cfg.n
    assert img.shape == (64, 32 * n, 3) and img.dtype == np.uint8
    a, h = env.cells
    ar, ac = divmod(a, n)
    hr, hc = divmod(h, n)
    assert tuple(img[ar * 32 + 16, ac * 32 + 16]) == (40, 80, 220)     # the agent blue
    assert tuple(img[hr * 32 + 16, hc * 32 + 16]) == (220, 40, 40)     # the human red
    with pytest.raises(GridEnvConfigError):
        parallel_env(render_mode="human")


@pytest.mark.parametrize("env_id, preset", PRESET_IDS)
def test_preset_id_vector_form_merges_the_users_config_too(env_id, preset):
    venv = gym.make_vec(f"narrow_road/{env_id}", 2, vectorization_mode="vector_entry_point",
                        config={"driver": "yielder"})
    assert venv.ref.scenario.preset == preset and venv.ref.config["driver"] == "yielder"
