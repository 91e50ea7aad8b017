"""Headless evaluation of the continuous scenario: a grid agent at the ego's wheel vs a driver.

:func:`run_episode` drives one seeded episode (the ego through :class:`GridPilot`), :func:`drive` runs
many (optionally in worker processes) and :func:`summarise` turns them into rates and means with 95%
confidence intervals (Wilson for rates, Student-t for means: :mod:`narrow_road.stats`).  Each episode is also a
:class:`~narrow_road.data.records.GameRecord` (:func:`episode_record`): the abstraction's cells and the
manoeuvres in effect at every grid step, the scores, and the continuous details in ``extra``.
"""
from __future__ import annotations


import numpy as np

from narrow_road.grid.rules import AGENT, HUMAN, GridConfig, parse_cell
from narrow_road.policy import Policy
from narrow_road.data.records import GameRecord
from narrow_road.stats import mean_ci, wilson_ci
from narrow_road.registry import make_agent
from narrow_road.scenario.abstraction import grid_log
from narrow_road.scenario.batched.drive import drive_batched
from narrow_road.scenario import DEFAULT_DRIVER
from narrow_road.scenario.pilot import GridPilot
from narrow_road.scenario.policies import resolve_agent


def make_env(preset_name: str = "passing-place", driver: str = DEFAULT_DRIVER, driver_params: dict | None = None,
             scenario: dict | None = None, **config):
    """The highway-env :class:`~narrow_road.scenario.env.NarrowRoadEnv` of these settings (the reference
    engine; highway-env is imported here, not with this module: the batched ``drive`` does not need it)."""
    from narrow_road.scenario.env import NarrowRoadEnv  # highway-env (~0.85 s): only for the reference engine
    return NarrowRoadEnv(config={"preset": preset_name, "driver": driver, "driver_params": driver_params or {},
                                 "scenario": scenario or {}, **config})


def run_episode(env, agent: str | Policy, seed: int, on_step=None) -> dict:
    """One episode with the ego driven by a grid agent; returns the episode's summary row.
    ``on_step(env, obs, reward, info)`` is called after reset (reward None) and after every step."""
    env = env.unwrapped
    obs, info = env.reset(seed=int(seed))
    rng = np.random.default_rng([int(seed), 1])
    policy = resolve_agent(agent, env.grid)
    pilot = GridPilot(policy, AGENT, agent if isinstance(agent, str) else policy.name)
    pilot.reset(env.grid, rng)
    if on_step:
        on_step(env, obs, None, info)
    trace = []                      # (time, agent cell, human cell, agent manoeuvre, human manoeuvre)
    next_tick = 0.0
    done = False
    deferred = braking = 0           # env steps the ego's safety envelope held a return / capped speed
    s0 = env.abstraction.state()
    states = [(s0.agent, s0.human)]      # the abstraction's cells after reset and after every step
    while not done:
        a, epoch = pilot.decide(env, rng)
        env.note_decision(AGENT, a, epoch, pilot.values, source=pilot.name)
        if env.time >= next_tick - 1e-9:
            s = env.abstraction.state()
            trace.append((env.time, s.agent, s.human, a))
            next_tick += env.scenario.grid_step
        obs, reward, term, trunc, info = env.step(a)
        deferred += int(info["deferred"]["agent"])
        braking += int(info["braking"]["agent"])
        st = env.abstraction.state()
        states.append((st.agent, st.human))
        if trace and len(trace[-1]) == 4:
            h = env.decisions[HUMAN]
            trace[-1] = trace[-1] + (h["executed"] if h else 1,)
        if on_step:
            on_step(env, obs, reward, info)
        done = term or trunc
    cars = env.cars
    t_pass = max(c.arrival_time for c in cars) if all(c.arrived for c in cars) else None
    return {
        "seed": int(seed), "outcome": info["outcome"], "first": info["first"],
        "agent_score": info["agent_score"], "human_score": info["human_score"],
        "time": info["time"], "time_to_pass": t_pass,
        "agent_time": cars[AGENT].arrival_time, "human_time": cars[HUMAN].arrival_time,
        "min_gap": None if not np.isfinite(env.min_gap) else float(env.min_gap),
        "driver": info["driver"], "epochs": pilot.epochs, "trace": trace, "states": states,
        "deferred_steps": deferred, "braking_steps": braking,
        "n": env.grid.n, "bays": env.grid.bays, "preset": env.scenario.preset,
    }


