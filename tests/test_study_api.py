"""The study server's API through an in-process client, on SQLite and on a PostgreSQL server started on
loopback: a full game, every bad request (a 4xx that changes nothing), idempotent retries, two
participants at once, two server workers sharing one database, partial games, and the export round
trip through ``narrow-road replay`` at 100% conformance."""
from __future__ import annotations

import json
import threading
import time

import numpy as np
import pytest
from starlette.testclient import TestClient
from sqlalchemy import bindparam, select, update
from typer.testing import CliRunner

from _study_helpers import QUIZ_OK, SURVEY_OK, Participant, new_database, postgres_server
from narrow_road.data.replay import replay
from narrow_road.data.study import read_export
from narrow_road.grid.rules import AGENT, HUMAN, GridConfig, advance, initial_state, parse_action
from narrow_road.registry import make_agent
from narrow_road.study import db
from narrow_road.study.app import StudyConfig, create_app
from narrow_road.study.export import build_export, export_dataset, write_export

_POLICIES: dict = {}


def policies(*specs):
    for s in specs:
        if s not in _POLICIES:
            _POLICIES[s] = make_agent(s, GridConfig())
    return {s: _POLICIES[s] for s in specs}


@pytest.fixture(scope="session")
def pg_server():
    try:
        with postgres_server() as url:
            yield url
    except RuntimeError as e:
        pytest.skip(str(e))


@pytest.fixture(params=["sqlite", "postgresql"])
def db_url(request, tmp_path):
    if request.param == "sqlite":
        return f"sqlite:///{tmp_path / 'study.db'}"
    return new_database(request.getfixturevalue("pg_server"))


def make(db_url, agents=("careful",), **kw):
    config = StudyConfig(agents=list(agents), db_url=db_url, policies=policies(*agents), admin_token="adm1n",
                         **kw)
    app = create_app(config)
    return app, TestClient(app)


def snapshot(app):
    eng = app.state.study.engine
    with eng.connect() as c:
        return tuple(tuple(tuple(r) for r in c.execute(select(t).order_by(*t.primary_key.columns)).all())
                     for t in (db.participants, db.games, db.moves))


def replayed(cfg, log):
    """Scores and outcome of a log of (agent action, human action) pairs, straight from the rules."""
    s = initial_state(cfg, 1)
    for a, h in log:
        s = advance(cfg, s, a, h)
    return s


def export_replay(app, tmp_path, name="export.json"):
    out = tmp_path / name
    write_export(app.state.study.engine, out, policies=_POLICIES)
    res = CliRunner().invoke(__import__("narrow_road.cli", fromlist=["app"]).app, ["replay", str(out), "--json"])
    assert res.exit_code == 0, res.output
    return out, json.loads(res.output)


# ---- a whole participant ------------------------------------------------------------------------

