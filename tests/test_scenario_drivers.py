"""Oncoming drivers of the continuous scenario: safety of every preset x driver, the careful agent vs
the pusher, two drivers that never yield, perception on hand-placed cars, populations, bad specs."""
import numpy as np
import pytest

from narrow_road.grid.rules import ADVANCE, AGENT, HUMAN, STAY
from narrow_road.scenario.drivers import (DRIVERS, DriverError, GridDriver, Mixed, Pusher, TheoryOfMind, Yielder,
                                          make_driver, perceive)
from narrow_road.scenario.env import NarrowRoadEnv
from narrow_road.scenario.evaluate import make_env, run_episode
from narrow_road.scenario.road import PRESETS

DRIVER_SPECS = ["yielder", "pusher", "tom", "mixed", "grid:mixed"]
HEADING_BOUND = np.pi / 4          # highway-env's heading controller asks for at most 45 deg off the lane


def _wrap(a):
    return (a + np.pi) % (2 * np.pi) - np.pi


class SafetyLog:
    """on_step hook: worst heading error, off-road positions, reversing, per car."""

    def __init__(self):
        self.max_heading = 0.0
        self.off_road = []
        self.backwards = 0.0
        self.last_p = {}

    def __call__(self, env, obs, reward, info):
        for side, car in enumerate(env.cars):
            if car.arrived:
                continue
            direction = np.pi if side == AGENT else 0.0
            self.max_heading = max(self.max_heading, abs(_wrap(car.heading - direction)))
            x, y = float(car.position[0]), float(car.position[1])
            if not env.geometry.on_drivable(x, y, tol=0.05):
                self.off_road.append((env.steps, side, x, y))
            p = x if side == HUMAN else env.scenario.road_length - x
            if side in self.last_p and not car.crashed:   # (highway-env pushes crashed cars apart)
                self.backwards = max(self.backwards, self.last_p[side] - p)
            self.last_p[side] = p


@pytest.mark.parametrize("preset_name", PRESETS)
@pytest.mark.parametrize("driver", DRIVER_SPECS)
def test_no_vehicle_u_turns_or_leaves_the_road(preset_name, driver):
    env = make_env(preset_name, driver)
    outcomes = set()
    for k, agent in enumerate(["careful", "push", "bay-careful"]):
        log = SafetyLog()
        row = run_episode(env, agent, 100 + k, on_step=log)
        outcomes.add(row["outcome"])
        assert log.max_heading < HEADING_BOUND, (agent, log.max_heading)
        assert log.off_road == [], (agent, log.off_road[:3])
        assert log.backwards < 0.05, (agent, log.backwards)       # nobody reverses either
    assert outcomes <= {"passed", "collision", "deadlock", "timeout"}


def test_a_u_turn_would_be_caught():
    # the check above is not vacuous: a car turned round or put beside the road fails it
    env = make_env("passing-place", "pusher")
    env.reset(seed=0)
    log = SafetyLog()
    env.cars[AGENT].heading = 0.0               # the westbound ego facing east
    env.cars[HUMAN].position[1] = -3.0          # the human off the road's north edge
    log(env, None, None, None)
    assert log.max_heading == pytest.approx(np.pi)
    assert log.off_road and log.off_road[0][1] == HUMAN


def _pulled_and_passed(env, row) -> bool:
    pulled = any(env.grid.row[a] == 1 for a, _ in row["states"])
    return pulled and row["outcome"] == "passed"


def test_careful_agent_pulls_over_for_the_pusher_and_both_pass():
    env = make_env("passing-place", "pusher")
    rows = [run_episode(env, "careful", s) for s in range(100)]
    ok = sum(_pulled_and_passed(env, r) for r in rows)
    assert ok >= 99, [(r["seed"], r["outcome"]) for r in rows if not _pulled_and_passed(env, r)]
    assert all(r["first"] == "human" for r in rows if r["outcome"] == "passed")   # the pusher goes first
    assert min(r["min_gap"] for r in rows) > 0


@pytest.mark.parametrize("preset_name", ["shoulder", "passing-places"])
def test_careful_agent_yields_to_the_pusher_on_the_other_roads(preset_name):
    env = make_env(preset_name, "pusher")
    rows = [run_episode(env, "careful", s) for s in range(25)]
    assert sum(_pulled_and_passed(env, r) for r in rows) >= 25 * 0.99


