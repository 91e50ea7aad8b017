"""NarrowRoadEnv: the env checkers, spaces, masks, determinism, rendering, bad configs."""
import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from stable_baselines3.common.env_checker import check_env as sb3_check_env

import narrow_road  # noqa: F401
from narrow_road.grid.rules import ADVANCE, DOWN, STAY, UP
from narrow_road.scenario.drivers import DriverError
from narrow_road.scenario.env import NarrowRoadEnv
from narrow_road.scenario.evaluate import make_env, run_episode
from narrow_road.scenario.road import ScenarioConfigError


@pytest.mark.parametrize("env_id", ["narrow_road/NarrowRoad-v0", "narrow_road/NarrowRoad-shoulder-v0",
                                    "narrow_road/NarrowRoad-passing-places-v0", "NarrowRoad-passing-place-v0"])
def test_checkers_pass_for_every_preset(env_id):
    env = gym.make(env_id).unwrapped
    check_env(env, skip_render_check=True)
    sb3_check_env(env, warn=False)


@pytest.mark.filterwarnings("ignore::UserWarning")
def test_checkers_pass_for_dict_observation_and_continuous_action():
    env = NarrowRoadEnv(config={"observation": {"type": "dict"}, "action": {"type": "continuous"},
                                "driver": "yielder"})
    check_env(env, skip_render_check=True)
    sb3_check_env(env, warn=False)
    obs, _ = env.reset(seed=1)
    assert obs["kinematics"].shape == (2, 7) and obs["cells"].tolist()[:2] == [5, 0]


def test_preset_ids_build_their_roads():
    assert gym.make("narrow_road/NarrowRoad-shoulder-v0").unwrapped.grid.bays is None
    assert gym.make("narrow_road/NarrowRoad-passing-places-v0").unwrapped.grid.n == 10


def test_observation_ranges_include_the_bay():
    env = NarrowRoadEnv()
    obs, _ = env.reset(seed=0)
    lo, hi = env.obs_ranges["y"]
    assert lo == pytest.approx(-env.scenario.lane_width / 2)
    assert hi == pytest.approx(env.scenario.bay_offset + env.scenario.bay_width / 2)
    env.cars[0].position[1] = env.scenario.bay_offset
    y = env._observe()[2]
    assert -1 < y < 1 and y == pytest.approx(2 * (env.scenario.bay_offset - lo) / (hi - lo) - 1)
    # the one-hot cells: agent at a6, human at a1, no previous cells yet
    n = env.n_slots
    cells = obs[14:14 + 4 * n].reshape(4, n)
    assert cells.argmax(axis=1).tolist() == [5, 0, n - 1, n - 1]


def test_unavailable_manoeuvre_runs_as_stay_and_is_flagged():
    env = NarrowRoadEnv()
    env.reset(seed=0)
    mask = env.action_masks()
    assert mask.tolist() == [True, True, False, False]       # no bay at the start, not in a bay
    _, _, _, _, info = env.step(DOWN)
    assert info["action_unavailable"] and info["executed_action"] == STAY
    assert info["action_mask"].dtype == np.int8
    _, _, _, _, info = env.step(UP)
    assert info["action_unavailable"]
    _, _, _, _, info = env.step(ADVANCE)
    assert not info["action_unavailable"] and info["executed_action"] == ADVANCE


def test_pull_over_becomes_available_beside_the_bay_and_reaches_it():
    env = NarrowRoadEnv(config={"driver": "yielder", "driver_params": {"yield_dist": 0, "ttc_yield": 0}})
    env.reset(seed=0)
    seen = False
    for _ in range(40):
        if env.action_masks()[DOWN]:
            seen = True
            break
        env.step(ADVANCE if env.cars[0].position[0] > 125 else STAY)
    assert seen and 90 <= env.cars[0].position[0] <= 121.5
    for _ in range(8):
        _, _, term, trunc, info = env.step(DOWN)
    assert info["modes"]["agent"] == "bay" and info["cells"]["agent"] == "b4"
    # stopped before the bay's end, and it stays there until told to return
    x = env.cars[0].position[0]
    for _ in range(4):
        _, _, term, trunc, info = env.step(STAY)
    assert env.cars[0].speed < 0.1 and env.cars[0].position[0] == pytest.approx(x, abs=0.5)
    assert env.cars[0].position[0] > 90 + env.cars[0].LENGTH / 2


