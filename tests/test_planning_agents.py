"""Planning agents (vi, vel-vi, social-vi, sarl, altruist): registry, options, caching, defaults."""
from __future__ import annotations

import numpy as np
import pytest

from narrow_road.data.records import Dataset
from narrow_road.grid.rules import AGENT, GridConfig, initial_state
from narrow_road.humans.laplace import LaplaceModel
from narrow_road.planning import agents as planned
from narrow_road.policy import observe
from narrow_road.registry import make_agent

SMALL = GridConfig(n=4)


@pytest.fixture()
def uniform4():
    return LaplaceModel.uniform(SMALL, velocity=True)


def test_names_map_to_their_parameters(uniform4):
    for name, beta in (("vel-vi", 1.0), ("social-vi", 0.5), ("altruist", 0.0)):
        p = make_agent(name, SMALL, model=uniform4)
        assert p.name == name and p.beta == beta and p.velocity
    vi = make_agent("vi", SMALL, model=LaplaceModel.uniform(SMALL, velocity=False))
    assert not vi.velocity and vi.beta == 1.0


def test_overrides_and_cache(uniform4):
    a = make_agent("sarl", SMALL, model=uniform4, beta=0.25)
    b = make_agent("sarl", SMALL, model=uniform4, beta=0.25)
    assert a.beta == 0.25
    assert a is not b and a.Q is b.Q                # solved once, each caller gets its own copy
    c = make_agent("sarl", SMALL, model=uniform4, beta=0.75)
    assert c.Q is not a.Q
    with pytest.raises(TypeError, match="beta="):
        make_agent("vel-vi", SMALL, betta=0.3)
    with pytest.raises(ValueError, match="beta"):
        make_agent("vel-vi", SMALL, model=uniform4, beta=1.5)


def test_model_from_a_file(tmp_path, uniform4):
    path = tmp_path / "m.json"
    uniform4.save(path)
    p = make_agent("vel-vi", SMALL, model=str(path))
    q = make_agent("vel-vi", SMALL, model=uniform4)
    np.testing.assert_allclose(p.Q, q.Q)
    with pytest.raises(FileNotFoundError, match="nope.json"):
        make_agent("vel-vi", SMALL, model=str(tmp_path / "nope.json"))


def test_planned_agent_plays_a_batch(uniform4):
    p = make_agent("vel-vi", SMALL, model=uniform4)
    rng = np.random.default_rng(0)
    p.reset(SMALL, AGENT, 3, rng)
    a = p.act(observe(SMALL, initial_state(SMALL, 3), AGENT), rng)
    assert a.shape == (3,) and SMALL.legal[AGENT, SMALL.start[0], a].all()


def test_default_model_without_data_falls_back(monkeypatch):
    """Off the study's grid there is no export to fit: the engine collects a dataset (or a uniform model)."""
    planned.clear_cache()
    monkeypatch.setattr(planned, "_COLLECT_EPISODES", 10)
    cfg = GridConfig(n=3)
    data = planned.default_dataset(cfg)
    if data is not None:
        assert "collected" in data[1] and len(data[0]) > 0
    m = planned.default_model(cfg)
    assert m.model_cfg == cfg
    p = make_agent("sarl", cfg)
    assert 0.0 <= p.beta <= 1.0
    planned.clear_cache()


def test_sarl_beta_comes_from_the_study_data(study_export, monkeypatch):
    from narrow_road.data.study import read_export
    from narrow_road.planning import beta_from_scores

    monkeypatch.setenv("NARROW_ROAD_STUDY_EXPORT", str(study_export))
    planned.clear_cache()
    ds = read_export(study_export).dataset.scored()
    want = beta_from_scores(*ds.scores())
    assert planned.data_beta(GridConfig()) == pytest.approx(want)
    assert abs(want - 0.13) > 0.05                  # the paper's 0.13 is not what the data gives
    planned.clear_cache()


def test_empty_dataset_model_is_uniform(monkeypatch):
    planned.clear_cache()
    cfg = GridConfig(n=5)
    monkeypatch.setitem(planned._DATA, (cfg.n, cfg.bays), (Dataset([]), "empty"))
    m = planned.default_model(cfg)
    p = m.action_probs(np.array([cfg.start[0]]), np.array([cfg.start[1]]), np.array([-1]), np.array([-1]))
    np.testing.assert_allclose(p, [[1 / 3, 1 / 3, 1 / 3, 0]])
    assert planned.data_beta(cfg) == 0.5
    planned.clear_cache()
