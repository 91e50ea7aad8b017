"""CLI command ``record``: play episodes and write them into a rerun ``.rrd`` file.

``narrow-road record --agent SPEC --humans SPEC [--grid] [--preset NAME] --episodes K --seed S
--out recordings/NAME.rrd``.  With ``--grid`` the game is the 2 x n grid and ``--humans`` is a humans
SPEC (a population name, ``model:PATH``, ``table:PATH#NAME``); otherwise it is the continuous
highway-env scenario and ``--humans`` names the oncoming car's driver (``--driver``: the old spelling).
Options of the other mode (``--preset``/``--frames`` with ``--grid``, ``--n``/``--bays`` without) are
rejected.  The file is finalised even
when the run fails; the command prints where it went and how to play it (``rerun PATH``).
"""
from __future__ import annotations

import re
from pathlib import Path
from typing import Optional

import typer

from narrow_road.cli.app import app
from narrow_road.cli.common import console, err_console, fail, print_json, table
from narrow_road.cli.vocab import hidden, one, unused
from narrow_road.cli.common import FORCE_HELP, console, err_console, fail, guard_out, print_json, table
from narrow_road.grid.rules import GridConfig
from narrow_road.registry import SpecError, make_agent, make_humans


# units of the summary columns (physical ones and scores)
SCENARIO_UNITS = {"time": "s", "min_gap": "m", "steps": "env steps", "agent_score": "game units",
                  "human_score": "game units"}
GRID_UNITS = {"steps": "grid steps", "agent_score": "game units", "human_score": "game units"}


def _default_out(agent: str, driver: str, grid: bool) -> Path:
    def clean(s: str) -> str:
        s = s.rsplit("/", 1)[-1]
        return re.sub(r"[^A-Za-z0-9_.-]+", "-", s).strip("-.") or "x"
    return Path("recordings") / f"{'grid-' if grid else ''}{clean(agent)}-vs-{clean(driver)}.rrd"


def _parse_bays(bays: str | None):
    if bays is None or bays.strip().lower() in ("", "all", "none"):
        return None
    try:
        return tuple(int(b) for b in bays.split(","))
    except ValueError:
        fail(f"--bays must be comma-separated column numbers (e.g. 3,4) or 'all', got {bays!r}")