def test_full_game_then_export_replays_at_full_conformance(db_url, tmp_path):
    app, client = make(db_url, agents=("careful", "aggressive"))
    p = Participant(client, pid="worker-17")
    assert p.join()["stage"] == "instructions"
    assert client.get("/api/me", headers=p.headers).json()["stage"] == "instructions"
    assert client.post("/api/me/instructions", headers=p.headers).json()["stage"] == "quiz"
    r = client.post("/api/me/quiz", headers=p.headers, json={"answers": {**QUIZ_OK, "arrive": "100"}}).json()
    assert r == {"passed": False, "wrong": ["arrive"], "attempts": 1}
    assert client.post("/api/me/game", headers=p.headers).status_code == 409      # quiz not passed yet
    assert client.post("/api/me/quiz", headers=p.headers, json={"answers": QUIZ_OK}).json()["passed"]
    g = p.start()
    assert (g["you"], g["agent"], g["t"], g["legal"]) == ("a1", "a6", 0, ["right", "stay", "down"])
    # the human stays twice then drives on: the moves the server logs follow the rules
    script = ["stay", "stay"] + ["right"] * 10
    k = 0
    while not p.game["over"]:
        before = p.game
        after = p.step(script[k])
        k += 1
        assert after["last"]["you"] == {"from": before["you"], "action": script[k - 1]}
        assert after["last"]["agent"]["from"] == before["agent"]
    assert p.game["outcome"] in ("arrived", "collision")
    assert client.get("/api/me", headers=p.headers).json()["stage"] == "survey"
    code = p.survey().json()["code"]
    me = client.get("/api/me", headers=p.headers).json()
    assert me["stage"] == "done" and me["code"] == code

    doc = build_export(app.state.study.engine, policies=_POLICIES)
    (gid, entry), = doc["all-games"].items()
    assert entry["behavior"] == "careful"                           # balanced: the first agent first
    assert entry["log"][0] is None and len(entry["log"]) == k + 1
    assert entry["aggressively_value"] == 2.0 and entry["drivinglicense"] == "valid"
    assert entry["answer-the-quiz"] is True and entry["quiz_attempts"] == 2
    assert "worker-17" not in json.dumps(doc)                       # only the salted hash
    assert len(doc["careful"]) == 601                               # the agent's table, study format
    # scores the server stored = the rules replayed on the logged moves
    moves = [(parse_action(AGENT, m["blue"].split()[-1]), parse_action(HUMAN, m["red"].split()[-1]))
             for m in entry["log"][1:]]
    s = replayed(GridConfig(), moves)
    assert (entry["redScore"], entry["blueScore"]) == (s.human_score[0], s.agent_score[0])

    out, rep = export_replay(app, tmp_path)
    c = rep["conformance"]
    assert c["games"] == 1 and c["human_score_rate"] == c["agent_score_rate"] == c["outcome_rate"] == 1.0
    ex = read_export(out)
    assert ex.games[0].survey["wisely_value"] == 5.0 and not ex.skipped


def test_admin_view_needs_the_token(db_url):
    app, client = make(db_url, agents=("careful", "aggressive"))
    for _ in range(3):
        Participant(client).ready()
    p = Participant(client)
    p.ready()
    p.play()
    assert client.get("/api/admin/summary").status_code == 401
    assert client.get("/api/admin/summary", headers={"X-Admin-Token": "nope"}).status_code == 403
    assert client.get("/admin?token=wrong").status_code == 403
    s = client.get("/api/admin/summary", headers={"X-Admin-Token": "adm1n"}).json()
    rows = {r["agent"]: r for r in s["agents"]}
    assert rows["careful"]["participants"] == 2 and rows["aggressive"]["participants"] == 2
    assert sum(r["games_finished"] for r in rows.values()) == 1
    page = client.get("/admin?token=adm1n")
    assert page.status_code == 200 and "careful" in page.text and "aggressive" in page.text


# ---- every bad request: a clear 4xx and nothing changed ---------------------------------------------

