"""CLI commands of the RL package: ``train`` (SB3 agents), ``sweep`` (grids of experiments), ``bc``
(behaviour-cloned human players).  Heavy imports (torch, SB3) happen inside the commands."""
from __future__ import annotations

from pathlib import Path
from typing import Optional

import typer

from narrow_road.cli import app
from narrow_road.cli.common import console, fail, print_json, table


def _eval_rows(ev: dict | None) -> list[list]:
    if not ev:
        return []
    rows = []
    for k in ("agent_score", "human_score", "welfare"):
        p = k.split("_")[0]
        if k in ev:
            rows.append([k, ev[k], f"[{ev.get(p + '_low', float('nan')):.2f}, {ev.get(p + '_high', float('nan')):.2f}]"])
    for k in ("collision_rate", "timeout_rate", "mean_steps"):
        if k in ev:
            rows.append([k, ev[k], ""])
    return rows


@app.command()
def train(
    algo: str = typer.Option("ppo", help="ppo | dqn | maskable-ppo"),
    env: str = typer.Option("GridRoad-v0", help="GridRoad-v0 | HumanSide-v0 | NarrowRoad-v0"),
    humans: Optional[str] = typer.Option(None, help="humans SPEC the agent trains against (default: mixed)"),
    agents: Optional[str] = typer.Option(None, help="HumanSide-v0: comma-separated agent SPECs to train against"),
    steps: int = typer.Option(50_000, help="total environment steps"),
    seed: int = typer.Option(0),
    name: str = typer.Option(..., help="folder name under --out (policies/NAME)"),
    beta: float = typer.Option(1.0, help="weight of the learner's own score (1 selfish, 0.5 social)"),
    n: int = typer.Option(6, help="grid columns"),
    n_envs: int = typer.Option(4, help="parallel envs (DummyVecEnv)"),
    eval_episodes: int = typer.Option(2000, help="evaluation episodes written to the manifest"),
    checkpoint_every: int = typer.Option(10_000, help="checkpoint period in steps"),
    out: Path = typer.Option(Path("policies"), help="where policies/NAME goes"),
    resume: bool = typer.Option(False, "--resume", help="continue from the newest checkpoint / saved model"),
    keep_checkpoints: bool = typer.Option(False, "--keep-checkpoints"),
    json_out: bool = typer.Option(False, "--json", help="print the manifest as JSON"),
):
    """Train an SB3 agent (or human-side player) and write policies/NAME/{model.zip,manifest.json}."""
    from narrow_road.registry import SpecError
    from narrow_road.rl.grid_env import GridEnvConfigError
    from narrow_road.rl.train import TrainConfig, TrainError, train as _train
    tc = TrainConfig(algo=algo, env=env, humans=humans, agents=agents, steps=steps, seed=seed, name=name,
                     beta=beta, n=n, n_envs=n_envs, eval_episodes=eval_episodes,
                     checkpoint_every=checkpoint_every, out_dir=str(out))
    try:
        man = _train(tc, resume=resume, progress=not json_out, keep_checkpoints=keep_checkpoints,
                     log=(lambda *a: None) if json_out else console.print)
    except (TrainError, GridEnvConfigError, SpecError) as e:
        fail(str(e))
    if json_out:
        print_json(man)
        return
    console.print(table(f"{man['algorithm']} {man['name']}: {man['steps']} steps in {man['train_seconds']} s "
                        f"({out / name})", ["metric", "value", "95% CI"], _eval_rows(man["evaluation"])))


@app.command()
def sweep(
    config: Path = typer.Argument(..., help="sweep config (.json or .toml)"),
    out: Optional[Path] = typer.Option(None, help="results folder (default: the config's 'out' or sweeps/NAME)"),
    workers: int = typer.Option(1, help="local worker processes"),
    ray_address: Optional[str] = typer.Option(None, "--ray-address", help="run cells on Ray ('local' or host:port)"),
    json_out: bool = typer.Option(False, "--json"),
):
    """Run a grid of experiments (beta x populations x seeds x agents, or training seeds); resumable."""
    from narrow_road.rl.sweep import SweepError, load_sweep, run_sweep, summary_rows
    try:
        sw = load_sweep(config, out=out)
        res = run_sweep(sw, workers=workers, ray_address=ray_address, progress=not json_out)
    except SweepError as e:
        fail(str(e))
    if json_out:
        print_json({"out": str(res.out), "csv": str(res.csv), "cells": len(res.rows), "done_before": res.skipped,
                    "ran": res.ran, "summary": summary_rows(res.rows)})
        return
    rows = summary_rows(res.rows)
    cols = list(rows[0].keys()) if rows else ["cell"]
    console.print(table(f"sweep {sw.name}: {res.ran} cells run, {res.skipped} already done -> {res.csv}",
                        cols, [[r[c] for c in cols] for r in rows]))


@app.command()
def bc(
    export: Optional[Path] = typer.Option(None, help="study export JSON or a dataset (.jsonl/.parquet); "
                                                    "default: the shared study export"),
    out: Path = typer.Option(Path("policies/bc-study.json"), help="where the fitted player is written"),
    model: str = typer.Option("logistic", help="logistic | mlp"),
    folds: int = typer.Option(5, help="k for the held-out log-likelihood (k-fold by game); 0 skips it"),
    seed: int = typer.Option(0),
    epochs: int = typer.Option(300),
    json_out: bool = typer.Option(False, "--json"),
):
    """Fit a behaviour-cloned human player on the study's moves; report held-out log-likelihood."""
    from narrow_road.rl.bc import BCError, fit_and_report
    try:
        rep = fit_and_report(export, out, kind=model, folds=folds, seed=seed, epochs=epochs,
                             progress=not json_out)
    except BCError as e:
        fail(str(e))
    if json_out:
        print_json(rep)
        return
    rows = [[r["model"], r["moves"], r["mean_loglik"], r.get("note", "")] for r in rep["held_out"]]
    console.print(table(f"held-out log-likelihood per human move ({rep['folds']}-fold by game); "
                        f"player written to {rep['out']}", ["model", "moves", "mean log-lik", "note"], rows))
