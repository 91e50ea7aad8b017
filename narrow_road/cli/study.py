"""CLI of studies with people: ``narrow-road study serve`` (the web study server), ``narrow-road study
export`` (the database -> the study's export format or the toolkit's dataset) and ``narrow-road play``
(a person drives the oncoming car of the continuous road with the keyboard)."""
from __future__ import annotations

from pathlib import Path
from typing import List, Optional

import typer

from narrow_road.cli.app import app
from narrow_road.cli.common import console, err_console, fail, print_json, table
from narrow_road.grid.rules import GameConfigError
from narrow_road.registry import SpecError

study_app = typer.Typer(no_args_is_help=True, add_completion=False,
                        help="Run a study with people in a browser, and export its games.")
app.add_typer(study_app, name="study")

DEFAULT_DB = "sqlite:///study.db"


def _parse_bays(bays: str | None):
    if bays is None or bays.strip().lower() in ("", "all", "none"):
        return None
    try:
        return tuple(int(b) for b in bays.split(","))
    except ValueError:
        fail(f"--bays must be comma-separated column numbers (e.g. 3,4) or 'all', got {bays!r}")


@study_app.command()
def serve(
    agent: List[str] = typer.Option(..., "--agent", help="agent SPEC (repeatable): careful, sarl, table:PATH#NAME, sb3:..."),
    agents_alias: Optional[str] = typer.Option(None, "--agents", hidden=True),
    assign: str = typer.Option("balanced", "--assign", help="balanced (fewest finished games first) or random"),
    n: int = typer.Option(6, "--n", min=3, max=100, help="road length (columns, 3..100)"),
    bays: Optional[str] = typer.Option(None, "--bays", help="pull-over columns, e.g. 3,4 (default: every column)"),
    max_steps: int = typer.Option(50, "--max-steps", min=1, help="move cap of a game (a timeout)"),
    db_url: str = typer.Option(DEFAULT_DB, "--db", help="SQLAlchemy URL: sqlite:///study.db or postgresql://USER@HOST/DB"),
    host: str = typer.Option("127.0.0.1", "--host", help="address to bind (keep 127.0.0.1 behind a proxy)"),
    port: int = typer.Option(8000, "--port", min=1, max=65535),
    workers: int = typer.Option(1, "--workers", min=1, help="server processes (PostgreSQL for more than one)"),
    quiz: bool = typer.Option(True, "--quiz/--no-quiz", help="the comprehension quiz before the game"),
    move_seconds: Optional[float] = typer.Option(None, "--move-seconds", help="per-move time limit (a late move is a stay)"),
    keep_pid: bool = typer.Option(False, "--keep-pid", help="store panel ids as given (default: a salted hash only)"),
    admin_token: Optional[str] = typer.Option(None, "--admin-token", help="token of the admin view (default: a new one, printed)"),
    seed: Optional[int] = typer.Option(None, "--seed", help="seed of the agents' draws and of random assignment"),
    sqlite_sync: str = typer.Option("normal", "--sqlite-sync", help="normal (survives a server crash) or full (also a power cut)"),
    title: str = typer.Option("The single track road game", "--title", help="title of the pages"),
):
    """Serve the study: consent and instructions, quiz, the game against an assigned agent, the
    survey and a completion code.  The server referees every move; every move is committed as made."""
    from narrow_road.study.app import StudyConfig, create_app  # loads fastapi, pydantic, sqlalchemy (heavy): only when used
    from narrow_road.study.db import DatabaseError  # loads sqlalchemy (heavy): only when used
    from narrow_road.study.server import serve as run  # loads fastapi, pydantic, sqlalchemy (heavy): only when used

    specs = list(agent) + ([a.strip() for a in agents_alias.split(",") if a.strip()] if agents_alias else [])
    if move_seconds is not None and move_seconds <= 0:
        fail(f"--move-seconds must be > 0, got {move_seconds}")
    config = StudyConfig(agents=specs, db_url=db_url, assign=assign, n=n, bays=_parse_bays(bays),
                         max_steps=max_steps, quiz=quiz, move_seconds=move_seconds, keep_pid=keep_pid,
                         admin_token=admin_token, seed=seed, sqlite_sync=sqlite_sync, title=title)
    try:
        web = create_app(config)
    except SpecError as e:
        fail(str(e))
    except (DatabaseError, GameConfigError, ValueError, OSError) as e:
        fail(str(e))
    config.admin_token = web.state.study.admin_token
    if workers > 1 and db_url.startswith("sqlite"):
        err_console.print("note: several workers on SQLite take turns writing; use PostgreSQL for a large study")
    shown = "127.0.0.1" if host in ("0.0.0.0", "::") else host
    err_console.print(f"study: {', '.join(specs)} ({assign}) on {db_url}")
    err_console.print(f"participants: http://{shown}:{port}/?pid=PARTICIPANT_ID")
    err_console.print(f"admin:        http://{shown}:{port}/admin?token={config.admin_token}")
    try:
        run(config, host=host, port=port, workers=workers, app=web if workers == 1 else None)
    except OSError as e:
        fail(f"cannot serve on {host}:{port}: {e.strerror or e}")
    except SystemExit as e:           # uvicorn exits 1 when the port is taken
        if e.code not in (0, None):
            fail(f"the server stopped (exit {e.code}); is port {port} free?")