def test_bad_requests_change_nothing(db_url):
    app, client = make(db_url)
    a, b = Participant(client, pid="A"), Participant(client, pid="B")
    a.ready()
    b.join()
    a.step("right")
    H = a.headers

    def bad(status, method, path, phrase, **kw):
        before = snapshot(app)
        r = client.request(method, path, **kw)
        assert r.status_code == status, (path, kw, r.status_code, r.text)
        assert phrase in r.json()["error"], r.json()
        assert snapshot(app) == before, f"{path} {kw} changed the database"

    gid = a.game["game"]
    mv = f"/api/games/{gid}/moves"
    bad(401, "POST", mv, "no session token", json={"t": 1, "action": "right"})
    bad(403, "POST", mv, "unknown session token", json={"t": 1, "action": "right"}, headers={"X-Study-Token": "forged"})
    bad(403, "POST", mv, "another participant", json={"t": 1, "action": "right"}, headers=b.headers)
    bad(403, "GET", f"/api/games/{gid}", "another participant", headers=b.headers)
    bad(404, "POST", f"/api/games/{gid + 99}/moves", "no game", json={"t": 1, "action": "right"}, headers=H)
    bad(400, "POST", mv, "illegal move: cannot up from a2", json={"t": 1, "action": "up"}, headers=H)
    bad(400, "POST", mv, "unknown human action 'left'", json={"t": 1, "action": "left"}, headers=H)
    bad(422, "POST", mv, "t:", json={"action": "right"}, headers=H)
    bad(422, "POST", mv, "bad request", content=b"not json", headers={**H, "Content-Type": "application/json"})
    bad(409, "POST", mv, "out of order: move 2 sent, the game is at move 1", json={"t": 2, "action": "right"}, headers=H)
    bad(409, "POST", mv, "out of order", json={"t": -1, "action": "right"}, headers=H)
    bad(409, "POST", mv, "move 0 was already made (as right)", json={"t": 0, "action": "stay"}, headers=H)
    bad(409, "POST", "/api/me/survey", "after the game is over", json=SURVEY_OK, headers=H)
    bad(409, "POST", "/api/me/game", "after the instructions", headers=b.headers)
    bad(400, "POST", "/api/participants", "consent is required", json={"pid": "C", "consent": False})
    bad(400, "POST", "/api/me/quiz", "unknown quiz question", json={"answers": {"x": "y"}}, headers=H)
    bad(409, "POST", "/api/me/quiz", "read the instructions", json={"answers": QUIZ_OK}, headers=b.headers)

    # a retry of the last move (a lost response) gets the same answer and changes nothing
    before = snapshot(app)
    r = a.move("right", t=0)
    assert r.status_code == 200 and r.json()["repeat"] and r.json()["t"] == 1
    assert {k: v for k, v in r.json().items() if k != "repeat"} == a.game
    assert snapshot(app) == before

    a.play()
    assert a.game["over"]
    t_end = a.game["t"]
    bad(409, "POST", mv, "is over", json={"t": t_end, "action": "stay"}, headers=H)
    bad(400, "POST", "/api/me/survey", "must be 1..7", json={**SURVEY_OK, "wisely": 8}, headers=H)
    bad(400, "POST", "/api/me/survey", "drivinglicense must be", json={**SURVEY_OK, "drivinglicense": "x"}, headers=H)
    assert a.survey().status_code == 200
    bad(409, "POST", "/api/me/survey", "already submitted", json=SURVEY_OK, headers=H)
    bad(409, "POST", "/api/participants", "already completed", json={"pid": "A", "consent": True})


def test_returning_participant_resumes_their_game(db_url):
    app, client = make(db_url)
    a = Participant(client, pid="P-9")
    a.ready()
    a.step("stay")
    old = a.headers
    again = Participant(client, pid="P-9")
    r = again.join()
    assert r["resumed"] and r["stage"] == "game"
    assert client.get("/api/me", headers=old).status_code == 403        # the old tab's session ended
    g = again.start()
    assert g["game"] == a.game["game"] and g["t"] == 1                 # the same game, not a new one


# ---- assignment, participant ids ------------------------------------------------------------------

def test_balanced_assignment_and_salted_ids(db_url):
    app, client = make(db_url, agents=("careful", "aggressive", "semi-careful"))
    agents = []
    for i in range(6):
        Participant(client, pid=f"w{i}").join()
    with app.state.study.engine.connect() as c:
        rows = c.execute(select(db.participants.c.agent, db.participants.c.pid_hash, db.participants.c.pid_raw)).all()
    agents = sorted(r[0] for r in rows)
    assert agents == sorted(["careful", "aggressive", "semi-careful"] * 2)
    salt = db.get_meta(app.state.study.engine, "salt")
    assert {r[1] for r in rows} == {db.hash_text(salt, f"w{i}") for i in range(6)}
    assert all(r[2] is None for r in rows)


