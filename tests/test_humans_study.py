"""The shipped humans SPEC `study`, ensembles of human models and the KL-regularised soft response."""
from __future__ import annotations

import json

import numpy as np
import pytest

from narrow_road.experiments.engine import run_episodes
from narrow_road.grid.rules import ADVANCE, DOWN, GridConfig
from narrow_road.humans.conditional import ConditionalHumans
from narrow_road.humans.ensemble import EnsembleError, HumansEnsemble, load_humans_file
from narrow_road.humans.features import FEATURES
from narrow_road.humans.outcomes import agent_probs_on
from narrow_road.humans.soft_response import SoftResponseHumans
from narrow_road.humans.study_model import STUDY_PATH, default_humans, load_study, manifest
from narrow_road.policy import observe
from narrow_road.registry import make_agent, make_humans

CFG = GridConfig()


def _cond(push: float, name="c"):
    th = np.zeros((1, len(FEATURES), 4))
    th[0, FEATURES.index("way1"), DOWN] = 2.0 - push
    th[0, FEATURES.index("bias"), ADVANCE] = 1.0 + push
    return ConditionalHumans(CFG, th, name=name)


def test_study_is_shipped_with_its_validation():
    m = make_humans("study", CFG)
    assert m.name == "study"
    man = manifest()
    v = man["validation"]
    assert man["export_sha256"] and man["recipe"] and man["fitted_by"].startswith("python scripts/")
    for part in ("leave_one_agent_out", "in_sample"):
        assert len(v[part]["rows"]) == 4
        assert {"chi_s", "chi_c", "mae_s", "mae_c", "cover"} <= set(v[part]["summary"])
    # it is JSON only and every component gives exact probabilities over the legal moves
    d = json.loads(STUDY_PATH.read_text())
    assert d["format"].startswith("narrow-road/")
    r = run_episodes(CFG, make_agent("careful", CFG), m, 50, 0, record=True)
    g = r.dataset.games[0]
    m.reset(CFG, 1, 1, np.random.default_rng(0))
    from narrow_road.grid.rules import initial_state
    p = m.action_probs(observe(CFG, initial_state(CFG, 1), 1))
    assert p.shape == (1, 4) and p.sum() == pytest.approx(1.0) and (p[0][~CFG.legal[1, 0]] == 0).all()
    assert g.steps > 0


def test_study_plays_the_scenario_boards():
    for cfg in (GridConfig(n=6, bays=(4,)), GridConfig(n=10, bays=(3, 6, 9))):
        m, name = default_humans(cfg)
        assert name == "study"
        e = run_episodes(cfg, make_agent("careful", cfg), m, 100, 0, record=False).episodes
        assert len(e) == 100
    # on the 10-column road the BC member (column one-hots) sits out and the conditional members play
    m = load_study(GridConfig(n=10, bays=(3, 6, 9)))
    if isinstance(m, HumansEnsemble):
        m.reset(GridConfig(n=10, bays=(3, 6, 9)), 1, 20, np.random.default_rng(0))
        assert all(m.members[i].name != "bc" for i in np.unique(m.member))


def test_ensemble_draws_members_per_game_and_round_trips(tmp_path):
    ens = HumansEnsemble([_cond(-1.5, "yielder"), _cond(2.0, "pusher")], [0.25, 0.75], name="two")
    r = run_episodes(CFG, make_agent("aggressive", CFG), ens, 4000, 1, record=True)
    share = np.mean([g.extra["participant"] == "pusher" for g in r.dataset.games])
    assert abs(share - 0.75) < 0.03
    # the ensemble's outcomes are the weighted means of its members'
    e = r.episodes
    y = run_episodes(CFG, make_agent("aggressive", CFG), _cond(-1.5), 4000, 2, record=False).episodes
    p = run_episodes(CFG, make_agent("aggressive", CFG), _cond(2.0), 4000, 3, record=False).episodes
    mix = 0.25 * (y.outcome == 2).mean() + 0.75 * (p.outcome == 2).mean()
    assert abs((e.outcome == 2).mean() - mix) < 0.04
    path = ens.save(tmp_path / "ens.json")
    back = load_humans_file(path)
    assert back.to_json() == ens.to_json()
    a = run_episodes(CFG, make_agent("careful", CFG), back, 300, 5, record=False).episodes
    b = run_episodes(CFG, make_agent("careful", CFG), ens, 300, 5, record=False).episodes
    assert np.array_equal(a.agent_score, b.agent_score)
    assert make_humans(f"model:{path}", CFG).to_json() == ens.to_json()


