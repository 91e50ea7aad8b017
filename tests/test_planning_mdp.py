"""The agent's MDP on the grid (paper and seed rewards), the solved policy and exact evaluation:
hand-worked games on a 3-column road, state sets, Monte Carlo agreement, timeouts."""
from __future__ import annotations

import numpy as np
import pytest

from narrow_road.grid.rules import (ADVANCE, AGENT, DOWN, NONE, STAY, UP, GridConfig, parse_cell)
from narrow_road.grid.states import state_index
from narrow_road.humans.laplace import LaplaceModel
from narrow_road.planning import (BetaError, BuildError, SolvedPolicy, build_agent_mdp, evaluate,
                                  running_states, solve)
from narrow_road.planning.query import make_obs
from narrow_road.policy import Policy

from planning_helpers import always_advance, always_stay, simulate

N3 = GridConfig(n=3)


def start_q(mdp, sol):
    return sol.Q[mdp.start]


@pytest.mark.parametrize("velocity", [True, False])
@pytest.mark.parametrize("beta", [1.0, 0.0, 0.5])
def test_hand_solved_three_columns_against_an_advancing_human(velocity, beta):
    # human a1 -> a2 -> a3 whatever happens.  Agent at a3: advancing meets it in a2 (-100); staying
    # or pulling down costs -1, then it must be in b3 when the human arrives in a3:
    # reward beta*(30 - remaining(b3) = 3) + (1-beta)*30.
    g = 0.999
    mdp = build_agent_mdp(N3, always_advance, beta=beta, velocity=velocity)
    assert mdp.gamma == g
    for method in ("exact", "vi", "vi-inplace"):
        sol = solve(mdp, method)
        arrival = beta * 27 + (1 - beta) * 30
        assert sol.V[mdp.start] == pytest.approx(-1 + g * arrival, abs=1e-8)
        q = start_q(mdp, sol)
        assert q[ADVANCE] == pytest.approx(-100.0)
        assert q[STAY] == pytest.approx(-1 + g * arrival)
        assert q[DOWN] == pytest.approx(-1 + g * arrival)
        assert np.isneginf(q[UP])
    pol = SolvedPolicy(mdp, sol)
    pred = evaluate(N3, pol, always_advance, velocity=velocity)
    # web-game scores: human -1 -1 +30; agent -1 -1, then credited -3 (from b3) + 30
    assert pred.human_score == pytest.approx(28.0)
    assert pred.agent_score == pytest.approx(25.0)
    assert pred.welfare == pytest.approx(53.0)
    assert pred.collision_prob == 0.0 and pred.timeout_prob == 0.0 and pred.horizon is None
    assert pred.expected_steps == pytest.approx(2.0)


def test_paper_rewards_for_arrivals():
    # human that pulls down at once and waits in b1: the agent drives a3 -> a2 -> a1 and arrives;
    # beta*30 + (1-beta)*(30 - remaining(human in b1) = 3)
    waiter = type("Waiter", (Policy,), {"act": lambda self, o, rng: np.where(o.me == 0, DOWN, STAY)})()
    for beta in (1.0, 0.3):
        mdp = build_agent_mdp(N3, waiter, beta=beta, velocity=True)
        sol = solve(mdp)
        assert sol.V[mdp.start] == pytest.approx(-1 + 0.999 * (beta * 30 + (1 - beta) * 27))
        pred = evaluate(N3, SolvedPolicy(mdp, sol), waiter)
        assert pred.agent_score == pytest.approx(-2 + 30)       # two steps, +30 on arrival
        assert pred.timeout_prob == 1.0 and pred.horizon == N3.max_steps   # the human never leaves b1
        assert pred.human_score == pytest.approx(-N3.max_steps)