def test_random_assignment_is_seeded_and_keep_pid(tmp_path):
    def draw(path):
        app, client = make(f"sqlite:///{path}", agents=("careful", "aggressive"), assign="random", seed=5,
                           keep_pid=True)
        for i in range(12):
            Participant(client, pid=f"x{i}").join()
        with app.state.study.engine.connect() as c:
            return [tuple(r) for r in c.execute(select(db.participants.c.agent, db.participants.c.pid_raw)
                                                .order_by(db.participants.c.id)).all()]
    a, b = draw(tmp_path / "a.db"), draw(tmp_path / "b.db")
    assert a == b and {x for x, _ in a} == {"careful", "aggressive"}
    assert [p for _, p in a] == [f"x{i}" for i in range(12)]


# ---- concurrency: two participants, two workers ---------------------------------------------------

def test_two_participants_at_once(db_url, tmp_path):
    app, client = make(db_url, agents=("careful", "aggressive"))
    ps = [Participant(client, pid=f"p{i}") for i in range(2)]
    for p in ps:
        p.ready()
    errors = []

    def play(p, script):
        try:
            for a in script:
                if p.game["over"]:
                    break
                p.step(a if a in p.game["legal"] else "stay")
        except Exception as e:  # noqa: BLE001
            errors.append(e)
    scripts = [["right"] * 20, ["stay", "down", "stay", "stay", "up"] + ["right"] * 20]
    ts = [threading.Thread(target=play, args=(p, s)) for p, s in zip(ps, scripts)]
    for t in ts:
        t.start()
    for t in ts:
        t.join()
    assert not errors
    doc = build_export(app.state.study.engine, policies=_POLICIES)
    assert sorted(e["behavior"] for e in doc["all-games"].values()) == ["aggressive", "careful"]
    for p, entry in zip(ps, doc["all-games"].values()):
        assert len(entry["log"]) - 1 == p.game["t"] and entry["redScore"] == p.game["score"]
    _, rep = export_replay(app, tmp_path)
    assert rep["conformance"]["games"] == 2 and rep["conformance"]["human_score_rate"] == 1.0


def test_two_workers_share_one_database(db_url):
    """Two apps on one database (two server workers): a participant's requests alternate between
    them; a random agent's moves are the same as in one uninterrupted game with the same seed."""
    cfg = dict(agents=("fresh-random",), seed=11)
    w1, c1 = make(db_url, **cfg)
    w2, c2 = make(db_url, **cfg)
    p = Participant([c1, c2], pid="alternating")
    p.ready()
    script = ["stay", "stay", "down", "stay", "stay", "up"] + ["right"] * 20
    k = 0
    while not p.game["over"] and k < len(script):
        p.step(script[k] if script[k] in p.game["legal"] else "stay")
        k += 1
    assert w1.state.study.agents.rebuilds + w2.state.study.agents.rebuilds >= 2
    doc = build_export(w1.state.study.engine, tables=False)
    (entry,) = doc["all-games"].values()
    with w1.state.study.engine.connect() as c:
        seed = c.execute(select(db.games.c.seed)).scalar_one()
    # the same agent, one worker, one uninterrupted game with that seed, the same human moves
    cfg6 = GridConfig()
    pol = make_agent("fresh-random", cfg6)
    rng = np.random.default_rng(seed)
    pol.reset(cfg6, AGENT, 1, rng)
    s = initial_state(cfg6, 1)
    from narrow_road.policy import observe
    for m in entry["log"][1:]:
        a = int(pol.act(observe(cfg6, s, AGENT), rng)[0])
        assert m["blue"].endswith(["left", "stay", "down", "up"][a]), (m, a)
        s = advance(cfg6, s, a, parse_action(HUMAN, m["red"].split()[-1]))