@study_app.command("export")
def export_cmd(
    out: Path = typer.Option(..., "--out", help="FILE.json (the study's export format), FILE.jsonl or FILE.parquet"),
    db_url: str = typer.Option(DEFAULT_DB, "--db", help="SQLAlchemy URL of the study database"),
    force: bool = typer.Option(False, "--force", help="replace --out if it exists"),
    json_out: bool = typer.Option(False, "--json", help="machine-readable JSON"),
):
    """Export every game of a study database: finished games with scores, partial games marked as such.
    `narrow-road replay OUT` and the fit/beta/calibrate commands read the result."""
    from narrow_road.study.db import DatabaseError, connect  # loads sqlalchemy (heavy): only when used
    from narrow_road.study.export import ExportError, write_export  # loads sqlalchemy (heavy): only when used

    if db_url.startswith("sqlite:///") and not Path(db_url[len("sqlite:///"):]).is_file():
        fail(f"--db {db_url}: no such database file")
    try:
        engine = connect(db_url, create=False)
        info = write_export(engine, out, force=force)
    except (DatabaseError, ExportError) as e:
        fail(str(e))
    except OSError as e:
        fail(f"cannot write {out}: {e.strerror or e}")
    if json_out:
        print_json(info)
        return
    console.print(table("study export", list(info), [list(info.values())]))


__all__ = ["study_app"]


@app.command()
def play(
    agent: str = typer.Option("sarl", "--agent", help="agent SPEC driving the ego (careful, sarl, sb3:...)"),
    preset: str = typer.Option("passing-place", "--preset", help="road preset: passing-place, shoulder, passing-places"),
    episodes: int = typer.Option(1, "--episodes", min=1, help="episodes to play"),
    seed: int = typer.Option(0, "--seed", min=0, help="seed of episode 0 (episode k: seed + k)"),
    out: Path = typer.Option(Path("recordings/play"), "--out", help="folder for play-K.rrd and play.jsonl"),
    speed: float = typer.Option(1.0, "--speed", min=0.1, help="simulated seconds per real second"),
    force: bool = typer.Option(False, "--force", help="replace an earlier session's files in --out"),
    json_out: bool = typer.Option(False, "--json", help="machine-readable JSON"),
):
    """Drive the oncoming (red) car of NarrowRoad-v0 yourself, in a window.

    Right = drive on, Down = pull over, Up = back onto the road, Space = stay, Esc = stop.  The ego is
    driven by --agent through the controller.  Each episode is saved as a rerun recording and as a
    dataset record (grid log included).
    """
    from narrow_road.study.play import PlayError, play as run_play  # highway_env, pettingzoo is heavy to import: loaded only when used

    if out.exists() and not out.is_dir():
        fail(f"--out {out} is a file, expected a folder")
    clash = [p for p in [out / "play.jsonl"] + [out / f"play-{k}.rrd" for k in range(episodes)] if p.exists()]
    if clash and not force:
        fail(f"--out {out} already has {clash[0].name} (use --force to replace, or another --out)")

    def shown(ep):
        if not json_out:
            err_console.print(f"episode {ep['episode']}: {ep['outcome']}, you {ep.get('human_score', 0):.1f}, "
                              f"agent {ep.get('agent_score', 0):.1f}")
    try:
        res = run_play(agent, preset, episodes, seed, out, speed=speed, progress=shown)
    except PlayError as e:
        fail(str(e))
    if json_out:
        print_json(res)
        return
    console.print(table(f"narrow-road play vs {agent} ({preset})", ["episode", "outcome", "you", "agent", "recording"],
                        [[e["episode"], e["outcome"], e.get("human_score", "-"), e.get("agent_score", "-"),
                          e["recording"]] for e in res["episodes"]]))
    if res["dataset"]:
        console.print(f"dataset: {res['dataset']} (narrow-road replay / fit / beta read it)")
