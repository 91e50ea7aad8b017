"""The scalar fast path (narrow_road.scenario.fast, kinematics) against the highway-env single env.

From the same seeds and the same ego actions, every step: both cars' positions, headings and speeds, the
controller modes, the observation, the reward, the info's scores and outcome.  The fast path uses the single
env's controller, drivers and abstraction and highway-env's formulas in floats, bit for bit, with one
exception: a car whose speed decays below ``fast.STOPPED`` (1e-6 m/s) towards a zero target has stopped
(the single env keeps shrinking it by 5/6 a frame forever).  So positions, headings and speeds are asserted
equal to TOL (1e-5 m, rad, m/s), the observation to 1e-6, rewards and scores to 1e-9, and everything discrete
- modes, held returns, the grid cells, arrivals, crashes, outcomes, decisions - exactly.  The float
kinematics are checked against highway-env's own methods on random states.
"""
import math

import numpy as np
import pytest

from narrow_road.rl.narrow_env import PilotDecisionEnv
from narrow_road.scenario.env import NarrowRoadEnv
from narrow_road.scenario.fast import FastRoadEnv
from narrow_road.scenario.road import PRESETS

DRIVERS = ("pusher", "yielder", "tom", "mixed", "grid:careful", "grid:bay-careful")


def _actions(kind: str, steps: int, seed: int = 7):
    rng = np.random.default_rng(seed)
    if kind == "manoeuvre":
        return rng.choice(4, size=steps, p=[0.55, 0.15, 0.15, 0.15]).tolist()
    return list(np.clip(rng.normal(0.2, 0.5, size=(steps, 2)) * [1.0, 0.05], -1, 1))


TOL = 1e-5


def _state(env):
    return ([(float(c.position[0]), float(c.position[1]), float(c.heading), float(c.speed), c.arrived, c.crashed)
             for c in env.cars], [c.mode for c in env.controllers], [c.deferred for c in env.controllers],
            env.abstraction.state().as_tuple())


def _same_state(ref, fast) -> bool:
    """The cars' floats to TOL, everything discrete exactly."""
    (c1, m1, d1, a1), (c2, m2, d2, a2) = _state(ref), _state(fast)
    close = all(abs(u - v) <= TOL for x, y in zip(c1, c2) for u, v in zip(x[:4], y[:4]))
    return close and [x[4:] for x in c1] == [y[4:] for y in c2] and (m1, d1, a1) == (m2, d2, a2)


def _same_obs(a, b) -> bool:
    if isinstance(a, dict):
        return a.keys() == b.keys() and all(_same_obs(a[k], b[k]) for k in a)
    if a.dtype != b.dtype or a.shape != b.shape:
        return False
    return np.array_equal(a, b) if a.dtype.kind in "iub" else bool(np.allclose(a, b, rtol=0, atol=1e-6))


def _same_info(i1, i2) -> bool:
    for k in i2:
        u, v = i1[k], i2[k]
        if isinstance(v, float) and not isinstance(v, bool):
            if not (u == v or abs(u - v) <= (TOL if k == "min_gap" else 1e-9)):
                return False
        elif not np.array_equal(u, v):
            return False
    return True


def _compare(config: dict, seed: int, steps: int) -> str:
    kind = config.get("action", {}).get("type", "manoeuvre")
    ref, fast = NarrowRoadEnv(config=config), FastRoadEnv(config=config)
    o1, i1 = ref.reset(seed=seed)
    o2, i2 = fast.reset(seed=seed)
    assert _same_obs(o1, o2) and _same_state(ref, fast)
    for t, a in enumerate(_actions(kind, steps, seed)):
        o1, r1, te1, tr1, i1 = ref.step(a)
        o2, r2, te2, tr2, i2 = fast.step(a)
        assert _same_state(ref, fast), (config, seed, t)
        assert _same_obs(o1, o2) and abs(r1 - r2) <= 1e-9 and (te1, tr1) == (te2, tr2), (config, seed, t)
        assert _same_info(i1, i2), (config, seed, t)
        if te1 or tr1:
            return i1["outcome"]
    return "running"


@pytest.mark.parametrize("kind", ["manoeuvre", "continuous"])
@pytest.mark.parametrize("driver", DRIVERS)
@pytest.mark.parametrize("preset_name", PRESETS)
def test_fast_path_matches_the_single_env_step_for_step(preset_name, driver, kind):
    _compare({"preset": preset_name, "driver": driver, "action": {"type": kind}}, 1, 36)