def test_same_step_sent_twice_at_once_is_made_once(db_url):
    w1, c1 = make(db_url)
    w2, c2 = make(db_url)
    p = Participant(c1)
    p.ready()
    results = []
    barrier = threading.Barrier(2)

    def send(c):
        barrier.wait()
        results.append(c.post(f"/api/games/{p.game['game']}/moves", headers=p.headers,
                              json={"t": 0, "action": "right"}))
    ts = [threading.Thread(target=send, args=(c,)) for c in (c1, c2)]
    for t in ts:
        t.start()
    for t in ts:
        t.join()
    assert sorted(r.status_code for r in results) == [200, 200]
    assert sum(bool(r.json().get("repeat")) for r in results) == 1
    with w1.state.study.engine.connect() as c:
        assert c.execute(select(db.moves)).all().__len__() == 1


# ---- partial games, time limit, dataset exports -----------------------------------------------------

def test_partial_games_are_marked_and_datasets_round_trip(db_url, tmp_path):
    from narrow_road.data.io import read_dataset

    app, client = make(db_url, agents=("careful",))
    done, left, idle = Participant(client), Participant(client), Participant(client)
    done.ready()
    done.play()
    left.ready()
    left.step("stay")
    left.step("right")            # then closes the tab
    idle.ready()                  # a game with no move
    doc = build_export(app.state.study.engine, tables=False)
    entries = list(doc["all-games"].values())
    assert [e["status"] for e in entries] == [done.game["outcome"], "partial", "not started"]
    assert entries[1]["partial"] is True and "redScore" not in entries[1] and len(entries[1]["log"]) == 3
    ds = export_dataset(doc)
    assert [g.scored for g in ds.games] == [True, False]
    assert ds.games[1].extra["partial"] and ds.skipped[0].reason == "no log"
    for suffix in (".jsonl", ".parquet"):
        info = write_export(app.state.study.engine, tmp_path / f"d{suffix}")
        assert (info["finished"], info["partial"], info["not_started"]) == (1, 1, 1)
        back = read_dataset(tmp_path / f"d{suffix}")
        assert [g.steps for g in back.games] == [done.game["t"], 2]
        assert back.games[0].human_score == done.game["score"] and back.games[1].human_score is None
        assert [s.reason for s in back.skipped] == ["no log"]
    out, rep = export_replay(app, tmp_path)
    assert rep["unscored"] == [list(doc["all-games"])[1]] and rep["conformance"]["games"] == 1
    with pytest.raises(ValueError, match="exists"):
        write_export(app.state.study.engine, out)


def test_move_time_limit_makes_a_late_move_a_stay(db_url):
    app, client = make(db_url, move_seconds=5.0)
    p = Participant(client)
    p.ready()
    assert p.game["move_seconds"] == 5.0
    p.step("right")
    assert not p.game["last"]["timed_out"]
    with app.state.study.engine.begin() as c:      # the participant waited 60 s
        c.execute(update(db.games).values(last_move_at=time.time() - 60))
    g = p.step("right")
    assert g["last"]["timed_out"] and g["last"]["you"]["action"] == "stay" and g["you"] == "a2"
    g = p.move("right", timed_out=True).json()      # the page's own timer ran out
    assert g["last"]["timed_out"] and g["you"] == "a2"
    doc = build_export(app.state.study.engine, tables=False)
    (entry,) = doc["all-games"].values()
    assert entry["timed_out"] == [2, 3]


# ---- the hot path's pieces ----------------------------------------------------------------------------

def test_memoised_step_is_the_rules_step_and_hands_out_copies():
    from narrow_road.study.referee import play_move, row_from_state, start_row

    cfg = GridConfig(n=5, bays=(2, 4))
    rng = np.random.default_rng(4)
    for _ in range(30):                      # random legal games: every memoised step = rules.advance
        s, row = initial_state(cfg, 1), start_row(cfg)
        while s.outcome[0] == 0:
            a = int(rng.choice(cfg.legal_actions(AGENT, int(s.agent[0]))))
            h = int(rng.choice(cfg.legal_actions(HUMAN, int(s.human[0]))))
            got = play_move(cfg, row, a, h)
            s = advance(cfg, s, a, h)
            assert got == row_from_state(s)
            got["outcome"] = 99               # the caller's copy, not the cache's
            row = play_move(cfg, row, a, h)
            assert row == row_from_state(s)


