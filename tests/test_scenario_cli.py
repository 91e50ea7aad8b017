"""The `drive` and `fidelity` commands: table, --json, --out records, reproducibility, workers, errors."""
import json

import pytest
from typer.testing import CliRunner

from narrow_road.cli import app
from narrow_road.data.io import read_dataset
from narrow_road.scenario.fidelity import FIDELITY_COLUMNS
from narrow_road.scenario.evaluate import drive

runner = CliRunner()
RATES = ("success", "collision", "deadlock", "timeout", "agent_first")
MEANS = ("time_to_pass", "min_gap", "agent_score", "human_score")


def _drive_json(*args):
    r = runner.invoke(app, ["drive", "--json", *args])
    assert r.exit_code == 0, r.output
    return json.loads(r.output)


def test_drive_prints_a_table_of_every_measure():
    r = runner.invoke(app, ["drive", "--agent", "careful", "--driver", "pusher", "--episodes", "3", "--seed", "1"],
                      env={"COLUMNS": "200"})
    assert r.exit_code == 0, r.output
    flat = " ".join(r.output.split())
    assert "drive: careful vs pusher on passing-place, 3 episodes from seed 1" in flat
    lines = {ln.split("│")[1].strip().split(" [")[0]: ln.split("│")[2].strip()
             for ln in r.output.splitlines() if ln.count("│") == 3}   # the means carry their unit: "min_gap [m]"
    assert set(lines) == {*RATES, *MEANS}
    rows = drive("careful", "pusher", "passing-place", episodes=3, seed=1)
    k = sum(x["outcome"] == "passed" for x in rows)
    assert lines["success"].startswith(f"{k / 3:.3f} [")
    assert lines["agent_score"].startswith(f"{sum(x['agent_score'] for x in rows) / 3:.2f} [")


def test_drive_json_keys_and_counts_match_the_episodes():
    s = _drive_json("--agent", "push", "--driver", "pusher", "--preset", "shoulder", "--episodes", "3")
    assert set(s) == {"episodes", *RATES, *MEANS, "agent", "driver", "preset", "seed"}
    assert (s["agent"], s["driver"], s["preset"], s["seed"], s["episodes"]) == ("push", "pusher", "shoulder", 0, 3)
    for name in RATES:
        assert set(s[name]) == {"rate", "lo", "hi", "count"} and s[name]["lo"] <= s[name]["rate"] <= s[name]["hi"]
    for name in MEANS:
        assert set(s[name]) == {"mean", "lo", "hi", "n"}
    assert s["collision"]["count"] + s["deadlock"]["count"] == 3       # two drivers that never yield
    assert s["time_to_pass"]["n"] == 0 and s["time_to_pass"]["mean"] is None
    rows = drive("push", "pusher", "shoulder", episodes=3, seed=0)
    assert s["agent_score"]["mean"] == pytest.approx(sum(r["agent_score"] for r in rows) / 3)


def test_same_seed_same_summary_and_workers_agree():
    args = ("--agent", "bay-careful", "--driver", "mixed", "--episodes", "4", "--seed", "7")
    a = _drive_json(*args)
    assert _drive_json(*args) == a
    assert _drive_json(*args, "--workers", "2") == a
    assert _drive_json("--agent", "bay-careful", "--driver", "mixed", "--episodes", "4", "--seed", "8") != a


@pytest.mark.parametrize("suffix", [".jsonl", ".parquet"])
def test_drive_out_writes_records_the_dataset_reader_reads(tmp_path, suffix):
    out = tmp_path / f"episodes{suffix}"
    s = _drive_json("--agent", "careful", "--driver", "yielder", "--episodes", "3", "--seed", "2", "--out", str(out))
    assert s["out"] == str(out)
    ds = read_dataset(out)
    assert len(ds) == 3 and ds.skipped == []
    assert [g.extra["seed"] for g in ds] == [2, 3, 4]
    assert all(g.behavior == "careful" and g.n == 6 and g.bays == (4,) for g in ds)
    assert sum(g.agent_score for g in ds) / 3 == pytest.approx(s["agent_score"]["mean"])
    passed = sum(g.extra["outcome"] == "passed" for g in ds)
    assert passed == s["success"]["count"]


