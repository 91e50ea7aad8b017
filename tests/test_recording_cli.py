"""`narrow-road record --grid`: writes a finalised file with the episodes, prints where and how to play it."""
from __future__ import annotations

import json


from typer.testing import CliRunner

from narrow_road.cli import app
from narrow_road.grid.rules import ADVANCE
from narrow_road.recording.stream import read_recording
from narrow_road.registry import register_agent, register_humans

from _recording_policies import Always, FailAt, RandomLegal


register_agent("rec-test-random", help="recording tests")(lambda cfg, **kw: RandomLegal())
register_agent("rec-test-crash", help="recording tests")(lambda cfg, **kw: FailAt(1))
register_humans("rec-test-advance", help="recording tests")(lambda cfg, **kw: Always(ADVANCE))

runner = CliRunner()


def test_record_grid_writes_the_file(tmp_path):
    out = tmp_path / "recordings" / "demo.rrd"
    r = runner.invoke(app, ["record", "--grid", "--agent", "rec-test-random", "--driver", "rec-test-advance",
                            "--episodes", "3", "--seed", "2", "--bays", "3,4", "--out", str(out), "--json"])
    assert r.exit_code == 0, r.output
    doc = json.loads(r.stdout)
    assert doc["path"] == str(out) and doc["command"] == f"rerun {out}"
    assert [e["episode"] for e in doc["episodes"]] == [0, 1, 2]
    got = read_recording(out)
    for e in doc["episodes"]:
        assert got[f"/episode/{e['episode']}/scene/agent"].rows() == e["steps"] + 1
    assert "/world/board/bays" in got


def test_record_table_output_names_file_and_command(tmp_path):
    out = tmp_path / "t.rrd"
    r = runner.invoke(app, ["record", "--grid", "--agent", "rec-test-random", "--driver", "rec-test-advance",
                            "--episodes", "1", "--out", str(out)])
    assert r.exit_code == 0, r.output
    assert "rerun" in r.stdout and out.name in r.stdout.replace("\n", "")
    assert out.is_file()


def test_record_errors(tmp_path):
    out = tmp_path / "bad.rrd"
    r = runner.invoke(app, ["record", "--grid", "--agent", "no-such-agent", "--driver", "rec-test-advance",
                            "--out", str(out)])
    assert r.exit_code == 2 and "unknown agent SPEC" in r.output and "rec-test-random" in r.output
    assert not out.exists()
    r = runner.invoke(app, ["record", "--grid", "--agent", "rec-test-random", "--driver", "rec-test-advance",
                            "--out", str(tmp_path / "bad.txt")])
    assert r.exit_code == 2 and ".rrd" in r.output
    r = runner.invoke(app, ["record", "--grid", "--agent", "rec-test-random", "--driver", "rec-test-advance",
                            "--bays", "x", "--out", str(out)])
    assert r.exit_code == 2 and "--bays" in r.output


def test_record_failure_leaves_a_finalised_file(tmp_path):
    out = tmp_path / "crash.rrd"
    r = runner.invoke(app, ["record", "--grid", "--agent", "rec-test-crash", "--driver", "rec-test-advance",
                            "--episodes", "2", "--out", str(out)])
    assert r.exit_code == 2 and "recording failed" in r.output and "crash.partial.rrd" in r.output
    assert not out.exists()            # a failed run's file is the partial one, beside --out
    got = read_recording(tmp_path / "crash.partial.rrd")
    assert got["/episode/0/scene/agent"].times["step"] == [0, 1]
    assert got["/run/error"].static == 1


def test_record_scenario_writes_the_file(tmp_path):
    import pytest
    pytest.importorskip("narrow_road.scenario.evaluate")
    out = tmp_path / "s.rrd"
    r = runner.invoke(app, ["record", "--agent", "bay-careful", "--driver", "yielder", "--preset", "shoulder",
                            "--episodes", "1", "--seed", "3", "--out", str(out), "--json"])
    assert r.exit_code == 0, r.output
    doc = json.loads(r.stdout)
    assert doc["kind"] == "scenario" and doc["episodes"][0]["seed"] == 3
    got = read_recording(out)
    assert got["/episode/0/scene/cells/human"].rows() == doc["episodes"][0]["steps"] + 1
    assert "/world/road/markings" in got
    for bad, msg in ((["--driver", "no-such-driver"], "unknown driver"), (["--preset", "nowhere"], "preset")):
        args = ["record", "--agent", "bay-careful", "--driver", "yielder", "--out", str(tmp_path / "b.rrd")]
        argv = list(args)
        if bad[0] in argv:
            argv[argv.index(bad[0]) + 1] = bad[1]
        else:
            argv += bad
        r = runner.invoke(app, argv)
        assert r.exit_code == 2 and msg in r.output, r.output
        assert not (tmp_path / "b.rrd").exists()


def test_ctrl_c_during_record_keeps_the_good_recording(tmp_path, monkeypatch):
    """Ctrl-C half way through `record --out good.rrd`: good.rrd stays as it was, the partial run is
    finalised beside it as good.partial.rrd, one line on stderr, exit 130."""
    from typer.testing import CliRunner

    import narrow_road.recording.grid as rgrid
    from narrow_road.cli import app
    out = tmp_path / "good.rrd"
    args = ["record", "--agent", "careful", "--driver", "mixed", "--grid", "--episodes", "3", "--out", str(out)]
    r = CliRunner().invoke(app, args)
    assert r.exit_code == 0, r.output
    good = out.read_bytes()
    real = rgrid.record_grid_episodes

    def interrupted(rec, *a, progress=None, **kw):
        real(rec, *a[:3], 1, *a[4:], **kw)         # one episode logged, then Ctrl-C
        raise KeyboardInterrupt
    monkeypatch.setattr(rgrid, "record_grid_episodes", interrupted)
    r = CliRunner().invoke(app, args)
    assert r.exit_code == 130 and "interrupted" in r.output and "Traceback" not in r.output
    assert out.read_bytes() == good
    assert (tmp_path / "good.partial.rrd").is_file()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["good.partial.rrd", "good.rrd"]