def test_wal_checkpoints_run_off_the_request_path(tmp_path):
    import gc
    import sqlite3

    url = f"sqlite:///{tmp_path / 'w.db'}"
    engine = db.connect(url, background_checkpoints=True)
    with engine.begin() as c:
        c.execute(db.meta.insert().values(key="k", value="x" * 100_000))
    wal, main = tmp_path / "w.db-wal", tmp_path / "w.db"
    assert wal.stat().st_size > 100_000 and main.stat().st_size < 100_000   # the commit did not checkpoint

    class Owner:
        pass
    owner = Owner()
    cp = db.WalCheckpointer(str(main), owner, every=0.02)
    t0 = time.time()
    # the count follows the checkpoint call: wait for both (the file can grow before the count does)
    while (main.stat().st_size < 100_000 or cp.checkpoints < 1) and time.time() - t0 < 5:
        time.sleep(0.02)
    assert main.stat().st_size > 100_000 and cp.checkpoints >= 1    # the thread copied the WAL in
    con = sqlite3.connect(main)
    assert con.execute("SELECT length(value) FROM meta WHERE key = 'k'").fetchone() == (100_000,)
    con.close()
    del owner
    gc.collect()
    cp._thread.join(timeout=2)
    assert not cp._thread.is_alive()                          # stops with its owner


# ---- other boards: the study's export format round trip ------------------------------------------------

def test_export_of_another_board_replays_and_fits_at_full_conformance(tmp_path):
    """A study on a 2 x 5 road with pull-over cells in columns 2 and 4: the JSON export names the board
    in each entry, `replay` reads every game on it at 100% conformance, `fit` fits a model of that board."""
    from narrow_road.cli import app as cli

    cfg = GridConfig(n=5, bays=(2, 4))
    pols = {s: make_agent(s, cfg) for s in ("careful", "aggressive")}
    config = StudyConfig(agents=["careful", "aggressive"], db_url=f"sqlite:///{tmp_path / 's.db'}", n=5, bays=(2, 4),
                         policies=pols, admin_token="a")
    app = create_app(config)
    client = TestClient(app)
    scripts = [["right", "down", "stay", "up"], [], ["stay", "right", "down", "stay", "stay", "up"]]
    logs = []
    for script in scripts:
        p = Participant(client)
        g = p.ready()
        assert (g["you"], g["agent"]) == ("a1", "a5")
        moves = []
        for k in range(60):
            if p.game["over"]:
                break
            a = script[k] if k < len(script) else "right"
            p.step(a if a in p.game["legal"] else "stay")
            moves.append((parse_action(AGENT, p.game["last"]["agent"]["action"]),
                          parse_action(HUMAN, p.game["last"]["you"]["action"])))
        assert p.game["over"]
        logs.append((moves, p.game))
    left = Participant(client)                      # a partial game: two moves, then the tab closes
    left.ready()
    left.step("stay")
    left.step("down" if "down" in left.game["legal"] else "stay")

    out = tmp_path / "study.json"
    write_export(app.state.study.engine, out)
    doc = json.loads(out.read_text())
    assert all((e["n"], e["bays"]) == (5, [2, 4]) for e in doc["all-games"].values())
    assert "careful" not in doc and "no table for board n=5" in doc["narrow_road"]["tables"]["careful"]

    ex = read_export(out)
    assert [(g.n, g.bays) for g in ex.games] == [(5, (2, 4))] * 4 and not ex.skipped
    for rec, (moves, final) in zip(ex.games, logs):
        s = replayed(cfg, moves)                     # the rules on the logged moves = what the server said
        assert rec.human_score == final["score"] == s.human_score[0] and rec.agent_score == s.agent_score[0]
    assert [g.game_id for g in ex.games if not g.scored] == [list(doc["all-games"])[3]]
    assert any(a == parse_action(HUMAN, "down") for a in ex.games[0].human_actions)   # used a bay

    res = CliRunner().invoke(cli, ["replay", str(out), "--json"])
    assert res.exit_code == 0, res.output
    c = json.loads(res.output)["conformance"]
    assert c["games"] == 3 and c["human_score_rate"] == c["agent_score_rate"] == c["outcome_rate"] == 1.0
    res = CliRunner().invoke(cli, ["fit", str(out), "--out", str(tmp_path / "m.json"), "--json"])
    assert res.exit_code == 0, res.output
    fit = json.loads(res.output)
    assert (fit["n"], fit["bays"], fit["games"]) == (5, [2, 4], 3)


