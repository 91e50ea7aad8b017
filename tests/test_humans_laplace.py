"""The Laplace human model: the formula on a hand dataset, velocity, unseen states, the Policy side,
log-likelihood, save/load, bad files, k-fold by game, the model: SPEC."""
from __future__ import annotations

import json

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from narrow_road.data.records import Dataset, GameRecord
from narrow_road.grid.rules import ADVANCE, DOWN, HUMAN, NONE, STAY, UP, GridConfig, parse_cell
from narrow_road.grid.states import n_states, decode_index
from narrow_road.humans.laplace import LaplaceModel, ModelError, cross_validate
from narrow_road.humans.laplace import fold_assignment
from narrow_road.policy import Observation

CFG = GridConfig()
c = lambda name: parse_cell(CFG, name)  # noqa: E731


def game(gid, agent, human, human_actions, behavior="aggressiveBehavior", scored=True, agent_actions=None):
    T = len(human_actions)
    return GameRecord(gid, behavior, np.array([c(x) for x in agent]), np.array([c(x) for x in human]),
                      np.array(agent_actions if agent_actions is not None else [STAY] * T),
                      np.array(human_actions), agent_score=-5.0 if scored else None,
                      human_score=10.0 if scored else None)


def hand_dataset():
    # game A: (a6 a1, -) stay ; (a5 a1, a6 a1) right
    A = game("A", ["a6", "a5"], ["a1", "a1"], [STAY, ADVANCE])
    # game B: (a6 a1, -) stay ; (a5 a1, a6 a1) stay ; (a5 a1, a5 a1) down
    B = game("B", ["a6", "a5", "a5"], ["a1", "a1", "a1"], [STAY, STAY, DOWN], behavior="randomBehavior")
    # game C: (a6 a1, -) right ; (a6 a2, a6 a1) down ; (a6 b2, a6 a2) up
    C = game("C", ["a6", "a6", "a6"], ["a1", "a2", "b2"], [ADVANCE, DOWN, UP])
    # an unscored game that must be ignored
    U = game("U", ["a6"], ["a1"], [DOWN], scored=False)
    return Dataset([A, B, C, U])


def probs(m, a, h, ap="a-9", hp="a-9"):
    return m.action_probs([c(a)], [c(h)], [c(ap)], [c(hp)])[0]


def test_formula_without_velocity():
    m = LaplaceModel.fit(hand_dataset(), velocity=False)
    # (a6, a1): stay x2, right x1, n_s = 3, |A_s| = 3 (right, stay, down; up is illegal on the road)
    np.testing.assert_allclose(probs(m, "a6", "a1"), [(1 + 1) / 6, (2 + 1) / 6, (0 + 1) / 6, 0.0])
    # (a5, a1): right 1, stay 1, down 1 (games A and B)
    np.testing.assert_allclose(probs(m, "a5", "a1"), [2 / 6, 2 / 6, 2 / 6, 0.0])
    # (a6, b2): up 1; in the pull-over row only stay and up are legal: (0+1)/3, (1+1)/3
    np.testing.assert_allclose(probs(m, "a6", "b2"), [0.0, 1 / 3, 0.0, 2 / 3])
    assert m.games == 3 and m.moves == 8


def test_formula_with_velocity_separates_previous_cells():
    m = LaplaceModel.fit(hand_dataset(), velocity=True)
    np.testing.assert_allclose(probs(m, "a6", "a1"), [2 / 6, 3 / 6, 1 / 6, 0.0])
    # (a5 a1) after (a6 a1): right (A) and stay (B): n_s = 2
    np.testing.assert_allclose(probs(m, "a5", "a1", "a6", "a1"), [2 / 5, 2 / 5, 1 / 5, 0.0])
    # (a5 a1) after (a5 a1): down (B)
    np.testing.assert_allclose(probs(m, "a5", "a1", "a5", "a1"), [1 / 4, 1 / 4, 2 / 4, 0.0])
    with pytest.raises(ModelError, match="velocity"):
        m.action_probs([c("a5")], [c("a1")])


