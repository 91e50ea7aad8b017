"""``drive`` on the batched scene: many seeded episodes of a grid agent at the ego's wheel vs a driver.

:func:`drive_batched` returns the rows :func:`narrow_road.scenario.evaluate.run_episode` returns for the same
seeds (outcome, scores, times, minimum gap, the driver's description, the pilot's epochs, the trace of cells
and manoeuvres per grid step, the abstraction's states, the envelope's counts), computed for up to
``chunk`` episodes at a time as one :class:`~narrow_road.scenario.batched.sim.BatchedScene`: the ego's
:class:`~narrow_road.scenario.batched.sim.BatchPilot` asks the grid agent for all deciding envs at once (env
by env, with each episode's own generator ``default_rng([seed, 1])``, when the agent draws).
"""
from __future__ import annotations

import numpy as np

from narrow_road.grid.rules import AGENT, HUMAN, STAY
from narrow_road.scenario.batched.sim import (FIRST_NAMES, KIND_TOM, OUTCOME_CODES, BatchPilot, PolicyRunner)
from narrow_road.scenario.batched.config import scene_from_config
from narrow_road.scenario.policies import resolve_agent


def _chunk_rows(agent, driver, preset_name, seeds, driver_params, scenario, details: bool) -> list[dict]:
    M = len(seeds)
    config = {"preset": preset_name, "driver": driver, "driver_params": driver_params or {}, "scenario": scenario or {}}
    sc, ref = scene_from_config(M, config, reference=False)     # no highway-env
    grid, cfg = sc.grid, sc.cfg
    sc.reset_envs(np.arange(M), seeds)
    policy = resolve_agent(agent, grid)
    pilot = BatchPilot(sc, AGENT, PolicyRunner(policy, grid, AGENT, M))
    rngs = [np.random.default_rng([int(s), 1]) for s in seeds]
    pilot.reset_envs(np.arange(M), rngs)
    next_tick = np.zeros(M)
    deferred = np.zeros(M, np.int64)
    braking = np.zeros(M, np.int64)
    traces: list[list] = [[] for _ in range(M)]
    cur = sc.cur_cells()
    states = [[(int(cur[i, 0]), int(cur[i, 1]))] for i in range(M)] if details else None
    while not sc.done.all():
        run = ~sc.done
        a, _ = pilot.decide(run, rngs)
        tick = np.flatnonzero(run & (sc.time >= next_tick - 1e-9))
        if details and len(tick):
            cur = sc.cur_cells()
            for i in tick.tolist():
                traces[i].append([float(sc.time[i]), int(cur[i, 0]), int(cur[i, 1]), int(a[i])])
        next_tick[tick] += cfg.grid_step
        sc.step(np.where(run, a, STAY))
        deferred += run & sc.deferred[:, AGENT]
        braking += run & sc.braking[:, AGENT]
        if details:
            cur = sc.cur_cells()
            for i in np.flatnonzero(run).tolist():
                states[i].append((int(cur[i, 0]), int(cur[i, 1])))
            for i in tick.tolist():
                traces[i][-1].append(int(sc.exec_human[i]))
    rows = []
    for i, s in enumerate(seeds):
        desc = dict(sc.descriptions[i])
        if sc.kind[i] == KIND_TOM:
            desc["belief"] = round(float(1 / (1 + np.exp(-sc.logit[i]))), 4)
        arrived = sc.arrived[i]
        at = [float(sc.arrival_time[i, k]) if arrived[k] else None for k in (AGENT, HUMAN)]
        mg = float(sc.min_gap[i])
        rows.append({
            "seed": int(s), "outcome": OUTCOME_CODES[sc.outcome[i]], "first": FIRST_NAMES[sc.first[i]],
            "agent_score": float(sc.scores[i, AGENT]), "human_score": float(sc.scores[i, HUMAN]),
            "time": float(sc.time[i]), "time_to_pass": max(at) if all(arrived) else None,
            "agent_time": at[0], "human_time": at[1], "min_gap": mg if np.isfinite(mg) else None,
            "driver": desc, "epochs": int(pilot.epochs[i]),
            "trace": [tuple(t) for t in traces[i]], "states": states[i] if details else [],
            "deferred_steps": int(deferred[i]), "braking_steps": int(braking[i]),
            "n": grid.n, "bays": grid.bays, "preset": cfg.preset,
        })
    ref.close()
    return rows


def drive_batched(agent, driver: str, preset_name: str = "passing-place", seeds=None, *, driver_params=None,
                  scenario: dict | None = None, chunk: int = 4096, progress=None, details: bool = True) -> list[dict]:
    """Rows of ``run_episode`` for every seed (in order), ``chunk`` episodes per batched scene;
    ``progress(k)`` after each chunk; ``details=False`` leaves out the per-step states (rows for summaries)."""
    seeds = [int(s) for s in seeds]
    rows: list[dict] = []
    for k in range(0, len(seeds), max(1, int(chunk))):
        part = seeds[k:k + chunk]
        rows += _chunk_rows(agent, driver, preset_name, part, driver_params, scenario, details)
        if progress:
            progress(len(part))
    return rows


__all__ = ["drive_batched"]