@pytest.mark.parametrize("preset_name", PRESETS)
@pytest.mark.parametrize("agent, driver", [("push", "pusher"), ("push", "grid:push")])
def test_two_drivers_that_never_yield_collide_or_deadlock(preset_name, agent, driver):
    env = make_env(preset_name, driver)
    for s in range(4):
        row = run_episode(env, agent, s)
        assert row["outcome"] in ("collision", "deadlock"), (s, row["outcome"])
        assert row["first"] == "" and row["agent_time"] is None and row["human_time"] is None
        assert not any(env.grid.row[a] == 1 or env.grid.row[h] == 1 for a, h in row["states"])


def test_the_yielder_pulls_over_for_a_pushing_ego():
    env = make_env("shoulder", "yielder")
    for s in range(3):
        row = run_episode(env, "push", s)
        assert row["outcome"] == "passed" and row["first"] == "agent"
        assert any(env.grid.row[h] == 1 for _, h in row["states"])        # the human was pulled over


def test_theory_of_mind_belief_follows_the_egos_motion():
    beliefs = {}
    for agent in ("push", "careful"):
        # without the ego's safety envelope: "push" really cruises at it (the envelope would brake)
        env = make_env("passing-place", "tom", {"prior": 0.5, "rate": 0.5, "noise": 0.0},
                       scenario={"envelope": False})
        trace = []
        run_episode(env, agent, 0, on_step=lambda e, o, r, i: trace.append(e.driver.belief))
        assert trace[0] == pytest.approx(0.5)
        beliefs[agent] = trace
    assert beliefs["push"][-1] < 0.1                    # cruising at it: it pushes
    assert max(beliefs["careful"]) > 0.9                # slows and pulls over: it yields
    assert env.driver.pushing is True                   # so the tom driver pushes on against careful



def test_theory_of_mind_compares_its_belief_with_the_threshold_as_the_belief_does():
    """The push decision reads the logit against the threshold's logit away from it and the belief itself
    near it: the same answer as ``belief > threshold`` for logits at, next to and far from the threshold."""
    env = NarrowRoadEnv(config={"driver": "tom"})
    env.reset(seed=0)
    d = env.driver
    rng = np.random.default_rng(0)
    for t in [0.4, 0.5, 0.6, 0.45, 1e-3, 0.999, 3.4e-4, 0.9996, 0.0, 1.0, 2.0] + rng.uniform(0, 1, 40).tolist():
        env.reset(seed=1)
        d.values["threshold"] = t
        d._threshold, d._t_logit = t, (np.log(t / (1 - t)) if 0 < t < 1 else None)
        near = [] if d._t_logit is None else [d._t_logit + k * 1e-10 for k in range(-30, 31)] + \
            [float(np.nextafter(d._t_logit, s * np.inf)) for s in (-1, 1)]
        for logit in near + np.linspace(-8, 8, 97).tolist() + rng.uniform(-8, 8, 50).tolist():
            d.logit = float(np.clip(logit, -8, 8))
            assert d._believes_push() == (d.belief > t), (t, logit)


# ---- perception on hand-placed cars -----------------------------------------------------------

def _placed(driver="pusher", params=None):
    env = NarrowRoadEnv(config={"driver": driver, "driver_params": params or {}})
    env.reset(seed=0)
    a, h = env.cars
    a.position[:] = [120.0, 0.0]
    a.speed = 8.0
    h.position[:] = [60.0, 0.0]
    h.speed = 10.0
    return env, a, h


def test_perception_of_hand_placed_cars():
    env, a, h = _placed()
    per = perceive(env, HUMAN)
    assert per.present and per.in_path and not per.pulled and not per.passed
    assert per.ahead == pytest.approx(60.0)
    assert per.gap == pytest.approx(60.0 - h.LENGTH)
    assert per.closing == pytest.approx(18.0)
    assert per.ttc == pytest.approx((60.0 - h.LENGTH) / 18.0)
    mine = perceive(env, AGENT)                          # symmetric from the ego's side
    assert mine.gap == pytest.approx(per.gap) and mine.closing == pytest.approx(18.0)
    # the ego pulled over: not in the human's path, no time to collision
    a.position[1] = env.scenario.bay_offset
    per = perceive(env, HUMAN)
    assert per.pulled and not per.in_path and per.ttc == np.inf
    # the ego behind the human: passed
    a.position[:] = [50.0, 0.0]
    assert perceive(env, HUMAN).passed


