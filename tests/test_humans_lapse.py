"""The trait model with lapses (narrow_road.humans.lapse): a lapse mixes a uniform legal move into every
move (never an illegal one), lapse 0 is the trait model exactly, the objective's gradient is exact in the
coefficients and the lapse rate (with the no-timeout prior), the likelihood of known coefficients peaks
at the lapse that generated the games, the JSON round trip keeps it (also through the ensemble, as
``study`` would load it), and bad values get a clear error."""
from __future__ import annotations

import math

import numpy as np
import pytest

from narrow_road.data.records import Dataset
from narrow_road.experiments.engine import run_episodes
from narrow_road.grid.rules import ADVANCE, DOWN, HUMAN, GridConfig, initial_state, parse_cell
from narrow_road.humans.conditional import ConditionalHumans, ConditionalModelError, moves
from narrow_road.humans.ensemble import HumansEnsemble, model_from_json
from narrow_road.humans.features import FEATURES, human_features, observation_features
from narrow_road.humans.lapse import (LapseHumans, _lapse_objective, agent_move_features, fit_lapse, pulled_over,
                                      trait_parts, uniform_legal)
from narrow_road.humans.outcomes import universe
from narrow_road.humans.random_effects import TraitConfig, quadrature, trait_mask
from narrow_road.humans.recipe import resolve
from narrow_road.humans.study_model import StudyModelError
from narrow_road.humans.study_recipes import fit_member
from narrow_road.policy import Observation
from narrow_road.registry import make_agent

I = {f: j for j, f in enumerate(FEATURES)}


def _theta(nodes=5, size=2.0):
    th0 = np.zeros((len(FEATURES), 4))
    th0[I["bias"], ADVANCE] = 1.5
    th0[I["clear"], ADVANCE] = 2.0
    th0[I["way1"], DOWN] = th0[I["way2"], DOWN] = 1.5
    D = np.zeros_like(th0)
    D[I["way1"], ADVANCE] = D[I["way2"], ADVANCE] = size
    D[I["way1"], DOWN] = D[I["way2"], DOWN] = -size
    z, w = quadrature(nodes)
    return th0[None] + z[:, None, None] * D[None], w


def _games(cfg, model, episodes, agents=("fresh-random", "aggressive")):
    games = []
    for k, spec in enumerate(agents):
        r = run_episodes(cfg, make_agent(spec, cfg), model, episodes, 21 + k, record=True)
        for g in r.dataset.games:
            g.behavior = spec
        games += r.dataset.games
    return games


def _first_obs(cfg, batch=3):
    s = initial_state(cfg, batch)
    return Observation(cfg, HUMAN, s.human, s.agent, s.human_prev, s.agent_prev, s.t, np.ones(batch, bool))


def test_a_lapse_mixes_a_uniform_legal_move_into_every_move():
    cfg = GridConfig()
    th, w = _theta()
    base = ConditionalHumans(cfg, th, w)
    zero = LapseHumans(cfg, th, w, lapse=0.0)
    lap = LapseHumans(cfg, th, w, lapse=0.25)
    for m in (base, zero, lap):
        m.reset(cfg, HUMAN, 3, np.random.default_rng(5))
    obs = _first_obs(cfg)
    p0, pz, pl = base.action_probs(obs), zero.action_probs(obs), lap.action_probs(obs)
    assert np.array_equal(p0, pz)
    legal = obs.legal
    u = legal / legal.sum(axis=1, keepdims=True)
    assert np.allclose(pl, 0.75 * p0 + 0.25 * u)
    assert np.allclose(pl.sum(axis=1), 1.0) and (pl[~legal] == 0).all()
    # the population average (no participants drawn for the batch) carries the lapse once
    fresh = LapseHumans(cfg, th, w, lapse=0.25)
    avg = np.einsum("k,kba->ba", w, ConditionalHumans(cfg, th, w).type_probs(observation_features(obs), legal))
    assert np.allclose(fresh.action_probs(obs), 0.75 * avg + 0.25 * u)
    # the exact tables for the outcome chain carry it too
    _, P0 = base._tables(cfg)
    _, PL = lap.lapse_tables(cfg)
    ul = uniform_legal(cfg.legal[HUMAN, universe(cfg)[1]])
    assert np.allclose(PL, 0.75 * P0 + 0.25 * ul[None, None])
    # per-game likelihood: lapse 0 is the trait model's
    games = _games(GridConfig(max_steps=12), ConditionalHumans(GridConfig(max_steps=12), th, w), 4)
    assert np.allclose(LapseHumans(cfg, th, w).game_loglik(games), ConditionalHumans(cfg, th, w).game_loglik(games))