def test_ensemble_bad_files(tmp_path):
    d = HumansEnsemble([_cond(0.0)]).to_json()
    d["members"][0]["model"]["format"] = "narrow-road/pickle"
    (tmp_path / "e.json").write_text(json.dumps(d))
    with pytest.raises(EnsembleError, match="member 0: unknown human model format 'narrow-road/pickle'"):
        load_humans_file(tmp_path / "e.json")
    (tmp_path / "l.json").write_text(json.dumps({"format": "narrow-road/laplace-model"}))
    with pytest.raises(EnsembleError, match="unknown human model format"):
        load_humans_file(tmp_path / "l.json")
    with pytest.raises(EnsembleError, match="weights"):
        HumansEnsemble([_cond(0.0)], [-1.0])


def test_soft_response_between_anchor_and_best_response():
    anchor = _cond(1.0)
    agent = make_agent("fresh-random", CFG)
    P = agent_probs_on(CFG, agent)
    near = SoftResponseHumans(CFG, anchor, 1e6, P)
    from narrow_road.humans.soft_response import anchor_table
    assert np.abs(near.table - anchor_table(CFG, anchor)).max() < 1e-3
    scores = []
    for m in (anchor, SoftResponseHumans(CFG, anchor, 5.0, P), SoftResponseHumans(CFG, anchor, 0.5, P)):
        scores.append(run_episodes(CFG, make_agent("fresh-random", CFG), m, 4000, 7, record=False).episodes.human_score.mean())
    assert scores[0] < scores[1] < scores[2]
    back = SoftResponseHumans.from_json(json.loads(json.dumps(near.to_json())))
    assert np.allclose(back.table, near.table)


def test_table_paths_give_the_computed_probabilities():
    from narrow_road.humans.conditional import masked_softmax
    from narrow_road.humans.features import observation_features
    from narrow_road.humans.outcomes import universe
    from narrow_road.policy import Observation
    m = load_study(CFG)
    ua, uh, uap, uhp, _, _ = universe(CFG)
    rng = np.random.default_rng(0)
    i = rng.integers(len(ua), size=400)
    t = rng.integers(0, 45, size=400)
    obs = Observation(CFG, 1, uh[i], ua[i], uhp[i], uap[i], t, np.ones(400, bool))
    members = m.members if isinstance(m, HumansEnsemble) else [m]
    for mem in members:
        if isinstance(mem, ConditionalHumans):
            mem.reset(CFG, 1, 400, rng)
            direct = masked_softmax(np.einsum("bf,bfa->ba", observation_features(obs), mem.theta[mem.type]), obs.legal)
            assert np.allclose(mem.action_probs(obs), direct)
    if isinstance(m, HumansEnsemble):
        m.reset(CFG, 1, 400, rng)
        for k, mem in enumerate(m.members):
            rows = m.member == k
            assert np.allclose(m.action_probs(obs)[rows], mem.action_probs(obs)[rows])


def test_ensemble_batch_of_one_fast_path_makes_the_same_moves_as_act():
    """HumansEnsemble.act_index (GridRoad-v0's batch-1 path) draws the same move as act on that
    observation: for `study` and for an ensemble of a BC player and a three-type conditional model."""
    from pathlib import Path

    from narrow_road.grid.rules import HUMAN
    from narrow_road.grid.states import decode_index
    from narrow_road.humans.bc import load_bc
    from narrow_road.humans.outcomes import universe
    from narrow_road.policy import Observation
    study = load_study(CFG)
    cond = next(x for x in (study.members if isinstance(study, HumansEnsemble) else [study])
                if isinstance(x, ConditionalHumans))
    bc = load_bc(Path(__file__).resolve().parents[1] / "policies" / "bc-study.json", CFG)
    idx = universe(CFG)[4]
    pick = np.random.default_rng(1)
    for m in (study, HumansEnsemble([bc, cond], [0.5, 0.5])):
        members = set()
        for game in range(40):
            m.reset(CFG, HUMAN, 1, np.random.default_rng(game))
            members.add(int(m.member[0]))
            r1, r2 = np.random.default_rng(100 + game), np.random.default_rng(100 + game)
            for t in (0, 1, 2, 5, 9, 30, 49):
                j = int(idx[pick.integers(len(idx))])
                a, h, ap, hp = (np.array([int(x)]) for x in decode_index(CFG, j, velocity=True))
                obs = Observation(CFG, HUMAN, h, a, hp, ap, np.array([t]), np.ones(1, bool))
                assert m.act_index(j, t, r1) == int(m.act(obs, r2)[0])
        assert members == set(range(len(m.members)))


def test_study_is_the_default_humans_of_gridroad_and_evaluate():
    import gymnasium as gym
    from typer.testing import CliRunner

    from narrow_road.cli import app
    env = gym.make("narrow_road/GridRoad-v0")
    _, info = env.reset(seed=0)
    assert env.unwrapped.humans_spec == "study" and info["humans"] == "study"
    assert env.unwrapped._act_index is not None            # the batch-1 fast path is taken
    r = CliRunner().invoke(app, ["evaluate", "--agent", "careful", "--episodes", "30", "--json"])
    assert r.exit_code == 0, r.output
    assert json.loads(r.stdout)["humans"] == "study"
