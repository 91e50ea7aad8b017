"""Replay conformance: the rules against the study's logged scores, and hand-worked replays."""
from __future__ import annotations

import json

import numpy as np

from narrow_road.data.replay import PARKED_REASON, replay
from narrow_road.data.study import read_export
from narrow_road.data.survey import QUESTIONS, survey_means

from test_data_study import entry, write

# the agent drives home while the human waits in b1, then the human comes up into the parked agent:
# human -6 - 100 = -106; agent -5 + 30 (arrived) - 100 = -75 (a parked agent pays no steps)
PARKED = [("a6", "left", "a1", "down"), ("a5", "left", "b1", "stay"), ("a4", "left", "b1", "stay"),
          ("a3", "left", "b1", "stay"), ("a2", "left", "b1", "stay"), ("a1", "stay", "b1", "up")]


def test_hand_worked_replays(tmp_path):
    games = {"yield": entry(),
             "parked-as-web-game": entry(moves=PARKED, blue=-106.0, red=-106.0, win=False),
             "parked-as-rules": entry(moves=PARKED, blue=-75.0, red=-106.0, win=False),
             "wrong": entry(blue=0.0)}
    rep = replay(read_export(write(tmp_path, games)).dataset)
    r = {g.game_id: g for g in rep.games}
    assert (r["yield"].agent_score, r["yield"].human_score, r["yield"].outcome) == (20.0, 25.0, "arrived")
    assert r["yield"].match and r["yield"].reason == ""
    web = r["parked-as-web-game"]
    assert (web.agent_score, web.human_score, web.outcome) == (-75.0, -106.0, "collision")
    assert web.parked_collision and not web.agent_match and web.human_match and web.reason == PARKED_REASON
    assert r["parked-as-rules"].match and r["parked-as-rules"].parked_collision
    assert not r["wrong"].match and r["wrong"].reason.startswith("unexplained: agent score 20")
    c = rep.conformance()
    assert (c["games"], c["human_score"], c["agent_score"], c["explained_mismatches"]) == (4, 4, 2, 1)


def test_conformance_on_the_shared_export(study_export):
    ex = read_export(study_export)
    rep = replay(ex.dataset)
    c = rep.conformance()
    assert c["games"] == len(ex.dataset.scored())
    assert c["human_score"] == c["games"]                      # 100%
    assert c["outcome"] == c["outcome_logged"] == c["games"]   # 100%
    assert c["agent_score"] >= 0.96 * c["games"]
    bad = rep.mismatches()
    assert bad and all(g.reason == PARKED_REASON for g in bad)
    for g in bad:   # detected, not assumed: the agent was parked when they collided
        assert g.parked_collision and g.outcome == "collision"
        assert g.logged_agent == g.logged_human != g.agent_score
    # the vertical swap of game-0162 is a pass, and the game matches
    g162 = [g for g in rep.games if g.game_id == "game-0162"]
    assert g162 and g162[0].match and g162[0].outcome == "arrived"


def test_per_behavior_summary_matches_the_records(study_export):
    ex = read_export(study_export)
    rep = replay(ex.dataset)
    summ = {b.behavior: b for b in rep.by_behavior()}
    assert sum(b.n for b in summ.values()) == rep.n
    for beh, b in summ.items():
        gs = [g for g in ex.dataset.scored() if g.behavior == beh]
        a = np.array([g.agent_score for g in gs])
        h = np.array([g.human_score for g in gs])
        assert b.n == len(gs)
        assert np.isclose(b.mean_agent, a.mean()) and np.isclose(b.mean_human, h.mean())
        assert np.isclose(b.mean_welfare, (a + h).mean())
    d = rep.to_dict()
    json.dumps(d)   # serialisable
    assert d["conformance"]["games"] == rep.n and len(d["skipped"]) == len(ex.skipped)


def test_survey_means(tmp_path):
    games = {"a": entry(aggressively_value=2.0, computer_value=7.0),
             "b": entry(aggressively_value=5.0),
             "c": entry(aggressively_value=9.0),          # out of the 1-7 scale: not counted
             "d": entry(behavior="aggressiveBehavior", aggressively_value=6.0)}
    t = survey_means(read_export(write(tmp_path, games)).dataset)
    rows = {r.behavior: r for r in t.rows}
    semi = rows["semiCarefulBehavior"]
    assert semi.mean["aggressively_value"] == 3.5 and semi.n["aggressively_value"] == 2
    assert semi.mean["computer_value"] == 7.0 and semi.n["computer_value"] == 1
    assert rows["aggressiveBehavior"].mean["aggressively_value"] == 6.0
    assert t.out_of_scale == [("c", "aggressively_value", 9.0)]


def test_survey_on_the_shared_export(study_export):
    ds = read_export(study_export).dataset
    t = survey_means(ds)
    assert set(t.questions) == set(QUESTIONS)
    for r in t.rows:
        for q in t.questions:
            vals = [g.survey[q] for g in ds.games if g.behavior == r.behavior and q in g.survey]
            assert r.n[q] == len(vals) and np.isclose(r.mean[q], np.mean(vals))
            assert 1 <= r.mean[q] <= 7