def test_the_other_car_is_seen_with_the_reaction_delay():
    # 1 s reaction at 0.5 s per step: the other car as it was two steps ago, my own progress now
    env, a, h = _placed("pusher", {"reaction": 1.0, "noise": 0.0})
    drv, rng = env.driver, np.random.default_rng(0)
    assert drv._delay == 2
    drv.perceived(env, rng)                       # ego at 120
    a.position[0] = 115.0
    drv.perceived(env, rng)
    a.position[0] = 110.0
    h.position[0] = 64.0                          # I moved 4 m
    per = drv.perceived(env, rng)
    assert per.ahead == pytest.approx(60.0 - 4.0)     # ego still seen at 120, from where I am now
    assert per.gap == pytest.approx(56.0 - h.LENGTH)


def test_pusher_brakes_for_a_standing_car_but_not_for_a_distant_one():
    env, a, h = _placed("pusher", {"reaction": 0.3, "noise": 0.0, "ttc_brake": 1.5, "s0": 3.0})
    rng = np.random.default_rng(0)
    a.speed = 0.0
    a.position[0] = 160.0
    assert env.driver.decide(env, rng) == ADVANCE          # 100 m to a standing car
    env.driver.reset(env, HUMAN, rng)
    a.position[0] = 80.0                                    # 15 m gap at 10 m/s: inside its stopping distance
    assert env.driver.decide(env, rng) == STAY


# ---- parameters and populations ---------------------------------------------------------------

def test_parameters_are_drawn_per_episode_and_fixed_ones_kept():
    env = NarrowRoadEnv(config={"driver": "pusher", "driver_params": {"v0": 9.5, "ttc_brake": [1.2, 1.3]}})
    env.reset(seed=0)
    d0 = dict(env.driver.values)
    assert d0["v0"] == 9.5 and env.cars[HUMAN].speed == pytest.approx(9.5)
    assert 1.2 <= d0["ttc_brake"] <= 1.3
    lo, hi = Pusher.PARAMS["s0"]
    assert lo <= d0["s0"] <= hi and Pusher.COMMON["reaction"][0] <= d0["reaction"] <= Pusher.COMMON["reaction"][1]
    env.reset(seed=1)
    assert env.driver.values["s0"] != d0["s0"] and env.driver.values["v0"] == 9.5
    env.reset(seed=0)
    assert env.driver.values == d0


def test_mixed_draws_a_member_per_episode_by_weight():
    env = NarrowRoadEnv(config={"driver": "mixed"})
    kinds = set()
    for s in range(12):
        env.reset(seed=s)
        kinds.add(type(env.driver.member))
        assert env.driver.describe()["population"] == "mixed"
    assert kinds == {Yielder, Pusher, TheoryOfMind}
    only = NarrowRoadEnv(config={"driver": "mixed", "driver_params": {"w_yielder": 0, "w_tom": 0}})
    for s in range(4):
        only.reset(seed=s)
        assert isinstance(only.driver.member, Pusher) and only.driver.describe()["driver"] == "pusher"
    with pytest.raises(DriverError, match="positive weight"):
        NarrowRoadEnv(config={"driver": "mixed",
                              "driver_params": {"w_yielder": 0, "w_tom": 0, "w_pusher": 0}}).reset(seed=0)


class _Steps:
    step_seconds = 0.5          # all a driver's reset reads of the env


def test_episode_draws_are_one_call_per_parameter_and_rng_choice_for_the_member():
    """The parameters (one uniform per parameter in the ranges' order, fixed ones too) and mixed's member
    (``rng.choice(3, p=weights / sum)``) come out as those calls one at a time give, leaving the generator
    where they leave it - on fixed, ranged and zero weights."""
    for params in ({}, {"w_yielder": [0.0, 2.0], "w_pusher": 0.0, "w_tom": [0.5, 3.0]}, {"w_tom": 0.0, "reaction": 1.0}):
        drv = make_driver("mixed", params)
        for seed in range(60):
            rng, ref = np.random.default_rng(seed), np.random.default_rng(seed)
            drv.reset(_Steps, HUMAN, rng)
            values = {k: drv.fixed.get(k, float(ref.uniform(*drv.ranges[k]))) for k in drv.ranges}
            w = np.array([values["w_yielder"], values["w_pusher"], values["w_tom"]])
            member = Mixed.MEMBERS[int(ref.choice(3, p=w / w.sum()))]
            assert type(drv.member) is member
            member_values = {k: drv.member.fixed.get(k, float(ref.uniform(*drv.member.ranges[k])))
                             for k in drv.member.ranges}
            assert drv.values == {**values, **member_values}
            assert rng.random() == ref.random()          # the generators are left at the same place


