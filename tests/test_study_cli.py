"""``narrow-road study serve`` / ``study export``: one-line errors, exports by suffix, no overwrite."""
from __future__ import annotations

import json

from starlette.testclient import TestClient
from typer.testing import CliRunner

from _study_helpers import Participant
from narrow_road.cli import app as cli
from narrow_road.study.app import StudyConfig, create_app


def run(*args):
    return CliRunner().invoke(cli, [str(a) for a in args])


def one_line_error(res, phrase):
    assert res.exit_code != 0
    assert phrase in res.output, res.output
    # one error (rich may wrap a long one at the console width), no traceback
    assert "Traceback" not in res.output and res.output.count("error:") == 1, res.output
    assert res.output.startswith("error:"), res.output


def test_serve_rejects_bad_input_in_one_line(tmp_path):
    one_line_error(run("study", "serve", "--agent", "nobody", "--db", f"sqlite:///{tmp_path}/s.db"),
                   "unknown agent SPEC 'nobody'")
    one_line_error(run("study", "serve", "--agent", "careful", "--assign", "fair", "--db", f"sqlite:///{tmp_path}/s.db"),
                   "--assign must be one of balanced, random")
    one_line_error(run("study", "serve", "--agent", "careful", "--db", "mysql+nodriver://x/y"), "database")
    one_line_error(run("study", "serve", "--agent", "careful", "--bays", "9", "--db", f"sqlite:///{tmp_path}/s.db"),
                   "bays")
    one_line_error(run("study", "serve", "--agent", "careful", "--move-seconds", "0"), "--move-seconds must be > 0")


def test_export_by_suffix_and_never_over_a_file(tmp_path):
    url = f"sqlite:///{tmp_path / 'study.db'}"
    client = TestClient(create_app(StudyConfig(agents=["careful"], db_url=url)))
    p = Participant(client)
    p.ready()
    p.play()
    res = run("study", "export", "--db", url, "--out", tmp_path / "e.json", "--json")
    assert res.exit_code == 0, res.output
    assert json.loads(res.output)["finished"] == 1
    doc = json.loads((tmp_path / "e.json").read_text())
    assert list(doc["all-games"].values())[0]["behavior"] == "careful" and "careful" in doc
    res = run("replay", tmp_path / "e.json")
    assert res.exit_code == 0 and "human score 1/1 (100.0%)" in res.output, res.output
    one_line_error(run("study", "export", "--db", url, "--out", tmp_path / "e.json"), "exists (use --force")
    assert run("study", "export", "--db", url, "--out", tmp_path / "e.json", "--force").exit_code == 0
    assert run("study", "export", "--db", url, "--out", tmp_path / "e.jsonl").exit_code == 0
    assert run("convert", tmp_path / "e.jsonl", "--out", tmp_path / "f.parquet").exit_code == 0
    one_line_error(run("study", "export", "--db", url, "--out", tmp_path / "e.csv"), "use a .json")
    one_line_error(run("study", "export", "--db", f"sqlite:///{tmp_path}/none.db", "--out", tmp_path / "x.json"),
                   "no such database file")


def test_worker_processes_get_the_same_study(monkeypatch, tmp_path):
    """`--workers N`: each uvicorn worker builds its app from the settings in the environment."""
    from narrow_road.study import server

    config = StudyConfig(agents=["careful", "aggressive"], db_url=f"sqlite:///{tmp_path / 's.db'}", bays=(2, 4),
                         move_seconds=7.5, admin_token="tok", seed=3, assign="random")
    back = server.config_from_json(server.config_to_json(config))
    assert back == config
    monkeypatch.setenv(server.ENV, server.config_to_json(config))
    client = TestClient(server.app_from_env())
    assert client.get("/api/config").json()["bays"] == [2, 4]
    assert client.get("/api/admin/summary", headers={"X-Admin-Token": "tok"}).status_code == 200
