"""CLI commands on human-like populations: ``populations`` (list and describe the shipped ones) and
``calibrate`` (fit a population to the human moves of a dataset or study export)."""
from __future__ import annotations

from pathlib import Path

import typer

from narrow_road.cli.app import app
from narrow_road.cli.common import FORCE_HELP, console, fail, guard_out, print_json, table
from narrow_road.data.io import DatasetError, SUFFIXES, read_dataset
from narrow_road.data.records import Dataset
from narrow_road.data.study import ExportError, read_export
from narrow_road.humans.calibrate import CalibrationError, fit_population, held_out_table
from narrow_road.humans.players import PlayerSpecError, TYPES
from narrow_road.humans.populations import describe, population_names
from narrow_road.humans.players import PlayerSpecError


@app.command()
def populations(
    name: str = typer.Argument(None, help="describe only this population"),
    json_out: bool = typer.Option(False, "--json", help="machine-readable JSON"),
):
    """List the shipped human-like populations (humans SPECs).

    Their components, weights and parameter distributions.
    """

    if name is not None and name not in population_names():
        fail(f"unknown population {name!r}; shipped: {', '.join(population_names())}")
    try:
        items = [describe(name)] if name else describe()
    except PlayerSpecError as e:
        fail(str(e))
    if json_out:
        print_json(items)
        return
    for d in items:
        rows = []
        for c in d["components"]:
            ps = ", ".join(f"{k}={_dist(v)}" for k, v in c["params"].items())
            rows.append([c["type"], f"{c['weight']:.3f}", ps or "-"])
        console.print(table(f"{d['name']}: {d['description']}", ["type", "weight", "parameters"], rows))
        held = d.get("meta", {}).get("held_out")
        if held:
            console.print(table(f"{d['name']}: held-out log-likelihood ({d['meta'].get('folds')}-fold, by game)",
                                ["model", "LL per move", "LL per game"],
                                [[h["model"], h["ll_per_move"], h["ll_per_game"]] for h in held]))
    console.print("Other humans SPECs: pop:PATH (a population JSON), model:PATH (a fitted Laplace model), "
                  "table:PATH#NAME (a study table).")


def _dist(v) -> str:
    if isinstance(v, (int, float)):
        return f"{v:.3g}"
    kind = next(k for k in v if k != "p")
    arg = v[kind]
    if kind == "choice" and v.get("p"):
        return "choice(" + ", ".join(f"{a}:{p:.2g}" for a, p in zip(arg, v["p"])) + ")"
    return f"{kind}({', '.join(f'{a:.3g}' if isinstance(a, (int, float)) else str(a) for a in (arg if isinstance(arg, list) else [arg]))})"


def _read(path: Path):

    if not path.exists():
        fail(f"{path} not found")
    try:
        if path.suffix.lower() in SUFFIXES:
            return read_dataset(path)
        return read_export(path).dataset
    except (ExportError, DatasetError) as e:
        fail(str(e))


@app.command()
def calibrate(
    data: Path = typer.Argument(..., help="a dataset (.jsonl/.parquet) or a study export (.json)"),
    out: Path = typer.Option(..., "--out", help="where to write the fitted population JSON (a pop:PATH SPEC)"),
    types: str = typer.Option(",".join(("yielder", "pusher", "reactive", "tom", "level-k", "uniform")),
                              "--types", help="comma-separated player types (repeat a type for several components)"),
    folds: int = typer.Option(0, "--folds", help="also k-fold held-out LL by game beside the Laplace models (0: skip)"),
    max_iter: int = typer.Option(25, "--max-iter", help="EM iterations at most"),
    seed: int = typer.Option(0, "--seed", help="seed of the fold assignment"),
    name: str = typer.Option("calibrated", "--name", help="name stored in the population file"),
    json_out: bool = typer.Option(False, "--json", help="machine-readable JSON"),
    force: bool = typer.Option(False, "--force", help=FORCE_HELP),
):
    """Fit a population to the human moves of the scored games by maximum likelihood.

    The mixture weights and the players' parameters (a per-game mixture; EM + bounded L-BFGS-B).
    """
    guard_out(out, [data], force)
    import numpy as np  # numpy is heavy to import: loaded only when used
    from rich.progress import Progress  # ~20 ms of start-up: only when the progress bar is shown


    tlist = [t.strip() for t in types.split(",") if t.strip()]
    bad = [t for t in tlist if t not in TYPES]
    if bad or not tlist:
        fail(f"unknown player type(s) {bad or types!r}; valid: {', '.join(TYPES)}")
    ds = _read(data)
    games = Dataset([g for g in ds.games if g.scored and g.steps > 0], source=str(data))
    if not games.games:
        fail(f"{data}: no scored games with moves")
    if folds and not 2 <= folds <= len(games.games):      # checked before the fit, not after it
        fail(f"--folds must be 0 (skip) or between 2 and the {len(games.games)} scored games, got {folds}")
    if max_iter < 1:
        fail(f"--max-iter must be >= 1, got {max_iter}")
    rows = []
    try:
        with Progress(console=console, disable=json_out) as prog:
            task = prog.add_task("EM fit", total=max_iter)
            fit = fit_population(games, tlist, max_iter=max_iter,
                                 progress=lambda i, n, ll: prog.update(task, completed=i,
                                                                       description=f"EM fit (LL {ll:.1f})"))
            prog.update(task, completed=max_iter)
            if folds:
                t2 = prog.add_task(f"{folds}-fold held-out", total=folds)
                rows = held_out_table(games, k=folds, types=tlist, rng=np.random.default_rng(seed),
                                      max_iter=max_iter, progress=lambda f, k: prog.update(t2, completed=f))
    except (CalibrationError, PlayerSpecError) as e:
        fail(str(e))
    meta = {"source": Path(data).name, "types": tlist}
    if rows:
        meta |= {"folds": folds, "fold_seed": seed,
                 "held_out": [{"model": r.model, "ll_per_move": r.ll_per_move, "ll_per_game": r.ll_per_game,
                               "moves": r.moves, "games": r.games} for r in rows]}
    pop = fit.population(name, meta=meta)
    pop.save(out)
    if json_out:
        print_json({"out": str(out), **pop.to_spec()})
        return
    console.print(table(f"fitted on {fit.games} games, {fit.moves} moves: LL/move {fit.ll_per_move:.4f}",
                        ["type", "weight", "parameters"],
                        [[c.type, f"{c.weight:.3f}", ", ".join(f"{k}={v:.3g}" for k, v in c.params.items()) or "-"]
                         for c in fit.components]))
    if rows:
        console.print(table(f"held-out log-likelihood ({folds}-fold, by game)", ["model", "LL per move", "LL per game"],
                            [[r.model, r.ll_per_move, r.ll_per_game] for r in rows]))
    console.print(f"wrote {out}  (use it as --humans pop:{out})")
