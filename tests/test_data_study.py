"""Study export reader: conformance-ready records from the shared export, every bad-input path."""
from __future__ import annotations

import json

import numpy as np
import pytest

from narrow_road.data.study import ExportError, default_export_path, read_export
from narrow_road.grid.rules import ADVANCE, AGENT, DOWN, HUMAN, STAY, GridConfig, parse_cell

CFG = GridConfig()

# agent yields into b5, human drives through: hand-worked scores human -5+30 = 25,
# agent -5 steps - (4 columns + 1 from the pull-over row) + 30 = 20
YIELD_LOG = [("a6", "left", "a1", "right"), ("a5", "down", "a2", "right"), ("b5", "stay", "a3", "right"),
             ("b5", "stay", "a4", "right"), ("b5", "stay", "a5", "right")]


def log_of(moves):
    return [None] + [{"blue": f"from: {b}, action: {ba}", "red": f"from: {r}, action: {ra}"}
                     for b, ba, r, ra in moves]


def entry(moves=YIELD_LOG, blue=20.0, red=25.0, **kw):
    e = {"behavior": "semiCarefulBehavior", "log": log_of(moves), "blueScore": blue, "redScore": red,
         "steps": float(len(moves)), "win": True, "aggressively_value": 2.0, "drivinglicense": "valid"}
    e.update(kw)
    return {k: v for k, v in e.items() if v is not None}


def write(tmp_path, games, **top):
    p = tmp_path / "export.json"
    p.write_text(json.dumps({"all-games": games, **top}))
    return p


def test_good_entry_becomes_a_record(tmp_path):
    ex = read_export(write(tmp_path, {"g1": entry()}))
    assert ex.skipped == [] and len(ex.dataset) == 1
    g = ex.games[0]
    assert g.game_id == "g1" and g.behavior == "semiCarefulBehavior"
    assert g.agent_cells.tolist() == [parse_cell(CFG, c) for c in ("a6", "a5", "b5", "b5", "b5")]
    assert g.human_cells.tolist() == [parse_cell(CFG, c) for c in ("a1", "a2", "a3", "a4", "a5")]
    assert g.agent_actions.tolist() == [ADVANCE, DOWN, STAY, STAY, STAY]
    assert g.human_actions.tolist() == [ADVANCE] * 5
    assert (g.agent_score, g.human_score, g.outcome) == (20.0, 25.0, "arrived")
    assert g.survey == {"aggressively_value": 2.0}
    assert g.extra["drivinglicense"] == "valid" and g.extra["win"] is True and g.extra["steps"] == 5.0


BAD = {
    "no-log": (entry(log=None), "no log"),
    "empty-log": (entry(log=[None]), "no log"),
    "one-score": (entry(blue=None), "no score"),
    "score-text": (entry(red="ten"), "redScore is not a finite number"),
    "bad-action": (entry(moves=[("a6", "fly", "a1", "right")]), "unparseable move 1"),
    "bad-format": (entry(log=[None, {"blue": "a6 left", "red": "from: a1, action: right"}]), "unparseable move 1"),
    "no-red": (entry(log=[None, {"blue": "from: a6, action: left"}]), "unparseable move 1: no red"),
    "off-board": (entry(moves=[("a9", "left", "a1", "right")]), "unparseable move 1"),
    "agent-says-right": (entry(moves=[("a6", "right", "a1", "right")]), "unparseable move 1"),
    "not-start": (entry(moves=[("a5", "left", "a1", "right")]), "move 1: position blue a5 red a1 is not the start"),
    "jump": (entry(moves=YIELD_LOG[:2] + [("b5", "stay", "a4", "right")]),
             "move 3: position blue b5 red a4 does not follow from the previous move"),
    "illegal": (entry(moves=[("a6", "up", "a1", "right")]), "move 1: illegal action: blue (agent) cannot up from a6"),
    "after-over": (entry(moves=YIELD_LOG + [("b5", "stay", "a6", "stay")]), "move 6: logged after the game was over"),
    "not-an-object": (5, "entry is not an object"),
    "log-not-list": (entry(log="moves"), "log is not a list"),
    "move-not-object": (entry(log=[None, "left"]), "unparseable move 1"),
}


def test_every_bad_entry_is_skipped_with_its_reason_and_good_ones_kept(tmp_path):
    games = {k: v for k, (v, _) in BAD.items()}
    games["good"] = entry()
    games["firebase-object-log"] = entry(log={str(i + 1): m for i, m in enumerate(log_of(YIELD_LOG)[1:])})
    ex = read_export(write(tmp_path, games))
    assert sorted(g.game_id for g in ex.games) == ["firebase-object-log", "good"]
    reasons = {s.game_id: s.reason for s in ex.skipped}
    assert set(reasons) == set(BAD)
    for gid, (_, want) in BAD.items():
        assert want in reasons[gid], (gid, reasons[gid])