def test_seed_rewards_by_hand():
    # seed: state rewards (-1 collected where the agent acts), gamma .995, the human parks on a3
    # after arriving; an agent in b3 under it waits forever (-1/(1-gamma) = -200) or drives up into
    # the parked human (-1 + gamma * -100): it drives up.
    g = 0.995
    mdp = build_agent_mdp(N3, always_advance, beta=1.0, velocity=True, reward="seed")
    assert mdp.gamma == g
    sol = solve(mdp, "exact")
    a, h, ap, hp = mdp.info["cells"]
    b3, a3, a2 = parse_cell(N3, "b3"), parse_cell(N3, "a3"), parse_cell(N3, "a2")
    stuck = np.flatnonzero((a == b3) & (h == a3))
    assert len(stuck) and np.allclose(sol.V[stuck], max(-1 / (1 - g), -1 + g * -100))
    assert (sol.policy[stuck] == UP).all()
    np.testing.assert_allclose(sol.Q[stuck, STAY], -1 + g * (-1 + g * -100))   # wait one step, then up
    # every way on from (a3, a2) ends in a collision (-100) or stuck: -1 + g * -100
    k = np.flatnonzero((a == a3) & (h == a2))
    np.testing.assert_allclose(sol.V[k], -1 + g * -100)
    # at the start the best is to crash at once: -1 + g * -100
    assert sol.V[mdp.start] == pytest.approx(-1 + g * -100)
    assert sol.policy[mdp.start] == ADVANCE
    # the study's way of solving lands close to it
    from narrow_road.planning import SEED_SOLVE
    s2 = solve(mdp, **SEED_SOLVE)
    assert abs(s2.V[mdp.start] - sol.V[mdp.start]) < 0.1


def test_seed_agent_arrival_after_the_human_scores_minus_one():
    # on a 4-column road the advancing human can run past a pulled-over agent and park on a4; the
    # agent's own later arrival (both on their goals) is a terminal state worth -1, not +30
    cfg = GridConfig(n=4)
    mdp = build_agent_mdp(cfg, always_advance, beta=1.0, velocity=False, reward="seed")
    tv = mdp.terminal_value[mdp.terminal]
    # terminal states: collision -100, both at their goals -1, agent arrived alone 30
    assert set(np.round(tv, 6)) <= {-100.0, -1.0, 30.0}
    ta, th = mdp.info["terminal_cells"]
    both = (ta == cfg.goal[0]) & (th == cfg.goal[1])
    assert both.any()
    np.testing.assert_allclose(mdp.terminal_value[mdp.info["n_running"]:-1][both], -1.0)


def test_state_sets_match_the_rules_reachability():
    from narrow_road.grid.states import reachable_velocity_states
    cfg = GridConfig()
    a, h, ap, hp = running_states(cfg, velocity=True)
    ra, rh, rap, rhp = reachable_velocity_states(cfg)
    mine = np.sort(state_index(cfg, a, h, ap, hp, velocity=True))
    theirs = np.sort(state_index(cfg, ra, rh, rap, rhp, velocity=True))
    np.testing.assert_array_equal(mine, theirs)   # 492 on the study's grid
    assert len(mine) == 492
    pa, ph, _, _ = running_states(cfg, velocity=False)
    assert set((pa * 12 + ph).tolist()) == set((a * 12 + h).tolist())


def test_transition_rows_are_distributions_and_illegal_actions_masked():
    cfg = GridConfig(n=5, bays=(2, 4))
    m = LaplaceModel.uniform(cfg)
    mdp = build_agent_mdp(cfg, m, beta=0.5)
    rs = np.asarray(mdp.P.sum(axis=1)).ravel().reshape(-1, 4)
    assert (rs <= 1 + 1e-12).all()
    assert (rs[~mdp.legal] == 0).all()
    a = mdp.info["cells"][0]
    np.testing.assert_array_equal(mdp.legal, cfg.legal[AGENT, a])
    sol = solve(mdp)
    assert np.isneginf(sol.Q[~mdp.legal]).all()


