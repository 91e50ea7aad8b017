"""A plain `narrow-road evaluate` runs without Typer, click or rich (narrow_road/cli/plain.py): its option
table is the Typer command's, it prints and fails exactly as the Typer path does, and anything that is
not plainly valid goes through Typer."""
from __future__ import annotations

import io
import json
import os
import subprocess
import sys
from contextlib import redirect_stderr, redirect_stdout
from pathlib import Path

import pytest
from typer.testing import CliRunner

from narrow_road.cli import app, main
from narrow_road.cli.plain import EVALUATE, PLAIN, parse

ROOT = Path(__file__).resolve().parents[1]
QUICK = ["evaluate", "--agent", "careful", "--agent", "aggressive", "--humans", "mixed", "--episodes", "60"]


def _run(code: str) -> subprocess.CompletedProcess:
    env = dict(os.environ, PYTHONPATH=str(ROOT), COLUMNS="200")
    return subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120, env=env)


def _run_main(argv: list[str], loaded: str) -> subprocess.CompletedProcess:
    """``main(argv)`` in a fresh process; its stderr ends with ``LOADED [...]``: the modules of ``sys.modules``
    for which the expression ``loaded`` (in ``m``) holds, when main returned or raised."""
    return _run("import sys\nfrom narrow_road.cli import main\n"
                f"try:\n    main({argv!r})\nfinally:\n"
                f"    print('LOADED', sorted(m for m in sys.modules if {loaded}), file=sys.stderr)")


def test_the_plain_options_are_the_typer_commands():
    from typer.main import get_command
    cmd = get_command(app).get_command(None, "evaluate")
    options, required = PLAIN["evaluate"]
    seen = set()
    for p in cmd.params:
        if p.hidden:                       # an old spelling: not plain, Typer handles it
            assert not set(p.opts) & set(options), p.opts
            continue
        if p.name == "help":
            continue
        name = p.opts[0]
        assert name in options, f"{name} of evaluate is missing from narrow_road/cli/plain.py"
        param, kind, default, least = options[name]
        seen.add(name)
        assert param == p.name and len(p.opts) == 1 and not p.secondary_opts, name
        assert (kind == "flag") == bool(p.is_flag) and (kind == "multi") == bool(p.multiple), name
        assert (param in required) == bool(p.required), name
        if not p.required:
            assert p.default == default, name
        assert getattr(p.type, "min", None) == least, name
        assert getattr(p, "envvar", None) is None, name
    assert seen == set(options)


@pytest.mark.parametrize("argv", [
    ["evaluate", "--agent", "careful", "--help"], ["evaluate", "--agent", "careful", "--episodes", "0"],
    ["evaluate", "--agent", "careful", "--episodes", "1e3"], ["evaluate", "--agent", "careful", "--no-such"],
    ["evaluate", "--agent", "careful", "--json=1"], ["evaluate", "--agent", "a", "--humans", "x", "--humans", "y"],
    ["evaluate", "--humans", "mixed"], ["evaluate", "--agent", "--json"], ["evaluate", "--agent", "careful", "extra"],
    ["evaluate", "--agent"], ["evaluate", "--agent="], ["evaluate", "--agent", "careful", "--seed", "-1"],
    ["evaluate", "--agent", "careful", "--json", "--json"], ["drive", "--agent", "careful"], [],
])
def test_anything_not_plainly_valid_goes_through_typer(argv):
    assert parse(argv) is None


def test_a_plain_call_gives_every_option_its_typer_default():
    cmd, v = parse(["evaluate", "--agent", "a", "--agent=b", "--episodes=5", "--out", "x.jsonl", "--json"])
    assert cmd == "evaluate" and v["agent"] == ["a", "b"] and v["episodes"] == 5 and v["out"] == Path("x.jsonl")
    assert v["json_out"] is True and v["force"] is False and v["humans"] == "study" and v["seed"] == 0
    assert set(v) == {p for p, *_ in EVALUATE.values()}