def episode_record(row: dict, agent_spec: str, driver_spec: str):
    """A GameRecord of an episode row: the grid-game log of the abstraction's cell sequence
    (:func:`~narrow_road.scenario.abstraction.grid_log`, valid under the grid rules, so the toolkit's
    readers accept it), the continuous scores and outcome, and the continuous details in ``extra``
    (``grid_outcome`` says how the grid log ends; ``trace`` the cells and manoeuvres at each grid step)."""
    grid = GridConfig(n=int(row["n"]), bays=row["bays"])
    ac, hc, aa, ha, grid_outcome = grid_log(grid, row["states"])
    outcome = {"passed": "arrived", "collision": "collision"}.get(row["outcome"], "timeout")
    extra = {k: row[k] for k in ("seed", "outcome", "first", "time", "time_to_pass", "agent_time",
                                 "human_time", "min_gap", "driver", "epochs", "preset")}
    extra.update({"continuous": True, "driver_spec": driver_spec, "grid_outcome": grid_outcome,
                  "trace": [[round(float(t[0]), 3), *map(int, t[1:])] for t in row["trace"]]})
    return GameRecord(
        game_id=f"drive-{row['preset']}-{row['seed']}", behavior=agent_spec,
        agent_cells=ac, human_cells=hc, agent_actions=aa, human_actions=ha,
        agent_score=float(row["agent_score"]), human_score=float(row["human_score"]), outcome=outcome,
        n=grid.n, bays=grid.bays, extra=extra)


def _single_rows(agent, driver, preset_name, driver_params, seeds, details: bool, progress=None) -> list[dict]:
    env = make_env(preset_name, driver, driver_params)
    out = []
    for s in seeds:
        row = run_episode(env, agent, s)
        if not details:
            row["trace"], row["states"] = [], []
        out.append(row)
        if progress:
            progress(1)
    env.close()
    return out


def _worker(args):
    agent, driver, preset_name, driver_params, seeds, details = args
    return _single_rows(agent, driver, preset_name, driver_params, seeds, details)


def _batched_worker(args):
    agent, driver, preset_name, driver_params, seeds, details = args
    return drive_batched(agent, driver, preset_name, seeds, driver_params=driver_params, details=details)


ENGINES = ("batched", "single")


