"""The shipped `study` model's move tables (narrow_road/humans/study_tables.npy): current, equal to building
them now, used only for the coefficients, board, states and code they were computed from."""
from __future__ import annotations

import json

import numpy as np
import pytest

from narrow_road.experiments.engine import run_episodes
from narrow_road.grid.rules import GridConfig
from narrow_road.humans import type_tables
from narrow_road.humans.conditional import ConditionalHumans
from narrow_road.humans.study_model import load_study
from narrow_road.registry import make_agent

CFG = GridConfig()
REGENERATE = "run python scripts/ship_study_tables.py"


@pytest.fixture(autouse=True)
def fresh():
    type_tables.clear_cache()
    yield
    type_tables.clear_cache()


def _member():
    study = load_study(CFG)
    found = [m for m in study.members if isinstance(m, ConditionalHumans) and not m.uses_history]
    assert len(found) == 1, "the shipped table holds the study's one conditional member without history"
    return found[0]


def test_shipped_table_is_current_and_equals_building_it_now():
    theta = _member().theta
    meta = json.loads(type_tables.META_PATH.read_text())
    now = type_tables.meta_for(CFG, theta)
    assert meta["theta_sha256"] == now["theta_sha256"], f"study.json was refitted: {REGENERATE}"
    assert meta["code"] == now["code"], f"the code behind study_tables.npy changed: {REGENERATE}"
    assert meta == now, REGENERATE
    pos, P = type_tables.shipped(CFG, theta)
    pos_b, P_b = type_tables.build(CFG, theta)
    assert np.array_equal(pos, pos_b)
    assert P.shape == P_b.shape and P.dtype == P_b.dtype
    # bit for bit on the machine that wrote it; another CPU's einsum may round the last bit otherwise
    np.testing.assert_allclose(P, P_b, rtol=0, atol=1e-12, err_msg=REGENERATE)
    assert not P.flags.writeable


def test_the_model_plays_the_same_games_with_and_without_the_shipped_table(monkeypatch):
    assert type_tables.shipped(CFG, _member().theta) is not None
    agent = make_agent("careful", CFG)
    fast = run_episodes(CFG, agent, load_study(CFG), 300, 3, record=False)
    monkeypatch.setattr(type_tables, "shipped", lambda cfg, theta: None)
    built = []
    monkeypatch.setattr(type_tables, "build", lambda cfg, theta, _b=type_tables.build: built.append(1) or _b(cfg, theta))
    slow_model = load_study(CFG)
    slow_model.__dict__.pop("_cum_cache", None)
    slow_model.__dict__.pop("_chain_cache", None)
    for m in slow_model.members:
        m.__dict__.pop("_tab_cache", None)
    slow = run_episodes(CFG, agent, slow_model, 300, 3, record=False)
    assert built, "the slow side did not build its table"
    assert fast.summary.to_dict() == slow.summary.to_dict()
    for f in ("agent_score", "human_score", "steps", "outcome"):
        assert np.array_equal(getattr(fast.episodes, f), getattr(slow.episodes, f)), f


def test_other_coefficients_boards_or_code_build_the_table(monkeypatch):
    theta = _member().theta
    other = theta.copy()
    other[0, 0, 0] += 1e-9
    assert type_tables.shipped(CFG, other) is None
    assert type_tables.shipped(GridConfig(n=7), theta) is None
    assert type_tables.shipped(GridConfig(bays=(2, 4)), theta) is None
    monkeypatch.setattr(type_tables, "code_fingerprint", lambda: "edited")
    type_tables.clear_cache()
    assert type_tables.shipped(CFG, theta) is None
    pos, P = type_tables.tables(CFG, theta)          # built: the same numbers
    monkeypatch.undo()
    type_tables.clear_cache()
    np.testing.assert_array_equal(P, type_tables.shipped(CFG, theta)[1])


def test_a_missing_or_foreign_file_builds_the_table(tmp_path, monkeypatch):
    theta, shipped_path = _member().theta, type_tables.PATH
    monkeypatch.setattr(type_tables, "PATH", tmp_path / "none.npy")
    assert type_tables.shipped(CFG, theta) is None
    type_tables.clear_cache()
    bad = tmp_path / "t.json"
    bad.write_text(json.dumps({"format": "something else"}))
    monkeypatch.setattr(type_tables, "PATH", shipped_path)
    monkeypatch.setattr(type_tables, "META_PATH", bad)
    assert type_tables.shipped(CFG, theta) is None


def test_a_state_with_no_legal_move_has_no_nan_and_plays_action_0():
    """A state off the board's cells (the continuous road lifts the human to one) has no legal move: the
    softmax row is all 0 (no NaN, no numpy warning), and sampling plays action 0 there - the move it always
    got - while drawing one uniform per row as every other row does."""
    import warnings

    from narrow_road.humans.type_tables import masked_softmax
    from narrow_road.policy import sample_legal
    logits = np.array([[0.3, -1.0, 2.0, 0.5], [1.0, 2.0, 3.0, 4.0], [5.0, 0.0, 0.0, 0.0]])
    legal = np.array([[True, True, False, True], [False, False, False, False], [True, False, False, False]])
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        p = masked_softmax(logits, legal)
        z = np.exp(logits[0, [0, 1, 3]])
        assert p[0, [0, 1, 3]] == pytest.approx(z / z.sum()) and p[0, 2] == 0
        assert p[1].tolist() == [0.0] * 4 and p[2].tolist() == [1.0, 0.0, 0.0, 0.0]
        rng, twin = np.random.default_rng(4), np.random.default_rng(4)
        a = sample_legal(legal, p, rng)
        assert a[1] == 0 and a[2] == 0 and legal[0, a[0]]
        assert sample_legal(legal, None, np.random.default_rng(0))[1] == 0
    twin.random(3)
    assert rng.random() == twin.random()
