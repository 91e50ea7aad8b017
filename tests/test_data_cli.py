"""`narrow-road replay` and `narrow-road convert` through typer's CliRunner."""
from __future__ import annotations

import json

from typer.testing import CliRunner

from narrow_road.cli import app
from narrow_road.data.io import read_dataset

from test_data_study import BAD, entry, write

runner = CliRunner()


def test_replay_json_on_the_shared_export(study_export):
    r = runner.invoke(app, ["replay", str(study_export), "--json"])
    assert r.exit_code == 0, r.output
    d = json.loads(r.stdout)
    c = d["conformance"]
    assert c["human_score"] == c["games"] == c["outcome"] and c["agent_score"] >= 0.96 * c["games"]
    assert len(d["games"]) == c["games"] and {b["behavior"] for b in d["by_behavior"]}
    assert all(s["reason"] == "no log" for s in d["skipped"])


def test_replay_table_lists_games_skipped_and_summary(tmp_path):
    p = write(tmp_path, {"good": entry(), "jump": BAD["jump"][0], "nolog": BAD["no-log"][0]})
    r = runner.invoke(app, ["replay", str(p)], env={"COLUMNS": "200"})
    assert r.exit_code == 0, r.output
    out = r.stdout
    assert "good" in out and "does not follow" in out and "no log" in out
    assert "per behavior" in out and "conformance: human score 1/1" in out


def test_convert_then_replay_the_dataset(study_export, tmp_path):
    for suffix in (".jsonl", ".parquet"):
        out = tmp_path / f"study{suffix}"
        r = runner.invoke(app, ["convert", str(study_export), "--out", str(out), "--json"])
        assert r.exit_code == 0, r.output
        info = json.loads(r.stdout)
        ds = read_dataset(out)
        assert info["games"] == len(ds) and info["skipped"] == len(ds.skipped)
        a = json.loads(runner.invoke(app, ["replay", str(out), "--json"]).stdout)
        b = json.loads(runner.invoke(app, ["replay", str(study_export), "--json"]).stdout)
        assert a["conformance"] == b["conformance"] and a["games"] == b["games"]


def test_bad_files_exit_2_with_a_clear_error(tmp_path):
    (tmp_path / "x.json").write_text("[]")
    for args, want in ((["replay", str(tmp_path / "missing.json")], "no such file"),
                       (["replay", str(tmp_path / "x.json")], "top level is a JSON list"),
                       (["replay", str(tmp_path / "missing.jsonl")], "no such file"),
                       (["convert", str(tmp_path / "x.json"), "--out", str(tmp_path / "o.jsonl")], "top level"),
                       (["convert", str(tmp_path / "x.json"), "--out", str(tmp_path / "o.csv")], ".jsonl or .parquet")):
        r = runner.invoke(app, args)
        assert r.exit_code == 2, (args, r.output)
        assert want in " ".join(r.output.split()), (args, r.output)
    assert not (tmp_path / "o.jsonl").exists()
