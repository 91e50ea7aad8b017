"""The lazy command line: --help lists every command without importing the topic modules or any heavy
dependency, the command table is what the modules register, and the gymnasium ids are registered however
narrow_road and gymnasium are imported."""
from __future__ import annotations

import inspect
import os
import subprocess
import sys
from pathlib import Path

from typer.main import get_command_name
from typer.testing import CliRunner

import narrow_road
from narrow_road.cli import COMMANDS, app, load_all

ROOT = Path(__file__).resolve().parents[1]


def _run(code: str) -> subprocess.CompletedProcess:
    env = dict(os.environ, PYTHONPATH=str(ROOT), COLUMNS="200")
    return subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120, env=env)


def test_help_imports_no_topic_module_and_nothing_heavy():
    r = _run("import sys\nfrom narrow_road.cli import main\n"
             "try:\n    main(['--help'])\nexcept SystemExit:\n    pass\n"
             "bad = sorted(m for m in sys.modules if m.split('.')[0] in ('scipy', 'torch', 'highway_env', 'pandas',"
             " 'matplotlib', 'gymnasium', 'numpy', 'stable_baselines3', 'rerun', 'typer', 'click', 'rich')"
             " or (m.startswith('narrow_road.cli.') and m not in ('narrow_road.cli.app', 'narrow_road.cli.vocab', 'narrow_road.cli.topics',"
             " 'narrow_road.cli.common', 'narrow_road.cli.commands', 'narrow_road.cli.topics', 'narrow_road.cli.plain')))\n"
             "print('LOADED', bad, file=sys.stderr)")
    assert r.returncode == 0, r.stderr
    assert "LOADED []" in r.stderr, r.stderr
    for name in COMMANDS:                                   # every command is listed
        assert any(line.startswith(f"│ {name} ") for line in r.stdout.splitlines()), name


def test_a_command_imports_only_its_own_module():
    r = _run("import sys\nfrom narrow_road.cli import main\n"
             "try:\n    main(['version'])\nexcept SystemExit:\n    pass\n"
             "print('TOPICS', sorted(m for m in sys.modules if m.startswith('narrow_road.cli.')), file=sys.stderr)")
    assert r.returncode == 0, r.stderr
    assert "narrow_road.cli.demo" in r.stderr and "narrow_road.cli.rl'" not in r.stderr, r.stderr


def test_the_command_table_is_what_the_modules_register():
    load_all()
    registered = {}
    for ci in app.registered_commands:
        name = ci.name or get_command_name(ci.callback.__name__)
        doc = " ".join((ci.help or inspect.getdoc(ci.callback) or "").split("\n\n")[0].split())
        registered[name] = (ci.callback.__module__.rsplit(".", 1)[1], doc)
    for gi in app.registered_groups:
        registered[gi.name] = (COMMANDS.get(gi.name, ("?",))[0], " ".join(gi.typer_instance.info.help.split()))
    assert set(registered) == set(COMMANDS)
    for name, (module, short) in COMMANDS.items():
        assert registered[name] == (module, short), name


def test_commands_run_and_show_their_help_through_the_lazy_group():
    from narrow_road import __version__
    r = CliRunner().invoke(app, ["version"])
    assert r.exit_code == 0 and r.output.strip() == __version__
    r = CliRunner().invoke(app, ["study", "--help"])
    assert r.exit_code == 0 and "export" in r.output
    r = CliRunner().invoke(app, ["no-such-command"])
    assert r.exit_code != 0


def test_gym_ids_are_registered_when_gymnasium_is_imported_after_narrow_road():
    # (gymnasium imported first: registered at once - every other env test runs that way)
    r = _run("import narrow_road, sys\nassert 'gymnasium' not in sys.modules\nimport gymnasium as gym\n"
             "env = gym.make('narrow_road/GridRoad-v0', humans='agent:careful')\nprint(env.reset(seed=0)[0].shape)")
    assert r.returncode == 0 and "(4,)" in r.stdout, r.stderr


def test_the_quick_top_level_help_is_typers():
    """``narrow-road --help`` without Typer (cli.commands.top_help) lists what Typer's help lists: the same
    options and commands, each with the same words of help, in the same order."""
    import re
    from narrow_road.cli.commands import top_help

    def rows(text):
        out, cur = [], None
        for line in text.splitlines():
            m = re.match(r"│ (\S+)?\s+(.*?)\s*│$", line)
            if not m:
                continue
            if m.group(1):
                cur = [m.group(1), m.group(2)]
                out.append(cur)
            elif cur is not None:
                cur[1] += " " + m.group(2)
        return [(name, " ".join(words.split())) for name, words in out]
    typer_help = CliRunner().invoke(app, ["--help"], env={"COLUMNS": "100"})
    assert typer_help.exit_code == 0
    ours = top_help(100)
    assert rows(ours) == rows(typer_help.output) and len(rows(ours)) == len(COMMANDS) + 2
    assert "Usage: narrow-road [OPTIONS] COMMAND [ARGS]..." in ours
    r = _run("from narrow_road.cli import main\nmain(['--help'])\n")
    assert r.returncode == 0 and r.stdout == top_help(200)
    r = _run("from narrow_road.cli import main\nmain([])\n")
    assert r.returncode == 2 and r.stdout == top_help(200)          # no arguments: Typer's code, as before
    r = _run("from narrow_road.cli import main\nmain(['--version'])\n")
    assert r.returncode == 0 and r.stdout.strip() == f"narrow-road {narrow_road.__version__}"
