"""The agent as played (narrow_road.agents.played): agreement with a table, change points, the fresh
uniform test, and the played agent's exact action probabilities - on constructed logs and the export."""
from __future__ import annotations

import json

import numpy as np
import pytest
from typer.testing import CliRunner

from narrow_road.agents.played import (
    PlayedError, agent_moves, behavior_agreement, played_policy, table_lut,
)
from narrow_road.agents.table import TablePolicy, reachable_velocity_states, table_from_policy
from narrow_road.data.records import Dataset, GameRecord
from narrow_road.experiments.engine import run_episodes
from narrow_road.grid.rules import ADVANCE as LEFT, AGENT, DOWN, NONE, STAY, GridConfig, parse_cell
from narrow_road.policy import Observation
from narrow_road.registry import make_agent, make_humans

CFG = GridConfig()


def games(agent, n, seed, behavior="X", humans="mixed"):
    res = run_episodes(CFG, make_agent(agent, CFG) if isinstance(agent, str) else agent,
                       make_humans(humans, CFG), n, seed, record=True)
    for k, g in enumerate(res.dataset.games):
        g.behavior, g.game_id = behavior, f"{behavior}-{seed}-{k:04d}"
    return res.dataset.games


def agent_obs(a, h, ap, hp):
    a, h, ap, hp = (np.asarray(x, np.int64) for x in (a, h, ap, hp))
    return Observation(CFG, AGENT, a, h, ap, hp, np.zeros(len(a), np.int64), np.ones(len(a), bool))


def test_table_following_agent_agrees_and_plays_its_table_everywhere():
    table = table_from_policy(make_agent("careful", CFG), CFG)
    ds = Dataset(games("careful", 60, 1))
    a = behavior_agreement(ds, "X", table, CFG, reps=300)
    assert a.verdict == "table" and a.agree == a.moves > 0 and a.disagreeing_games == []
    assert a.table_weight == 1.0 and not a.change.significant
    pol = played_policy(ds, "X", table, CFG, info=a)
    st = reachable_velocity_states(CFG)           # every state the agent chooses in, observed or not
    p = pol.action_probs(agent_obs(*st))
    want = TablePolicy(CFG, table).action_probs(agent_obs(*st))
    np.testing.assert_array_equal(p, want)
    assert pol.observed_states < len(st[0])       # some states come from the table, not the logs


def test_per_move_random_agent_is_not_its_table_and_passes_the_uniform_test():
    study_like = table_from_policy(make_agent("random", CFG), CFG)   # one fixed random table
    ds = Dataset(games("fresh-random", 150, 2))
    a = behavior_agreement(ds, "X", study_like, CFG, seed=3, reps=500)
    assert a.verdict == "not-table" and a.table_weight == 0.0
    assert len(a.disagreeing_games) > 0.8 * a.games
    u = a.uniform
    assert u.consistent and u.chi2_p > 0.01 and u.table_agree_p > 0.01
    assert abs(u.table_agree - u.table_agree_expected) < 4 * np.sqrt(u.table_agree_expected)
    assert u.inconsistent_states > 0              # no fixed table shows two actions in one state
    pol = played_policy(ds, "X", study_like, CFG, info=a)
    st = reachable_velocity_states(CFG)
    p = pol.action_probs(agent_obs(*st))
    legal = CFG.legal[AGENT, st[0]]
    np.testing.assert_allclose(p.sum(axis=1), 1.0)
    assert not (p[~legal] > 0).any()
    # where the logs are silent: a uniform legal draw (the test accepted it)
    from narrow_road.grid.states import state_index
    idx = state_index(CFG, *st, velocity=True)
    silent = pol.counts[idx].sum(axis=1) == 0
    assert silent.any()
    np.testing.assert_allclose(p[silent], legal[silent] / legal[silent].sum(axis=1, keepdims=True))
    # where they speak: the empirical frequencies
    seen = ~silent
    c = pol.counts[idx][seen]
    np.testing.assert_allclose(p[seen], c / c.sum(axis=1, keepdims=True))


def test_a_biased_random_agent_fails_the_uniform_test_and_falls_back_to_pooled_frequencies():
    from narrow_road.policy import Policy, sample_legal

    class StayHeavy(Policy):
        name = "stay-heavy"

        def act(self, obs, rng):
            p = np.where(obs.legal, 1.0, 0.0)
            p[:, STAY] *= 4.0
            return sample_legal(obs.legal, p, rng)

    ds = Dataset(games(StayHeavy(), 150, 4))
    a = behavior_agreement(ds, "X", None, CFG, reps=300)
    assert a.verdict == "no-table" and not a.uniform.consistent and a.uniform.stay_rate > 0.5
    pol = played_policy(ds, "X", None, CFG, info=a)
    st = reachable_velocity_states(CFG)
    p = pol.action_probs(agent_obs(*st))
    from narrow_road.grid.states import state_index
    silent = pol.counts[state_index(CFG, *st, velocity=True)].sum(axis=1) == 0
    road = silent & CFG.legal[AGENT, st[0], DOWN] & (st[0] != st[2])   # on the road, moved last move
    assert road.any() and (p[road, STAY] > 0.45).all()   # 4/6 of the draws, not uniform's 1/3


