"""The two-learner PettingZoo env of the continuous scenario: PettingZoo's API and seed tests, masks,
head-on collision, yielding at the bay, mirrored observations, determinism, rendering, bad configs."""
from __future__ import annotations

import numpy as np
import pytest
from pettingzoo.test import parallel_api_test, parallel_seed_test

from narrow_road.grid.rules import ADVANCE, DOWN, STAY, UP
from narrow_road.rl.pettingzoo_scenario import (NarrowRoadParallelEnv, ScenarioParallelConfigError,
                                                parallel_env)
from narrow_road.scenario.env import N_KIN

NAMES = ("agent", "human")


@pytest.mark.parametrize("config", [{"time_limit": 8.0},
                                    {"preset": "shoulder", "observation": "dict", "time_limit": 6.0}])
def test_pettingzoo_parallel_api_and_seed_tests(config):
    parallel_api_test(NarrowRoadParallelEnv(config), num_cycles=100)
    parallel_seed_test(lambda: NarrowRoadParallelEnv(config), num_cycles=100)


def _play(env, policy, seed=0):
    """Run an episode; policy(env, infos) -> actions.  Returns per-step records and summed rewards."""
    obs, infos = env.reset(seed=seed)
    steps, total = [], {a: 0.0 for a in NAMES}
    while env.agents:
        acts = policy(env, infos)
        live = list(env.agents)
        obs, rew, term, trunc, inf = env.step(acts)
        for a, r in rew.items():
            total[a] += r
        steps.append({"live": live, "acts": acts, "obs": obs, "rew": rew, "term": term, "trunc": trunc,
                      "infos": inf, "masks": {a: infos[a]["action_mask"] for a in live}})
        infos = {**infos, **inf}
    return steps, total


def _advance_all(env, infos):
    return {a: ADVANCE for a in env.agents}


def test_both_advancing_head_on_collide_without_envelope():
    env = parallel_env(scenario={"envelope": False})
    steps, total = _play(env, _advance_all)
    last = steps[-1]
    assert env.env.outcome == "collision" and env.agents == []
    assert last["term"] == {"agent": True, "human": True} and not any(last["trunc"].values())
    t = env.env.time
    for a in NAMES:
        # -1 per grid step (3 s: 30 m columns at 10 m/s) of elapsed time, then -100 at the collision
        assert env.scores[NAMES.index(a)] == pytest.approx(-100.0 - t / 3.0)
        assert total[a] == pytest.approx(env.scores[NAMES.index(a)])
        assert last["rew"][a] < -100.0
    assert 5.0 < t < 10.0          # the cars start 150 m apart at 10 m/s each


def test_both_advancing_with_the_envelope_stop_short_and_time_out():
    env = parallel_env(time_limit=20.0)
    steps, total = _play(env, _advance_all)
    assert env.env.outcome == "deadlock" and not env.env.crashed
    assert steps[-1]["trunc"] == {"agent": True, "human": True}
    assert steps[-1]["term"] == {"agent": False, "human": False}
    for a in NAMES:
        assert total[a] == pytest.approx(-20.0 / 3.0)


def _yields(side):
    """A policy: the car on ``side`` brakes before the first passing place ahead, pulls in as soon as
    that is available, waits until the oncoming car is past it, returns and drives on; the other car
    always advances."""
    name = NAMES[side]

    def policy(env, infos):
        acts = {a: ADVANCE for a in env.agents}
        if name in env.agents:
            me, other = env.env.cars[side], env.env.cars[1 - side]
            ctrl = env.env.controllers[side]
            p, p0 = ctrl.progress(), ctrl._bays_p[0][0]
            mode, mask = infos[name]["mode"], infos[name]["action_mask"]
            ahead = ctrl.dir * (other.position[0] - me.position[0])
            passed = other.arrived or ahead < -(me.LENGTH + 1)
            if mode == "road" and not passed:
                acts[name] = DOWN if mask[DOWN] else (STAY if p > p0 - 10 and me.speed > 3 else ADVANCE)
            elif mode in ("to-bay", "bay"):
                acts[name] = UP if passed else DOWN
        return acts
    return policy


