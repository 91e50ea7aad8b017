"""CLI: ``validate-humans`` - models of people judged by what they predict people do with an agent they
have not seen (leave one agent out, against the agents as played; see narrow_road.humans.validation)."""
from __future__ import annotations

import csv
import io
from pathlib import Path
from typing import List, Optional

import typer

from narrow_road.agents.played import PlayedError, read_source
from narrow_road.cli.app import app
from narrow_road.cli.common import console, err_console, fail, print_json, table
from narrow_road.files import to_json, write_atomic
from narrow_road.data.study import default_export_path
from narrow_road.experiments.engine import run_episodes
from narrow_road.humans.recipe import RecipeError, resolve
from narrow_road.registry import SpecError
from narrow_road.humans.recipe import RecipeError


def _fmt(v, pct=False, digits=2):
    if v is None or (isinstance(v, float) and v != v):
        return "-"
    return f"{100 * v:.0f}%" if pct else f"{v:.{digits}f}"


def _agent_table(rep, model: str, kind: str):
    rows = []
    for r in rep.rows:
        if r.model != model or r.kind != kind:
            continue
        q = r.quantities
        a, c = q["agent_score"], q["collision_rate"]
        rows.append([
            r.behavior, a["n_real"],
            f"{a['real']:.2f} [{a['real_low']:.1f}, {a['real_high']:.1f}] (SE {a['real_se']:.1f})",
            f"{a['pred']:.2f} [{a['pi_low']:.1f}, {a['pi_high']:.1f}]" + ("" if a["covered"] else " *"),
            f"{_fmt(c['real'], True)} [{_fmt(c['real_low'], True)}, {_fmt(c['real_high'], True)}]",
            f"{_fmt(c['pred'], True)} [{_fmt(c['pi_low'], True)}, {_fmt(c['pi_high'], True)}]"
            + ("" if c["covered"] else " *"),
            f"{q['human_score']['real']:.1f} / {q['human_score']['pred']:.1f}",
            f"{q['welfare']['real']:.1f} / {q['welfare']['pred']:.1f}",
            f"{_fmt(q['agent_first']['real'], True)} / {_fmt(q['agent_first']['pred'], True)}",
            f"{q['steps']['real']:.1f} / {q['steps']['pred']:.1f}",
            f"{r.dist_ll['total']:.2f} ({r.dist_ll_reference['total']:.2f})",
        ])
    what = "leave one agent out" if kind == "loao" else "in-sample (fitted on every game)"
    if any(s.model == model and not s.refitted for s in rep.summaries):
        what = "fixed SPEC, not refitted (scored as is)"
    return table(f"{model}: {what} - real vs predicted (* = real outside the 95% predictive interval)",
                 ["agent (as played)", "games", "real agent score [95% CI]", "predicted [95% PI]",
                  "real collisions", "predicted", "human real/pred", "welfare real/pred",
                  "agent first real/pred", "steps real/pred", "dist LL (reference)"], rows)


def _summary_table(rep):
    rows = []
    for s in rep.summaries:
        rows.append([
            s.model + ("" if s.refitted else " (not refitted)"), s.kind,
            f"{s.score_mae:.2f} ({s.score_mae_noise:.2f})", f"{s.collision_mae_pp:.1f} ({s.collision_mae_noise_pp:.1f})",
            _fmt(s.rank_corr), f"{_fmt(s.coverage_score, True)} / {_fmt(s.coverage_collision, True)} / "
                                f"{_fmt(s.coverage_all, True)}",
            f"{s.chi2_score:.1f}", f"{s.chi2_collisions:.1f}", f"{s.chi2_critical:.2f}",
            "yes" if s.passes else "no", f"{s.dist_ll:.3f} ({s.dist_ll_reference:.3f})",
            f"{_fmt(s.move_ll, digits=4)} {s.move_ll_kind}", f"{s.fit_seconds:.1f} / {s.seconds:.1f}"])
    return table("validation by outcomes (noise: the MAE a perfect model has from the real means' own noise)",
                 ["model", "rows", "score MAE (noise)", "collision MAE pp (noise)", "rank corr",
                  "coverage score / coll / all", "chi2 score", "chi2 collisions", "chi2 95%", "within noise",
                  "dist LL/game (reference)", "move LL/move", "fit / total s"], rows)