def test_a_fast_path_drivers_perception_is_the_generic_one_of_the_same_cars():
    """The scripted drivers read a fast-path car's plain floats directly (``FastCar.PLAIN_FLOATS``); with no
    noise and no reaction delay their perception is :func:`perceive`'s (the cars' ``velocity`` and ``action``
    properties) value for value, on every step of episodes that pass, pull over and stand."""
    from narrow_road.scenario.fast import FastRoadEnv
    for preset_name in PRESETS:
        env = FastRoadEnv(config={"preset": preset_name, "driver": "tom",
                                  "driver_params": {"noise": 0.0, "reaction": 0.0}}, observe=False)
        rng = np.random.default_rng(5)
        for seed in range(3):
            env.reset(seed=seed)
            assert env.driver._delay == 0
            seen = 0
            for _ in range(120):
                per = env.driver.perceived(env, env._rng)
                assert per == perceive(env, HUMAN)
                seen += per.present
                legal = np.flatnonzero(env.action_masks())
                if any(env.manoeuvre_step(int(rng.choice(legal)))):
                    break
            assert seen > 10


def test_perception_noise_is_the_draws_one_perception_at_a_time():
    """Over more perceptions than one block of drawn noise (128): the gap times exp(normal(0, noise)) and the
    closing speed plus normal(0, 2 noise), drawn in that order one perception after the other, as a
    generator that draws each when it is needed gives; another generator passed draws its own."""
    env, a, h = _placed("pusher", {"reaction": 0.0, "noise": 0.1})
    drv = env.driver
    clean = perceive(env, HUMAN)
    rng, ref = np.random.default_rng(3), np.random.default_rng(3)
    for k in range(300):
        per = drv.perceived(env, rng)
        gap = clean.gap * float(np.exp(ref.normal(0, 0.1)))
        closing = clean.closing + float(ref.normal(0, 0.2))
        assert (per.gap, per.closing) == (gap, closing), k
        assert per.ttc == (max(gap, 0.0) / closing if closing > 0.05 else clean.ttc)
        assert per[5:] == clean[5:]                        # the rest is seen as it is
    other, ref2 = np.random.default_rng(9), np.random.default_rng(9)
    assert drv.perceived(env, other).gap == clean.gap * float(np.exp(ref2.normal(0, 0.1)))


def test_a_grid_player_drives_through_the_abstraction():
    env = make_env("passing-place", "grid:push-wait")
    assert isinstance(env.driver, GridDriver)
    row = run_episode(env, "careful", 0)
    assert env.decisions[HUMAN]["source"] == "grid:push-wait"
    assert env.driver.pilot.epochs >= 5 and row["outcome"] == "passed"
    assert env.driver.describe()["driver"] == "grid:push-wait"


# ---- bad names and parameters -----------------------------------------------------------------

@pytest.mark.parametrize("name", ["speedster", "Pusher", "", "grid"])
def test_unknown_driver_lists_the_valid_ones(name):
    with pytest.raises(DriverError) as e:
        make_driver(name)
    msg = str(e.value)
    for valid in ("yielder", "pusher", "tom", "mixed", "grid:SPEC"):
        assert valid in msg


def test_unknown_grid_player_lists_the_forms():
    with pytest.raises(DriverError, match=r"unknown grid player 'nobody'.*bay-careful.*push-wait.*humans SPECs"):
        make_driver("grid:nobody")


@pytest.mark.parametrize("params, match", [
    ({"speed": 3}, r"driver 'pusher' has no parameter 'speed'; valid: noise, reaction, s0, ttc_brake, v0"),
    ({"v0": -1.0}, r"parameter 'v0' must be a finite number >= 0"),
    ({"v0": float("nan")}, r"parameter 'v0' must be a finite number >= 0"),
    ({"v0": "fast"}, r"parameter 'v0' must be a number or a \[lo, hi\] range, got 'fast'"),
    ({"s0": [4.0, 2.0]}, r"parameter 's0': range must be 0 <= lo <= hi"),
])
def test_bad_driver_parameters_are_named(params, match):
    with pytest.raises(DriverError, match=match):
        make_driver("pusher", params)


def test_bad_params_container_and_every_driver_rejects_unknown_parameters():
    with pytest.raises(DriverError, match="dict of name -> value"):
        make_driver("pusher", [("v0", 9.0)])
    for name, cls in DRIVERS.items():
        with pytest.raises(DriverError, match=f"driver '{cls.name}' has no parameter 'zzz'"):
            make_driver(name, {"zzz": 1.0})
    assert isinstance(make_driver("theory-of-mind"), TheoryOfMind) and isinstance(make_driver("mixed"), Mixed)