def test_unseen_states_are_uniform_over_legal_actions():
    m = LaplaceModel.fit(hand_dataset(), velocity=True)
    idx = np.arange(n_states(CFG, True))
    a, h, ap, hp = decode_index(CFG, idx, velocity=True)
    p = m.action_probs(a, h, ap, hp)
    legal = CFG.legal[HUMAN, h]
    seen = m.counts_at(idx).sum(axis=1) > 0
    assert seen.sum() == 5   # start, (a5 a1|a6 a1), (a5 a1|a5 a1), (a6 a2|a6 a1), (a6 b2|a6 a2)
    uni = legal / legal.sum(axis=1, keepdims=True)
    np.testing.assert_allclose(p[~seen], uni[~seen])
    np.testing.assert_allclose(p.sum(axis=1), 1.0)
    assert (p[~legal] == 0).all()


def test_behavior_filter_and_unknown_behavior():
    m = LaplaceModel.fit(hand_dataset(), velocity=False, behaviors=["randomBehavior"])
    assert m.games == 1
    np.testing.assert_allclose(probs(m, "a6", "a1"), [1 / 4, 2 / 4, 1 / 4, 0.0])
    with pytest.raises(ModelError, match="careful"):
        LaplaceModel.fit(hand_dataset(), behaviors=["carefulBehavior"])


def test_policy_side_samples_legal_actions_with_the_given_rng():
    m = LaplaceModel.fit(hand_dataset(), velocity=True)
    B = 40000
    obs = Observation(CFG, HUMAN, me=np.full(B, c("a1")), other=np.full(B, c("a6")),
                      me_prev=np.full(B, NONE), other_prev=np.full(B, NONE),
                      t=np.zeros(B, int), active=np.ones(B, bool))
    m.reset(CFG, HUMAN, B, np.random.default_rng(0))
    np.testing.assert_allclose(m.action_probs(obs)[0], probs(m, "a6", "a1"))
    x1 = m.act(obs, np.random.default_rng(5))
    x2 = m.act(obs, np.random.default_rng(5))
    np.testing.assert_array_equal(x1, x2)
    freq = np.bincount(x1, minlength=4) / B
    np.testing.assert_allclose(freq, probs(m, "a6", "a1"), atol=0.01)
    with pytest.raises(ModelError, match="human side"):
        m.reset(CFG, 0, B, np.random.default_rng(0))
    with pytest.raises(ModelError, match="n=7"):
        m.reset(GridConfig(n=7), HUMAN, B, np.random.default_rng(0))


def test_log_likelihood_by_hand():
    ds = hand_dataset()
    m = LaplaceModel.fit(ds, velocity=False)
    ll = m.log_likelihood(ds)
    expect = [3 / 6, 2 / 6,            # A: stay at (a6 a1), right at (a5 a1)
              3 / 6, 2 / 6, 2 / 6,     # B: stay (a6 a1), stay (a5 a1), down (a5 a1)
              2 / 6, 2 / 4, 2 / 3]     # C: right (a6 a1), down (a6 a2), up (a6 b2)
    assert ll.moves == 8 and ll.games == 3
    assert ll.total == pytest.approx(float(np.sum(np.log(expect))))
    assert ll.mean == pytest.approx(ll.total / 8)
    # argmax: (a6 a1) -> stay [hit, hit, miss], (a5 a1) all tied -> right [hit, miss, miss],
    # (a6 a2): counts down 1 -> down [hit], (a6 b2) -> up [hit]
    assert ll.accuracy == pytest.approx(5 / 8)


def test_save_load_round_trip(tmp_path):
    for vel in (True, False):
        m = LaplaceModel.fit(hand_dataset(), velocity=vel, behaviors=["aggressiveBehavior", "randomBehavior"])
        p = m.save(tmp_path / f"m{vel}.json")
        d = json.loads(p.read_text())
        assert d["velocity"] is vel and d["n"] == 6 and d["bays"] is None
        key = "a6 a1,a-9 a-9" if vel else "a6 a1"
        assert d["counts"][key] == {"stay": 2, "right": 1}
        m2 = LaplaceModel.load(p)
        idx = np.arange(n_states(CFG, vel))
        cells = decode_index(CFG, idx, velocity=vel)
        if not vel:
            cells = (*cells, None, None)
        np.testing.assert_array_equal(m.action_probs(*cells), m2.action_probs(*cells))
        assert m2.behaviors == m.behaviors and m2.games == m.games


