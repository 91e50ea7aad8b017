"""TabularMDP and its three solvers: agreement to 1e-6 on random MDPs and on the game's MDPs, and a
hand-solvable MDP."""
from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse as sp
from hypothesis import given, settings, strategies as st

from narrow_road.grid.rules import GridConfig
from narrow_road.humans.laplace import LaplaceModel
from narrow_road.planning import (MDPError, TabularMDP, build_agent_mdp, policy_values, solve)
from narrow_road.planning.mdp import METHODS


def random_mdp(rng, S=30, A=4, gamma=0.95, terminal=True):
    legal = rng.random((S, A)) < 0.7
    legal[np.arange(S), rng.integers(0, A, S)] = True
    dense = rng.random((S * A, S)) * (rng.random((S * A, S)) < 0.2)
    stop = rng.random(S * A) * 0.3          # sub-stochastic: the episode may end
    rs = dense.sum(axis=1)
    dense = np.where(rs[:, None] > 0, dense / np.maximum(rs, 1e-12)[:, None] * (1 - stop)[:, None], 0)
    R = rng.normal(size=(S, A)) * 5
    term = np.zeros(S, bool)
    tv = None
    if terminal:
        term[rng.choice(S, 3, replace=False)] = True
        tv = rng.normal(size=S) * 20
    return TabularMDP(sp.csr_matrix(dense), R, legal, gamma, start=0, terminal=term, terminal_value=tv)


@settings(max_examples=15, deadline=None)
@given(st.integers(0, 10**6), st.sampled_from([0.5, 0.9, 0.99]), st.booleans())
def test_solvers_agree_on_random_mdps(seed, gamma, terminal):
    mdp = random_mdp(np.random.default_rng(seed), gamma=gamma, terminal=terminal)
    sols = {m: solve(mdp, m, tol=1e-11) for m in METHODS}
    for m in METHODS:
        np.testing.assert_allclose(sols[m].V, sols["exact"].V, atol=1e-6, err_msg=m)
        assert np.isneginf(sols[m].Q[~mdp.legal & ~mdp.terminal[:, None]]).all()
    # Bellman optimality holds at the exact solution
    ex = sols["exact"]
    nt = ~mdp.terminal
    np.testing.assert_allclose(mdp.q_values(ex.V).max(axis=1)[nt], ex.V[nt], atol=1e-8)
    np.testing.assert_allclose(ex.V[mdp.terminal], mdp.terminal_value[mdp.terminal])
    np.testing.assert_allclose(policy_values(mdp, ex.policy)[nt], ex.V[nt], atol=1e-8)


def test_hand_solvable_chain():
    # states 0 -> 1 -> 2 (terminal, value 10); action 0 advances (reward -1), action 1 jumps from 0
    # straight to the end with reward 5 (no successor), action 2 is illegal everywhere.
    S, A, g = 3, 4, 0.9
    P = np.zeros((S * A, S))
    P[0 * A + 0, 1] = 1.0
    P[1 * A + 0, 2] = 1.0
    R = np.zeros((S, A))
    R[0, 0] = R[1, 0] = -1.0
    R[0, 1] = 5.0
    legal = np.zeros((S, A), bool)
    legal[0, [0, 1]] = True
    legal[1, 0] = True
    mdp = TabularMDP(sp.csr_matrix(P), R, legal, g, terminal=np.array([False, False, True]),
                     terminal_value=np.array([0, 0, 10.0]))
    v1 = -1 + g * 10
    v0 = max(-1 + g * v1, 5.0)
    for m in METHODS:
        s = solve(mdp, m)
        np.testing.assert_allclose(s.V, [v0, v1, 10.0], atol=1e-9)
        assert s.policy[0] == (0 if -1 + g * v1 > 5 else 1)
        assert np.isneginf(s.Q[0, 2])


def test_per_action_constructor_matches_stacked():
    rng = np.random.default_rng(3)
    mdp = random_mdp(rng, S=12, terminal=False)
    per = [mdp.P_action(a) for a in range(4)]
    m2 = TabularMDP.from_per_action(per, mdp.R, mdp.legal, mdp.gamma)
    assert (m2.P != mdp.P).nnz == 0


def test_bad_mdps():
    S, A = 2, 4
    R, legal = np.zeros((S, A)), np.ones((S, A), bool)
    with pytest.raises(MDPError, match="gamma"):
        TabularMDP(sp.csr_matrix((S * A, S)), R, legal, 1.5)
    with pytest.raises(MDPError, match="shape"):
        TabularMDP(sp.csr_matrix((S, S)), R, legal, 0.9)
    P = np.zeros((S * A, S))
    P[0] = [0.8, 0.8]
    with pytest.raises(MDPError, match="distributions"):
        TabularMDP(sp.csr_matrix(P), R, legal, 0.9)
    with pytest.raises(MDPError, match="no legal action"):
        TabularMDP(sp.csr_matrix((S * A, S)), R, np.zeros((S, A), bool), 0.9)
    with pytest.raises(MDPError, match="method"):
        solve(TabularMDP(sp.csr_matrix((S * A, S)), R, legal, 0.9), "magic")


@pytest.mark.parametrize("velocity", [True, False])
@pytest.mark.parametrize("reward", ["paper", "seed"])
@pytest.mark.parametrize("beta", [1.0, 0.13])
def test_solvers_agree_on_the_game(velocity, reward, beta):
    cfg = GridConfig()
    rng = np.random.default_rng(7)
    m = LaplaceModel.uniform(cfg, velocity)
    # a non-uniform model: random counts on every state the MDP visits
    mdp0 = build_agent_mdp(cfg, m, beta, velocity, reward)
    from narrow_road.grid.states import state_index
    a, h, ap, hp = mdp0.info["cells"]
    keys = state_index(cfg, a, h, ap, hp, velocity=velocity)
    counts = rng.integers(0, 6, (len(keys), 4)) * cfg.legal[1, h]
    m = LaplaceModel(cfg, velocity, keys, counts)
    mdp = build_agent_mdp(cfg, m, beta, velocity, reward)
    sols = {k: solve(mdp, k, tol=1e-12) for k in METHODS}
    for k in METHODS:
        np.testing.assert_allclose(sols[k].V, sols["exact"].V, atol=1e-6, err_msg=k)


def test_solving_leaves_the_mdp_unchanged_and_values_bounded():
    cfg = GridConfig()
    mdp = build_agent_mdp(cfg, LaplaceModel.uniform(cfg), 1.0)
    P0, R0 = mdp.P.copy(), mdp.R.copy()
    for method in METHODS:
        for order in ("auto", "sweep"):
            for loops in ("eliminate", "keep"):
                s = solve(mdp, method, order=order, self_loops=loops, tol=1e-10)
                assert (mdp.P != P0).nnz == 0 and np.array_equal(mdp.R, R0)
                # nothing is worth more than one arrival, nothing less than a collision
                assert s.V.max() <= cfg.arrival + 1e-9 and s.V.min() >= cfg.collision - 1e-9
                np.testing.assert_allclose(s.V, solve(mdp, "exact").V, atol=1e-6)
