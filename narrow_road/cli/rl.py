"""CLI commands of the RL package: ``train`` (SB3 agents), ``sweep`` (grids of experiments), ``bc``
(behaviour-cloned human players).  Heavy imports (torch, SB3) happen inside the commands."""
from __future__ import annotations

from pathlib import Path
from typing import List, Optional

import typer

from narrow_road.cli.app import app
from narrow_road.cli.common import console, fail, print_json, table
from narrow_road.cli.vocab import check_out, export_path, hidden, many, one, unused
from narrow_road.cli.common import FORCE_HELP, console, fail, guard_out, print_json, table
from narrow_road.experiments.sweep import SweepError, load_sweep, run_sweep, summary_rows
from narrow_road.humans.bc import BCError, fit_and_report, fit_bc_excluding_fold, load_moves_dataset
from narrow_road.humans.likelihood import human_loglik_table
from narrow_road.registry import SpecError
from narrow_road.rl.grid_env import GridEnvConfigError
from narrow_road.policy_folders import PolicyLoadError, UnsafeFileError, seal_folder
from narrow_road.rl.train import TrainConfig, TrainError, reevaluate as _reeval, train as _train
from narrow_road.humans.bc import BCError
from narrow_road.files import SHIPPED_POLICIES, write_atomic
from narrow_road.scenario import DEFAULT_DRIVER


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
    algo: str = typer.Option("ppo", help="ppo | maskable-ppo | a2c | dqn (every env acts in Discrete(4): "
                                         "no SAC / TD3)"),
    env: str = typer.Option("GridRoad-v0", help="GridRoad-v0 | HumanSide-v0 | NarrowRoad-v0 (the road at the "
                                                "grid pilot's decision epochs, NarrowRoadDecision-v0)"),
    humans: Optional[str] = typer.Option(None, help="the human side: GridRoad-v0 a humans SPEC [default: study]; "
                                                    "NarrowRoad-v0 the oncoming driver [default: grid:study]"),
    agent: Optional[List[str]] = typer.Option(None, "--agent", help="HumanSide-v0: agent SPEC to train against "
                                              "(repeatable) [default: the study's four]"),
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
    anchor: Optional[str] = typer.Option(None, help="HumanSide-v0: humans SPEC of the likelihood bonus "
                                                    "(e.g. bc:PATH)"),
    anchor_weight: float = typer.Option(0.0, help="HumanSide-v0: weight of log p_anchor(move | state)"),
    init_anchor: bool = typer.Option(False, "--init-anchor", help="HumanSide-v0: start the policy as the anchor "
                                     "(distilled over every state) before RL"),
    anchor_kl: bool = typer.Option(False, "--anchor-kl", help="HumanSide-v0: subtract weight * log pi(move) too "
                                   "(KL-regularised towards the anchor)"),
    preset: Optional[str] = typer.Option(None, help="NarrowRoad-v0: road preset [default: passing-place]"),
    play: str = typer.Option("greedy", help="how the saved policy plays by default: greedy | stochastic"),
    eval_seed: int = typer.Option(12345, help="first evaluation seed (NarrowRoad-v0: drive seeds from here)"),
    eval_baseline: Optional[List[str]] = typer.Option(None, "--eval-baseline",
                                                      help="NarrowRoad-v0: agent SPEC driven on the same seeds"),
    hp: Optional[List[str]] = typer.Option(None, "--hp", help="hyperparameter KEY=VALUE (JSON value), repeatable"),
    reevaluate: bool = typer.Option(False, "--reevaluate", help="do not train: re-run the evaluation of "
                                    "--out/--name with the current code and rewrite its manifest"),
    json_out: bool = typer.Option(False, "--json", help="print the manifest as JSON"),
    agents: Optional[str] = hidden(None, "--agents"),
    driver: Optional[str] = hidden(None, "--driver"),
    force: bool = typer.Option(False, "--force", help=FORCE_HELP),
):
    """Train an SB3 agent (or human-side player) into OUT/NAME.

    Writes OUT/NAME/model.zip, manifest.json, SB3's monitor and progress logs (logs/) and
    learning-curve.png.
    """
    guard_out(out / name, [], force or resume or reevaluate, folder=True)
    import json as _json

    hyper = {}
    for item in hp or []:
        k, sep, v = item.partition("=")
        if not sep or not k.strip():
            fail(f"--hp must be KEY=VALUE (VALUE as JSON, e.g. ent_coef=0.05), got {item!r}")
        try:
            hyper[k.strip()] = _json.loads(v)
        except _json.JSONDecodeError:
            hyper[k.strip()] = v
    envname = env.split("/")[-1]
    road = envname in ("NarrowRoad-v0", "NarrowRoadDecision-v0")
    agent_list = many("--agent", agent, agents=agents)
    if road:
        driver = one("--humans", humans, driver=driver) or DEFAULT_DRIVER
        humans = None
        unused("to --env NarrowRoad-v0 (the ego plays against --humans, the oncoming driver)",
               agent=agent_list or None)
    else:
        unused(f"to --env {env} (only NarrowRoad-v0 has a road)", preset=preset, driver=driver)
        driver = DEFAULT_DRIVER
        if envname == "HumanSide-v0":
            unused("to --env HumanSide-v0 (the learner is the human; give its opponents with --agent)",
                   humans=humans)
        else:
            unused(f"to --env {env} (the agent trains against --humans)", agent=agent_list or None)
    preset = preset or "passing-place"
    tc = TrainConfig(algo=algo, env=env, humans=humans, agents=",".join(agent_list) or None, steps=steps, seed=seed, name=name,
                     beta=beta, n=n, n_envs=n_envs, eval_episodes=eval_episodes, eval_seed=eval_seed,
                     checkpoint_every=checkpoint_every, out_dir=str(out), anchor=anchor,
                     anchor_weight=anchor_weight, init_anchor=init_anchor, anchor_kl=anchor_kl, preset=preset,
                     driver=driver, play=play,
                     eval_baselines=tuple(eval_baseline or ()), hyperparams=hyper)
    try:
        if reevaluate:
            try:
                man = _reeval(out / name, log=(lambda *a: None) if json_out else console.print)
            except PolicyLoadError as e:
                fail(str(e))
        else:
            man = _train(tc, resume=resume, progress=not json_out, keep_checkpoints=keep_checkpoints,
                         log=(lambda *a: None) if json_out else console.print)
    except (TrainError, GridEnvConfigError, SpecError) as e:
        fail(str(e))
    except TypeError as e:  # an SB3 constructor rejecting a --hp key
        fail(f"--hp: {e}")
    if json_out:
        print_json(man)
        return
    title = (f"{man['algorithm']} {man['name']}: {man['steps']} steps in {man['train_seconds']} s "
             f"({out / name})")
    if man["env_id"].endswith(("NarrowRoad-v0", "NarrowRoadDecision-v0")):
        console.print(table(title, ["agent", "success", "collision", "deadlock", "agent score", "human score"],
                            _drive_rows({man["evaluation"]["agent"]: man["evaluation"],
                                         **man.get("baselines_same_seeds", {})})))
        return
    console.print(table(title, ["metric", "value", "95% CI"], _eval_rows(man["evaluation"])))


