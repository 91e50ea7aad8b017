"""CLI commands: the main job (``narrow-road demo``) and small helpers.

``demo`` runs the toolkit end to end: the reproduction report (on the study export when it can be
found, else on the embedded default population), the abstraction-fidelity table of SARL and the careful
agent at the wheel of the highway-env single-track road against three scripted drivers, and one rerun
demonstration file of SARL on that road, plus one of the grid game.
"""
from __future__ import annotations

from pathlib import Path
from typing import Optional

import typer
from typer.main import get_command

from narrow_road.cli.app import app
from narrow_road.cli.common import console
from narrow_road.cli.vocab import hidden, one
from narrow_road.data.study import default_export_path


def _run(args: list[str]) -> None:
    """Run another narrow-road command in-process, exactly as on the command line."""

    console.rule(f"[bold]narrow-road {' '.join(args)}")
    get_command(app).main(args=args, prog_name="narrow-road", standalone_mode=False)


@app.command()
def demo(
    export: Optional[Path] = typer.Argument(None, help="study export [default: $NARROW_ROAD_STUDY_EXPORT or "
                                            "../shared/data/seed-study/road-game-export.json; without one the "
                                            "report runs on the embedded default population]"),
    out: Path = typer.Option(Path("reports/demo"), help="folder for the reproduction report"),
    recordings: Path = typer.Option(Path("recordings"), help="folder for the rerun demonstration files"),
    episodes: int = typer.Option(5000, min=10, help="evaluation episodes per agent in the report"),
    export_opt: Optional[Path] = hidden(None, "--export"),
):
    """The main job: the reproduction report and two rerun demonstration files."""

    export = one("EXPORT", export, export=export_opt) or default_export_path()
    if export is not None:
        console.print(f"study export: [bold]{export}[/]")
        _run(["replay", str(export), "--mismatches"])
    else:
        console.print("study export not found: running on the embedded default population")
    args = ["reproduce", "--out", str(out), "--episodes", str(episodes)]
    if export is not None:
        args += [str(export)]
    _run(args)
    _run(["fidelity", "--agent", "sarl", "--agent", "careful", "--humans", "pusher", "--humans", "yielder",
          "--humans", "tom", "--preset", "passing-place", "--episodes", "30", "--seed", "0"])
    _run(["record", "--agent", "sarl", "--humans", "pusher", "--preset", "passing-place",
          "--episodes", "2", "--seed", "0", "--out", str(recordings / "demo-scenario.rrd")])
    _run(["record", "--grid", "--agent", "sarl", "--humans", "mixed", "--episodes", "5", "--seed", "0",
          "--out", str(recordings / "demo-grid.rrd")])
    console.rule("[bold green]done")
    console.print(f"report: {out / 'report.md'}")
    console.print(f"play the recordings: rerun {recordings / 'demo-scenario.rrd'}   "
                  f"rerun {recordings / 'demo-grid.rrd'}")


@app.command()
def version():
    """Print the installed version."""
    from importlib.metadata import version as v
    typer.echo(v("narrow-road"))
