"""Calibration's all-at-once scoring of a player type's moves gives exactly the step-by-step numbers."""
from __future__ import annotations

import numpy as np
import pytest

import narrow_road.humans.calibrate as C
from narrow_road.experiments.collect import collect
from narrow_road.grid.rules import GridConfig
from narrow_road.humans.players import TYPES, make_player


@pytest.fixture(scope="module")
def traj():
    return C.trajectories(collect(GridConfig(), humans="mixed", episodes_per_agent=30, seed=5))


@pytest.mark.parametrize("type_name", list(TYPES))
def test_flat_scoring_equals_the_step_by_step_loop(traj, type_name, monkeypatch):
    assert C._stateless(make_player(type_name))          # every shipped type takes the flat path
    rng = np.random.default_rng(abs(hash(type_name)) % 2**31)
    tiled = traj.tile(2)
    for per_game in (False, True):
        params = {}
        for p in TYPES[type_name].params():
            v = rng.uniform(p.lo, p.hi, tiled.games) if per_game else rng.uniform(p.lo, p.hi)
            params[p.name] = np.round(v) if p.integer else v
        flat = C.game_loglik(type_name, params, tiled)
        with monkeypatch.context() as m:
            m.setattr(C, "_stateless", lambda player: False)
            loop = C.game_loglik(type_name, params, tiled)
        np.testing.assert_array_equal(flat, loop)
        assert np.isfinite(flat).all() and (flat < 0).all()