def _drive_rows(evals: dict) -> list[list]:
    def rate(d):
        return f"{d['rate']:.3f} [{d['lo']:.3f}, {d['hi']:.3f}]"

    def mean(d):
        return "-" if d["mean"] is None else f"{d['mean']:.2f} [{d['lo']:.2f}, {d['hi']:.2f}]"
    return [[name, rate(e["success"]), rate(e["collision"]), rate(e["deadlock"]), mean(e["agent_score"]),
             mean(e["human_score"])] for name, e in evals.items()]


@app.command()
def sweep(
    config: Path = typer.Argument(..., help="sweep config (.json or .toml)"),
    out: Optional[Path] = typer.Option(None, help="results folder (default: the config's 'out' or sweeps/NAME)"),
    workers: int = typer.Option(1, help="local worker processes"),
    ray_address: Optional[str] = typer.Option(None, "--ray-address", help="run cells on Ray ('local' or host:port)"),
    games: Optional[bool] = typer.Option(None, "--games/--no-games",
                                         help="also store every game in OUT/dataset.* (default: the config's "
                                              "'games', else summaries only)"),
    json_out: bool = typer.Option(False, "--json"),
    force: bool = typer.Option(False, "--force", help=FORCE_HELP),
):
    """Run a resumable grid of experiments (beta x populations x seeds x agents, or training seeds)."""
    guard_out(out, [config], force, folder=True)
    try:
        sw = load_sweep(config, out=out, games=games)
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
    export: Optional[Path] = typer.Argument(None, help="study export JSON or a dataset (.jsonl/.parquet) "
                                            "[default: $NARROW_ROAD_STUDY_EXPORT or the shared study export]"),
    out: Optional[Path] = typer.Option(None, "--out", help="where to write the fitted player (a bc:PATH SPEC); "
                                       "without it nothing is written"),
    model: str = typer.Option("logistic", help="logistic | mlp"),
    folds: int = typer.Option(5, help="k for the held-out log-likelihood (k-fold by game); 0 skips it"),
    seed: int = typer.Option(0),
    epochs: int = typer.Option(300),
    exclude_fold: Optional[int] = typer.Option(None, "--exclude-fold",
                                               help="fit on the games outside this fold of the --folds k-fold "
                                                    "(seed --seed) and skip the report: an anchor whose "
                                                    "held-out games are known"),
    force: bool = typer.Option(False, "--force", help=FORCE_HELP),
    json_out: bool = typer.Option(False, "--json"),
    export_opt: Optional[Path] = hidden(None, "--export"),
):
    """Fit a behaviour-cloned human player on the study's moves; report held-out log-likelihood.

    The player is written only where --out says.
    """
    export = export_path(export, export_opt)
    check_out(out, force=force, inputs=[export])
    if exclude_fold is not None and out is None:
        fail("--exclude-fold fits a player to save: give --out PATH")
    if exclude_fold is not None:
        try:
            if folds < 2:
                raise BCError(f"--exclude-fold needs --folds >= 2, got {folds}")
            player = fit_bc_excluding_fold(load_moves_dataset(export), k=folds, seed=seed, fold=exclude_fold,
                                           kind=model, epochs=epochs)
            player.meta["source"] = str(export) if export else "study export"
            player.save(out)
        except BCError as e:
            fail(str(e))
        info = {"out": str(out), "kind": model, **player.meta}
        if json_out:
            print_json(info)
        else:
            h = player.meta["held_out"]
            console.print(f"{player.name}: fitted on {player.meta['games']} games ({player.meta['moves']} moves), "
                          f"fold {h['fold']} of {h['k']} (seed {h['seed']}, {h['games']} games) held out -> {out}")
        return
    try:
        rep = fit_and_report(export, out, kind=model, folds=folds, seed=seed, epochs=epochs,
                             progress=not json_out)
    except BCError as e:
        fail(str(e))
    if json_out:
        print_json(rep)
        return
    rows = [[r["model"], r["moves"], r["mean_loglik"], r.get("note", "")] for r in rep["held_out"]]
    where = f"player written to {rep['out']}" if rep["out"] else "player not saved (give --out PATH)"
    console.print(table(f"held-out log-likelihood per human move ({rep['folds']}-fold by game); {where}",
                        ["model", "moves", "mean log-lik [nats]", "note"], rows))