_ego_yields = _yields(0)


def test_ego_yielding_at_the_bay_lets_both_pass_with_positive_scores():
    env = parallel_env()
    steps, total = _play(env, _ego_yields)
    assert env.env.outcome == "passed" and env.agents == []
    modes = [s["infos"]["agent"]["mode"] for s in steps if "agent" in s["infos"]]
    assert "bay" in modes and modes[-1] == "road"
    downs = [s for s in steps if s["acts"].get("agent") == DOWN]
    assert downs and all(s["masks"]["agent"][DOWN] for s in downs[:1])
    for side, a in enumerate(NAMES):
        car = env.env.cars[side]
        assert car.arrived
        assert env.scores[side] == pytest.approx(30.0 - car.arrival_time / 3.0) and env.scores[side] > 0
        assert total[a] == pytest.approx(env.scores[side])
    # the human passes first (it never stopped): it is terminated and leaves while the ego drives on
    k = next(i for i, s in enumerate(steps) if s["term"].get("human"))
    assert steps[k]["live"] == ["agent", "human"] and not steps[k]["term"]["agent"]
    assert all(s["live"] == ["agent"] and set(s["rew"]) == {"agent"} for s in steps[k + 1:])
    assert steps[-1]["term"] == {"agent": True}


def test_human_yielding_on_the_shoulder_lets_the_ego_pass_first():
    env = parallel_env(preset="shoulder")
    steps, total = _play(env, _yields(1))
    assert env.env.outcome == "passed" and env.env.first == "agent"
    modes = [s["infos"]["human"]["mode"] for s in steps if "human" in s["infos"]]
    assert "bay" in modes and modes[-1] == "road"
    assert any(s["infos"]["human"]["executed_action"] == UP for s in steps if "human" in s["infos"])
    k = next(i for i, s in enumerate(steps) if s["term"].get("agent"))
    assert all(s["live"] == ["human"] for s in steps[k + 1:]) and steps[-1]["term"] == {"human": True}
    for side, a in enumerate(NAMES):
        t = env.env.cars[side].arrival_time
        assert env.scores[side] == pytest.approx(30.0 - t / 3.0) and env.scores[side] > 0
        assert total[a] == pytest.approx(env.scores[side])
    assert env.env.cars[1].arrival_time > env.env.cars[0].arrival_time + 3.0   # the yield cost the human time


def test_masks_forbid_exactly_the_unavailable_manoeuvres():
    env = parallel_env(preset="passing-place")
    obs, infos = env.reset(seed=0)
    for a in NAMES:                  # both on the road, far from the bay: no pull over, no return
        assert infos[a]["action_mask"].tolist() == [1, 1, 0, 0]
    steps, _ = _play(env, _ego_yields)
    for s in steps:
        inf = s["infos"].get("agent")
        if inf is None:
            continue
        if inf["mode"] == "bay":     # standing in the bay: stay, stay pulled over, or return
            assert inf["action_mask"].tolist() == [0, 1, 1, 1]
    # random manoeuvres (unmasked): flagged unavailable exactly when the mask before the step forbade them
    rng = np.random.default_rng(5)
    flagged = 0
    for seed in range(3):
        env = parallel_env(preset="shoulder", time_limit=25.0)
        steps, _ = _play(env, lambda e, i: {a: int(rng.integers(4)) for a in e.agents}, seed=seed)
        for s in steps:
            for a in s["live"]:
                act, allowed = s["acts"][a], bool(s["masks"][a][s["acts"][a]])
                assert s["infos"][a]["action_unavailable"] == (not allowed)
                assert s["infos"][a]["executed_action"] == (act if allowed else STAY)
                flagged += not allowed
    assert flagged > 0


