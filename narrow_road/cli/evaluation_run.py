"""The work of ``narrow-road evaluate``, without Typer: :func:`run_evaluate` is the command's body from plain
values (the Typer command of :mod:`narrow_road.cli.evaluation` and the plain path of
:mod:`narrow_road.cli.plain` both call it), :func:`evaluate_agents` its evaluation.  The process / Ray
executors load only when ``--workers`` or ``--ray-address`` asks for them, rich only when a table or a
progress bar is drawn."""
from __future__ import annotations

from contextlib import nullcontext
from pathlib import Path

import numpy as np

from narrow_road.cli import common
from narrow_road.cli.common import fail, guard_out, print_json, table
from narrow_road.cli.vocab import check_out
from narrow_road.experiments.streaming import DEFAULT_CHUNK, compare_streams, evaluate_many, evaluate_stream
from narrow_road.grid.rules import GameConfigError, GridConfig
from narrow_road.registry import SpecError, make_agent, make_humans


def _progress():
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn  # ~20 ms: shown
    return Progress(TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(), TimeElapsedColumn(),
                    console=common.console, transient=True)


def _cfg(max_steps: int):
    try:
        return GridConfig(max_steps=max_steps)
    except GameConfigError as e:
        fail(str(e))


def _check_specs(agents: list[str], humans: str, cfg):
    for kind, spec, make in [*(("agent", a, make_agent) for a in agents), ("humans", humans, make_humans)]:
        try:
            make(spec, cfg)
        except SpecError as e:
            fail(str(e))
        except (OSError, ValueError) as e:
            fail(f"{kind} {spec!r}: {e}")


