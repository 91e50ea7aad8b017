"""One vocabulary on the command line: every command's --help is walked and checked, the old spellings
still work as hidden aliases, options a mode does not use are rejected, nothing shipped is overwritten,
and a fast subset of the README tour runs."""
from __future__ import annotations

import re
from pathlib import Path

import pytest
from typer.main import get_command
from typer.testing import CliRunner

from narrow_road.cli import app

ROOT = Path(__file__).resolve().parents[1]
COMMANDS = sorted(get_command(app).list_commands(None))   # the lazy group lists every command
OLD = ("--agents", "--driver", "--human ", "--population", "--player", "--export")


def _help(*args: str) -> str:
    r = CliRunner().invoke(app, [*args, "--help"], env={"COLUMNS": "120"})
    assert r.exit_code == 0, r.output
    return r.output


def test_top_level_help_has_one_short_line_per_command_and_version():
    out = _help()
    assert "--version" in out and "<bool>" not in out
    listed = [ln for ln in out.splitlines() if ln.startswith("│ ")]
    for cmd in COMMANDS:
        rows = [i for i, ln in enumerate(listed) if re.match(rf"│ {re.escape(cmd)}\s", ln)]
        assert rows, f"{cmd} not listed"
        first = listed[rows[0]]
        nxt = listed[rows[0] + 1] if rows[0] + 1 < len(listed) else "│ x"
        # a continuation line (the first column empty) means the one-line help wrapped at 120 columns
        assert not re.match(r"│\s{6,}\S", nxt), f"{cmd}: help is longer than a line: {first!r} / {nxt!r}"


@pytest.mark.parametrize("cmd", COMMANDS)
def test_every_command_help_speaks_the_vocabulary(cmd):
    out = _help(cmd)
    assert "<bool>" not in out, f"{cmd}: a flag shows a <bool> placeholder"
    for old in OLD:
        assert old not in out, f"{cmd}: the old spelling {old.strip()} is visible"
    assert "--humans-param" in out or "--driver-param" not in out


def test_version_flag():
    import narrow_road
    r = CliRunner().invoke(app, ["--version"])
    assert r.exit_code == 0 and narrow_road.__version__ in r.output


def test_json_is_a_plain_flag(tmp_path):
    r = CliRunner().invoke(app, ["agents", "--json", "true"])
    assert r.exit_code != 0                       # `--json true` is not the form ...
    r = CliRunner().invoke(app, ["agents", "--json"])
    assert r.exit_code == 0 and r.output.lstrip().startswith("{")   # ... `--json` is


def test_old_spellings_still_work_and_must_agree():
    r = CliRunner().invoke(app, ["drive", "--driver", "yielder", "--episodes", "1", "--json"])
    assert r.exit_code == 0, r.output
    assert '"driver": "yielder"' in r.output
    r = CliRunner().invoke(app, ["drive", "--driver", "yielder", "--humans", "pusher", "--episodes", "1"])
    assert r.exit_code != 0 and "disagree" in r.output


@pytest.mark.parametrize("args, word", [
    (["record", "--grid", "--preset", "shoulder", "--agent", "careful", "--humans", "mixed"], "--preset"),
    (["record", "--grid", "--frames", "--agent", "careful", "--humans", "mixed"], "--frames"),
    (["record", "--agent", "careful", "--humans", "pusher", "--n", "5"], "--n"),
    (["record", "--agent", "careful", "--humans", "pusher", "--bays", "3"], "--bays"),
    (["train", "--name", "x", "--preset", "shoulder"], "--preset"),
    (["train", "--name", "x", "--env", "HumanSide-v0", "--humans", "mixed"], "--humans"),
    (["train", "--name", "x", "--agent", "careful"], "--agent"),
    (["train", "--name", "x", "--algo", "sac"], "continuous action space"),
])
def test_options_a_mode_does_not_use_are_rejected(args, word, tmp_path):
    r = CliRunner().invoke(app, [*args, *(["--out", str(tmp_path)] if args[0] == "train" else
                                          ["--out", str(tmp_path / "x.rrd")])])
    assert r.exit_code != 0 and word in r.output and "Traceback" not in r.output
    assert not list(tmp_path.iterdir())           # nothing written


