"""Lifting grid decisions into continuous driving: the pilot's view of the other car (level / gap /
cells, and the lookahead), the controller's safety envelope (braking for a car in the path, returns from a bay held
until the road is clear), and SARL at the wheel against the pusher."""
import numpy as np
import pytest

from narrow_road.grid.rules import ADVANCE, AGENT, HUMAN, STAY, UP, parse_cell
from narrow_road.scenario.abstraction import predicted_cells
from narrow_road.scenario.controller import BAY, ROAD, TO_ROAD
from narrow_road.scenario.env import NarrowRoadEnv
from narrow_road.scenario.evaluate import make_env, run_episode
from narrow_road.scenario.road import ScenarioConfigError, bay_lane, preset, road_lane


def _env(**scenario):
    env = NarrowRoadEnv(config={"preset": "passing-place", "driver": "pusher", "scenario": scenario})
    env.reset(seed=0)
    return env


def _place(car, x, y=0.0, speed=0.0):
    car.position[:] = [x, y]
    car.speed = speed
    car.heading = np.pi if car.side == AGENT else 0.0


def _seen(env, side, **kw):
    """Name of the other car's cell in the grid view of ``side``'s pilot."""
    cells = predicted_cells(env.scenario, env.grid, env.cars, env._cells(), **kw)
    c = cells[1 - side]
    return ("ab"[c // env.grid.n]) + str(c % env.grid.n + 1)


# ---- the pilot's view of the other car ----------------------------------------------------------

def test_level_and_gap_views_place_the_other_car_by_where_it_is_relative_to_me():
    env = _env()                                   # 30 m columns, bay beside column 4 (90..120 m)
    a, h = env.cars
    yb = env.scenario.bay_offset
    # ego in the bay at x = 100 (b4); the human 8 m before it on the road: bumper gap 3 m -> d = 1
    _place(a, 100.0, yb)
    _place(h, 92.0, 0.0, 8.0)
    assert _seen(env, AGENT, view="cells") == "a4"  # same road segment: "directly above" (d = 0)
    assert _seen(env, AGENT, view="gap") == "a3"    # not level yet: still coming (d = 1)
    assert _seen(env, AGENT, view="level") == "a3"
    _place(h, 103.0, 0.0, 8.0)                      # bodies overlap along x: level, d = 0
    assert _seen(env, AGENT, view="gap") == _seen(env, AGENT, view="level") == "a4"
    _place(h, 110.0, 0.0, 8.0)                      # 10 m on: passed (d = -1), still segment 4
    assert _seen(env, AGENT, view="gap") == _seen(env, AGENT, view="level") == "a5"
    assert _seen(env, AGENT, view="cells") == "a4"
    # on the road: ego at 145 (a5), human at 95 (a4): gap 45 m -> two columns away by gap
    _place(a, 145.0, 0.0, 10.0)
    _place(h, 95.0, 0.0, 8.0)
    assert _seen(env, AGENT, view="gap") == "a3" and _seen(env, AGENT, view="cells") == "a4"
    assert _seen(env, AGENT, view="level") == "a4"  # other columns: the road segment
    # ... and the human's pilot sees the ego the same way (its own direction)
    assert _seen(env, HUMAN, view="gap") == "a6" and _seen(env, HUMAN, view="cells") == "a5"
    # both on the road in one segment, not touching: "coming" (d = 1), not the grid's collision
    _place(h, 130.0, 0.0, 0.0)
    assert _seen(env, AGENT, view="level") == "a4" and _seen(env, AGENT, view="cells") == "a5"
    assert _seen(env, HUMAN, view="level") == "a6"
    # a car in a bay keeps its cell
    _place(h, 100.0, yb)
    assert _seen(env, AGENT, view="gap") == _seen(env, AGENT, view="level") == "b4"
    assert env.scenario.view == "level" and env.scenario.envelope and env.scenario.lookahead == 0


def test_lookahead_moves_the_other_car_on_and_never_through_me():
    env = _env()
    a, h = env.cars
    _place(a, 165.0, 0.0, 10.0)                     # ego in a6
    _place(h, 40.0, 0.0, 10.0)                      # human in a2 at 10 m/s
    assert _seen(env, AGENT, view="cells", horizon=0.0) == "a2"
    assert _seen(env, AGENT, view="cells", horizon=3.0) == "a3"      # 70 m
    assert _seen(env, AGENT, view="gap", horizon=0.0) == "a2"        # gap 120 m: 4 columns
    assert _seen(env, AGENT, view="gap", horizon=3.0) == "a3"        # gap 90 m: 3 columns
    _place(a, 100.0, 0.0, 10.0)                     # ego on the road in a4, human 30 m on at 110 m
    _place(h, 80.0, 0.0, 10.0)
    assert _seen(env, AGENT, view="cells", horizon=3.0) == "a3"      # one column short, not a4
    # the pilot acts on the view: a policy that records what it is shown
    seen = []

    class Spy:
        name = "spy"

        def reset(self, *args):
            pass

        def act(self, obs, rng):
            seen.append((int(obs.me[0]), int(obs.other[0])))
            return np.array([STAY])

        def action_values(self, obs):
            return None

    from narrow_road.scenario.pilot import GridPilot
    for view, expect in (("gap", "a2"), ("cells", "a3")):
        env2 = _env(view=view)
        a2, h2 = env2.cars
        _place(a2, 145.0, 0.0, 10.0)
        _place(h2, 70.0, 0.0, 8.0)                  # bumper gap 70 m: d = 3 (a2) by gap; segment a3
        env2.abstraction.update(*env2._cells(), env2.time, *env2._view_cells())
        pilot = GridPilot(Spy(), AGENT)
        pilot.reset(env2.grid, np.random.default_rng(0))
        pilot.decide(env2, np.random.default_rng(0))
        assert seen[-1] == (parse_cell(env2.grid, "a5"), parse_cell(env2.grid, expect)), view


def test_bad_view_settings_raise_clear_errors():
    with pytest.raises(ScenarioConfigError, match="view"):
        preset("passing-place", view="ahead")
    with pytest.raises(ScenarioConfigError, match="lookahead"):
        preset("passing-place", lookahead=-1.0)
    with pytest.raises(ScenarioConfigError, match="envelope"):
        preset("passing-place", envelope="yes")


# ---- the controller's safety envelope -----------------------------------------------------------

def _frames(env, n, ego_m, hum_m):
    """Run ``n`` simulation frames with fixed manoeuvres (no drivers); returns (crashed, min gap)."""
    ea, ha = env.controllers
    ea.apply(ego_m)
    ha.apply(hum_m)
    gap = np.inf
    for _ in range(n):
        env.road.act()
        env.road.step(env.dt)
        gap = min(gap, env._clearance())
        if any(c.crashed for c in env.cars):
            return True, gap
    return False, gap


def test_envelope_speed_is_the_hand_worked_stopping_bound():
    env = _env()
    c = env.controllers[AGENT]                      # b_comf 3, margin 4
    assert c.envelope_speed(40.0, -10.0) == pytest.approx(-10 + np.sqrt(100 + 2 * 3 * 36))
    assert c.envelope_speed(40.0, 0.0) == pytest.approx(np.sqrt(2 * 3 * 36))
    assert c.envelope_speed(3.0, 0.0) == 0.0
    assert c.clear_distance(10.0) == pytest.approx(max(30 + 100 / 6 + 36 / 6 + 4, c.p.clear_min))


@pytest.mark.parametrize("envelope", [True, False])
def test_controller_brakes_for_a_standing_car_ahead(envelope):
    env = _env(envelope=envelope)
    a, h = env.cars
    _place(a, 130.0, 0.0, 10.0)
    _place(h, 80.0, 0.0, 0.0)                       # standing in the ego's lane, 45 m bumper gap
    crashed, gap = _frames(env, 100, ADVANCE, STAY)
    if envelope:
        assert not crashed and a.speed < 0.05
        assert env.controllers[AGENT].p.margin / 2 <= gap <= 10.0   # stopped short, close to the margin
    else:
        assert crashed                              # the old controller drives into it


def test_controller_brakes_for_an_oncoming_car_and_both_stop():
    env = _env()
    a, h = env.cars
    env.controllers[HUMAN].envelope = True          # as for a grid driver
    _place(a, 150.0, 0.0, 10.0)
    _place(h, 60.0, 0.0, 10.0)                      # head-on, 85 m apart, closing at 20 m/s
    ea = env.controllers[AGENT]
    ea.apply(ADVANCE)
    env.controllers[HUMAN].apply(ADVANCE)
    braked_at = None
    for _ in range(100):
        env.road.act()
        if ea.braking and braked_at is None:
            braked_at = env._clearance()
        env.road.step(env.dt)
        assert not any(c.crashed for c in env.cars)
    assert a.speed < 0.05 and h.speed < 0.05 and env._clearance() > 0
    # it braked once the gap fell below its stopping distance from 10 m/s with the other coming on
    need = 10.0 ** 2 / (2 * ea.p.b_comf) + 10.0 * 10.0 / ea.p.b_comf + ea.p.margin
    assert braked_at is not None and need - 5.0 <= braked_at <= need + 2.0
    # without either envelope the same start is a head-on crash
    env = _env(envelope=False)
    a, h = env.cars
    _place(a, 150.0, 0.0, 10.0)
    _place(h, 60.0, 0.0, 10.0)
    assert _frames(env, 100, ADVANCE, ADVANCE)[0]


def _in_bay(env, car, x):
    ctrl = env.controllers[car.side]
    _place(car, x, env.scenario.bay_offset, 0.0)
    ctrl.mode, ctrl.bay = BAY, 0
    car.target_lane_index = bay_lane(car.side, 0)
    car.lane_index = car.target_lane_index
    car.lane = env.road.network.get_lane(car.lane_index)


def test_return_from_the_bay_is_deferred_while_the_other_is_close_and_done_once_it_has_passed():
    env = _env()                                    # scripted pusher: drives past the pulled-over ego
    a, h = env.cars
    _in_bay(env, a, 100.0)
    _place(h, 50.0, 0.0, 9.0)
    ctrl = env.controllers[AGENT]
    log = []
    for _ in range(40):
        _, _, term, trunc, info = env.step(UP)
        log.append((h.position[0] - a.position[0], info["deferred"]["agent"], ctrl.mode, a.position[1],
                    info["executed_action"]))
        if term or trunc:
            break
    assert info["outcome"] != "collision"
    assert log[0][1] and log[0][2] == BAY and log[0][4] == UP    # held, flagged, not changed to stay
    before = [r for r in log if r[0] < a.LENGTH]    # the human has not passed yet
    assert before and all(r[1] and r[2] == BAY for r in before)
    assert all(r[3] > env.scenario.bay_offset - 0.5 for r in before)          # stayed in the bay
    after = [r for r in log if r[0] > a.LENGTH + 1.0]
    assert after and not after[-1][1] and after[-1][2] in (TO_ROAD, ROAD)     # then it returned
    assert any(r[2] == ROAD for r in log)


def test_return_onto_a_clear_road_starts_at_once_and_old_controller_never_waits():
    env = _env()
    a, h = env.cars
    _in_bay(env, a, 100.0)
    _place(h, 160.0, 0.0, 9.0)                      # already past the ego
    executed, unavailable = env.controllers[AGENT].apply(UP)
    assert (executed, unavailable) == (UP, False)
    assert env.controllers[AGENT].mode == TO_ROAD and not env.controllers[AGENT].deferred
    env = _env(envelope=False)
    a, h = env.cars
    _in_bay(env, a, 100.0)
    _place(h, 80.0, 0.0, 9.0)                       # close and coming: the old controller goes anyway
    env.controllers[AGENT].apply(UP)
    assert env.controllers[AGENT].mode == TO_ROAD and not env.controllers[AGENT].deferred
    assert road_lane(AGENT) == env.controllers[AGENT].target_lane()


# ---- SARL at the wheel --------------------------------------------------------------------------

def test_sarl_passes_the_pusher_on_the_passing_place():
    """Measured over seeds 0..99 (narrow-road fidelity): sarl vs pusher on passing-place passes in
    100/100 with the default lifting (level view + envelope), and collides in 72/100 with the old lifting (segment
    cells, no envelope).  Asserted on 40 seeds: >= 39 pass and none collide; the old lifting collides
    in >= 10 of the same seeds (so this test can fail)."""
    new = make_env("passing-place", "pusher")
    old = make_env("passing-place", "pusher", scenario={"view": "cells", "envelope": False})
    rows = [run_episode(new, "sarl", s) for s in range(40)]
    outcomes = [r["outcome"] for r in rows]
    assert outcomes.count("collision") == 0
    assert outcomes.count("passed") >= 39, outcomes
    old_col = sum(run_episode(old, "sarl", s)["outcome"] == "collision" for s in range(40))
    assert old_col >= 10