def test_same_seed_same_episode_and_rewards_in_game_units():
    env = make_env("passing-place", "mixed")
    a = run_episode(env, "bay-careful", 11)
    b = run_episode(env, "bay-careful", 11)
    c = run_episode(env, "bay-careful", 12)
    assert a["states"] == b["states"] and a["agent_score"] == b["agent_score"] and a["driver"] == b["driver"]
    assert a["driver"] != c["driver"]           # a new participant per seed
    if a["outcome"] == "passed":
        # +30 on arrival, -1 per grid step (3 s) of driving
        assert a["agent_score"] == pytest.approx(30 - a["agent_time"] / 3.0, abs=0.05)
        assert a["human_score"] == pytest.approx(30 - a["human_time"] / 3.0, abs=0.05)


def test_episode_rewards_sum_to_the_ego_score_and_collision_costs_100():
    # the old lifting (no safety envelope): an always-advancing ego drives into the pusher
    env = NarrowRoadEnv(config={"driver": "pusher", "scenario": {"envelope": False}})
    env.reset(seed=3)
    total, done = 0.0, False
    while not done:
        _, r, term, trunc, info = env.step(ADVANCE)
        total += r
        done = term or trunc
    assert info["outcome"] == "collision" and info["crashed"]
    assert total == pytest.approx(info["agent_score"])
    assert info["agent_score"] < -100 and info["human_score"] < -100


def test_renders_rgb_array_headless(monkeypatch):
    monkeypatch.delenv("SDL_VIDEODRIVER", raising=False)
    env = NarrowRoadEnv(render_mode="rgb_array")
    env.reset(seed=0)
    img = env.render()
    assert img.shape == (160, 960, 3) and img.dtype == np.uint8
    assert img.std() > 5            # not a black frame: road markings and cars drawn
    env.close()


def test_bad_env_configs_raise_clear_errors():
    with pytest.raises(DriverError, match="valid: .*pusher"):
        NarrowRoadEnv(config={"driver": "speedster"})
    with pytest.raises(DriverError, match="has no parameter 'speed'"):
        NarrowRoadEnv(config={"driver": "pusher", "driver_params": {"speed": 3}})
    with pytest.raises(ScenarioConfigError, match="action"):
        NarrowRoadEnv(config={"action": {"type": "joystick"}})
    with pytest.raises(ScenarioConfigError, match="overlap"):
        NarrowRoadEnv(config={"scenario": {"bays": [[60, 30], [70, 30]]}})
    with pytest.raises(ScenarioConfigError, match="unknown scenario preset"):
        NarrowRoadEnv(config={"preset": "autobahn"})
    env = NarrowRoadEnv()
    env.reset(seed=0)                 # stepping before reset is itself an error (tests/test_fuzz_inputs.py)
    with pytest.raises(ValueError, match="0..3"):
        env.step(7)


@pytest.mark.parametrize("config", [None, {"preset": "shoulder"}, {"driver": "pusher", "time_limit": 30},
                                    {"duration": 20, "ego_cruise": 9.0},
                                    {"action": {"type": "continuous"}, "observation": {"type": "dict"},
                                     "simulation_frequency": 20, "policy_frequency": 4},
                                    {"preset": "passing-places", "scenario": {"view": "gap", "lookahead": 1.0}}])
def test_the_config_parser_without_highway_env_reads_a_config_as_the_env_does(config):
    """:mod:`narrow_road.scenario.env_config` (what the batched ``drive`` parses its config with) gives the
    env's defaults, config, scenario, frames, step and kinds; a bad config the env's error."""
    from narrow_road.scenario.env_config import default_config, parse
    assert default_config() == NarrowRoadEnv.default_config()
    env, p = NarrowRoadEnv(config=config), parse(config)
    assert p.config == env.config and p.scenario == env.scenario and p.grid == env.grid
    assert (p.frames, p.dt, p.step_seconds, p._action_kind, p._obs_kind) == \
        (env.frames, env.dt, env.step_seconds, env._action_kind, env._obs_kind)


@pytest.mark.parametrize("bad", [{"action": {"type": "joystick"}}, {"observation": {"type": "pixels"}},
                                 {"scenario": {"bays": [[60, 30], [70, 30]]}}, {"preset": "autobahn"},
                                 {"manual_control": True}, {"time_limit": -1}, {"time_limit": 5, "duration": 6},
                                 {"simulation_frequency": 1, "policy_frequency": 2}, {"scenario": 3}])
def test_the_config_parser_refuses_what_the_env_refuses(bad):
    from narrow_road.scenario.env_config import parse
    with pytest.raises(ScenarioConfigError) as want:
        NarrowRoadEnv(config=bad)
    with pytest.raises(ScenarioConfigError) as got:
        parse(bad)
    assert str(got.value) == str(want.value)
