"""CLI commands on game data: ``replay`` (conformance of the rules with a study export) and
``convert`` (study export -> the toolkit's dataset format)."""
from __future__ import annotations

from pathlib import Path

import typer

from narrow_road.cli import app
from narrow_road.cli.common import console, fail, print_json, table


def _read(path: Path):
    """A study export (.json) or a dataset (.jsonl/.parquet) -> (Dataset, unscored list)."""
    from narrow_road.data.io import SUFFIXES, DatasetError, read_dataset
    from narrow_road.data.study import ExportError, read_export

    try:
        if path.suffix.lower() in SUFFIXES:
            ds = read_dataset(path)
            return ds, [g.game_id for g in ds.games if not g.scored]
        ex = read_export(path)
        return ex.dataset, [s.game_id for s in ex.unscored]
    except (ExportError, DatasetError) as e:
        fail(str(e))


@app.command()
def replay(
    export: Path = typer.Argument(..., help="study export JSON (or a .jsonl/.parquet dataset)"),
    json_out: bool = typer.Option(False, "--json", help="machine-readable JSON"),
    mismatches: bool = typer.Option(False, "--mismatches", help="list only games that do not match"),
):
    """Replay every scored game through the rules: per game replayed vs logged scores, skipped
    entries with reasons, per-behavior means and the conformance line."""
    from narrow_road.data.replay import replay as run_replay

    ds, _ = _read(export)
    rep = run_replay(ds)
    if json_out:
        print_json(rep.to_dict())
        return
    rows = [[g.game_id, g.behavior or "", g.outcome, g.logged_outcome or "-", g.agent_score,
             g.logged_agent, g.human_score, g.logged_human, "yes" if g.match else "NO", g.reason]
            for g in rep.games if not (mismatches and g.match)]
    console.print(table(f"replayed games ({len(rows)} of {rep.n} scored)",
                        ["game", "behavior", "outcome", "logged", "agent", "logged agent", "human",
                         "logged human", "match", "reason"], rows))
    if rep.skipped:
        by_reason: dict[str, list[str]] = {}
        for s in rep.skipped:
            by_reason.setdefault(s.reason, []).append(s.game_id)
        console.print(table(f"skipped entries ({len(rep.skipped)})", ["reason", "n", "ids"],
                            [[r, len(ids), ", ".join(ids)] for r, ids in by_reason.items()]))
    if rep.unscored:
        console.print(f"kept without a score (partial logs, not replayed): {', '.join(rep.unscored)}")
    console.print(table("per behavior (logged scores)",
                        ["behavior", "n", "mean agent", "mean human", "mean welfare",
                         "mean agent (replayed)", "collisions"],
                        [[b.behavior, b.n, b.mean_agent, b.mean_human, b.mean_welfare,
                          b.mean_agent_replayed, b.collisions] for b in rep.by_behavior()]))
    console.print(rep.conformance_line())


@app.command()
def convert(
    export: Path = typer.Argument(..., help="study export JSON (or a dataset to re-encode)"),
    out: Path = typer.Option(..., "--out", help="DATASET.jsonl or DATASET.parquet"),
    json_out: bool = typer.Option(False, "--json", help="machine-readable JSON"),
):
    """Convert a study export to the toolkit's dataset format (one record per game)."""
    from narrow_road.data.io import DatasetError, write_dataset

    if out.suffix.lower() not in (".jsonl", ".parquet"):
        fail(f"--out {out}: use a .jsonl or .parquet file name")
    ds, _ = _read(export)
    try:
        write_dataset(ds, out)
    except (DatasetError, OSError) as e:
        fail(f"cannot write {out}: {e}")
    info = {"source": str(export), "out": str(out), "games": len(ds.games),
            "scored": sum(g.scored for g in ds.games), "skipped": len(ds.skipped)}
    if json_out:
        print_json(info)
        return
    console.print(table("converted", list(info), [list(info.values())]))
