"""The atomic writer and the output guard (narrow_road.files): symlinks, FIFOs and devices, umask, no
temporaries left behind, a killed run's leftovers cleaned, no overwriting of inputs or shipped files,
and a re-run report that does not mix two runs."""
from __future__ import annotations

import json
import os
import stat
import subprocess
import sys
from pathlib import Path
from types import SimpleNamespace

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from typer.testing import CliRunner

from narrow_road.cli import app
from narrow_road.experiments.report import _write
from narrow_road.files import (PACKAGE_DIR, SHIPPED_POLICIES, TMP_SUFFIX, OutputError, atomic_writer,
                               check_output, leftover_temporaries, write_atomic)


def _temps(folder: Path) -> list[str]:
    return sorted(p.name for p in folder.iterdir() if p.name.endswith(TMP_SUFFIX) or p.name.endswith(".tmp"))


def test_writes_through_a_symlink_to_its_target(tmp_path):
    target = tmp_path / "real" / "data.json"
    target.parent.mkdir()
    target.write_text("old")
    link = tmp_path / "link.json"
    link.symlink_to(target)
    write_atomic(link, "new")
    assert link.is_symlink() and os.readlink(link) == str(target)
    assert target.read_text() == "new" and link.read_text() == "new"
    assert not _temps(tmp_path) and not _temps(target.parent)


def test_a_dangling_symlink_creates_its_target(tmp_path):
    link = tmp_path / "out.json"
    link.symlink_to(tmp_path / "made.json")
    write_atomic(link, b"x")
    assert link.is_symlink() and (tmp_path / "made.json").read_bytes() == b"x"


def test_refuses_fifo_folder_and_device(tmp_path):
    fifo = tmp_path / "pipe"
    os.mkfifo(fifo)
    with pytest.raises(OutputError, match="FIFO"):
        write_atomic(fifo, "x")
    assert stat.S_ISFIFO(fifo.stat().st_mode)           # still the FIFO, nothing replaced it
    with pytest.raises(OutputError, match="folder"):
        write_atomic(tmp_path, "x")
    with pytest.raises(OutputError, match="character device"):
        write_atomic("/dev/null", "x")
    link = tmp_path / "to-null"
    link.symlink_to("/dev/null")
    with pytest.raises(OutputError, match="a link to /dev/null"):
        write_atomic(link, "x")
    assert not _temps(tmp_path)


@pytest.mark.parametrize("umask, mode", [(0o022, 0o644), (0o077, 0o600), (0o002, 0o664)])
def test_new_files_follow_the_umask_and_old_ones_keep_their_mode(tmp_path, umask, mode):
    old = os.umask(umask)
    try:
        write_atomic(tmp_path / "new.txt", "x")
        keep = tmp_path / "keep.txt"
        keep.write_text("a")
        os.chmod(keep, 0o640)
        write_atomic(keep, "b")
    finally:
        os.umask(old)
    assert stat.S_IMODE((tmp_path / "new.txt").stat().st_mode) == mode
    assert stat.S_IMODE(keep.stat().st_mode) == 0o640 and keep.read_text() == "b"


@settings(max_examples=40, deadline=None)
@given(old=st.binary(max_size=200), new=st.binary(max_size=2000), fail_after=st.integers(0, 3))
def test_an_error_leaves_the_old_file_and_no_temporary(tmp_path_factory, old, new, fail_after):
    d = tmp_path_factory.mktemp("w")
    target = d / "f.bin"
    target.write_bytes(old)
    with pytest.raises(RuntimeError):
        with atomic_writer(target, "wb") as f:
            for i in range(fail_after):
                f.write(new)
            raise RuntimeError("disk on fire")
    assert target.read_bytes() == old and not _temps(d)
    write_atomic(target, new)
    assert target.read_bytes() == new and not _temps(d)


def test_keyboard_interrupt_leaves_no_temporary(tmp_path):
    with pytest.raises(KeyboardInterrupt):
        with atomic_writer(tmp_path / "f.txt") as f:
            f.write("half")
            raise KeyboardInterrupt
    assert not (tmp_path / "f.txt").exists() and not _temps(tmp_path)


def test_a_killed_runs_leftovers_are_recognised_and_cleaned_by_the_next_write(tmp_path):
    dead = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"], capture_output=True,
                          text=True).stdout.strip()
    stale = tmp_path / f".out.json.{dead}.abcd1234{TMP_SUFFIX}"
    stale.write_text("partial")
    alive = tmp_path / f".out.json.1.beef0000{TMP_SUFFIX}"     # pid 1 runs: another writer's, kept
    alive.write_text("in progress")
    other = tmp_path / f".other.json.{dead}.abcd1234{TMP_SUFFIX}"
    other.write_text("another path's")
    assert leftover_temporaries(tmp_path / "out.json") == [stale]
    write_atomic(tmp_path / "out.json", "{}")
    assert not stale.exists() and alive.exists() and other.exists()