def _plain(args):
    """(exit code, stdout, stderr) of the plain path of ``narrow-road ARGS``, here."""
    assert parse(args) is not None
    out, err = io.StringIO(), io.StringIO()
    code = 0
    with redirect_stdout(out), redirect_stderr(err):
        try:
            main(list(args))
        except SystemExit as e:
            code = e.code or 0
    return code, out.getvalue(), err.getvalue()


def test_a_plain_evaluate_loads_no_typer():
    r = _run_main(QUICK + ["--json"], "m.split('.')[0] in ('typer', 'click', 'rich')")
    assert r.returncode == 0 and "LOADED []" in r.stderr, r.stderr
    assert [s["agent"] for s in json.loads(r.stdout)["summaries"]] == ["careful", "aggressive"]


def test_evaluate_against_study_loads_no_fitting_code_and_no_dataset_writer():
    # the start-up of `narrow-road evaluate --agent careful` (issue 10's 0.5 s): the default study humans without
    # the recipes, behaviour cloning, population calibration or the export reader; the dataset writer only for --out
    unused = ["narrow_road.humans." + m for m in ("bc", "calibrate", "populations", "players", "laplace", "recipe",
                                                  "recipe_registry", "study_recipes", "lapse", "random_effects")]
    unused += ["narrow_road.data.io", "narrow_road.data.study"]
    r = _run_main(["evaluate", "--agent", "careful", "--episodes", "20", "--json"], f"m in {unused!r}")
    assert r.returncode == 0 and "LOADED []" in r.stderr, r.stderr
    assert json.loads(r.stdout)["summaries"][0]["humans"] == "study"


def test_a_plain_evaluate_prints_what_typer_prints(monkeypatch):
    monkeypatch.setenv("COLUMNS", "200")
    for extra in (["--json"], []):
        code, out, _ = _plain(QUICK + extra)
        typer_way = CliRunner().invoke(app, QUICK + extra, env={"COLUMNS": "200"})
        assert code == typer_way.exit_code == 0
        assert out == typer_way.stdout and "aggressive" in out


def test_a_plain_evaluate_fails_in_the_same_line_with_the_same_code():
    for bad in (["--baseline", "nobody"], ["--out", "games.csv"], ["--agent", "no-such-agent"]):
        code, _, err = _plain(QUICK + bad + ["--json"])
        typer_way = CliRunner().invoke(app, QUICK + bad + ["--json"])
        lines = err.strip().splitlines()
        assert code == typer_way.exit_code == 2, err
        assert len(lines) == 1 and lines[0].startswith("error:") and lines == typer_way.stderr.strip().splitlines()


def test_table_output_into_a_pipe_builds_no_progress_bar():
    # the bar is transient: off a terminal rich would draw nothing of it, so it is not built (rich.progress and its
    # refresh thread are ~15 ms of a short call); the tables are all the output, drawn from plain Text (no emoji
    # codes: ~5 ms of their import)
    r = _run_main(QUICK, "m.startswith(('rich.progress', 'rich._emoji_codes'))")
    assert r.returncode == 0 and "LOADED []" in r.stderr, r.stderr
    assert "careful" in r.stdout and "aggressive" in r.stdout and "evaluating" not in r.stdout


def test_on_a_terminal_evaluate_draws_its_progress_bar(monkeypatch):
    from rich.console import Console

    from narrow_road.cli import common
    from narrow_road.cli import evaluation_run as er
    out = io.StringIO()
    monkeypatch.setattr(common, "console", Console(file=out, force_terminal=True, width=200), raising=False)
    built = []
    real = er._progress
    monkeypatch.setattr(er, "_progress", lambda: built.append(1) or real())
    er.run_evaluate(["careful"], "uniform-random", episodes=30)
    assert built == [1] and "careful" in out.getvalue()