def evaluate_agents(cfg, agents: list[str], humans: str, episodes: int, seed: int, *, workers: int = 1,
                    record: bool = False, baseline: str | None = None, progress=None, chunk: int | None = None,
                    on_chunk=None, ray_address: str | None = None) -> dict:
    """Run every agent on one population with one seed (common random numbers: the same participants
    for every agent) and compare each with the baseline (``sarl`` if evaluated, else the first agent).

    The engine runs in chunks (:mod:`narrow_road.experiments.streaming`): memory does not grow with
    ``episodes``; ``on_chunk(agent, k, result)`` receives each chunk (its games when ``record``).
    ``workers > 1`` spreads the chunks over processes, ``ray_address`` over a Ray cluster (record-less);
    the numbers do not depend on either.  ``progress(done, total)`` counts chunks."""

    chunk = chunk or DEFAULT_CHUNK
    names = list(dict.fromkeys(agents))
    if not record and on_chunk is None and (workers > 1 or ray_address):
        from narrow_road.experiments.parallel import make_executor  # multiprocessing (~30 ms): only when asked
        executor = make_executor(workers, ray_address)
        try:     # every chunk of every agent is one job: the agents run side by side
            res = evaluate_many(cfg, names, humans, episodes, seed, chunk=chunk, executor=executor,
                                progress=progress)
        finally:
            executor.close()
        by_name = dict(zip(names, res))
    else:
        by_name = {}
        per = -(-episodes // chunk)
        for i, a in enumerate(names):
            cb = None if on_chunk is None else (lambda k, r, a=a: on_chunk(a, k, r))
            pr = None if progress is None else (lambda d, n, i=i: progress(i * per + d, per * len(names)))
            by_name[a] = evaluate_stream(cfg, a, humans, episodes, seed, chunk=chunk, record=record, on_chunk=cb,
                                         progress=pr)
    if baseline is None:
        baseline = "sarl" if "sarl" in by_name else names[0]
    comps = compare_streams(by_name, baseline, np.random.default_rng(seed)) if len(names) > 1 else []
    return {"humans": humans, "episodes": episodes, "seed": seed, "baseline": baseline,
            "results": [by_name[a] for a in names], "comparisons": comps}


def run_evaluate(agent: list[str], humans: str = "study", episodes: int = 10000, seed: int = 0, workers: int = 1,
                 out: Path | None = None, baseline: str | None = None, max_steps: int = 50,
                 chunk: int = 1_000_000, ray_address: str | None = None, json_out: bool = False,
                 force: bool = False) -> None:
    """``narrow-road evaluate`` with these option values (see its help)."""
    guard_out(out, [], force)
    cfg = _cfg(max_steps)
    check_out(out)
    _check_specs(agent, humans, cfg)
    if baseline is not None and baseline not in agent:
        fail(f"--baseline {baseline!r} is not one of the --agent SPECs {agent}")
    if out is not None and ray_address:
        fail("--out writes every game on this machine; run it without --ray-address")

    names = list(dict.fromkeys(agent))
    writer, write_errors = None, ()
    if out is not None:
        if out.suffix.lower() not in (".jsonl", ".parquet"):
            fail(f"--out {out}: use a .jsonl or .parquet file")
        # the dataset writer (data.io, data.study, data.validate: ~5 ms of start-up, ~20 ms uncompiled) only for
        # --out (tests/test_layers.py: LAZY_FOR_STARTUP)
        from narrow_road.data.io import DatasetError, DatasetWriter
        write_errors = (DatasetError,)
        # the games go to the file chunk by chunk; it replaces --out only once every game is in it
        writer = DatasetWriter(out, games=episodes * len(names), n=cfg.n, bays=cfg.bays,
                               source=f"narrow-road evaluate vs {humans}, seed {seed}")
    on_chunk = None if writer is None else (lambda a, k, r: writer.write(r.dataset.games))

    def run(progress=None):
        return evaluate_agents(cfg, agent, humans, episodes, seed, workers=workers, record=out is not None,
                               baseline=baseline, chunk=chunk, on_chunk=on_chunk, ray_address=ray_address,
                               progress=progress)

    try:
        with writer if writer is not None else nullcontext():
            # the bar is transient: rich draws it on a terminal (or in Jupyter) only and leaves nothing in a pipe
            # or a file, so elsewhere it is not built (rich.progress, its refresh thread: ~15 ms of a short call)
            if json_out or not (common.console.is_terminal or common.console.is_jupyter):
                rep = run()
            else:
                with _progress() as p:
                    task = p.add_task(f"evaluating on {humans} (chunks)", total=-(-episodes // chunk) * len(names))
                    rep = run(lambda done, total: p.update(task, completed=done, total=total))
    except write_errors as e:
        fail(str(e))
    if json_out:
        print_json({"humans": humans, "episodes": episodes, "seed": seed, "baseline": rep["baseline"],
                    "summaries": [r.summary.to_dict() for r in rep["results"]],
                    "comparisons": [c.to_dict() for c in rep["comparisons"]],
                    "out": str(out) if out else None})
        return
    rows = []
    for r in rep["results"]:
        s = r.summary
        rows.append([s.agent, _ci(s.agent_score), _ci(s.human_score), _ci(s.welfare),
                     f"{s.collision_rate.rate:.3f}", f"{s.timeout_rate.rate:.3f}", f"{s.mean_steps:.1f}",
                     " ".join(f"{k}={v:.2f}" for k, v in s.first.items() if v)])
    common.console.print(table(f"{humans}: {episodes} episodes per agent, seed {seed} (95% CIs)",
                        ["agent", "agent score [game units]", "human score [game units]",
                         "welfare [game units]", "collision [rate]", "timeout [rate]", "steps [grid steps]",
                         "first through [share]"], rows))
    if rep["comparisons"]:
        crow = [[c.x, c.measure, f"{c.diff:+.2f} [{c.diff_low:+.2f}, {c.diff_high:+.2f}]",
                 _p(c.welch_p), _p(c.p_holm), _p(c.mwu_p), _p(c.mwu_p_holm)] for c in rep["comparisons"]]
        common.console.print(table(f"against {rep['baseline']} (Holm over {len(crow)} comparisons)",
                            ["agent", "measure", "difference [bootstrap 95% CI]", "Welch p", "Holm", "MWU p",
                             "Holm"], crow))
    if out is not None:
        common.console.print(f"wrote {out}")


def _ci(m) -> str:
    return f"{m.mean:.2f} [{m.low:.2f}, {m.high:.2f}]"


def _p(p: float) -> str:
    if p != p:
        return "n/a"
    return "<1e-4" if p < 1e-4 else f"{p:.4f}"


__all__ = ["run_evaluate", "evaluate_agents"]
