"""The README speed table's generator (scripts/speed_table.py) and the benches' JSON rows (scripts/benchjson.py),
on small fake results files: no test here runs a benchmark."""
from __future__ import annotations

import importlib.util
import json
from pathlib import Path

import pytest

SCRIPTS = Path(__file__).resolve().parents[1] / "scripts"


def _load(name):
    spec = importlib.util.spec_from_file_location(name, SCRIPTS / f"{name}.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


st = _load("speed_table")
bj = _load("benchjson")


def _row(id, ours, peer=None, ratio=None, load=1.0, what="a thing", units="env steps/s", target=None,
         peer_name="peer-env"):
    return {"id": id, "what": what, "units": units, "better": "higher", "ours": ours, "peer": peer,
            "peer_name": peer_name if peer is not None else None, "ratio": ratio, "target": target, "load": load,
            "extra": {}}


def _run(rows, commit="aaaa", bench="bench_scenario", quick=False, date="2026-12-17T01:00:00+00:00", dirty=False):
    return {"schema": 1, "bench": bench, "argv": [], "commit": commit, "dirty": dirty, "date": date, "quick": quick,
            "seconds": 1.0, "cpus": 2, "load_start": [1, 1, 1], "load_end": [1, 1, 1], "rows": rows}


README = "# project\n\nintro | with a pipe\n\n## Speed\n<!-- speed-table:begin -->\nold table\n" \
         "<!-- speed-table:end -->\n\nafter the table\n"


def _files(tmp_path, runs, readme=README):
    res, rd = tmp_path / "speed-results.json", tmp_path / "README.md"
    res.write_text(json.dumps({"schema": 1, "runs": runs}))
    rd.write_text(readme)
    return res, rd


def test_min_max_over_the_last_three_runs_at_the_newest_commit():
    runs = [_run([_row("x", 999.0, 1.0, 999.0, load=9.0)], commit="old"),       # another commit: not used
            _run([_row("x", 50.0, 10.0, 5.0, load=0.5)], commit="new"),          # 4th from the end: dropped
            _run([_row("x", 100.0, 10.0, 10.0, load=1.5)], commit="new"),
            _run([_row("x", 120.0, 12.0, 10.0, load=1.0), _row("y", 3.0)], commit="new"),
            _run([_row("x", 110.0, 10.0, 11.0, load=2.0)], commit="new")]
    (x, y) = st.table_rows(runs)
    assert x["id"] == "x" and x["n"] == 3 and x["commit"] == "new"
    assert x["ours"] == (100.0, 120.0) and x["peer"] == (10.0, 12.0)
    assert x["ratio"] == (10.0, 11.0) and x["load"] == (1.0, 2.0)
    assert y["n"] == 1 and y["ours"] == (3.0, 3.0) and y["peer"] == (None, None)
    text = st.render(runs)
    line = next(ln for ln in text.splitlines() if ln.startswith("| `x`"))
    cells = [c.strip() for c in line.strip("|").split("|")]
    assert cells[3] == "100-120" and cells[4] == "peer-env: 10.0-12.0" and cells[5] == "10.0-11.0x"
    assert cells[7] == "1.0-2.0" and cells[8] == "3 @new"


def test_a_newer_commit_starts_over_and_full_runs_beat_quick_ones():
    runs = [_run([_row("x", 1.0)], commit="a"), _run([_row("x", 2.0)], commit="a"),
            _run([_row("x", 7.0)], commit="b", quick=True), _run([_row("x", 8.0)], commit="b"),
            _run([_row("x", 9.0)], commit="b", quick=True)]
    (x,) = st.table_rows(runs)
    assert x["commit"] == "b" and x["n"] == 1 and x["ours"] == (8.0, 8.0) and not x["quick"]
    (q,) = st.table_rows(runs[2:3] + runs[4:])
    assert q["quick"] and q["n"] == 2 and "2 quick @b" in st.render(runs[2:3] + runs[4:])
    (d,) = st.table_rows(runs + [_run([_row("x", 5.0)], commit="b", dirty=True)])
    assert d["commit"] == "b+dirty" and d["n"] == 1


def test_targets_and_number_formats():
    runs = [_run([_row("t", v, target=">= 100000"), _row("r", 1.0, 4.0, 0.25, target="ratio >= 0.5")])
            for v in (96_000.0, 117_000.0)]
    t, r = st.table_rows(runs)
    assert st._target_cell(t) == ">= 100k: met 1/2" and st._target_cell(r) == "ratio >= 0.5: missed"
    assert st.fmt_range(96_000, 117_000) == "96-117k"
    assert st.fmt_range(5.3e6, 6.2e6) == "5.30-6.20 M"
    assert st.fmt_range(0.054, 0.067) == "0.0540-0.0670"
    assert st.fmt_range(1700, 1700) == "1,700" and st.fmt_range(None, None) == "-"
    with pytest.raises(ValueError):
        st.parse_target("about 5")


def test_render_writes_only_between_the_markers_and_check_sees_staleness(tmp_path, capsys):
    res, rd = _files(tmp_path, [_run([_row("x", 10.0, 5.0, 2.0, what="a | piped what")])])
    assert st.main(["--check", "--readme", str(rd), "--results", str(res)]) == 1
    assert "stale" in capsys.readouterr().err
    assert st.main(["--render", "--readme", str(rd), "--results", str(res)]) == 0
    text = rd.read_text()
    before, after = README.split("old table\n")
    assert text.startswith(before) and text.endswith(after)
    assert "a \\| piped what" in text and "old table" not in text
    assert st.main(["--check", "--readme", str(rd), "--results", str(res)]) == 0
    assert st.main(["--render", "--readme", str(rd), "--results", str(res)]) == 0 and rd.read_text() == text
    # one more run in the results: the table is stale again
    st.append_run(res, _run([_row("x", 12.0, 5.0, 2.4)]))
    assert st.main(["--check", "--readme", str(rd), "--results", str(res)]) == 1


def test_markers_missing_or_doubled_is_a_one_line_error(tmp_path, capsys):
    for readme in ("# no markers\n", README + README):
        res, rd = _files(tmp_path, [_run([_row("x", 1.0)])], readme)
        assert st.main(["--render", "--readme", str(rd), "--results", str(res)]) == 2
        err = capsys.readouterr().err
        assert err.startswith("error: ") and err.count("\n") == 1 and "speed-table:begin" in err
        assert rd.read_text() == readme


@pytest.mark.parametrize("content, says", [
    ("{not json", "not JSON (line 1"),
    ('{"rows": []}', "not a speed-results file"),
    ('{"runs": [{"bench": "b", "date": "d", "rows": [{"id": "x", "what": "w", "units": "u", "ours": "fast"}]}]}',
     "run 1 (b), row 1 (x): 'ours' must be a number or null"),
    ('{"runs": [{"bench": "b", "date": "d", "rows": [{"id": "x", "what": "w", "units": "u", "ours": 1, '
     '"target": "soon"}]}]}', "target 'soon'"),
])
def test_a_bad_results_file_gives_a_one_line_error(tmp_path, capsys, content, says):
    res, rd = _files(tmp_path, [])
    res.write_text(content)
    assert st.main(["--render", "--readme", str(rd), "--results", str(res)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: ") and err.count("\n") == 1 and says in err, err
    assert rd.read_text() == README
    assert st.main(["--check", "--readme", str(rd), "--results", str(tmp_path / "missing.json")]) == 2
    assert "no such results file" in capsys.readouterr().err


def test_append_is_atomic_and_keeps_the_file_on_a_bad_run(tmp_path):
    from narrow_road.files import leftover_temporaries
    res = tmp_path / "sub" / "speed-results.json"
    st.append_run(res, _run([_row("x", 1.0)]))
    st.append_run(res, _run([_row("x", 2.0)]))
    before = res.read_text()
    assert [r["rows"][0]["ours"] for r in st.load_results(res)] == [1.0, 2.0]
    with pytest.raises(st.ResultsError):
        st.append_run(res, _run([_row("x", "two")]))
    assert res.read_text() == before and not leftover_temporaries(res)
    assert not [p for p in res.parent.iterdir() if p.name != res.name]


def test_unknown_bench_and_no_runs_are_refused_before_running(tmp_path, capsys):
    res, rd = _files(tmp_path, [])
    assert st.main(["--bench", "nope", "--readme", str(rd), "--results", str(res)]) == 2
    assert "unknown --bench nope" in capsys.readouterr().err
    assert st.main(["--bench", "data", "--runs", "0", "--readme", str(rd), "--results", str(res)]) == 2
    rd.write_text("# no markers\n")                # checked before any bench runs
    assert st.main(["--bench", "data", "--readme", str(rd), "--results", str(res)]) == 2
    assert "speed-table:begin" in capsys.readouterr().err


def test_every_table_bench_exists_with_json_rows():
    for name, (script, _) in st.BENCHES.items():
        src = (SCRIPTS / script).read_text()
        assert "benchjson.run(" in src, name
        # --json, and --quick (the table passes it to every bench): benchjson's, or the bench's own
        assert "benchjson.add_arguments(ap)" in src or ("benchjson.add_arguments(ap, quick=False)" in src
                                                        and '"--quick"' in src), name
    assert {p.name for p in SCRIPTS.glob("bench_*.py")} == {s for s, _ in st.BENCHES.values()}


def test_benchjson_rows_and_json_to_stdout(capsys, monkeypatch):
    def main():
        print("the human printout")
        bj.row("a.rate", "a rate", 30.0, "steps/s", peer=10.0, peer_name="peer", target=">= 20")
        bj.row("a.time", "a time", 2.0, "s", peer=8.0, peer_name="peer", better="lower", nan=float("nan"))
        bj.row("a.alone", "no peer", 1.0, "MB", better="lower")
        return 7

    assert bj.run(main, "bench_fake", ["--json", "--quick"]) == 7
    out, err = capsys.readouterr()
    doc = json.loads(out)
    assert "the human printout" in err and "printout" not in out
    assert doc["bench"] == "bench_fake" and doc["quick"] is True and doc["schema"] == 1
    a, b, c = doc["rows"]
    assert a["ratio"] == 3.0 and b["ratio"] == 4.0 and c["ratio"] is None and b["extra"] == {"nan": None}
    st.check_results({"runs": [doc]})           # what a bench writes is what the table reads
    with pytest.raises(ValueError):
        bj.row("bad", "bad", 1.0, "s", better="sideways")


def test_benchjson_json_to_stdout_keeps_a_child_process_printout_off_stdout(tmp_path):
    import subprocess
    import sys
    code = ("import subprocess, sys; sys.path.insert(0, sys.argv[1]); import benchjson\n"
            "def main():\n"
            "    print('python printout')\n"
            "    subprocess.run([sys.executable, '-c', 'print(\"child printout\")'])\n"
            "    benchjson.row('c', 'c', 1.0, 's')\n"
            "benchjson.run(main, 'bench_child', ['--json'])\n")
    r = subprocess.run([sys.executable, "-c", code, str(SCRIPTS)], capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stderr
    assert json.loads(r.stdout)["rows"][0]["id"] == "c"
    assert "python printout" in r.stderr and "child printout" in r.stderr


def test_benchjson_writes_a_path(tmp_path, capsys):
    out = tmp_path / "rows.json"
    bj.run(lambda: bj.row("z", "z", 1.0, "s") and None, "bench_fake", ["--json", str(out)])
    assert json.loads(out.read_text())["rows"][0]["id"] == "z"
    assert "rows written" in capsys.readouterr().err
    bj.run(lambda: print("plain"), "bench_fake", [])             # no --json: nothing written, printout as is
    assert capsys.readouterr().out == "plain\n"


def test_the_readme_table_is_the_one_generated_from_the_stored_results():
    root = SCRIPTS.parent
    assert not st.is_stale(root / "README.md", root / "benchmarks" / "speed-results.json"), \
        "README.md's speed table was edited by hand or the results changed: python scripts/speed_table.py --render"
