"""CLI commands of the continuous scenario: ``drive`` (headless evaluation of a grid agent at the ego's
wheel against an oncoming driver) and ``fidelity`` (grid-predicted vs continuous outcomes)."""
from __future__ import annotations

from pathlib import Path
from typing import List, Optional

import typer

from narrow_road.cli.app import app
from narrow_road.cli.common import FORCE_HELP, console, fail, guard_out, print_json, table
from narrow_road.cli.vocab import hidden, many, one
from narrow_road.data.io import write_dataset
from narrow_road.data.records import Dataset
from narrow_road.registry import SpecError
from narrow_road.scenario import DEFAULT_DRIVER
from narrow_road.scenario.drivers import DriverError, make_driver
from narrow_road.scenario.evaluate import drive as run_drive, episode_record, resolve_agent, summarise
from narrow_road.scenario.fidelity import FIDELITY_COLUMNS, fidelity as run_fidelity
from narrow_road.scenario.road import ScenarioConfigError, preset
from narrow_road.scenario.road import preset as make_preset

# the unit of each measure `drive` prints
# the fidelity table's physical columns (JSON keys stay bare): rates are shares of the episodes
FIDELITY_UNITS = {"collision": "0-1", "agent_first": "0-1", "human_first": "0-1", "no_pass": "0-1",
                  "agent_score": "game units", "human_score": "game units",
                  "deferred_steps": "env steps", "braking_steps": "env steps"}
DRIVE_UNITS = {"time_to_pass": "s", "min_gap": "m", "agent_score": "game units", "human_score": "game units"}


def _progress():
    from rich.progress import (BarColumn, MofNCompleteColumn, Progress,  # ~20 ms: only when shown
                               TextColumn, TimeElapsedColumn)
    return Progress(TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(), TimeElapsedColumn(),
                    console=console, transient=True)


def _params(items: list[str] | None) -> dict:
    out = {}
    for it in items or []:
        if "=" not in it:
            fail(f"--humans-param must be NAME=VALUE or NAME=LO,HI, got {it!r}")
        k, v = it.split("=", 1)
        try:
            vals = [float(x) for x in v.split(",")]
        except ValueError:
            fail(f"--humans-param {k}: {v!r} is not a number (or LO,HI)")
        out[k.strip()] = vals[0] if len(vals) == 1 else vals
    return out


def _check(agent: str, driver: str, preset_name: str, params: dict):
    try:
        cfg = preset(preset_name)
    except ScenarioConfigError as e:
        fail(str(e))
    try:
        resolve_agent(agent, cfg.grid_config())
    except SpecError as e:
        fail(str(e) + ", or a scenario policy: bay-careful, push, push-wait, read-motion")
    except (OSError, ValueError) as e:
        fail(f"agent {agent!r}: {e}")
    try:
        make_driver(driver, params, cfg.grid_config())
    except DriverError as e:
        fail(str(e))
    return cfg


def _fmt_rate(d):
    if d["lo"] is None:
        return f"{d['rate']:.3f}"
    return f"{d['rate']:.3f} [{d['lo']:.3f}, {d['hi']:.3f}]"


def _fmt_mean(d):
    if d["mean"] is None:
        return "-"
    if d["lo"] is None:          # one value: no interval
        return f"{d['mean']:.2f}"
    return f"{d['mean']:.2f} [{d['lo']:.2f}, {d['hi']:.2f}]"