def drive(agent: str, driver: str, preset_name: str = "passing-place", episodes: int = 100, seed: int = 0,
          workers: int = 1, driver_params: dict | None = None, progress=None, engine: str = "batched",
          executor=None, details: bool = True) -> list[dict]:
    """Run ``episodes`` seeded episodes (seeds ``seed .. seed + episodes - 1``); ``progress(k)`` is
    called with the number of finished episodes.  ``engine="batched"`` (default) runs them as numpy
    arrays (:func:`narrow_road.scenario.batched.drive.drive_batched`, streamed through up to 16,384 envs
    at a time), ``"single"`` one highway-env episode after another (:func:`run_episode`); both give the
    same rows.  ``details=False``: rows without the per-step ``trace`` and ``states`` (empty lists; what
    :func:`summarise` reads is all there; :func:`episode_record` needs them).
    Workers split the seeds in chunks (same results).  ``executor`` - anything with ``map(fn, items)``
    yielding ``(index, result, error)`` as items finish, such as the evaluation's process or Ray executor
    (:func:`narrow_road.experiments.parallel.make_executor`) - runs the chunks instead of a local pool:
    the rows come back in seed order, the same rows as one process."""
    if engine not in ENGINES:
        raise ValueError(f"drive engine must be one of {', '.join(ENGINES)}, got {engine!r}")
    for name, v, lo, hi in (("seed", seed, 0, 2**32 - 1), ("episodes", episodes, 1, 10**7),
                            ("workers", workers, 1, 1024)):
        if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or not lo <= v <= hi:
            raise ValueError(f"{name} must be an integer in {lo}..{hi}, got {v!r}")
    if seed + episodes - 1 > 2**32 - 1:
        raise ValueError(f"seeds {seed}..{seed + episodes - 1} go past 2**32 - 1")
    seeds = list(range(int(seed), int(seed) + int(episodes)))
    if workers <= 1 and executor is None:
        if engine == "batched":
            return drive_batched(agent, driver, preset_name, seeds, driver_params=driver_params,
                                 progress=progress, details=details)
        return _single_rows(agent, driver, preset_name, driver_params, seeds, details, progress)
    shares = max(workers, getattr(executor, "workers", 1) or 1)
    if engine == "batched":      # a share per worker, in jobs of at most 8,192 episodes (two batches' worth)
        chunk = max(1, min(8192, -(-len(seeds) // shares)))
        work = _batched_worker
    else:
        chunk = max(1, min(25, len(seeds) // (shares * 2) or 1))
        work = _worker
    jobs = [(agent, driver, preset_name, driver_params, seeds[i:i + chunk], details)
            for i in range(0, len(seeds), chunk)]
    if executor is None:
        from narrow_road.experiments.parallel import ProcessExecutor  # multiprocessing: only when it runs
        executor = ProcessExecutor(workers)
    parts: list = [None] * len(jobs)
    for i, part, err in executor.map(work, jobs):
        if err is not None:
            raise err
        parts[i] = part
        if progress:
            progress(len(part))
    return [r for part in parts for r in part]


def _rate(k: int, n: int) -> dict:
    ci = wilson_ci(k, n)
    nan = lambda v: None if v != v else float(v)  # noqa: E731  (strict JSON: no NaN)
    return {"rate": nan(ci.rate), "lo": nan(ci.low), "hi": nan(ci.high), "count": int(k)}


def _mean(x) -> dict:
    vals = [v for v in x if v is not None]
    if not vals:
        return {"mean": None, "lo": None, "hi": None, "n": 0}
    ci = mean_ci(vals)
    nan = lambda v: None if v != v else float(v)  # noqa: E731
    return {"mean": nan(ci.mean), "lo": nan(ci.low), "hi": nan(ci.high), "n": int(ci.n)}


def summarise(rows: list[dict]) -> dict:
    """Success (both passed), collision and deadlock rates (Wilson 95% CIs); time to pass, minimum gap
    and both scores (mean, Student-t 95% CI) - both from :mod:`narrow_road.stats`, the
    toolkit's one statistics module.  A bound that is not defined (no episodes; one value of a mean) is
    None."""
    n = len(rows)
    out = {"episodes": n}
    for name, pred in (("success", lambda r: r["outcome"] == "passed"),
                       ("collision", lambda r: r["outcome"] == "collision"),
                       ("deadlock", lambda r: r["outcome"] == "deadlock"),
                       ("timeout", lambda r: r["outcome"] == "timeout"),
                       ("agent_first", lambda r: r["first"] == "agent")):
        k = sum(1 for r in rows if pred(r))
        out[name] = _rate(k, n)
    out["time_to_pass"] = _mean([r["time_to_pass"] for r in rows])
    out["min_gap"] = _mean([r["min_gap"] for r in rows])
    out["agent_score"] = _mean([r["agent_score"] for r in rows])
    out["human_score"] = _mean([r["human_score"] for r in rows])
    return out


__all__ = ["resolve_agent", "make_env", "run_episode", "episode_record", "drive", "ENGINES", "summarise", "parse_cell"]
