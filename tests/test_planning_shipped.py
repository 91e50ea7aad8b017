"""The planning agents solved ahead of time (narrow_road/planning/planned_agents.npz): current, identical to
solving now, and used only for the export and code they were computed from."""
from __future__ import annotations

import numpy as np
import pytest

from narrow_road.grid.rules import AGENT, GridConfig, initial_state
from narrow_road.planning import agents as planned
from narrow_road.planning import shipped
from narrow_road.policy import observe
from narrow_road.registry import make_agent


@pytest.fixture
def at_export(study_export, monkeypatch):
    monkeypatch.setenv("NARROW_ROAD_STUDY_EXPORT", str(study_export))
    planned.clear_cache()
    yield study_export
    planned.clear_cache()


def test_shipped_file_is_current_and_equals_solving_now(at_export):
    """Every entry is bit for bit what the normal build and solve give now (regenerate:
    python scripts/ship_planned.py)."""
    with np.load(shipped.PATH, allow_pickle=False) as z:
        d = {k: z[k] for k in z.files}
    assert str(d["export_sha256"]) == shipped.file_sha256(at_export), \
        "planned_agents.npz was solved from another export: run python scripts/ship_planned.py"
    assert str(d["code"]) == shipped.code_fingerprint(), \
        "the code behind planned_agents.npz changed: run python scripts/ship_planned.py"
    now = shipped.contents(planned.solve_defaults(), at_export)
    assert sorted(now) == sorted(d)
    for k, v in now.items():
        assert v.dtype == d[k].dtype and v.shape == d[k].shape, k
        assert np.array_equal(v, d[k]), k


def test_planned_agents_play_the_shipped_solution_identically(at_export):
    cfg = GridConfig()
    fast = {n: make_agent(n, cfg) for n in planned.PLANNED}
    assert all("mdp" not in p.__dict__ for p in fast.values())        # nothing was built or solved
    planned.clear_cache()
    for n, p in fast.items():
        slow = planned.planned_agent(cfg, velocity=planned.PLANNED[n][0], beta=planned.PLANNED[n][1], name=n,
                                     use_shipped=False)
        assert p.name == n and p.beta == slow.beta and p.start_value == slow.start_value
        assert np.array_equal(p.Q, slow.Q) and np.array_equal(p.keys, slow.keys)
        rng = np.random.default_rng(1)
        obs = observe(cfg, initial_state(cfg, 4), AGENT)
        assert np.array_equal(p.act(obs, rng), slow.act(obs, rng))
        assert np.array_equal(p._pair_q, slow._pair_q)
        # the MDP and solution are rebuilt on first use: the same as solving now
        assert p.mdp.n_states == slow.mdp.n_states and np.array_equal(p.solution.Q, slow.solution.Q)


def test_another_export_or_options_solve_as_before(at_export, tmp_path, monkeypatch):
    other = tmp_path / "export.json"
    other.write_bytes(at_export.read_bytes() + b"\n")      # the same games, other bytes: not what was shipped
    monkeypatch.setenv("NARROW_ROAD_STUDY_EXPORT", str(other))
    planned.clear_cache()
    assert "mdp" in make_agent("sarl", GridConfig()).__dict__
    monkeypatch.setenv("NARROW_ROAD_STUDY_EXPORT", str(at_export))
    planned.clear_cache()
    assert "mdp" not in make_agent("sarl", GridConfig()).__dict__
    assert "mdp" in make_agent("sarl", GridConfig(max_steps=30)).__dict__
    planned.clear_cache()
    assert "mdp" in make_agent("vel-vi", GridConfig(), beta=0.7).__dict__
    # the default model is now in memory: that is what any default agent is solved against from here on
    assert "mdp" in make_agent("social-vi", GridConfig()).__dict__
    planned.clear_cache()
    assert "mdp" in make_agent("sarl", GridConfig(), gamma=0.9).__dict__


def test_a_damaged_or_missing_file_solves_as_before(at_export, tmp_path, monkeypatch):
    real = shipped.PATH
    for content in (b"not a zip file", None):
        bad = tmp_path / "planned_agents.npz"
        if content is None:
            bad.unlink()
        else:
            bad.write_bytes(content)
        monkeypatch.setattr(shipped, "PATH", bad)
        planned.clear_cache()
        assert "mdp" in make_agent("sarl", GridConfig()).__dict__
    monkeypatch.setattr(shipped, "PATH", real)
    planned.clear_cache()
    assert "mdp" not in make_agent("sarl", GridConfig()).__dict__
    # the shipped file is read member by member: one agent reads its own arrays, not all of them
    d = shipped._load()
    assert "sarl.Q" in d and len(d._read) < len(d._z.files)
