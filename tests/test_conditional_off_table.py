"""A conditional human model's table path with some games off its table (finished games' collision cells,
unreachable states): those games' moves from the features (running games) or any legal distribution
(finished games, whose moves are never played); the others still from the table."""
from __future__ import annotations

import numpy as np

from narrow_road.grid.rules import HUMAN, GridConfig
from narrow_road.grid.states import state_index
from narrow_road.humans.conditional import masked_softmax, observation_features
from narrow_road.policy import Observation


def test_off_table_games_get_the_features_probabilities_and_finished_ones_a_legal_distribution():
    from narrow_road.registry import make_humans
    cfg = GridConfig()
    m = make_humans("study", cfg).members[0]
    rng = np.random.default_rng(0)
    B = 400
    m.reset(cfg, HUMAN, B, rng)
    ex = cfg.exists
    a, h = rng.integers(0, 12, B), rng.integers(0, 12, B)
    a, h = np.where(ex[a], a, 0), np.where(ex[h], h, 1)
    ap, hp = np.clip(a + rng.integers(-1, 2, B), -1, 11), np.clip(h + rng.integers(-1, 2, B), -1, 11)
    ap = np.where(ap >= 0, np.where(ex[np.maximum(ap, 0)], ap, 0), -1)
    hp = np.where(hp >= 0, np.where(ex[np.maximum(hp, 0)], hp, 1), -1)
    active = rng.random(B) < 0.7
    obs = Observation(cfg, HUMAN, h, a, hp, ap, rng.integers(0, 20, B), active)
    pos, _ = m._tables(cfg)
    off = pos[state_index(cfg, a, h, ap, hp, velocity=True)] < 0
    assert 20 < off.sum() < B                       # a mix of games on and off the table
    got = m.action_probs(obs)
    want = masked_softmax(np.einsum("bf,bfa->ba", observation_features(obs, None), m.theta[m.type]), obs.legal)
    run = active | ~off
    assert np.allclose(got[run], want[run], rtol=0, atol=1e-12)
    idle = ~active & off
    assert idle.any()
    assert np.allclose(got[idle].sum(axis=1), 1.0) and (got[idle][~obs.legal[idle]] == 0).all()