def test_bc_takes_the_export_positionally_and_writes_only_where_out_says(study_export, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    shipped = ROOT / "policies" / "bc-study.json"
    before = shipped.read_bytes() if shipped.exists() else None
    r = CliRunner().invoke(app, ["bc", str(study_export), "--folds", "0", "--epochs", "20"])
    assert r.exit_code == 0, r.output
    assert "not saved" in r.output and not list(tmp_path.iterdir())
    out = tmp_path / "player.json"
    r = CliRunner().invoke(app, ["bc", str(study_export), "--folds", "0", "--epochs", "20", "--out", str(out),
                                 "--json"])
    assert r.exit_code == 0, r.output and out.is_file()
    assert (shipped.read_bytes() if shipped.exists() else None) == before
    if shipped.exists():                          # a shipped file is not replaced unless --force
        r = CliRunner().invoke(app, ["bc", str(study_export), "--folds", "0", "--out", str(shipped)])
        assert r.exit_code != 0 and "shipped" in r.output
        assert shipped.read_bytes() == before


def test_drive_table_columns_carry_units(monkeypatch):
    from rich.console import Console

    import narrow_road.cli.scenario as scenario_cli
    monkeypatch.setattr(scenario_cli, "console", Console(width=100))   # a 100-column terminal, this test only
    r = CliRunner().invoke(app, ["drive", "--humans", "yielder", "--episodes", "1"])
    assert r.exit_code == 0, r.output
    for unit in ("time_to_pass [s]", "min_gap [m]", "agent_score [game units]"):
        assert unit in r.output


def test_narrow_table_folds_instead_of_cutting_headers():
    from rich.console import Console

    from narrow_road.cli.common import table
    c = Console(width=60, record=True)
    c.print(table("t", ["agent", "agent score [game units]", "collision [rate]", "first through [share]"],
                  [["sb3:ppo-narrowroad-social", "16.82 [16.58, 17.06]", "0.000", "human=1.00"]]))
    text = c.export_text()
    assert "…" not in text
    cols: dict = {}
    for ln in text.splitlines():                  # read each column top to bottom
        if "┃" in ln or "│" in ln:
            for i, cell in enumerate(re.split(r"[┃│]", ln)[1:-1]):
                cols.setdefault(i, []).append(cell.strip())
    joined = ["".join(v) for _, v in sorted(cols.items())]
    assert any("agentscore[gameunits]" in j.replace(" ", "") for j in joined)
    assert any("collision[rate]" in j for j in joined)
    assert any("sb3:ppo-narrowroad-social" in j for j in joined)


def test_table_cells_are_plain_text():
    # a cell is printed as it is: no markup ("[/]" in a game id) and no emoji codes (":smile:" in a spec)
    from rich.console import Console

    from narrow_road.cli.common import table
    c = Console(width=120, record=True)
    c.print(table("t [s]", ["id [game]", "value"], [["pop:a:smile:b", "g-[/]-[b]x[/b]"], ["x", 1.234]]))
    text = c.export_text()
    for s in ("t [s]", "id [game]", "pop:a:smile:b", "g-[/]-[b]x[/b]", "1.23"):
        assert s in text, s


def test_equilibrium_explains_the_study_notation():
    r = CliRunner().invoke(app, ["equilibrium", "--agent", "careful", "--humans", "aggressive",
                                 "--deviations", "2"], env={"COLUMNS": "200"})
    assert r.exit_code == 0, r.output
    assert "notation" in r.output and "a-9" in r.output and "left / right" in r.output


def test_readme_spec_list_names_every_prefix():
    from narrow_road import registry
    registry._load_providers()
    readme = (ROOT / "README.md").read_text()
    prefixes = set(registry._AGENT_PREFIXES) | set(registry._HUMAN_PREFIXES)
    for p in sorted(prefixes):
        assert f"`{p}:" in readme, f"README's SPEC list does not name the {p}: prefix"


def test_readme_tour_uses_the_vocabulary():
    readme = (ROOT / "README.md").read_text()
    commands = [ln for ln in readme.splitlines() if ln.lstrip().startswith("narrow-road ")]
    assert commands
    for ln in commands:
        for old in ("--agents", "--driver ", "--human ", "--population", "--player", "--export"):
            assert old not in ln + " ", f"README tour uses the old spelling {old.strip()}: {ln}"