def test_whole_episodes_outcomes_and_the_lifting_options_match():
    outcomes = [_compare({"driver": "mixed"}, s, 100) for s in range(2)]
    # without the envelope random manoeuvres crash: the collision test and the impact are compared too
    outcomes += [_compare({"driver": "pusher", "scenario": {"envelope": False}}, s, 100) for s in range(2)]
    assert "collision" in outcomes and set(outcomes) <= {"passed", "collision", "deadlock", "timeout"}
    for scen in ({"view": "gap"}, {"view": "cells", "lookahead": 1.0}, {"stop_cell": True}):
        _compare({"driver": "grid:careful", "scenario": scen}, 2, 36)
    _compare({"observation": {"type": "dict"}, "driver": "tom"}, 3, 20)


def _plain(info: dict) -> dict:
    return {k: np.asarray(v).tolist() for k, v in info.items()}


def test_the_decision_env_on_the_fast_path_plays_the_highway_env_episodes():
    rng = np.random.default_rng(0)
    for seed in (0, 3):
        envs = [PilotDecisionEnv(driver="mixed", engine=e) for e in ("highway", "fast")]
        outs = [e.reset(seed=seed) for e in envs]
        assert np.array_equal(outs[0][0], outs[1][0]) and _plain(outs[0][1]) == _plain(outs[1][1])
        done, decisions = False, 0
        while not done and decisions < 25:
            decisions += 1
            a = int(rng.choice(np.flatnonzero(outs[0][1]["action_mask"])))
            outs = [e.step(a) for e in envs]
            (o1, r1, te1, tr1, i1), (o2, r2, te2, tr2, i2) = outs
            assert np.array_equal(o1, o2) and r1 == r2 and (te1, tr1) == (te2, tr2)
            assert _plain(i1) == _plain(i2)
            outs = [(o1, i1), (o2, i2)]
            done = te1 or tr1


def test_float_kinematics_are_highway_envs():
    from highway_env.road.lane import StraightLane
    from highway_env.vehicle.controller import ControlledVehicle
    from highway_env.vehicle.kinematics import Vehicle

    from narrow_road.scenario import kinematics as K
    from narrow_road.scenario.road import build_road, preset
    assert (K.LENGTH, K.WIDTH, K.MAX_SPEED, K.MIN_SPEED) == (Vehicle.LENGTH, Vehicle.WIDTH, Vehicle.MAX_SPEED,
                                                             Vehicle.MIN_SPEED)
    assert (K.KP_HEADING, K.KP_LATERAL, K.MAX_STEERING_ANGLE) == (
        ControlledVehicle.KP_HEADING, ControlledVehicle.KP_LATERAL, ControlledVehicle.MAX_STEERING_ANGLE)
    road, _ = build_road(preset("passing-place"))
    rng = np.random.default_rng(0)
    for _ in range(300):
        side = int(rng.integers(2))
        lane_y = float(rng.choice([0.0, 3.25]))
        x, y = float(rng.uniform(0, 180)), lane_y + float(rng.normal(0, 1) * 10 ** rng.uniform(-12, 0))
        h = (math.pi if side == 0 else 0.0) + float(rng.normal(0, 0.3) * 10 ** rng.uniform(-10, 0))
        v = float(rng.choice([rng.uniform(-0.5, 0.5), rng.uniform(0, 12)]))
        car = ControlledVehicle(road, np.array([x, y]), heading=h, speed=v)
        lane = StraightLane([180.0, lane_y], [0.0, lane_y]) if side == 0 else StraightLane([0.0, lane_y], [180.0, lane_y])
        road.network.graph.setdefault("T0", {})["T1"] = [lane]
        want = car.steering_control(("T0", "T1", 0))
        got = K.steering(v, h, (1.0 if side else -1.0) * (y - lane_y), 0.0 if side else math.pi)
        assert got == want
        acc, steer = float(rng.uniform(-7, 3)), float(rng.uniform(-1, 1) * 10 ** rng.uniform(-12, 0))
        car.action = {"acceleration": acc, "steering": steer}
        Vehicle.step(car, 0.1)
        assert K.bicycle(x, y, h, v, acc, steer, 0.1) == (car.position[0], car.position[1], car.heading, car.speed)
    for _ in range(300):       # two cars near each other: intersecting / will intersect / the translation
        xa, ya, xb, yb = 50.0, 0.0, 50 + float(rng.uniform(-8, 8)), float(rng.uniform(-3, 3))
        ha, hb = (float(rng.uniform(-math.pi, math.pi)) for _ in range(2))
        va, vb = rng.uniform(0, 10, 2)
        a = Vehicle(road, np.array([xa, ya]), ha, float(va))
        b = Vehicle(road, np.array([xb, yb]), hb, float(vb))
        want = a._is_colliding(b, 0.1)
        got = K.collide(xa, ya, ha, float(va), xb, yb, hb, float(vb), 0.1)
        assert got[:2] == want[:2]
        if want[1]:
            assert got[2] == pytest.approx(tuple(want[2]), abs=1e-12)