@app.command()
def drive(agent: str = typer.Option("careful", "--agent", help="agent SPEC driving the ego (a grid policy)"),
          humans: Optional[str] = typer.Option(None, "--humans",
                                               help="the oncoming driver: yielder, pusher, tom, mixed, grid:SPEC "
                                                    "[default: grid:study]"),
          preset: str = typer.Option("passing-place", "--preset",
                                     help="road preset: passing-place, shoulder, passing-places"),
          episodes: int = typer.Option(100, "--episodes", min=1), seed: int = typer.Option(0, "--seed", min=0),
          workers: int = typer.Option(1, "--workers", min=1, help="worker processes (results do not depend on it)"),
          ray_address: Optional[str] = typer.Option(None, "--ray-address",
                                                    help="run the episodes' chunks on Ray: 'local' or HOST:PORT "
                                                         "(the same rows as one process)"),
          humans_param: Optional[List[str]] = typer.Option(None, "--humans-param",
                                                           help="driver parameter NAME=VALUE (fixed) or NAME=LO,HI "
                                                                "(population range); repeatable"),
          json: bool = typer.Option(False, "--json", help="machine-readable output"),
          out: Optional[Path] = typer.Option(None, "--out", help="write per-episode records (.jsonl / .parquet)"),
          driver: Optional[str] = hidden(None, "--driver"),
          driver_param: Optional[List[str]] = hidden(None, "--driver-param"),
          force: bool = typer.Option(False, "--force", help=FORCE_HELP)):
    """Drive the continuous road headless: pass, collision and deadlock rates with 95% CIs.

    Also the time to pass [s], the minimum gap between the cars [m] and both cars' scores [game units],
    with 95% CIs, over episodes seeded SEED, SEED+1, ...
    """
    guard_out(out, [], force)
    driver = one("--humans", humans, driver=driver) or DEFAULT_DRIVER
    driver_param = many("--humans-param", humans_param, driver_param=driver_param)
    params = _params(driver_param)
    _check(agent, driver, preset, params)
    executor = None
    if ray_address:
        try:
            from narrow_road.experiments.parallel import make_executor  # multiprocessing: only when asked
            executor = make_executor(workers, ray_address)
        except Exception as e:  # noqa: BLE001 - Ray missing or the cluster unreachable: one line
            fail(f"--ray-address {ray_address}: {e}")
    try:
        if json:
            rows = run_drive(agent, driver, preset, episodes, seed, workers, params, executor=executor,
                             details=out is not None)
        else:
            with _progress() as prog:
                task = prog.add_task(f"drive {agent} vs {driver} ({preset})", total=episodes)
                rows = run_drive(agent, driver, preset, episodes, seed, workers, params,
                                 progress=lambda k: prog.advance(task, k), executor=executor,
                                 details=out is not None)   # the per-step trace only for --out's records
    finally:
        if executor is not None:
            executor.close()
    summary = summarise(rows)
    summary.update({"agent": agent, "driver": driver, "preset": preset, "seed": seed})
    if out is not None:
        ds = Dataset([episode_record(r, agent, driver) for r in rows], source=f"drive:{agent}:{driver}:{preset}")
        try:
            write_dataset(ds, out)
        except (OSError, ValueError) as e:
            fail(f"cannot write {out}: {e}")
        summary["out"] = str(out)
    if json:
        print_json(summary)
        return
    rows_t = [[name, _fmt_rate(summary[name])] for name in ("success", "collision", "deadlock", "timeout", "agent_first")]
    rows_t += [[f"{name} [{DRIVE_UNITS[name]}]", _fmt_mean(summary[name])]
               for name in ("time_to_pass", "min_gap", "agent_score", "human_score")]
    console.print(table(f"drive: {agent} vs {driver} on {preset}, {episodes} episodes from seed {seed}",
                        ["measure", "value [95% CI]"], rows_t))
    console.print("rates: share of episodes [0-1]; time_to_pass: until both cars passed; min_gap: the smallest "
                  "clearance between the two cars; scores: -1 per grid step of time, +30 on arrival, -100 collision")
    if out is not None:
        console.print(f"records: {out}")


@app.command()
def fidelity(agent: Optional[List[str]] = typer.Option(None, "--agent",
                                                      help="agent SPEC (repeatable) [default: careful]"),
             humans: Optional[List[str]] = typer.Option(None, "--humans",
                                                       help="oncoming driver (repeatable) [default: pusher, yielder]"),
             preset: str = typer.Option("passing-place", "--preset"),
             episodes: int = typer.Option(30, "--episodes", min=1),
             seed: int = typer.Option(0, "--seed", min=0), grid_episodes: int = typer.Option(2000, min=1),
             view: Optional[str] = typer.Option(None, help="pilot's grid view: level (default), gap, cells (old)"),
             lookahead: Optional[float] = typer.Option(None, help="seconds of constant-velocity prediction of "
                                                                 "the other car in the pilot's view (default 0)"),
             envelope: Optional[bool] = typer.Option(None, "--envelope/--no-envelope",
                                                     help="the controller's safety envelope (default on)"),
             json: bool = typer.Option(False, "--json"),
             driver: Optional[List[str]] = hidden(None, "--driver")):
    """The abstraction's fidelity: grid-predicted vs continuous outcomes per agent and driver.

    For each agent x driver, the grid game's predicted outcome distribution beside the continuous one.
    """
    agent = agent or ["careful"]
    driver = many("--humans", humans, driver=driver) or ["pusher", "yielder"]
    overrides = {k: v for k, v in (("view", view), ("lookahead", lookahead), ("envelope", envelope))
                 if v is not None}
    try:
        make_preset(preset, **overrides)
    except ScenarioConfigError as e:
        fail(str(e))
    for a in agent:
        for d in driver:
            _check(a, d, preset, {})
    with _progress() as prog:
        task = prog.add_task("fidelity", total=len(agent) * len(driver))
        rows = []
        for a in agent:
            for d in driver:
                rows += run_fidelity([a], [d], preset, episodes, seed, grid_episodes, scenario=overrides or None)
                prog.advance(task)
    if json:
        print_json(rows)
        return
    console.print(table(f"abstraction fidelity on {preset} ({episodes} continuous episodes per pair)",
                        [f"{c} [{FIDELITY_UNITS[c]}]" if c in FIDELITY_UNITS else c for c in FIDELITY_COLUMNS], [["-" if r[c] is None else r[c] for c in FIDELITY_COLUMNS] for r in rows]))