@app.command()
def record(
    agent: str = typer.Option(..., "--agent", help="agent SPEC (careful, sarl, table:PATH#NAME, sb3:..., ...)"),
    humans: Optional[str] = typer.Option(None, "--humans",
                                         help="the human side: with --grid a humans SPEC (population, model:PATH, "
                                              "table:...); else the scenario's oncoming driver SPEC"),
    grid: bool = typer.Option(False, "--grid", help="record the grid game instead of the continuous scenario"),
    preset: Optional[str] = typer.Option(None, "--preset",
                                         help="scenario preset [default: passing-place] (not with --grid)"),
    episodes: int = typer.Option(3, "--episodes", "-k", min=1, help="episodes to record"),
    seed: int = typer.Option(0, "--seed", min=0),
    out: Path = typer.Option(None, "--out", "-o", help="output .rrd (default recordings/<agent>-vs-<humans>.rrd)"),
    n: Optional[int] = typer.Option(None, "--n", help="grid columns [default: 6] (with --grid only)"),
    bays: Optional[str] = typer.Option(None, "--bays",
                                       help="grid pull-over columns, e.g. 3,4 [default: all] (with --grid only)"),
    frames: bool = typer.Option(False, "--frames", help="also log the rendered frame (scenario only; slower)"),
    json_out: bool = typer.Option(False, "--json", help="machine-readable output"),
    driver: Optional[str] = hidden(None, "--driver"),
    force: bool = typer.Option(False, "--force", help=FORCE_HELP),
):
    """Record K episodes of an agent against the human side into a rerun file (`rerun FILE`)."""
    from rich.progress import Progress  # rich.progress: ~20 ms, only when shown


    driver = one("--humans", humans, driver=driver)
    if driver is None:
        fail("give the human side: --humans SPEC (with --grid a humans SPEC such as mixed; else a driver "
             "such as pusher)")
    if grid:
        unused("with --grid (the grid game has no road preset or frames)", preset=preset, frames=frames)
    else:
        unused("to the continuous scenario (the road's grid comes from --preset)", n=n, bays=bays)
    preset = preset or "passing-place"
    n = 6 if n is None else n
    out = out if out is not None else _default_out(agent, driver, grid)
    guard_out(out, [], force)
    if out.suffix != ".rrd":
        fail(f"--out must end in .rrd, got {str(out)!r}")
    what = (f"narrow-road record --agent {agent} --humans {driver} "
            + (f"--grid --n {n} --bays {bays or 'all'} " if grid else f"--preset {preset} ")
            + f"--episodes {episodes} --seed {seed}" + (" --frames" if frames and not grid else ""))
    try:
        if grid:
            runner, title = _grid_runner(agent, driver, n, _parse_bays(bays), episodes, seed, what), "grid"
        else:
            runner, title = (_scenario_runner(agent, driver, preset, episodes, seed, frames, what),
                             f"scenario {preset}")
    except (SpecError, ValueError, KeyError) as e:
        fail(str(e).strip("'\""))

    with Progress(console=err_console, transient=True, disable=json_out) as bar:
        task = bar.add_task(f"recording {episodes} episode(s)", total=episodes)
        try:
            summaries = runner(out, lambda m: bar.advance(task, m))
        except (Exception, KeyboardInterrupt) as e:  # open_recording finalised the partial file beside --out
            from narrow_road.recording.stream import partial_path  # rerun is heavy to import: loaded only when used
            part = partial_path(out)
            where = f" (partial recording finalised at {part}; {out} was not changed)" if part.exists() else ""
            stop = isinstance(e, KeyboardInterrupt)
            what_failed = type(e).__name__ + (f": {e}" if str(e) else "")
            fail(f"recording {'interrupted' if stop else 'failed'}: {what_failed}{where}", code=130 if stop else 2)

    rows = [dict(s.__dict__) for s in summaries]
    command = f"rerun {out}"
    if json_out:
        print_json({"path": str(out), "kind": "grid" if grid else "scenario", "agent": agent, "driver": driver,
                    "seed": seed, "episodes": rows, "command": command})
        return
    cols = list(rows[0]) if rows else []
    units = SCENARIO_UNITS if not grid else GRID_UNITS
    console.print(table(f"recorded {title}: {agent} vs {driver}, seed {seed}",
                        [f"{c} [{units[c]}]" if c in units else c for c in cols],
                        [[r[c] for c in cols] for r in rows]))
    console.print(f"wrote [bold]{out}[/]  ({out.stat().st_size / 1024:.0f} KiB)")
    console.print(f"play it: [bold]{command}[/]")


def _grid_runner(agent: str, driver: str, n: int, bays, episodes: int, seed: int, what: str):
    from narrow_road.recording.blueprint import grid_blueprint  # loads rerun (heavy): only when used
    from narrow_road.recording.grid import record_grid_episodes  # loads rerun (heavy): only when used
    from narrow_road.recording.stream import open_recording  # loads rerun (heavy): only when used

    cfg = GridConfig(n=n, bays=bays)
    a, h = make_agent(agent, cfg), make_humans(driver, cfg)

    def run(out: Path, progress):
        with open_recording(out, app_id="narrow-road-grid", blueprint=grid_blueprint(episodes, cfg.n),
                            description=what) as rec:
            return record_grid_episodes(rec, cfg, a, h, episodes, seed, progress=progress)
    return run


def _scenario_runner(agent: str, driver: str, preset: str, episodes: int, seed: int, frames: bool, what: str):
    try:
        from narrow_road.recording import scenario as rs  # loads rerun (heavy): only when used
    except ImportError as e:
        raise ValueError(f"the continuous scenario recorder is unavailable ({e}); use --grid") from e
    return rs.cli_runner(agent, driver, preset, episodes, seed, frames, description=what)