@pytest.mark.parametrize("content, match", [
    ("not json", "not JSON"),
    ('{"n": 6}', "not a narrow-road Laplace model"),
    ('{"format": "narrow-road/laplace-model", "n": 6, "bays": null, "velocity": true}', "missing field"),
    ('{"format": "narrow-road/laplace-model", "n": 6, "bays": null, "velocity": true, '
     '"counts": {"a6 z1,a-9 a-9": {"right": 1}}}', "a6 z1"),
    ('{"format": "narrow-road/laplace-model", "n": 6, "bays": null, "velocity": true, '
     '"counts": {"a6 b1,a-9 a-9": {"right": 1}}}', "illegal"),
    ('{"format": "narrow-road/laplace-model", "n": 6, "bays": null, "velocity": true, '
     '"counts": {"a6 a1,a-9 a-9": {"right": -1}}}', "non-negative"),
    ('{"format": "narrow-road/laplace-model", "n": 6, "bays": null, "velocity": false, '
     '"counts": {"a6 a1,a-9 a-9": {"right": 1}}}', "wrong number"),
    ('{"format": "narrow-road/laplace-model", "n": 2, "bays": null, "velocity": false, "counts": {}}', "n must"),
])
def test_bad_model_files(tmp_path, content, match):
    p = tmp_path / "bad.json"
    p.write_text(content)
    with pytest.raises(ModelError, match=match):
        LaplaceModel.load(p)
    with pytest.raises(ModelError, match="does not exist"):
        LaplaceModel.load(tmp_path / "nope.json")


@settings(max_examples=30, deadline=None)
@given(st.integers(2, 60), st.integers(2, 8), st.integers(0, 10**6))
def test_fold_assignment_partitions_games(n, k, seed):
    if n < k:
        with pytest.raises(ModelError):
            fold_assignment(n, k, np.random.default_rng(seed))
        return
    f = fold_assignment(n, k, np.random.default_rng(seed))
    sizes = np.bincount(f, minlength=k)
    assert sizes.sum() == n and sizes.max() - sizes.min() <= 1 and set(f.tolist()) == set(range(k))


def test_cross_validation_is_by_game():
    # every game visits its own unique state (the agent waits at a distinct column), so a held-out
    # game's move is scored uniformly iff none of its moves was in the training folds
    games = []
    for i, col in enumerate(["a2", "a3", "a4", "a5", "b2", "b3"]):
        games.append(game(f"g{i}", [col, col], ["a1", "a1"], [STAY, STAY], agent_actions=[STAY, STAY]))
    ds = Dataset(games)
    cv = cross_validate(ds, k=3, rng=np.random.default_rng(1), velocity=True)
    # move 0 of every game is in the shared start-like state (col, a1, a-9, a-9) - unique per game;
    # move 1 in (col, a1, col, a1) - also unique: all held-out moves are uniform over 3 actions
    assert cv.moves == 12
    assert cv.mean_log_likelihood == pytest.approx(np.log(1 / 3))
    # whereas scoring the training data itself sees every state
    m = LaplaceModel.fit(ds, velocity=True)
    assert m.log_likelihood(ds).mean == pytest.approx(np.log(2 / 4))
    with pytest.raises(ModelError, match="k >= 2"):
        cross_validate(ds, k=1)


def test_model_spec(tmp_path):
    from narrow_road.registry import make_humans
    p = LaplaceModel.fit(hand_dataset()).save(tmp_path / "m.json")
    h = make_humans(f"model:{p}", CFG)
    assert isinstance(h, LaplaceModel) and h.velocity
    with pytest.raises(ModelError, match="n=7"):
        make_humans(f"model:{p}", GridConfig(n=7))


def test_study_export_fit_and_cross_validation(study_export):
    from narrow_road.data.io import read_games
    ds = read_games(study_export)
    scored = [g for g in ds.games if g.scored]
    for vel in (True, False):
        m = LaplaceModel.fit(ds, velocity=vel)
        assert m.games == len(scored) and m.moves == sum(g.steps for g in scored)
        cv = cross_validate(ds, k=5, rng=np.random.default_rng(0), velocity=vel)
        assert cv.moves == m.moves
        # held out is worse than in-sample, better than uniform guessing
        assert np.log(1 / 3) < cv.mean_log_likelihood < m.log_likelihood(ds).mean
        assert 0.5 < cv.accuracy < 1.0