def test_unscored_logs_are_kept_or_skipped_on_request(tmp_path):
    p = write(tmp_path, {"partial": entry(moves=YIELD_LOG[:2], blue=None, red=None, win=None, steps=None),
                         "good": entry()})
    ex = read_export(p)
    part = [g for g in ex.games if g.game_id == "partial"][0]
    assert not part.scored and part.outcome is None and part.extra["partial"] is True and part.steps == 2
    assert [s.game_id for s in ex.unscored] == ["partial"] and ex.skipped == []
    assert len(ex.dataset.scored()) == 1
    ex2 = read_export(p, unscored="skip")
    assert [(s.game_id, s.reason) for s in ex2.skipped] == [("partial", "no score")]


def test_collision_on_the_humans_destination_is_logged_outcome_collision(tmp_path):
    # as game-0296: the agent waits on a6, the human drives into it; the web game says win=true
    moves = [("a6", "stay", f"a{i}", "right") for i in range(1, 6)]
    ex = read_export(write(tmp_path, {"g": entry(moves=moves, blue=-105.0, red=-105.0, win=True)}))
    assert ex.games[0].outcome == "collision"


def test_tables_are_loaded_and_other_keys_ignored(tmp_path):
    p = write(tmp_path, {"g": entry()}, myBehavior={"a6 a1,a-9 a-9": "left"}, meta=3)
    ex = read_export(p)
    assert ex.tables == {"myBehavior": {"a6 a1,a-9 a-9": "left"}} and ex.ignored_keys == ["meta"]


@pytest.mark.parametrize("content, want", [
    ("not json at all", "not JSON"),
    ("[1, 2]", "top level is a JSON list"),
    ('{"games": {}}', "no 'all-games' key"),
    ('{"all-games": "x"}', "'all-games' is a JSON str"),
])
def test_a_file_that_is_not_an_export_gets_one_clear_error(tmp_path, content, want):
    p = tmp_path / "x.json"
    p.write_text(content)
    with pytest.raises(ExportError) as e:
        read_export(p)
    assert str(p) in str(e.value) and want in str(e.value)


def test_missing_binary_and_folder_paths(tmp_path):
    with pytest.raises(ExportError, match="no such file"):
        read_export(tmp_path / "nope.json")
    with pytest.raises(ExportError, match="is a folder"):
        read_export(tmp_path)
    b = tmp_path / "b.json"
    b.write_bytes(b"\xff\xfe\x00\x81")
    with pytest.raises(ExportError, match="not a text file"):
        read_export(b)


def test_default_export_path_env(tmp_path, monkeypatch):
    p = write(tmp_path, {"g": entry()})
    monkeypatch.setenv("NARROW_ROAD_STUDY_EXPORT", str(p))
    assert default_export_path() == p
    monkeypatch.setenv("NARROW_ROAD_STUDY_EXPORT", str(tmp_path / "missing.json"))
    assert default_export_path() is None
    monkeypatch.delenv("NARROW_ROAD_STUDY_EXPORT")
    monkeypatch.chdir(tmp_path)     # falls back to the repository root's ../shared
    found = default_export_path()
    assert found is None or found.name == "road-game-export.json"


def test_shared_export_reads_completely(study_export):
    ex = read_export(study_export)
    raw = json.loads(study_export.read_text())["all-games"]
    assert len(ex.games) + len(ex.skipped) == len(raw)
    assert {s.reason for s in ex.skipped} <= {"no log"}
    for s in ex.skipped:
        assert not raw[s.game_id].get("log")
    assert len(ex.dataset.scored()) == sum("redScore" in v and "log" in v for v in raw.values())
    assert sorted(ex.tables) == sorted(k for k in json.loads(study_export.read_text()) if k != "all-games")
    for g in ex.games:       # every record's moves are the logged ones
        log = raw[g.game_id]["log"][1:]
        assert g.steps == len(log)
        assert g.agent_cells[0] == CFG.start[AGENT] and g.human_cells[0] == CFG.start[HUMAN]
    assert all(np.isfinite(v) for g in ex.games for v in g.survey.values())


def test_outcome_from_the_replay_when_the_score_does_not_say(tmp_path):
    # a score that is neither steps+arrival nor steps+collision and no win flag
    ex = read_export(write(tmp_path, {"g": entry(red=0.0, win=None)}))
    g = ex.games[0]
    assert g.outcome == "arrived" and g.extra["outcome_source"] == "replay"


def test_all_games_as_a_firebase_array(tmp_path):
    ex = read_export(write(tmp_path, [None, entry(), entry(log=None)]))
    assert [g.game_id for g in ex.games] == ["1"] and [(s.game_id, s.reason) for s in ex.skipped] == [("2", "no log")]