def test_table_changed_mid_study_is_detected_at_the_change():
    careful = table_from_policy(make_agent("careful", CFG), CFG)
    first = games("careful", 50, 5)
    then = games("aggressive", 50, 6)
    ds = Dataset(first + then)
    a = behavior_agreement(ds, "X", careful, CFG, reps=300)
    assert a.verdict == "changed"
    cp = a.change
    assert cp.significant and cp.index == 50 and cp.after_game == first[-1].game_id
    assert cp.rate_before == 1.0 and cp.rate_after < 0.9
    assert 0 < a.table_weight < 1
    assert set(a.disagreeing_games) <= {g.game_id for g in then}
    # the reverse order too: a change, not a verdict about the table
    b = behavior_agreement(Dataset(then + first), "X", careful, CFG, reps=300)
    assert b.change.significant and b.change.index == 50 and b.change.rate_after == 1.0


def test_exact_probabilities_on_a_hand_built_log():
    a6, a5, b6, a1, a2 = (parse_cell(CFG, c) for c in ("a6", "a5", "b6", "a1", "a2"))
    RIGHT = 0

    def rec(gid, acts_cells):
        ac = np.array([x[0] for x in acts_cells]); aa = np.array([x[1] for x in acts_cells])
        hc = np.array([x[2] for x in acts_cells]); ha = np.array([x[3] for x in acts_cells])
        return GameRecord(gid, "X", ac, hc, aa, ha, agent_score=0.0, human_score=0.0, outcome="timeout")

    g1 = rec("g1", [(a6, LEFT, a1, RIGHT), (a5, STAY, a2, STAY)])
    g2 = rec("g2", [(a6, DOWN, a1, RIGHT), (b6, STAY, a2, STAY)])
    g3 = rec("g3", [(a6, LEFT, a1, RIGHT)])
    ds = Dataset([g1, g2, g3])
    mv = agent_moves(ds, "X", CFG)
    assert len(mv.action) == 5
    pol = played_policy(ds, "X", None, CFG)
    p = pol.action_probs(agent_obs([a6, a5, a1], [a1, a2, a2], [NONE, a6, a5], [NONE, a1, a1]))
    np.testing.assert_allclose(p[0], [2 / 3, 0, 1 / 3, 0])       # start: left twice, down once
    np.testing.assert_allclose(p[1], [0, 1, 0, 0])               # seen once: stay
    np.testing.assert_allclose(p[2], [0, 1, 0, 0])               # parked on a1: stays
    acts = pol.act(agent_obs([a6] * 3000, [a1] * 3000, [NONE] * 3000, [NONE] * 3000), np.random.default_rng(0))
    assert abs(np.mean(acts == LEFT) - 2 / 3) < 0.03 and set(np.unique(acts)) == {LEFT, DOWN}
    with pytest.raises(PlayedError, match="human side"):
        pol.reset(CFG, 1, 1, np.random.default_rng(0))


def test_played_specs_on_the_export(study_export):
    from narrow_road.data.study import read_export
    ex = read_export(study_export)
    semi = make_agent(f"played:{study_export}#semiCarefulBehavior", CFG)
    st = reachable_velocity_states(CFG)
    np.testing.assert_array_equal(
        semi.action_probs(agent_obs(*st)),
        TablePolicy(CFG, ex.tables["semiCarefulBehavior"]).action_probs(agent_obs(*st)))
    rnd = make_agent(f"played:{study_export}#randomBehavior", CFG)
    assert rnd.info.verdict == "not-table" and rnd.info.agree == 324 and rnd.info.moves == 933
    lut = table_lut(CFG, ex.tables["randomBehavior"])
    assert lut.max() >= 0
    res = run_episodes(CFG, rnd, make_humans("mixed", CFG), 400, 0, record=False)
    assert res.summary.episodes == 400
    with pytest.raises(PlayedError, match="randomBehavior"):
        make_agent(f"played:{study_export}#noSuchBehavior", CFG)
    with pytest.raises(PlayedError, match="no such file"):
        make_agent("played:/nonexistent/export.json#randomBehavior", CFG)
    with pytest.raises(PlayedError, match="EXPORT#BEHAVIOR"):
        make_agent(f"played:{study_export}", CFG)


def test_replay_reports_agreement_per_behavior(study_export):
    from narrow_road.cli import app
    r = CliRunner().invoke(app, ["replay", str(study_export), "--json"])
    assert r.exit_code == 0, r.output
    rows = {a["behavior"]: a for a in json.loads(r.stdout)["agent_agreement"]}
    assert (rows["randomBehavior"]["agree"], rows["randomBehavior"]["moves"]) == (324, 933)
    assert len(rows["randomBehavior"]["disagreeing_games"]) == 82
    for b in ("semiCarefulBehavior", "aggressiveBehavior", "semiAggressiveBehavior"):
        assert rows[b]["verdict"] == "table" and rows[b]["agree"] == rows[b]["moves"]
    r = CliRunner().invoke(app, ["replay", str(study_export), "--mismatches"])
    assert r.exit_code == 0 and "agent as played" in r.stdout and "not-table" in r.stdout