def test_objective_gradient_is_exact_in_coefficients_and_lapse():
    cfg = GridConfig(max_steps=12)
    th, w = _theta()
    games = _games(cfg, LapseHumans(cfg, th, w, lapse=0.2), 12)
    mv = moves(games, cfg, history=False)
    tc = TraitConfig(nodes=5, scope="push", ridge=0.5, trait_ridge=2.0, no_timeout=1.0, probes=("careful",))
    for features, lapse in (("base", None), ("pulled-over", None), ("pulled-over", 0.0)):
        fg, _, n0, nd = _lapse_objective(mv, len(games), cfg, tc, features, lapse)
        rng = np.random.default_rng(3)
        x = 0.3 * rng.standard_normal(n0 + nd)
        if lapse is None:
            x = np.concatenate([x, [-1.5]])
        _, g = fg(x)
        idx = list(rng.choice(np.flatnonzero(np.abs(g[:n0 + nd]) > 1e-9), 5, replace=False))
        for i in idx + ([n0 + nd] if lapse is None else []):
            e = np.zeros_like(x)
            e[i] = 1e-6
            num = (fg(x + e)[0] - fg(x - e)[0]) / 2e-6
            assert num == pytest.approx(g[i], rel=1e-4, abs=1e-6)


def test_the_likelihood_finds_the_lapse_of_known_coefficients_and_a_fit_returns_one():
    """With the coefficients that generated the games, the likelihood peaks at their lapse rate.  (A
    free fit does not recover it: the ridge-penalised logit absorbs a uniform tremble into its ~300
    coefficients - see the module doc - so a fit is only checked to return a valid lapse model.)"""
    cfg = GridConfig(max_steps=14)
    th, w = _theta()
    games = _games(cfg, LapseHumans(cfg, th, w, lapse=0.3), 60)
    mv = moves(games, cfg, history=False)
    tc = TraitConfig(nodes=5, no_timeout=0.0, restarts=1, max_iter=60)
    fg, _, n0, nd = _lapse_objective(mv, len(games), cfg, tc)
    th0, D = trait_parts(th, tc)
    x = np.concatenate([th0.ravel(), D[trait_mask("all")]])
    grid = [0.05, 0.15, 0.3, 0.45, 0.6]
    f = [fg(np.concatenate([x, [math.log(e / (1 - e))]]))[0] for e in grid]
    assert grid[int(np.argmin(f))] == 0.3
    m = fit_lapse(games, cfg, tc, np.random.default_rng(1))
    assert isinstance(m, LapseHumans) and m.meta["fit"]["model"] == "trait-lapse"
    assert 0.0 <= m.lapse < 1.0 and m.k == 5


def test_round_trip_parts_and_errors(tmp_path):
    cfg = GridConfig()
    th, w = _theta(nodes=9)
    m = LapseHumans(cfg, th, w, lapse=0.1, name="x")
    back = LapseHumans.from_json(m.to_json())
    assert back.lapse == pytest.approx(0.1) and np.allclose(back.theta, m.theta)
    th0, D = trait_parts(th, TraitConfig(nodes=9))
    z, _ = quadrature(9)
    assert np.allclose(th0[None] + z[:, None, None] * D[None], th)
    for bad in (-0.1, 1.0, math.nan):
        with pytest.raises(ConditionalModelError, match="lapse"):
            LapseHumans(cfg, th, w, lapse=bad)
    d = m.to_json()
    d["lapse"] = "often"
    with pytest.raises(ConditionalModelError, match="lapse"):
        LapseHumans.from_json(d, "f.json")
    assert resolve("trait-lapse", cfg).refitted
    assert trait_mask("all").any()


