"""The batched continuous road (narrow_road.scenario.batched) against the highway-env single env.

From the same seeds and the same ego actions, every step: both cars' positions, headings and speeds, the
controller modes, the observation, the reward, and at the end the outcome.  Tolerance: 1e-9 (the batched
arrays use numpy's vectorised functions; they agree bit for bit on this machine, the tolerance leaves room
for a last-bit difference of another libm).
"""
import numpy as np
import pytest

from narrow_road.scenario.batched.sim import OUTCOME_CODES, BatchedScene
from narrow_road.scenario.env import NarrowRoadEnv
from narrow_road.scenario.road import PRESETS, preset

TOL = 1e-9
DRIVERS = ("pusher", "yielder", "tom", "mixed", "grid:careful", "grid:bay-careful")


def _ego_actions(kind: str, steps: int, n: int, seed: int = 123) -> np.ndarray:
    rng = np.random.default_rng(seed)
    if kind == "manoeuvre":      # mostly advance, with every other manoeuvre mixed in
        return rng.choice(4, size=(steps, n), p=[0.55, 0.15, 0.15, 0.15])
    return np.clip(rng.normal(0.2, 0.5, size=(steps, n, 2)) * [1.0, 0.05], -1, 1)


def _single(preset_name, driver, seed, actions, kind, scenario=None):
    env = NarrowRoadEnv(config={"preset": preset_name, "driver": driver, "action": {"type": kind},
                                "scenario": scenario or {}})
    obs, _ = env.reset(seed=seed)

    def snap(obs, r, info):
        return {"obs": obs, "r": r, "info": info, "x": [c.position[0] for c in env.cars],
                "y": [c.position[1] for c in env.cars], "v": [c.speed for c in env.cars],
                "h": [c.heading for c in env.cars], "mode": [c.mode for c in env.controllers]}
    out = [snap(obs, 0.0, None)]
    for a in actions:
        obs, r, term, trunc, info = env.step(a)
        out.append(snap(obs, r, info))
        out[-1]["done"] = term or trunc
        if term or trunc:
            break
    return out


def _compare(preset_name, driver, kind, seeds, steps, scenario=None):
    cfg = preset(preset_name, **(scenario or {}))
    acts = _ego_actions(kind, steps, len(seeds))
    traces = [_single(preset_name, driver, s, acts[:, i], kind, scenario) for i, s in enumerate(seeds)]
    sc = BatchedScene(len(seeds), cfg, driver, action=kind)
    sc.reset_envs(np.arange(len(seeds)), seeds)
    obs, r = sc.flat_obs(), np.zeros(len(seeds))
    outcomes = []
    for t in range(steps + 1):
        if t:
            r = sc.step(acts[t - 1])
            obs = sc.flat_obs()
        for i, tr in enumerate(traces):
            if t >= len(tr):
                continue
            e = tr[t]
            for name, arr in (("x", sc.x), ("y", sc.y), ("v", sc.v), ("h", sc.h)):
                np.testing.assert_allclose(arr[i], e[name], rtol=0, atol=TOL, err_msg=f"{name} seed {seeds[i]} step {t}")
            assert sc.mode[i].tolist() == e["mode"], (seeds[i], t)
            np.testing.assert_allclose(obs[i], e["obs"], rtol=0, atol=1e-6)
            assert r[i] == pytest.approx(e["r"], abs=TOL)
            if t == len(tr) - 1 and t:
                assert bool(sc.done[i]) == e["done"]
                if e["done"]:
                    assert OUTCOME_CODES[sc.outcome[i]] == e["info"]["outcome"]
                    assert sc.scores[i].tolist() == pytest.approx([e["info"]["agent_score"], e["info"]["human_score"]],
                                                                  abs=TOL)
                    outcomes.append(e["info"]["outcome"])
    return outcomes


@pytest.mark.parametrize("kind", ["manoeuvre", "continuous"])
@pytest.mark.parametrize("driver", DRIVERS)
@pytest.mark.parametrize("preset_name", PRESETS)
def test_batched_scene_matches_the_single_env_step_for_step(preset_name, driver, kind):
    # up to 36 steps (18 s): the cars meet at the bay in that time
    _compare(preset_name, driver, kind, [1], 36)


def test_whole_episodes_and_their_outcomes_match():
    outcomes = _compare("passing-place", "mixed", "manoeuvre", list(range(4)), 100)
    assert len(outcomes) == 4 and set(outcomes) <= {"passed", "collision", "deadlock", "timeout"}
    # without the envelope random manoeuvres crash: the collision test (SAT, impact) is compared too
    crashes = _compare("passing-place", "pusher", "manoeuvre", list(range(4)), 100, {"envelope": False})
    assert "collision" in crashes