def test_observations_are_mirrored_for_the_human():
    env = parallel_env()
    obs, _ = env.reset(seed=0)
    ka = obs["agent"][:2 * N_KIN].reshape(2, N_KIN)
    kh = obs["human"][:2 * N_KIN].reshape(2, N_KIN)
    # x scaled to [-1, 1] over the 180 m road: the ego starts at 165 m, the human at 15 m
    assert ka[0, 1] == pytest.approx(2 * 165 / 180 - 1) and ka[1, 1] == pytest.approx(2 * 15 / 180 - 1)
    assert np.array_equal(kh, ka[::-1])
    s = env.env.n_slots
    ca = obs["agent"][2 * N_KIN:2 * N_KIN + 4 * s].reshape(4, s).argmax(1)
    ch = obs["human"][2 * N_KIN:2 * N_KIN + 4 * s].reshape(4, s).argmax(1)
    assert ca.tolist() == [5, 0, s - 1, s - 1] and ch.tolist() == [0, 5, s - 1, s - 1]
    assert np.array_equal(env.state(), obs["agent"])
    for a in NAMES:
        assert env.observation_space(a).contains(obs[a])


def test_same_seed_same_episode():
    def run(seed):
        rng = np.random.default_rng(11)
        env = parallel_env(preset="passing-places", time_limit=20.0)
        steps, total = _play(env, lambda e, i: {a: int(rng.choice(4, p=i[a]["action_mask"] / i[a]["action_mask"].sum()))
                                                for a in e.agents}, seed=seed)
        return steps, total, env.scores
    s1, t1, sc1 = run(3)
    s2, t2, sc2 = run(3)
    assert len(s1) == len(s2) and t1 == t2 and sc1 == sc2
    for x, y in zip(s1, s2):
        assert x["acts"] == y["acts"] and x["rew"] == y["rew"]
        for a in x["obs"]:
            assert np.array_equal(x["obs"][a], y["obs"][a])


def test_renders_rgb_array_headless(monkeypatch):
    monkeypatch.delenv("SDL_VIDEODRIVER", raising=False)
    env = parallel_env(render_mode="rgb_array")
    env.reset(seed=0)
    img = env.render()
    assert img.shape == (160, 960, 3) and img.dtype == np.uint8 and img.std() > 5
    env.close()
    assert parallel_env().render() is None


def test_bad_configs_and_actions_raise_clear_errors():
    cases = [({"presets": "shoulder"}, "unknown key.*'presets'.*valid: preset"),
             ({"driver": "pusher"}, "'human' learner"),
             ({"preset": "motorway"}, "config\\['preset'\\] must be one of passing-place"),
             ({"time_limit": -1}, "time_limit.*positive finite"),
             ({"time_limit": 5, "scenario": {"duration": 4}}, "both set the time limit"),
             ({"observation": "pixels"}, "observation.*'flat' or 'dict'"),
             ({"scenario": [1]}, "scenario.*dict of ScenarioConfig"),
             ({"scenario": {"speed": 3}}, "unknown ScenarioConfig field.*speed"),
             ({"policy_frequency": 0}, "policy_frequency.*positive integer"),
             ({"simulation_frequency": 1, "policy_frequency": 2}, "simulation_frequency.*>= policy_frequency")]
    for config, msg in cases:
        with pytest.raises(ScenarioParallelConfigError, match=msg):
            NarrowRoadParallelEnv(config)
    with pytest.raises(ScenarioParallelConfigError, match="render_mode"):
        parallel_env(render_mode="human")
    env = parallel_env(time_limit=2.0)
    with pytest.raises(RuntimeError, match="reset"):
        env.step({"agent": 0, "human": 0})
    env.reset(seed=0)
    with pytest.raises(ValueError, match="'human' must be in 0..3"):
        env.step({"agent": 0, "human": 4})
    with pytest.raises(KeyError, match="no action for live agent.*human"):
        env.step({"agent": 0})
    with pytest.raises(KeyError, match="unknown agent.*'car'"):
        env.step({"agent": 0, "human": 0, "car": 1})
    with pytest.raises(KeyError, match="unknown agent"):
        env.observation_space("car")