def test_pulled_over_reads_an_agent_waiting_in_a_bay_as_yielding():
    """Hand-worked positions (2 x 6 board, the human drives a1 -> a6, the agent a6 -> a1): the agent's stay
    counts with ``o_down`` when it stays pulled over ahead of or beside the human, and stays ``o_stay`` when it
    holds the road."""
    cfg = GridConfig()
    c = lambda name: parse_cell(cfg, name)  # noqa: E731
    #              agent  human  agent_prev human_prev   pulled  o_stay'  o_down'
    cases = [("b4", "a3", "b4", "a2", 1, 0, 1),   # waiting in a bay one ahead (the random agent's trap)
             ("b4", "b3", "b4", "a3", 1, 0, 1),   # both pulled over, the agent ahead, it stayed
             ("b3", "a3", "b3", "a2", 1, 0, 1),   # pulled over beside the human on the road
             ("a4", "a3", "a4", "a2", 0, 1, 0),   # holding the road one ahead
             ("a3", "b3", "a3", "b3", 0, 1, 0),   # on the road beside the human in a bay
             ("b5", "a3", "a5", "a2", 1, 0, 1)]   # just went down (o_down already)
    a, h, ap, hp = (np.array([c(x[i]) for x in cases]) for i in range(4))
    X = human_features(cfg, a, h, ap, hp, np.full(len(cases), 3))
    Y = agent_move_features(X, "pulled-over")
    assert np.array_equal(pulled_over(X), [x[4] for x in cases])
    assert np.array_equal(Y[:, I["o_stay"]], [x[5] for x in cases])
    assert np.array_equal(Y[:, I["o_down"]], [x[6] for x in cases])
    rest = [j for j in range(len(FEATURES)) if j not in (I["o_stay"], I["o_down"])]
    assert np.array_equal(Y[:, rest], X[:, rest]) and agent_move_features(X, "base") is X
    with pytest.raises(ConditionalModelError, match="agent move features"):
        agent_move_features(X, "sideways")


def test_a_pulled_over_model_plays_its_features_and_round_trips():
    cfg = GridConfig(max_steps=16)
    th, w = _theta()
    th[:, I["o_down"], ADVANCE] += 2.0          # so the variant changes the moves
    m = LapseHumans(cfg, th, w, lapse=0.1, features="pulled-over")
    games = _games(cfg, m, 6)
    mv = moves(games, cfg, history=False)
    # the table path (action_probs in play) and the feature path (type_probs) agree move by move
    base = ConditionalHumans(cfg, th, w)
    P = m.type_probs(mv.X, mv.legal)
    Xf = agent_move_features(mv.X, "pulled-over")
    assert np.allclose(P, 0.9 * base.type_probs(Xf, mv.legal) + 0.1 * mv.legal / mv.legal.sum(1, keepdims=True))
    g = games[0]
    obs = Observation(cfg, HUMAN, np.asarray(g.human_cells), np.asarray(g.agent_cells),
                      np.concatenate([[-1], g.human_cells[:-1]]), np.concatenate([[-1], g.agent_cells[:-1]]),
                      np.arange(g.steps), np.ones(g.steps, bool))
    m.reset(cfg, HUMAN, g.steps, np.random.default_rng(0))
    m.type[:] = 2
    assert np.allclose(m.action_probs(obs), P[2, mv.game == 0])
    back = LapseHumans.from_json(m.to_json())
    assert back.features == "pulled-over" and back.lapse == pytest.approx(0.1)
    with pytest.raises(ConditionalModelError, match="agent move features"):
        LapseHumans(cfg, th, w, features="sideways")
    assert resolve("trait-pulled", cfg).refitted


def test_a_lapse_member_loads_through_the_ensemble_and_fits_as_a_study_member():
    """What shipping it as ``study`` needs: an ensemble of one LapseHumans saves and loads with its lapse and
    feature reading (model_from_json), playing the same probabilities; ``fit_member`` knows ``trait-lapse``."""
    cfg = GridConfig(max_steps=16)
    th, w = _theta()
    th[:, I["o_down"], ADVANCE] += 2.0
    m = LapseHumans(cfg, th, w, lapse=0.05, features="pulled-over")
    back = model_from_json(HumansEnsemble([m], [1.0], name="study").to_json(), "study.json")
    member = back.members[0]
    assert isinstance(member, LapseHumans) and member.features == "pulled-over" and member.lapse == pytest.approx(0.05)
    assert not isinstance(model_from_json(ConditionalHumans(cfg, th, w).to_json(), "x"), LapseHumans)
    obs = _first_obs(cfg, 4)
    for pol in (m, back):
        pol.reset(cfg, HUMAN, 4, np.random.default_rng(9))
    assert np.allclose(m.action_probs(obs), back.action_probs(obs))
    games = _games(cfg, m, 8)
    fit = fit_member("trait-lapse", {"features": "pulled-over", "lapse": 0.0, "nodes": 5, "restarts": 1,
                                     "max_iter": 15, "no_timeout": 0.0}, Dataset(games, [], "t"), cfg,
                     np.random.default_rng(2))
    assert isinstance(fit, LapseHumans) and fit.features == "pulled-over" and fit.lapse == 0.0
    with pytest.raises(StudyModelError, match="unknown"):
        fit_member("trait-lapse", {"tremble": 1}, Dataset(games, [], "t"), cfg, np.random.default_rng(2))