def _csv(rows: list[dict]) -> str:
    buf = io.StringIO()
    if rows:
        w = csv.DictWriter(buf, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    return buf.getvalue()


def write_outputs(rep, out: Path) -> list[Path]:
    """validation.json, validation.csv and validation.png in ``out`` (each written atomically)."""
    from narrow_road.humans.validation import plot  # loads scipy (heavy): only when used
    out.mkdir(parents=True, exist_ok=True)
    paths = [write_atomic(out / "validation.json", to_json(rep.to_dict()) + "\n"),
             write_atomic(out / "validation.csv", _csv(rep.csv_rows()))]
    plot(rep, out / "validation.png")
    paths.append(out / "validation.png")
    return paths


@app.command("validate-humans")
def validate_humans(
    export: Optional[Path] = typer.Argument(None, help="study export JSON or a dataset (.jsonl/.parquet); default "
                                            "$NARROW_ROAD_STUDY_EXPORT or ../shared/data/seed-study/road-game-export.json"),
    humans: List[str] = typer.Option(..., "--humans", help="a recipe (laplace, laplace-vel, population, bc, "
                                     "uniform, ...: refitted per fold) or any humans SPEC (scored as is); repeatable"),
    json_out: bool = typer.Option(False, "--json", help="machine-readable JSON on stdout"),
    out: Optional[Path] = typer.Option(None, "--out", help="folder for validation.json / .csv / .png"),
    episodes: int = typer.Option(4000, "--episodes", help="simulated games per agent and fit"),
    seed: int = typer.Option(0, "--seed"),
    folds: int = typer.Option(5, "--folds", help="k of the held-out move log-likelihood (0: skip it)"),
    export_opt: Optional[Path] = typer.Option(None, "--export", hidden=True),
):
    """Judge models of people by leaving one agent out: predicted vs real outcomes.

    Fit each model on the other behaviors' games, predict the held-out agent's (as played) real games -
    scores, collisions, who passed first, steps - against the real means with their noise; plus the
    in-sample row, the held-out move log-likelihood and a distributional score.
    """
    from narrow_road.humans.validation import ValidationError, validate  # scipy is heavy to import: loaded only when used

    export = export or export_opt or default_export_path()
    if export is None:
        fail("no study export found: pass EXPORT or set NARROW_ROAD_STUDY_EXPORT")
    try:
        ds, tables = read_source(export)
    except PlayedError as e:
        fail(str(e))
    models = []
    for spec in humans:
        try:
            models.append(resolve(spec))
        except (RecipeError, SpecError, ValueError, OSError, KeyError, TypeError) as e:
            msg = str(e).splitlines()[0] if str(e) else type(e).__name__
            fail(f"--humans {spec}: {msg}")

    def progress(msg):
        err_console.print(f"[dim]validate-humans:[/] {msg}", highlight=False)

    try:
        rep = validate(ds, models, simulate=run_episodes, tables=tables, episodes=episodes, seed=seed, folds=folds,
                       progress=progress)
    except (ValidationError, PlayedError, RecipeError, SpecError) as e:
        fail(str(e))
    paths = write_outputs(rep, out) if out else []
    if json_out:
        print_json(rep.to_dict() | {"written": [str(p) for p in paths]})
        return
    for m in dict.fromkeys(r.model for r in rep.rows):
        console.print(_agent_table(rep, m, "loao"))
    console.print(_summary_table(rep))
    console.print("agents as played: " + "; ".join(
        f"{p['behavior']} {p['verdict']} ({p['agree']}/{p['moves']} moves agree with its table)" for p in rep.played))
    for p in paths:
        console.print(f"wrote {p}")