def test_a_killed_writer_leaves_a_recognisable_temporary(tmp_path):
    code = ("import os, sys; from narrow_road.files import atomic_writer\n"
            "with atomic_writer(sys.argv[1]) as f:\n    f.write('half'); f.flush(); os._exit(9)\n")
    env = {**os.environ, "PYTHONPATH": str(Path(__file__).resolve().parents[1])}
    r = subprocess.run([sys.executable, "-c", code, str(tmp_path / "r.json")], env=env)
    assert r.returncode == 9 and not (tmp_path / "r.json").exists()
    (left,) = _temps(tmp_path)
    assert left.startswith(".r.json.") and left.endswith(TMP_SUFFIX)
    write_atomic(tmp_path / "r.json", "whole")
    assert _temps(tmp_path) == [] and (tmp_path / "r.json").read_text() == "whole"


def test_check_output_refuses_inputs_and_shipped_files(tmp_path):
    x = tmp_path / "x.json"
    x.write_text("{}")
    with pytest.raises(OutputError, match="input"):
        check_output(x, [x])
    link = tmp_path / "alias.json"
    link.symlink_to(x)
    with pytest.raises(OutputError, match="input"):
        check_output(link, [x])
    assert check_output(x, [x], force=True) == x
    assert check_output(tmp_path / "y.json", [x]) == tmp_path / "y.json"
    shipped = next(p for p in PACKAGE_DIR.rglob("*.json"))
    with pytest.raises(OutputError, match="ships with narrow-road"):
        check_output(shipped)
    if SHIPPED_POLICIES.is_dir():
        existing = next(p for p in SHIPPED_POLICIES.iterdir() if p.is_dir())
        with pytest.raises(OutputError, match="ships with narrow-road"):
            check_output(existing, folder=True)
        check_output(SHIPPED_POLICIES / "a-new-name-nobody-ships", folder=True)   # a new name is fine
    with pytest.raises(OutputError, match="input"):                                 # a folder holding an input
        check_output(tmp_path, [x], folder=True)


def test_cli_refuses_its_own_input_and_a_shipped_file_with_one_line(tmp_path):
    runner = CliRunner()
    x = tmp_path / "games.json"
    x.write_text('{"precious": true}')
    r = runner.invoke(app, ["fit", str(x), "--out", str(x)])
    assert r.exit_code != 0 and "input" in r.output and "Traceback" not in r.output
    assert x.read_text() == '{"precious": true}'
    m = tmp_path / "model.json"
    m.write_text("{}")
    r = runner.invoke(app, ["solve", "--model", str(m), "--beta", "1", "--out", str(m)])
    assert r.exit_code != 0 and "input" in r.output and m.read_text() == "{}"
    shipped = PACKAGE_DIR / "data" / "study-fit.json"
    before = shipped.read_bytes()
    r = runner.invoke(app, ["calibrate", str(x), "--out", str(shipped)])
    assert r.exit_code != 0 and "ships with narrow-road" in r.output
    assert shipped.read_bytes() == before
    fifo = tmp_path / "pipe.jsonl"
    os.mkfifo(fifo)
    r = runner.invoke(app, ["collect", "--out", str(fifo)])
    assert r.exit_code != 0 and "FIFO" in r.output and stat.S_ISFIFO(fifo.stat().st_mode)


def _builder(out: Path, files: dict, md: str = "# r"):
    return SimpleNamespace(out=out, files=files, collected=None, numbers={}, sections={"a": "ok"}, md=[md])


def test_a_rerun_report_removes_only_what_the_earlier_one_listed(tmp_path):
    _write(_builder(tmp_path, {"a.csv": b"1", "figures/old.png": b"png", "only-first.csv": b"x"}))
    (tmp_path / "my-notes.txt").write_text("mine")
    res = _write(_builder(tmp_path, {"a.csv": b"2", "figures/new.png": b"png2"}, md="# second"))
    names = sorted(p.relative_to(tmp_path).as_posix() for p in tmp_path.rglob("*") if p.is_file())
    assert names == ["a.csv", "figures/new.png", "my-notes.txt", "numbers.json", "report.md"]
    assert json.loads((tmp_path / "numbers.json").read_text())["files"] == \
        ["a.csv", "figures/new.png", "numbers.json", "report.md"]
    assert res.report.read_text() == "# second\n"
    # a listed path that escapes the folder is never touched
    outside = tmp_path.parent / "outside.txt"
    outside.write_text("keep")
    nums = json.loads((tmp_path / "numbers.json").read_text())
    (tmp_path / "numbers.json").write_text(json.dumps({**nums, "files": nums["files"] + ["../outside.txt"]}))
    _write(_builder(tmp_path, {"a.csv": b"3"}))
    assert outside.read_text() == "keep" and not (tmp_path / "figures").exists()