def test_drive_out_to_a_bad_suffix_fails_clearly(tmp_path):
    r = runner.invoke(app, ["drive", "--episodes", "1", "--out", str(tmp_path / "x.csv")])
    assert r.exit_code == 2 and "cannot write" in r.output


@pytest.mark.parametrize("args, expect", [
    (["--preset", "autobahn"], ["unknown scenario preset 'autobahn'", "passing-place", "shoulder", "passing-places"]),
    (["--agent", "nobody"], ["unknown agent SPEC 'nobody'", "careful", "sarl", "bay-careful"]),
    (["--driver", "speedster"], ["unknown driver 'speedster'", "yielder", "pusher", "tom", "mixed", "grid:SPEC"]),
    (["--driver", "grid:nobody"], ["unknown grid player 'nobody'", "push-wait"]),
    (["--driver", "pusher", "--driver-param", "speed=3"], ["no parameter 'speed'", "ttc_brake", "v0"]),
    (["--driver-param", "v0"], ["NAME=VALUE"]),
    (["--driver-param", "v0=fast"], ["not a number"]),
])
def test_drive_bad_input_gives_a_clear_error_and_nonzero_exit(args, expect):
    r = runner.invoke(app, ["drive", "--episodes", "1", *args], env={"COLUMNS": "400"})
    assert r.exit_code == 2, r.output
    flat = " ".join(r.output.split())
    for text in expect:
        assert text in flat


def test_fidelity_rows_pair_grid_and_continuous():
    r = runner.invoke(app, ["fidelity", "--agent", "careful", "--driver", "pusher", "--driver", "grid:push",
                            "--episodes", "2", "--grid-episodes", "20", "--json"])
    assert r.exit_code == 0, r.output
    rows = json.loads(r.output)
    assert [(x["driver"], x["source"]) for x in rows] == [("pusher", "grid"), ("pusher", "continuous"),
                                                          ("grid:push", "grid"), ("grid:push", "continuous")]
    for x in rows:
        assert set(x) == set(FIDELITY_COLUMNS)
        parts = x["collision"] + x["agent_first"] + x["human_first"] + x["no_pass"]
        assert parts == pytest.approx(1.0)          # the outcomes partition the episodes
    # the careful agent yields to the pusher in both worlds; vs the always-advancing grid:push too
    assert rows[0]["human_first"] == 1.0 and rows[1]["human_first"] == 1.0
    t = runner.invoke(app, ["fidelity", "--agent", "careful", "--driver", "pusher", "--episodes", "1",
                            "--grid-episodes", "5"])
    assert t.exit_code == 0, t.output
    for head in ("collision [0-1]", "no_pass [0-1]", "agent_score [game", "deferred_steps [env"):   # wide ones fold
        assert head in t.output, head
    bad = runner.invoke(app, ["fidelity", "--driver", "speedster", "--episodes", "1"])
    assert bad.exit_code == 2 and "unknown driver" in bad.output


def test_fidelity_lifting_flags_compare_the_old_lifting():
    base = ["fidelity", "--agent", "sarl", "--driver", "pusher", "--episodes", "10", "--grid-episodes", "20", "--json"]
    new = json.loads(runner.invoke(app, base).output)
    old = runner.invoke(app, base + ["--view", "cells", "--lookahead", "0", "--no-envelope"])
    assert old.exit_code == 0, old.output
    old = json.loads(old.output)
    assert new[1]["source"] == old[1]["source"] == "continuous"
    assert new[1]["collision"] == 0.0 and old[1]["collision"] > 0.0     # SARL's last-moment yield needs the new lifting
    bad = runner.invoke(app, ["fidelity", "--view", "sideways", "--episodes", "1"])
    assert bad.exit_code == 2 and "view" in bad.output