@app.command("human-ll")
def human_ll(
    export: Optional[Path] = typer.Argument(None, help="study export JSON or a dataset (.jsonl/.parquet) "
                                            "[default: $NARROW_ROAD_STUDY_EXPORT or the shared study export]"),
    folds: int = typer.Option(5, help="k of the k-fold by game"),
    seed: int = typer.Option(0, help="seed of the fold assignment"),
    humans: Optional[List[str]] = typer.Option(None, "--humans", help="humans SPEC of a learned player not "
                                               "fitted to the moves (repeatable) [default: every shipped "
                                               "human-side SB3 policy]"),
    eps: float = typer.Option(1e-3, help="uniform-over-legal mixed into the learned players' probabilities"),
    bc_kind: str = typer.Option("logistic", help="BC model kind of the k-fold row: logistic | mlp"),
    calibrated: bool = typer.Option(True, "--calibrated/--no-calibrated",
                                    help="include the calibrated population (EM per fold; the slow part)"),
    json_out: bool = typer.Option(False, "--json"),
    export_opt: Optional[Path] = hidden(None, "--export"),
    player: Optional[List[str]] = hidden(None, "--player"),
    population: Optional[bool] = hidden(None, "--population/--no-population"),
):
    """Log-likelihood per move of the study's human moves under each model of people.

    Learned human players (BC k-fold, PPO) beside the Laplace models, the calibrated population and
    uniform, on all games and on one held-out fold.
    """
    export = export_path(export, export_opt)
    player = many("--humans", humans, player=player) or None
    population = calibrated if population is None else population
    try:
        if json_out:
            rep = human_loglik_table(export, k=folds, seed=seed, players=player, eps=eps, bc_kind=bc_kind,
                                     population=population)
        else:
            from rich.progress import (BarColumn, MofNCompleteColumn, Progress,  # ~20 ms: only when shown
                                       TextColumn, TimeElapsedColumn)
            with Progress(TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(),
                          TimeElapsedColumn(), console=console, transient=True) as prog:
                task = prog.add_task("human-ll", total=None)

                def cb(done, total, label):
                    prog.update(task, completed=done, total=total, description=f"human-ll: {label}")
                rep = human_loglik_table(export, k=folds, seed=seed, players=player, eps=eps, bc_kind=bc_kind,
                                         population=population, progress=cb)
    except (BCError, SpecError) as e:
        fail(str(e))
    if json_out:
        print_json(rep)
        return
    s = rep["subset"]
    sub = rep["rows"][0]
    rows = [[r["model"], r["kind"], f"{r['ll_all']:.3f}", f"{r['ll_subset']:.3f}", r["note"]] for r in rep["rows"]]
    console.print(table(f"log-likelihood per human move: {rep['games']} games / {rep['moves']} moves; subset = "
                        f"fold {s['fold']} of {s['k']} (seed {s['seed']}): {sub['subset_games']} games / "
                        f"{sub['subset_moves']} moves", ["model", "kind", "all games", "subset", "note"], rows))


@app.command("policy-seal")
def policy_seal(
    folder: Path = typer.Argument(..., help="a policy folder (model.zip + manifest.json) you made or checked"),
    json_out: bool = typer.Option(False, "--json", help="print the manifest's new sha256 entries as JSON"),
):
    """Record the SHA-256 of each policy file in its manifest.

    Train does this for the models it writes.  Loading refuses a folder whose files do not match; seal only
    files you trust to be what you think they are - loading never unpickles anything, the digest guards
    against a changed file."""
    if Path(folder).resolve().is_relative_to(SHIPPED_POLICIES.resolve()):
        fail(f"{folder} is a shipped policy; its digests are part of the release (copy it elsewhere to reseal)")
    try:
        man = seal_folder(folder, write=write_atomic)
    except UnsafeFileError as e:
        fail(str(e))
    if json_out:
        print_json(man["sha256"])
    else:
        console.print(table(f"sealed {folder}", ["file", "sha256"], [[k, v] for k, v in man["sha256"].items()]))