def test_bad_build_requests():
    cfg = GridConfig()
    m = LaplaceModel.uniform(cfg, velocity=True)
    with pytest.raises(BetaError):
        build_agent_mdp(cfg, m, beta=1.5)
    with pytest.raises(BetaError):
        build_agent_mdp(cfg, m, beta=float("nan"))
    with pytest.raises(BuildError, match="reward"):
        build_agent_mdp(cfg, m, reward="nice")
    with pytest.raises(BuildError, match="velocity"):
        build_agent_mdp(cfg, m, velocity=False)
    with pytest.raises(BuildError, match="gamma"):
        build_agent_mdp(cfg, m, gamma=1.2)


def test_solved_policy_acts_everywhere_with_documented_fallback():
    cfg = GridConfig()
    m = LaplaceModel.uniform(cfg)
    pol = SolvedPolicy(build_agent_mdp(cfg, m, beta=1.0))
    # every state of many random games
    s, ds = simulate(cfg, pol, m, 300, seed=1)
    assert all(g.outcome in ("arrived", "collision", "timeout") for g in ds.games)
    # a parked agent (a1) stays; a state with no modelled sibling (human on a6) stays
    a1, a6, a3, b4 = (parse_cell(cfg, x) for x in ("a1", "a6", "a3", "b4"))
    obs = make_obs(cfg, AGENT, np.array([a1, a3, a3]), np.array([a3, a6, b4]),
                   np.array([parse_cell(cfg, "a2"), a3, a3]), np.array([a3, parse_cell(cfg, "a5"), b4]))
    np.testing.assert_array_equal(pol.act(obs, None), [STAY, STAY, pol.act(make_obs(
        cfg, AGENT, np.array([a3]), np.array([b4]), np.array([parse_cell(cfg, "a4")]), np.array([b4])), None)[0]])
    q = pol.action_values(obs)
    assert np.isneginf(q[:, UP]).all() and q[0, STAY] == 0.0
    with pytest.raises(ValueError, match="agent side"):
        pol.reset(cfg, 1, 1, np.random.default_rng(0))
    from narrow_road.agents.table import table_from_policy
    tab = table_from_policy(pol, pol.grid)
    assert len(tab) == 601 and tab["a6 a1,a-9 a-9"] in ("left", "stay", "down")


def test_evaluate_matches_monte_carlo():
    cfg = GridConfig()
    rng = np.random.default_rng(11)
    base = LaplaceModel.uniform(cfg)
    mdp0 = build_agent_mdp(cfg, base, 1.0)
    a, h, ap, hp = mdp0.info["cells"]
    counts = rng.integers(0, 4, (len(a), 4)) * cfg.legal[1, h] * np.array([6, 1, 1, 2])
    human = LaplaceModel(cfg, True, state_index(cfg, a, h, ap, hp, velocity=True), counts)
    pol = SolvedPolicy(build_agent_mdp(cfg, human, 0.5))
    pred = evaluate(cfg, pol, human, horizon=cfg.max_steps)
    s, _ = simulate(cfg, pol, human, 40000, seed=3)
    for est, x in ((pred.agent_score, s.agent_score), (pred.human_score, s.human_score)):
        se = x.std() / np.sqrt(len(x))
        assert abs(est - x.mean()) < 4.5 * se + 1e-9
    assert abs(pred.collision_prob - (s.outcome == 2).mean()) < 0.01
    exact = evaluate(cfg, pol, human)
    assert exact.horizon is None and exact.timeout_prob == 0.0
    assert abs(exact.agent_score - pred.agent_score) < 1.0


def test_evaluate_never_ending_game_uses_the_step_cap():
    cfg = GridConfig(max_steps=17)
    pred = evaluate(cfg, always_stay, always_stay)
    assert pred.horizon == 17 and pred.timeout_prob == pytest.approx(1.0)
    assert pred.agent_score == pytest.approx(-17) and pred.human_score == pytest.approx(-17)
    assert pred.states == 2      # (a6 a1, a-9 a-9) and (a6 a1, a6 a1)


def test_evaluate_crash_course():
    # both advance on a 3-column road: they meet in a2 on the first step
    pred = evaluate(N3, always_advance, always_advance)
    assert pred.collision_prob == pytest.approx(1.0)
    assert pred.agent_score == pytest.approx(-101) and pred.human_score == pytest.approx(-101)
