"""CLI commands on human models: ``fit`` (the paper's Laplace model from games) and ``model-score``
(log-likelihood and accuracy of a saved model on games)."""
from __future__ import annotations

from pathlib import Path

import typer

from narrow_road.cli.app import app
from narrow_road.cli.common import FORCE_HELP, console, fail, guard_out, print_json, table
from narrow_road.data.io import DatasetError, read_games
from narrow_road.data.study import ExportError
from narrow_road.humans.laplace import LaplaceModel, ModelError
from narrow_road.humans.laplace import ModelError


def _kv(d: dict) -> list[list]:
    """field/value rows with floats at full useful precision (the shared table rounds to 2 places)."""
    return [[k, f"{v:.6g}" if isinstance(v, float) else v] for k, v in d.items()]


def read_games_or_fail(path: Path):
    """A study export (.json) or a dataset (.jsonl/.parquet) -> Dataset; a clear error otherwise."""

    if not path.exists():
        fail(f"{path}: no such file")
    try:
        return read_games(path)
    except (ExportError, DatasetError, ValueError, OSError) as e:
        fail(f"{path}: {e}")


def load_model_or_fail(path: Path):

    try:
        return LaplaceModel.load(path)
    except ModelError as e:
        fail(str(e))


@app.command()
def fit(
    export: Path = typer.Argument(..., help="study export JSON or a .jsonl/.parquet dataset"),
    out: Path = typer.Option(..., "--out", help="MODEL.json to write"),
    no_velocity: bool = typer.Option(False, "--no-velocity", help="state = (agent, human) cells only"),
    behaviors: str = typer.Option("", "--behaviors", help="only games against these agents, comma separated"),
    json_out: bool = typer.Option(False, "--json", help="machine-readable JSON"),
    force: bool = typer.Option(False, "--force", help=FORCE_HELP),
):
    """Fit the paper's Laplace-rule human model on the scored games; save it as JSON."""
    guard_out(out, [export], force)

    ds = read_games_or_fail(export)
    want = [b.strip() for b in behaviors.split(",") if b.strip()] or None
    try:
        m = LaplaceModel.fit(ds, velocity=not no_velocity, behaviors=want)
        m.save(out)
    except ModelError as e:
        fail(str(e))
    except OSError as e:
        fail(f"cannot write {out}: {e}")
    ll = m.log_likelihood(ds, behaviors=want)
    res = {"model": str(out), "velocity": m.velocity, "n": m.model_cfg.n, "bays": m.model_cfg.bays,
           "behaviors": want, "games": m.games, "moves": m.moves, "seen_states": m.seen_states,
           "train_log_likelihood": ll.total, "train_mean_log_likelihood": ll.mean,
           "train_accuracy": ll.accuracy}
    if json_out:
        print_json(res)
        return
    console.print(table(f"Laplace model -> {out}", ["field", "value"], _kv(res)))


@app.command("model-score")
def model_score(
    model: Path = typer.Argument(..., help="MODEL.json written by `fit`"),
    export: Path = typer.Argument(..., help="study export JSON or a .jsonl/.parquet dataset"),
    behaviors: str = typer.Option("", "--behaviors", help="only games against these agents, comma separated"),
    json_out: bool = typer.Option(False, "--json", help="machine-readable JSON"),
):
    """Log-likelihood and accuracy of a human model on the human moves of games.

    The total log-likelihood, its mean per move and the accuracy of the model's most likely move.
    """

    m = load_model_or_fail(model)
    ds = read_games_or_fail(export)
    want = [b.strip() for b in behaviors.split(",") if b.strip()] or None
    try:
        ll = m.log_likelihood(ds, behaviors=want)
    except ModelError as e:
        fail(str(e))
    if ll.moves == 0:
        have = sorted({g.behavior for g in ds.games if g.behavior})
        fail(f"no human moves to score in {export}"
             + (f" among games against {', '.join(want)} (behaviors in the data: {', '.join(have)})" if want else ""))
    res = {"model": str(model), "data": str(export), "games": ll.games, "moves": ll.moves,
           "log_likelihood": ll.total, "mean_log_likelihood": ll.mean, "accuracy": ll.accuracy}
    if json_out:
        print_json(res)
        return
    console.print(table("model score", ["field", "value"], _kv(res)))