@pytest.mark.parametrize("scenario", [{"envelope": False}, {"view": "gap"}, {"view": "cells", "lookahead": 1.0},
                                      {"stop_cell": True}])
def test_the_lifting_options_match(scenario):
    _compare("passing-place", "grid:careful", "manoeuvre", [2], 36, scenario)


def test_highway_env_constants_are_the_ones_the_batch_uses():
    from highway_env.vehicle.controller import ControlledVehicle

    from narrow_road.scenario.batched import sim
    assert (sim.LENGTH, sim.WIDTH) == (ControlledVehicle.LENGTH, ControlledVehicle.WIDTH)
    assert (sim.KP_HEADING, sim.KP_LATERAL) == (ControlledVehicle.KP_HEADING, ControlledVehicle.KP_LATERAL)
    assert sim.MAX_STEERING_ANGLE == ControlledVehicle.MAX_STEERING_ANGLE
    assert (sim.MAX_SPEED, sim.MIN_SPEED) == (ControlledVehicle.MAX_SPEED, ControlledVehicle.MIN_SPEED)


def test_envs_reset_on_their_own_keep_the_others_running():
    cfg = preset("passing-place")
    sc = BatchedScene(3, cfg, "tom")
    sc.reset_envs(np.arange(3), [5, 6, 7])
    for _ in range(4):
        sc.step(np.zeros(3, np.int64))
    x_before = sc.x[[0, 2]].copy()
    sc.reset_envs([1], [6])          # env 1 starts over from seed 6: its first step is the first step again
    assert sc.x[[0, 2]].tolist() == x_before.tolist()
    ref = BatchedScene(1, cfg, "tom")
    ref.reset_envs([0], [6])
    for _ in range(3):
        sc.step(np.zeros(3, np.int64))
        ref.step(np.zeros(1, np.int64))
        assert sc.x[1].tolist() == ref.x[0].tolist() and sc.v[1].tolist() == ref.v[0].tolist()


@pytest.mark.parametrize("driver", ["grid:study", "grid:mixed"])
def test_grid_drivers_with_a_batch_one_move_match_over_whole_episodes(driver):
    """The default oncoming driver (`grid:study`, per-game types) and a population (`grid:mixed`) move
    through their batch-1 ``act_index`` in the batched scene: the same draws as the single env's act."""
    outcomes = _compare("passing-place", driver, "manoeuvre", list(range(3)), 100)
    assert outcomes and set(outcomes) <= {"passed", "collision", "deadlock", "timeout"}


def test_an_ensembles_batched_moves_are_act_index_env_by_env(monkeypatch):
    """The default humans (`study`, an ensemble with per-game types) move all deciding envs at once: the
    same moves and the same draws as each env's own ``act_index``, on and off the members' tables (a state
    off them the first time and from act_index's cache the second) - here with a copy per env, as for an
    ensemble whose reset is not its uniforms alone (the next test: without copies)."""
    from narrow_road.grid.rules import HUMAN
    from narrow_road.humans.ensemble import HumansEnsemble
    from narrow_road.scenario.batched.sim import PolicyRunner
    from narrow_road.scenario.drivers import make_driver

    cfg = preset("passing-place")
    grid = cfg.grid_config()
    n = 120
    monkeypatch.setattr(HumansEnsemble, "reset_draws", lambda self, cfg: None)
    # max_moves=1: an env whose uniforms are drawn ahead draws its next block at every move after the first
    runner = PolicyRunner(make_driver("grid:study", {}, grid).policy, grid, HUMAN, n, max_moves=1)
    assert runner.ensemble is not None and runner.copies is not None
    gens = [np.random.default_rng(i) for i in range(n)]
    for i in range(0, n, 3):        # as if their member were not Markov: these draw from their generators
        runner.copies[i].draws_one = lambda: False
    for i in range(n):
        runner.reset_env(i, gens[i])
    assert len(set(runner.type_of.tolist())) > 1
    assert runner.ahead.any() and not runner.ahead.all()
    # each env's twin: its copy reset again from the same seed (the same game), its generator where the
    # episode's draws start
    twins = [np.random.default_rng(i) for i in range(n)]
    for i in range(n):
        runner.copies[i].reset(grid, HUMAN, 1, twins[i])
    rng = np.random.default_rng(0)
    c = grid.n_cells
    idx = np.sort(rng.choice(n, 100, replace=False))
    vi = rng.integers(0, c * c * (c + 1) * (c + 1), len(idx))      # mostly lifted states off the tables
    vi[::3] = rng.choice(np.flatnonzero(runner.copies[0]._cum_table(0, grid)[0] >= 0), len(vi[::3]))
    t = rng.integers(0, 40, len(idx))
    for _ in range(3):
        got = runner._ensemble_act(idx, vi, t, gens)
        want = [runner.copies[i].act_index(int(j), int(s), twins[i]) for i, j, s in zip(idx.tolist(), vi, t)]
        assert got.tolist() == want
    # the same draws: each env's next uniform (drawn ahead, or from its generator) is its twin's next draw
    for i in idx.tolist():
        nxt = (runner.uniforms[i, runner.next_u[i]] if runner.next_u[i] < runner.block else gens[i].random()) \
            if runner.ahead[i] else gens[i].random()
        assert nxt == twins[i].random()


