"""open_recording: one stream per file, always finalised (footer), blueprint inside, atomic name."""
from __future__ import annotations

import subprocess
import sys

import pytest
import rerun as rr
from rerun.chunk import RrdReader

from narrow_road.recording.blueprint import default_blueprint, grid_blueprint
from narrow_road.recording.stream import RUN_ERROR, open_recording, read_recording


def _log_steps(rec, entity, n):
    for t in range(n):
        rec.set_time("step", sequence=t)
        rec.log(entity, rr.Scalars(float(t)))


def test_file_is_finalised_and_has_the_rows(tmp_path):
    p = tmp_path / "a.rrd"
    with open_recording(p, app_id="t") as rec:
        assert not p.exists()  # written under a temporary name until the block ends
        _log_steps(rec, "x/y", 5)
    RrdReader(p).store()  # raises on a file without footer
    got = read_recording(p)
    assert got["/x/y"].times["step"] == [0, 1, 2, 3, 4]
    assert "log_time" not in got["/x/y"].times  # wall clock off by default
    assert [f.name for f in tmp_path.iterdir()] == ["a.rrd"]  # no temp file left


def test_failing_run_leaves_a_finalised_partial_file_and_the_good_one_untouched(tmp_path):
    p = tmp_path / "fail.rrd"
    with open_recording(p) as rec:             # a good recording first
        _log_steps(rec, "good", 4)
    good = p.read_bytes()
    for exc in (ZeroDivisionError, KeyboardInterrupt):   # an error, or Ctrl-C
        with pytest.raises(exc):
            with open_recording(p) as rec:
                _log_steps(rec, "x", 3)
                raise exc()
        assert p.read_bytes() == good          # the good recording is not replaced by a partial one
        part = tmp_path / "fail.partial.rrd"
        RrdReader(part).store()
        got = read_recording(part, with_text=False)
        assert got["/x"].rows() == 3 and "/good" not in got
        assert got["/" + RUN_ERROR].static == 1
        assert sorted(f.name for f in tmp_path.iterdir()) == ["fail.partial.rrd", "fail.rrd"]


def test_a_file_depends_on_the_seed_only(tmp_path):
    """Two runs of one recording: the same recording id and the same rows, times and values."""
    from narrow_road.grid.rules import GridConfig
    from narrow_road.recording.grid import record_grid_episodes
    from narrow_road.registry import make_agent, make_humans
    cfg = GridConfig()
    stores = []
    for name in ("one", "two"):
        d = tmp_path / name
        with open_recording(d / "g.rrd", description="record --grid --seed 3") as rec:
            record_grid_episodes(rec, cfg, make_agent("careful", cfg), make_humans("mixed", cfg), 2, 3)
        r = RrdReader(d / "g.rrd")
        rows = []
        for chunk in r.store().stream():
            rb = chunk.to_record_batch()
            cols = sorted(n for n in rb.schema.names if n not in ("rerun.controls.RowId",) and "RowId" not in n)
            rows.append((chunk.entity_path, chunk.is_static, [(c, rb.column(c).to_pylist()) for c in cols]))
        stores.append((r.recordings()[0].recording_id, sorted(rows, key=repr)))
    assert stores[0][0] == stores[1][0]
    assert stores[0][1] == stores[1][1]


def test_unfinalised_file_is_reported(tmp_path):
    # a process killed before disconnecting leaves a file without footer: read_recording says so
    p = tmp_path / "raw.rrd"
    code = ("import os, uuid, rerun as rr\n"
            f"rec = rr.RecordingStream('t', recording_id=uuid.uuid4()); rec.save({str(p)!r})\n"
            "rec.set_time('step', sequence=0); rec.log('x', rr.Scalars(1.0)); rec.flush(); os._exit(0)\n")
    subprocess.run([sys.executable, "-c", code], check=True, timeout=60)
    with pytest.warns(Warning, match="no footer"), pytest.raises(ValueError, match="not a finalised"):
        read_recording(p)


def test_two_files_at_once_are_independent(tmp_path):
    a, b = tmp_path / "a.rrd", tmp_path / "b.rrd"
    with open_recording(a) as ra, open_recording(b) as rb:
        _log_steps(ra, "only/a", 2)
        _log_steps(rb, "only/b", 4)
    ga, gb = read_recording(a), read_recording(b)
    assert "/only/a" in ga and "/only/b" not in ga
    assert "/only/b" in gb and "/only/a" not in gb
    assert gb["/only/b"].rows() == 4
    ids = {RrdReader(a).recordings()[0].recording_id, RrdReader(b).recordings()[0].recording_id}
    assert len(ids) == 2        # ids are derived from the file name too


def test_description_is_logged(tmp_path):
    p = tmp_path / "d.rrd"
    with open_recording(p, description="narrow-road record --agent x") as rec:
        _log_steps(rec, "x", 1)
    got = read_recording(p)
    assert got["/run/info"].static == 1 and "/run/error" not in got
    with open_recording(tmp_path / "e.rrd") as rec:
        _log_steps(rec, "x", 1)
    assert "/run/info" not in read_recording(tmp_path / "e.rrd")


def test_blueprint_is_sent_into_the_file(tmp_path):
    p = tmp_path / "bp.rrd"
    with open_recording(p, app_id="narrow-road-test", blueprint=grid_blueprint(3, 6)) as rec:
        _log_steps(rec, "episode/0/series/scores/agent", 2)
    r = RrdReader(p)
    assert len(r.blueprints()) == 1
    assert r.blueprints()[0].application_id == r.recordings()[0].application_id == "narrow-road-test"


def test_bad_paths_and_blueprint_args(tmp_path):
    with pytest.raises(ValueError, match=r"\.rrd"):
        with open_recording(tmp_path / "x.txt"):
            pass
    with pytest.raises(ValueError, match="at least one episode"):
        default_blueprint([])
    with pytest.raises(FileNotFoundError):
        read_recording(tmp_path / "missing.rrd")
