"""CLI command ``evaluate``: agents against a population, with statistics (a topic of its own, so that
the command loads the engine and the statistics but not the data-gathering, the report or the planners
unless an agent SPEC needs them).  The command's work is :mod:`narrow_road.cli.evaluation_run`, which
a plain call (:mod:`narrow_road.cli.plain`) runs without Typer."""
from __future__ import annotations

from pathlib import Path
from typing import List, Optional

import typer

from narrow_road.cli.app import app
from narrow_road.cli.common import FORCE_HELP
from narrow_road.cli.evaluation_run import run_evaluate


@app.command()
def evaluate(
    agent: List[str] = typer.Option(..., "--agent", help="agent SPEC (repeatable): a name, table:PATH#NAME, ..."),
    humans: str = typer.Option("study", "--humans", help="humans SPEC: study (the validated model of the study's "
                               "people), a population name, model:PATH, table:PATH#NAME"),
    episodes: int = typer.Option(10000, "--episodes", min=1),
    seed: int = typer.Option(0, "--seed", min=0),
    workers: int = typer.Option(1, "--workers", min=1, help="processes (results do not depend on it)"),
    out: Optional[Path] = typer.Option(None, "--out", help="write every game to this dataset (.jsonl/.parquet)"),
    baseline: Optional[str] = typer.Option(None, "--baseline", help="compare against this agent (default sarl, else the first)"),
    max_steps: int = typer.Option(50, "--max-steps", min=1, help="step cap of a game (then a timeout)"),
    chunk: int = typer.Option(1_000_000, "--chunk", min=1,
                              help="episodes per engine chunk (memory; part of the seed's definition)"),
    ray_address: Optional[str] = typer.Option(None, "--ray-address",
                                              help="run the chunks on Ray: 'local' or HOST:PORT"),
    json_out: bool = typer.Option(False, "--json", help="machine-readable output"),
    force: bool = typer.Option(False, "--force", help=FORCE_HELP),
):
    """Evaluate agents against a population: scores with 95% CIs and comparisons.

    Scores [game units] with 95% CIs, collision/timeout rates, game length [grid steps], and each agent
    against a baseline (Welch and Mann-Whitney, Holm-corrected; bootstrap CIs of the differences).
    Any number of episodes at constant memory (the engine runs in chunks; --out streams the games).
    """
    run_evaluate(agent, humans, episodes, seed, workers, out, baseline, max_steps, chunk, ray_address, json_out, force)
