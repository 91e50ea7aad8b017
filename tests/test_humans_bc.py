"""Behaviour cloning: beats uniform on held-out games, round trips, plays as a human, clear errors."""
from __future__ import annotations

import numpy as np
import pytest

from narrow_road.data.records import Dataset, GameRecord
from narrow_road.grid import rules
from narrow_road.grid.rules import ADVANCE, AGENT, HUMAN, STAY, GridConfig
from narrow_road.policy import Observation, Policy, observe, sample_legal
from narrow_road.registry import SpecError, make_humans
from narrow_road.humans.bc import (BCError, BCPlayer, cross_validate_bc, features, fit_bc, load_bc,
                               policy_game_loglik)


class Hesitant(Policy):
    """Advances with prob. 0.8 when the other is 3+ columns away, else mostly waits (stays / pulls over)."""

    batch_independent = True

    def action_probs(self, obs):
        far = np.abs(obs.gap()) >= 3
        p = np.where(far[:, None], [0.8, 0.1, 0.05, 0.05], [0.1, 0.5, 0.3, 0.1])
        p = np.where(obs.legal, p, 0)
        return p / p.sum(axis=1, keepdims=True)

    def act(self, obs, rng):
        return sample_legal(obs.legal, self.action_probs(obs), rng)


def simulate(cfg, n_games, seed) -> Dataset:
    rng = np.random.default_rng(seed)
    agent, human = Hesitant(), Hesitant()
    s = rules.initial_state(cfg, n_games)
    A, H, AA, HA, R = [], [], [], [], []
    while not s.done.all():
        aa = agent.act(observe(cfg, s, AGENT), rng)
        ha = human.act(observe(cfg, s, HUMAN), rng)
        R.append(~s.done), A.append(s.agent), H.append(s.human), AA.append(aa), HA.append(ha)
        s = rules.advance(cfg, s, aa, ha)
    A, H, AA, HA, R = map(np.array, (A, H, AA, HA, R))
    games = []
    for i in range(n_games):
        k = int(R[:, i].sum())
        games.append(GameRecord(f"g{i}", "sim", A[:k, i], H[:k, i], AA[:k, i], HA[:k, i],
                                float(s.agent_score[i]), float(s.human_score[i]), "arrived", cfg.n, cfg.bays))
    return Dataset(games)


def test_features_are_side_relative():
    """The start position looks the same from both sides; the gap and progress features say so."""
    cfg = GridConfig()
    s = rules.initial_state(cfg, 1)
    fa, fh = features(observe(cfg, s, AGENT)), features(observe(cfg, s, HUMAN))
    assert np.array_equal(fa, fh)
    n = cfg.n
    assert fh[0, 0] == 1 and fh[0, n + 1] == 1      # both at progress 0
    assert fh[0, 2 * (n + 1) + (n - 1) + 5] == 1   # gap 5
    assert fh[0, -1] == 1                           # bias


@pytest.mark.parametrize("kind", ["logistic", "mlp"])
def test_bc_recovers_a_known_player_better_than_uniform(kind):
    cfg = GridConfig(n=6)
    train, test = simulate(cfg, 300, 1), simulate(cfg, 100, 2)
    player = fit_bc(train, cfg, kind=kind, epochs=200)
    from narrow_road.humans.players import UniformRandomHuman
    bc = policy_game_loglik(player, test.games, cfg).sum()
    uni = policy_game_loglik(UniformRandomHuman(), test.games, cfg).sum()
    true = policy_game_loglik(Hesitant(), test.games, cfg).sum()
    moves = sum(g.steps for g in test.games)
    assert bc > uni + 0.1 * moves           # clearly better than uniform per move
    assert bc > true - 0.05 * moves         # and close to the player that generated the data


def test_bc_beats_uniform_on_held_out_study_games(study_export):
    from narrow_road.data.study import read_export
    ds = read_export(study_export).dataset
    ll = cross_validate_bc(ds, k=3, seed=0, kind="logistic")
    moves = sum(g.steps for g in ds.games if g.scored and g.steps > 0)
    assert ll["bc-logistic"].sum() / moves > ll["uniform"].sum() / moves + 0.2
    if "laplace-vel" in ll:  # same folds: within reach of the paper's model
        assert ll["bc-logistic"].sum() > ll["laplace-vel"].sum() - 0.05 * moves


def test_save_load_round_trip_and_play_as_human(tmp_path):
    cfg = GridConfig()
    player = fit_bc(simulate(cfg, 80, 3), cfg, kind="mlp", epochs=50)
    path = player.save(tmp_path / "bc.json")
    back = load_bc(path)
    s = rules.initial_state(cfg, 1)
    obs = observe(cfg, s, HUMAN)
    assert np.allclose(player.action_probs(obs), back.action_probs(obs))
    humans = make_humans(f"bc:{path}", cfg)
    assert isinstance(humans, BCPlayer)
    from narrow_road.rl.grid_env import GridRoadEnv
    env = GridRoadEnv(humans=f"bc:{path}")
    env.reset(seed=0)
    done = False
    while not done:
        _, _, term, trunc, _ = env.step(STAY)
        done = term or trunc
    assert env.human != cfg.start[1]  # the cloned human drove


def test_bc_errors_name_the_valid_forms(tmp_path):
    with pytest.raises(SpecError, match="bc:PATH"):
        make_humans(f"bc:{tmp_path / 'missing.json'}")
    (tmp_path / "x.json").write_text('{"format": "other"}')
    with pytest.raises(BCError, match="narrow-road/bc-player"):
        load_bc(tmp_path / "x.json")
    with pytest.raises(BCError, match="logistic, mlp"):
        fit_bc(Dataset([]), GridConfig(), kind="forest")
    cfg = GridConfig()
    player = fit_bc(simulate(cfg, 20, 4), cfg)
    with pytest.raises(BCError, match="n=6"):
        player.reset(GridConfig(n=7), HUMAN, 1, np.random.default_rng(0))


def test_bc_player_plays_another_bay_layout_of_the_same_road_and_is_lifted_into_the_scenario(tmp_path):
    from narrow_road.scenario.drivers import DriverError, make_driver
    cfg = GridConfig()
    path = fit_bc(simulate(cfg, 40, 5), cfg).save(tmp_path / "bc.json")
    one_bay = GridConfig(n=6, bays=(4,))
    p = load_bc(path, one_bay)
    assert p.meta["extrapolated_bays"] == {"fitted": None, "played": (4,)}
    rng = np.random.default_rng(0)
    p.reset(one_bay, HUMAN, 64, rng)
    s = rules.initial_state(one_bay, 64)
    for _ in range(12):                          # random-ish play: every chosen move is legal on the one-bay road
        obs = observe(one_bay, s, HUMAN)
        probs = p.action_probs(obs)
        legal = one_bay.legal[HUMAN, s.human]
        assert np.all(probs[~legal] == 0)
        s = rules.advance(one_bay, s, rng.integers(0, 2, 64), p.act(obs, rng))
    with pytest.raises(BCError, match="n=6"):
        load_bc(path, GridConfig(n=5))
    assert make_driver(f"grid:bc:{path}", None, one_bay) is not None
    with pytest.raises(DriverError, match="cannot read BC player"):
        make_driver(f"grid:bc:{tmp_path / 'missing.json'}", None, one_bay)
