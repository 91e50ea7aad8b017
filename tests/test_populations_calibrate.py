"""Calibration: likelihoods along logged games, parameter recovery, held-out comparison on the study export."""
from __future__ import annotations

import numpy as np
import pytest

from narrow_road.data.records import Dataset
from narrow_road.humans.calibrate import (CalibrationError, fit_population, fit_type, game_loglik,
                                               held_out_table, simulate_dataset, trajectories)
from narrow_road.humans.players import make_player
from narrow_road.humans.populations import Population
from narrow_road.grid.rules import HUMAN, NONE, GridConfig, advance, initial_state
from narrow_road.policy import Observation

CFG = GridConfig()
# the opponent in the simulated studies: a noisy mix of level-0/1/2 drivers (a fixed stochastic rule)
OPPONENT = dict(k={"choice": [0, 1, 2]}, l0_go=0.7, temp=5.0, eps=0.2)


def simulate(components, games, seed):
    agent = make_player("level-k", **OPPONENT)
    return simulate_dataset(CFG, agent, Population(components), games, np.random.default_rng(seed))


def test_simulated_records_follow_the_rules():
    ds = simulate([{"type": "tom", "weight": 1, "params": {}}], 200, seed=0)
    for g in ds.games[:50]:
        s = initial_state(CFG, 1)
        for t in range(g.steps):
            assert s.agent[0] == g.agent_cells[t] and s.human[0] == g.human_cells[t]
            s = advance(CFG, s, g.agent_actions[t], g.human_actions[t])
        assert s.done[0] and s.agent_score[0] == g.agent_score and s.human_score[0] == g.human_score
        assert g.extra["participant"]["type"] == "tom"


def test_game_loglik_is_the_product_of_action_probs_along_the_game():
    """The batched, length-sorted, compacted likelihood equals a plain step-by-step loop per game."""
    ds = simulate([{"type": "pusher", "weight": 1, "params": {"patience": {"uniform": [0, 5]}}},
                   {"type": "tom", "weight": 1, "params": {}}], 60, seed=1)
    traj = trajectories(ds)
    for typ, params in (("pusher", {"patience": 2.3, "eps": 0.1}), ("tom", {"prior": 0.3, "temp": 4.0, "eps": 0.05})):
        got = game_loglik(typ, params, traj)
        for i, g in enumerate(ds.games):
            p = make_player(typ)
            p.reset(CFG, HUMAN, 1, None, params=params)
            ll = 0.0
            for t in range(g.steps):
                prev = lambda c: np.array([c[t - 1] if t else NONE])  # noqa: E731
                o = Observation(CFG, HUMAN, g.human_cells[t:t + 1], g.agent_cells[t:t + 1], prev(g.human_cells),
                                prev(g.agent_cells), np.array([t]), np.array([True]))
                ll += np.log(p.action_probs(o)[0, g.human_actions[t]])
            assert got[i] == pytest.approx(ll, rel=1e-9, abs=1e-9)


def test_calibration_recovers_the_population_that_generated_the_data():
    """1500 games from a 60/40 mix of a yielder and a pusher with known parameters; EM over weights and
    L-BFGS-B over parameters.  Tolerance: weights +-0.08, reach +-0.4 columns, hesitation +-0.1,
    patience +-0.75 steps, eps +-0.04."""
    truth = [{"type": "yielder", "weight": 0.6, "params": {"reach": 2.5, "hesitation": 0.2, "eps": 0.1}},
             {"type": "pusher", "weight": 0.4, "params": {"patience": 3.0, "eps": 0.1}}]
    ds = simulate(truth, 1500, seed=2)
    fit = fit_population(ds, ["pusher", "yielder"])
    got = {c.type: c for c in fit.components}
    assert abs(got["yielder"].weight - 0.6) < 0.08 and abs(got["pusher"].weight - 0.4) < 0.08
    assert abs(got["yielder"].params["reach"] - 2.5) < 0.4
    assert abs(got["yielder"].params["hesitation"] - 0.2) < 0.1
    assert abs(got["pusher"].params["patience"] - 3.0) < 0.75
    for c in got.values():
        assert abs(c.params["eps"] - 0.1) < 0.04
    # EM never decreases the likelihood
    assert all(b >= a - 1e-6 for a, b in zip(fit.history, fit.history[1:]))
    # the fitted population is a Population and scores its own data better than uniform play
    pop = fit.population("recovered")
    assert isinstance(pop, Population) and pop.meta["games"] == 1500
    assert fit.log_likelihood > game_loglik("uniform", {}, trajectories(ds)).sum()


@pytest.mark.parametrize("typ, params, tol", [
    ("tom", {"prior": 0.3, "temp": 4.0, "eps": 0.1}, {"prior": 0.1, "temp": 1.5, "eps": 0.03}),
    ("reactive", {"mirror": 0.7, "p_go": 0.4, "eps": 0.1}, {"mirror": 0.08, "p_go": 0.08, "eps": 0.03}),
])
def test_single_type_parameters_are_recovered(typ, params, tol):
    """800 games of one type; tolerances per parameter as listed."""
    ds = simulate([{"type": typ, "weight": 1, "params": params}], 800, seed=3)
    got, _ = fit_type(typ, trajectories(ds))
    for k, t in tol.items():
        assert abs(got[k] - params[k]) < t, (k, got[k])


def test_level_k_level_is_recovered_by_profiling():
    ds = simulate([{"type": "level-k", "weight": 1, "params": {"k": 2, "temp": 3.0, "l0_go": 0.6, "eps": 0.1}}],
                  400, seed=4)
    got, _ = fit_type("level-k", trajectories(ds))
    assert got["k"] == 2


def test_bad_data_is_reported():
    with pytest.raises(CalibrationError, match="no games"):
        trajectories(Dataset([]))
    ds = simulate([{"type": "yielder", "weight": 1, "params": {}}], 3, seed=5)
    g = ds.games[0]
    g.human_actions = g.human_actions.copy()
    g.human_actions[0] = 3      # up from a1: illegal
    with pytest.raises(CalibrationError, match=g.game_id):
        trajectories(ds)


def test_held_out_table_on_the_study_export(study_export):
    from narrow_road.data.study import read_export
    ds = read_export(study_export).dataset
    rows = held_out_table(ds, k=2, types=("yielder", "reactive", "uniform"), rng=np.random.default_rng(0),
                          max_iter=4)
    by = {r.model: r for r in rows}
    pop = by["population(yielder,reactive,uniform)"]
    assert set(by) >= {"uniform", "laplace", "laplace-vel"}
    n_scored = len([g for g in ds.games if g.scored and g.steps])
    assert all(r.games == n_scored for r in rows)
    # held out, the fitted population beats uniform play; every model's LL per move is a log-probability
    assert pop.ll_per_move > by["uniform"].ll_per_move
    assert all(r.ll_per_move < 0 for r in rows)
