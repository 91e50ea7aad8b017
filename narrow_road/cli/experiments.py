"""CLI commands: ``collect`` (the data-gathering agents against a population, as a dataset) and
``reproduce`` (the reproduction report); ``evaluate`` is :mod:`narrow_road.cli.evaluation`."""
from __future__ import annotations

from pathlib import Path
from typing import List, Optional

import typer

from narrow_road.cli.app import app
from narrow_road.cli.vocab import check_out, hidden, many, one
from narrow_road.cli import common
from narrow_road.cli.common import FORCE_HELP, escape, fail, guard_out, print_json, table
from narrow_road.cli.evaluation_run import _cfg, _check_specs, _progress, evaluate_agents  # noqa: F401 (re-exported)
from narrow_road.data.io import DatasetError, write_dataset
from narrow_road.experiments.collect import collect as run_collect
from narrow_road.experiments.report import ReportOptions, reproduce as run_reproduce
from narrow_road.cli.vocab import export_path


@app.command()
def collect(
    humans: str = typer.Option("mixed", "--humans", help="humans SPEC the data-gathering agents play against"),
    episodes: int = typer.Option(250, "--episodes", min=1, help="games per data-gathering agent"),
    seed: int = typer.Option(0, "--seed", min=0),
    out: Path = typer.Option(..., "--out", help="dataset to write (.jsonl or .parquet)"),
    agent: Optional[List[str]] = typer.Option(None, "--agent", help="data-gathering agent SPEC (repeatable) "
                                              "[default: random, semi-careful, aggressive, semi-aggressive]"),
    max_steps: int = typer.Option(50, "--max-steps", min=1),
    json_out: bool = typer.Option(False, "--json"),
    agents: Optional[str] = hidden(None, "--agents"),
    force: bool = typer.Option(False, "--force", help=FORCE_HELP),
):
    """Play the data-gathering agents against a population and write the games as a dataset.

    The dataset's behaviors are the study's names, so fit / beta / solve / evaluate run on it unchanged.
    """
    guard_out(out, [], force)

    cfg = _cfg(max_steps)
    names = many("--agent", agent, agents=agents) or ["random", "semi-careful", "aggressive", "semi-aggressive"]
    _check_specs(names, humans, cfg)
    check_out(out)
    if out.suffix.lower() not in (".jsonl", ".parquet"):
        fail(f"--out {out}: use a .jsonl or .parquet file")
    if json_out:
        ds = run_collect(cfg, names, humans, episodes, seed)
    else:
        with _progress() as p:
            task = p.add_task(f"collecting vs {humans}", total=len(names))
            ds = run_collect(cfg, names, humans, episodes, seed, progress=lambda i, n: p.advance(task))
    try:
        write_dataset(ds, out)
    except DatasetError as e:
        fail(str(e))
    per = {}
    for g in ds.games:
        d = per.setdefault(g.behavior, [0, 0.0, 0.0])
        d[0] += 1
        d[1] += g.agent_score
        d[2] += g.human_score
    rows = [[b, n, a / n, h / n, (a + h) / n] for b, (n, a, h) in per.items()]
    if json_out:
        print_json({"out": str(out), "games": len(ds), "humans": humans, "seed": seed,
                    "per_behavior": [dict(zip(["behavior", "n", "agent", "human", "welfare"], r)) for r in rows]})
        return
    common.console.print(table(f"collected {len(ds)} games vs {humans} (seed {seed})",
                        ["behavior", "n", "mean agent", "mean human", "mean welfare"], rows))
    common.console.print(f"wrote {out}")


@app.command()
def reproduce(
    export: Optional[Path] = typer.Argument(None, help="the study export (real games); without it the report "
                                            "runs on games collected from a shipped population"),
    out: Path = typer.Option(Path("report"), "--out", help="folder for report.md, figures and numbers"),
    episodes: int = typer.Option(5000, "--episodes", min=10, help="evaluation episodes per agent"),
    humans: Optional[str] = typer.Option(None, "--humans",
                                         help="humans for the agents' rows (default study, else study-fit, else mixed)"),
    seed: int = typer.Option(0, "--seed", min=0),
    collect_episodes: int = typer.Option(300, "--collect-episodes", min=10,
                                         help="games per data-gathering agent when collecting (no EXPORT)"),
    sweep_episodes: int = typer.Option(2000, "--sweep-episodes", min=10, help="episodes per point of the beta sweep"),
    workers: int = typer.Option(1, "--workers", min=1),
    agent: Optional[List[str]] = typer.Option(None, "--agent", help="also evaluate this agent SPEC (repeatable); "
                                              "the report's own list is fixed"),
    json_out: bool = typer.Option(False, "--json"),
    export_opt: Optional[Path] = hidden(None, "--export"),
    population: Optional[str] = hidden(None, "--population"),
    force: bool = typer.Option(False, "--force", help=FORCE_HELP),
):
    """Write the reproduction report: the paper's tables beside ours, with figures and numbers."""
    guard_out(out, [export], force, folder=True)

    export = export_path(export, export_opt, required=False)
    population = one("--humans", humans, population=population)
    opts = ReportOptions(export=export, out=out, episodes=episodes, population=population, seed=seed,
                         collect_episodes=collect_episodes, sweep_episodes=sweep_episodes, workers=workers,
                         agents=tuple(agent or ()))
    res = run_reproduce(opts, console=common.err_console)    # progress on stderr (stdout stays the result, --json too)
    failed = sorted((res.numbers or {}).get("errors") or {})   # sections that raised (not merely unavailable)
    if json_out:
        print_json({"report": str(res.report), "artefacts": [str(p) for p in res.artefacts],
                    "sections": res.sections, "failed_sections": failed})
    else:
        common.console.print(f"wrote {res.report} ({len(res.artefacts)} artefacts)")
        missing = {k: v for k, v in res.sections.items() if v != "ok"}
        for k, v in missing.items():
            common.console.print(f"  section {k}: {escape(v)}")
    if failed:
        fail(f"{len(failed)} report section(s) failed: "
             + "; ".join(f"{k} ({res.sections.get(k, '?').removeprefix('not available: ')})" for k in failed)
             + f" - the rest of the report is in {res.report}", code=1)