@pytest.mark.parametrize("max_moves", [1, 64])
def test_an_ensemble_reset_from_its_uniforms_plays_as_reset_copies(max_moves):
    """`study`'s members are conditional models without history, so an episode's reset is uniforms only
    (each member's participant type, then the member): the runner keeps no copies, resets many envs at
    once from one draw each (the reset's uniforms, then the moves' drawn ahead) and moves them by class -
    the same classes, moves and draws as a copy per env reset with its generator (``act_index``), on and
    off the tables, over several resets of the same envs."""
    from narrow_road.grid.rules import HUMAN
    from narrow_road.policy import shared_copies
    from narrow_road.scenario.batched.sim import PolicyRunner
    from narrow_road.scenario.drivers import make_driver

    grid = preset("passing-place").grid_config()
    proto = make_driver("grid:study", {}, grid).policy
    n = 90
    runner = PolicyRunner(proto, grid, HUMAN, n, max_moves=max_moves)
    assert runner.copies is None and runner.reset_draws == 2     # one 13-type member: its type, the member
    twins = shared_copies(proto, n)
    rng = np.random.default_rng(3)
    c = grid.n_cells
    on_table = np.flatnonzero(proto._cum_table(0, grid)[0] >= 0)
    for episode in range(3):
        gens = [np.random.default_rng([episode, i]) for i in range(n)]
        tw = [np.random.default_rng([episode, i]) for i in range(n)]
        idx = np.arange(n) if episode == 0 else np.sort(rng.choice(n, 40, replace=False))
        runner.reset_envs(idx, gens)
        for i in idx.tolist():
            twins[i].reset(grid, HUMAN, 1, tw[i])
            assert (runner.member_of[i], runner.type_of[i]) == twins[i].game_class()
        assert len(set(runner.type_of[idx].tolist())) > 1 and runner.ahead[idx].all()
        for _ in range(3):
            k = np.sort(rng.choice(idx, min(len(idx), 30), replace=False))
            vi = rng.integers(0, c * c * (c + 1) * (c + 1), len(k))         # mostly off the tables
            vi[::2] = rng.choice(on_table, len(vi[::2]))
            t = rng.integers(0, 45, len(k))
            got = runner._ensemble_act(k, vi, t, gens)
            assert got.tolist() == [twins[i].act_index(int(j), int(s), tw[i]) for i, j, s in zip(k.tolist(), vi, t)]
        for i in idx.tolist():      # the same draws: each env's next uniform is its twin's next draw
            nxt = runner.uniforms[i, runner.next_u[i]] if runner.next_u[i] < runner.block else gens[i].random()
            assert nxt == tw[i].random()


@pytest.mark.parametrize("driver,params", [
    ("pusher", {}), ("yielder", {}), ("tom", {"prior": [0.0, 1.0]}), ("mixed", {}),
    ("pusher", {"v0": 9.5, "noise": [0.1, 0.3]}), ("mixed", {"w_tom": [0.0, 3.0], "w_pusher": 0.5, "reaction": 0.5}),
])
def test_scripted_drivers_reset_in_bulk_as_the_drivers_reset_themselves(driver, params):
    """The scripted drivers' resets done for many envs at once (each env's uniforms in one call, the
    parameters, mixed's member - Generator.choice's arithmetic - and tom's prior logit computed for all)
    leave the state each driver's own reset leaves: parameters, delays, cruise speeds, noise blocks,
    descriptions, and each env's generator where the episode goes on."""
    cfg = preset("passing-place")
    n = 150
    objects, bulk = BatchedScene(n, cfg, driver, params), BatchedScene(n, cfg, driver, params)
    assert bulk._scripted_plan() is not None
    objects._plan = None                  # the drivers reset themselves
    for sc in (objects, bulk):
        sc.reset_envs(np.arange(n), list(range(300, 300 + n)))
    for name in ("kind", "delay", "logit", "cruise", "v", "zs"):
        assert np.array_equal(getattr(objects, name), getattr(bulk, name)), name
    for k in objects.dv:
        assert np.array_equal(objects.dv[k], bulk.dv[k]), k
    assert [objects.descriptions[i] for i in range(n)] == [bulk.descriptions[i] for i in range(n)]
    assert [g.random() for g in objects.rngs] == [g.random() for g in bulk.rngs]
    if driver == "mixed":
        assert len(set(bulk.kind.tolist())) == 3