def test_reader_reads_each_entry_on_its_own_board_and_skips_a_bad_board(tmp_path):
    """Entries without a board are the 2 x 6 study's (the original export's); a malformed board is skipped
    with its reason, the rest kept."""
    six = {"behavior": "x", "log": [None, {"red": "from: a1, action: right", "blue": "from: a6, action: left"}]}
    five = {"behavior": "y", "n": 5, "bays": [2, 4],
            "log": [None, {"red": "from: a1, action: right", "blue": "from: a5, action: left"},
                    {"red": "from: a2, action: down", "blue": "from: a4, action: stay"}]}
    doc = {"all-games": {"g6": six, "g5": five,
                         "bad-n": {**five, "n": 10**9}, "bad-bays": {**five, "bays": [9]},
                         "wrong-board": {**five, "bays": [3]}}}       # b2 has no pull-over cell here
    path = tmp_path / "mixed.json"
    path.write_text(json.dumps(doc))
    ex = read_export(path)
    assert [(g.game_id, g.n, g.bays, g.steps) for g in ex.games] == [("g6", 6, None, 1), ("g5", 5, (2, 4), 2)]
    reasons = {s.game_id: s.reason for s in ex.skipped}
    assert set(reasons) == {"bad-n", "bad-bays", "wrong-board"}
    assert "n must be a whole number of columns in 3..100" in reasons["bad-n"]
    assert "bays" in reasons["bad-bays"] and "9" in reasons["bad-bays"]


def test_raw_transactions_roll_back_and_drop_a_broken_connection(tmp_path):
    """db.Raw: an error inside a transaction rolls it back; a database error other than an integrity
    error drops the connection (e.g. the server restarted) instead of putting it back in the free list."""
    engine = db.connect(f"sqlite:///{tmp_path / 'r.db'}")
    raw = db.Raw(engine)
    put = raw.compile(db.meta.insert().values(key=bindparam("k"), value="v"))
    get = raw.compile(select(db.meta.c.value).where(db.meta.c.key == bindparam("k")))
    with pytest.raises(RuntimeError):
        with raw.begin() as c:
            c.run(put, k="a")
            raise RuntimeError("a 4xx after a write")
    assert len(raw._free) == 1                                  # kept: nothing wrong with the connection
    with raw.read() as c:
        assert c.one(get, k="a") is None                        # rolled back
    with raw.begin() as c:
        c.run(put, k="b")
    with pytest.raises(raw.IntegrityError):
        with raw.begin() as c:
            c.run(put, k="b")
    assert len(raw._free) == 1
    with pytest.raises(engine.dialect.dbapi.OperationalError):
        with raw.begin() as c:
            c.cur.execute("SELECT * FROM no_such_table")
    assert raw._free == []                                      # dropped
    with raw.read() as c:
        assert c.one(get, k="b") == {"value": "v"}              # a fresh connection serves the next one