@pytest.mark.parametrize("config", [{"driver": "tom", "observation": {"type": "dict"}},
                                    {"driver": "pusher", "action": {"type": "continuous"}}])
def test_the_vector_envs_fast_engine_gives_the_batched_engines_results(config):
    from narrow_road.rl.narrow_vector import NarrowRoadVectorEnv
    envs = [NarrowRoadVectorEnv(2, config=config, autoreset_mode="same-step", engine=e) for e in ("batched", "fast")]
    outs = [e.reset(seed=5) for e in envs]
    rng = np.random.default_rng(3)
    for _ in range(25):
        a = (rng.choice(4, size=2, p=[0.6, 0.2, 0.1, 0.1]) if "action" not in config
             else np.clip(rng.normal(0.3, 0.5, size=(2, 2)) * [1.0, 0.05], -1, 1))
        (o1, r1, te1, tr1, i1), (o2, r2, te2, tr2, i2) = [e.step(a) for e in envs]
        for k in (o1 if isinstance(o1, dict) else {"": None}):
            np.testing.assert_allclose(o1[k] if k else o1, o2[k] if k else o2, atol=1e-6)
        np.testing.assert_allclose(r1, r2, atol=1e-9)
        assert te1.tolist() == te2.tolist() and tr1.tolist() == tr2.tolist()
        for k in ("outcome", "action_mask", "executed_action", "action_unavailable", "crashed"):
            assert np.asarray(i1[k]).tolist() == np.asarray(i2[k]).tolist(), k


def test_train_builds_the_decision_env_on_the_fast_path_by_default():
    from narrow_road.rl.train import TrainConfig, make_vec_env
    venv = make_vec_env(TrainConfig(env="NarrowRoad-v0", n_envs=2).validate())
    inner = venv.venv                                        # SB3DecisionLoop (its own VecMonitor) -> the vector env
    assert inner.engine == "fast" and inner.num_envs == 2
    obs = venv.reset()
    assert obs.shape == (2, 4)
    masks = venv.env_method("action_masks")
    obs, rew, done, infos = venv.step(np.array([int(np.flatnonzero(m)[0]) for m in masks]))
    assert obs.shape == (2, 4) and rew.shape == (2,) and len(infos) == 2
    assert make_vec_env(TrainConfig(env="NarrowRoad-v0", n_envs=2).validate(), batched=True).venv.venv.engine == "batched"   # VecMonitor -> SB3VecEnv -> the vector env


@pytest.mark.parametrize("driver", ["grid:study", "yielder"])
def test_consecutive_episodes_of_one_env_match_the_single_envs(driver):
    """One env of each kind across several episodes (reset without a seed): the fast path keeps its driver
    and abstraction from episode to episode and skips the frames of a step in which nothing moves; the
    episodes (with arrivals, standing cars and deadlocks) stay the single env's."""
    config = {"driver": driver}
    ref, fast = NarrowRoadEnv(config=config), FastRoadEnv(config=config)
    ref.reset(seed=11)
    fast.reset(seed=11)
    rng = np.random.default_rng(4)
    outcomes, steps = [], 0
    while len(outcomes) < 3 and steps < 400:
        steps += 1
        mask = ref.action_masks()
        assert np.array_equal(mask, fast.action_masks())
        a = int(rng.choice(np.flatnonzero(mask), p=None)) if rng.random() < 0.3 else 0
        o1, r1, te1, tr1, i1 = ref.step(a)
        o2, r2, te2, tr2, i2 = fast.step(a)
        assert _same_state(ref, fast) and _same_obs(o1, o2) and abs(r1 - r2) <= 1e-9 and (te1, tr1) == (te2, tr2)
        assert ref.decisions == fast.decisions and _same_info(i1, i2), steps
        if te1 or tr1:
            outcomes.append(i1["outcome"])
            o1, _ = ref.reset()
            o2, _ = fast.reset()
            assert _same_obs(o1, o2) and _same_state(ref, fast)
    assert len(outcomes) == 3 and "passed" in outcomes and "deadlock" in outcomes, outcomes
