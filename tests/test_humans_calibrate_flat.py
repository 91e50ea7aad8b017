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


@pytest.mark.parametrize("type_name", list(TYPES))
def test_table_scoring_equals_the_per_move_way(traj, type_name, monkeypatch):
    """The distinct-(parameters, state) scoring of _game_loglik_tab gives exactly the per-move numbers:
    one parameter set, a few (as fit_type's finite differences), one per game."""
    rng = np.random.default_rng(abs(hash(type_name + "tab")) % 2**31)
    base = C.trajectories(collect(GridConfig(), humans="mixed", episodes_per_agent=30, seed=5))
    C._flat_rows(base)                      # the tiled copy takes the cached rows
    tiled = base.tile(3)
    for how in ("one", "blocks", "per-game"):
        params = {}
        for p in TYPES[type_name].params():
            v = {"one": lambda: rng.uniform(p.lo, p.hi),
                 "blocks": lambda: np.repeat(rng.uniform(p.lo, p.hi, 3), base.games),
                 "per-game": lambda: rng.uniform(p.lo, p.hi, tiled.games)}[how]()
            params[p.name] = np.round(v) if p.integer else v
        fast = C.game_loglik(type_name, params, tiled)
        with monkeypatch.context() as m:
            m.setattr(C, "_tabulated", False)
            rows = C.game_loglik(type_name, params, tiled)
        np.testing.assert_array_equal(fast, rows)
        np.testing.assert_array_equal(C._flat_rows(tiled)[0], np.nonzero(tiled.mask)[0])
