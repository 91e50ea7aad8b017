"""CLI commands on game data: ``replay`` (conformance of the rules with a study export) and
``convert`` (study export -> the toolkit's dataset format)."""
from __future__ import annotations

from pathlib import Path

import typer
from rich.markup import escape

from narrow_road.agents.played import PlayedError, agreement
from narrow_road.cli.app import app
from narrow_road.cli.common import FORCE_HELP, console, fail, guard_out, print_json, table
from narrow_road.data.io import DatasetError, SUFFIXES, read_dataset, write_dataset
from narrow_road.data.replay import replay as run_replay
from narrow_road.data.study import ExportError, read_export


def _read(path: Path, with_tables: bool = False):
    """A study export (.json) or a dataset (.jsonl/.parquet) -> (Dataset, unscored list[, tables])."""

    try:
        if path.suffix.lower() in SUFFIXES:
            ds = read_dataset(path)
            out = ds, [g.game_id for g in ds.games if not g.scored], {}
        else:
            ex = read_export(path)
            out = ex.dataset, [s.game_id for s in ex.unscored], ex.tables
    except (ExportError, DatasetError) as e:
        fail(str(e))
    ds = out[0]
    if not ds.games and ds.skipped:   # every entry was bad: say so (the good ones are kept when there are any)
        fail(f"{path}: no usable game ({len(ds.skipped)} entries skipped; first: {ds.skipped[0].game_id}: "
             f"{ds.skipped[0].reason})")
    return out if with_tables else out[:2]


def _ids(ids: list[str], limit: int = 1000) -> str:
    return ", ".join(ids[:limit]) + (f", ... ({len(ids) - limit} more)" if len(ids) > limit else "")


def print_agreement(rows) -> None:
    """The per-behavior agreement of the logged agent moves with the behaviors' tables."""
    def cp(a):
        c = a.change
        if c is None or not c.significant:
            return "none" if c is None else f"none (p={c.p_value:.2f})"
        return f"after {c.after_game}: {100 * c.rate_before:.0f}% -> {100 * c.rate_after:.0f}% (p={c.p_value:.3f})"

    def uni(a):
        u = a.uniform
        if u is None:
            return "-"
        return (f"{'consistent' if u.consistent else 'rejected'} (chi2 {u.chi2:.0f}/{u.chi2_df} df p={u.chi2_p:.3f}; "
                f"stays {100 * u.stay_rate:.0f}% vs {100 * u.stay_rate_uniform:.0f}%)")
    console.print(table(
        "agent as played: logged agent moves (agent not parked) vs the behavior's table",
        ["behavior", "games", "moves", "agree", "rate", "games differing", "verdict", "table weight",
         "change point", "fresh uniform draw per move"],
        [[a.behavior, a.games, a.moves, a.agree, f"{100 * a.rate:.1f}%" if a.moves else "-",
          len(a.disagreeing_games), a.verdict, a.table_weight, cp(a), uni(a)] for a in rows]))
    for a in rows:
        if a.disagreeing_games:
            console.print(f"{a.behavior}: games with a move differing from its table: {_ids(a.disagreeing_games)}")


@app.command()
def replay(
    export: Path = typer.Argument(..., help="study export JSON (or a .jsonl/.parquet dataset)"),
    json_out: bool = typer.Option(False, "--json", help="machine-readable JSON"),
    mismatches: bool = typer.Option(False, "--mismatches", help="list only games that do not match"),
    seed: int = typer.Option(0, "--seed", help="seed of the agreement tests' Monte Carlo draws"),
):
    """Replay every scored game through the rules and compare with the logged scores.

    Per game replayed vs logged scores, skipped entries with reasons, per-behavior means and the
    conformance line; and the agent as played: per behavior, how many logged agent moves agree with its
    table, the games that differ, a change point and a test of a fresh uniform draw per move (see
    narrow_road.agents.played).
    """

    ds, _, tables = _read(export, with_tables=True)
    rep = run_replay(ds)
    try:
        agree = agreement(ds, tables, seed=seed)
    except PlayedError as e:
        fail(str(e))
    if json_out:
        print_json(rep.to_dict() | {"agent_agreement": [a.to_dict() for a in agree]})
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
        console.print("kept without a score (partial logs, not replayed): " + escape(", ".join(rep.unscored)))
    console.print(table("per behavior (logged scores)",
                        ["behavior", "n", "mean agent", "mean human", "mean welfare",
                         "mean agent (replayed)", "collisions"],
                        [[b.behavior, b.n, b.mean_agent, b.mean_human, b.mean_welfare,
                          b.mean_agent_replayed, b.collisions] for b in rep.by_behavior()]))
    console.print(rep.conformance_line())
    print_agreement(agree)


@app.command()
def convert(
    export: Path = typer.Argument(..., help="study export JSON (or a dataset to re-encode)"),
    out: Path = typer.Option(..., "--out", help="DATASET.jsonl or DATASET.parquet"),
    json_out: bool = typer.Option(False, "--json", help="machine-readable JSON"),
    force: bool = typer.Option(False, "--force", help=FORCE_HELP),
):
    """Convert a study export to the toolkit's dataset format (one record per game)."""
    guard_out(out, [export], force)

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
