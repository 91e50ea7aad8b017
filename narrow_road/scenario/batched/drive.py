"""``drive`` on the batched scene: many seeded episodes of a grid agent at the ego's wheel vs a driver.

:func:`drive_batched` returns the rows :func:`narrow_road.scenario.evaluate.run_episode` returns for the same
seeds (outcome, scores, times, minimum gap, the driver's description, the pilot's epochs, the trace of cells
and manoeuvres per grid step, the abstraction's states, the envelope's counts).  The episodes stream through
one :class:`~narrow_road.scenario.batched.sim.BatchedScene` of up to ``width`` envs: an env whose episode
ends starts the next seed's at once (so the batch stays full however long its episodes last), and once no
seed is left and fewer than half the envs still run, the batch shrinks to those
(:meth:`~narrow_road.scenario.batched.sim.BatchedScene.compact`: the last long episodes no longer hold a wide
batch).  An episode's row does not depend on which env ran it, next to which others, or when: each has its
own generators (the env's ``np_random`` from its seed, the pilot's ``default_rng([seed, 1])``), the ego's
:class:`~narrow_road.scenario.batched.sim.BatchPilot` asks the grid agent for all deciding envs at once
(env by env, with each episode's own generator, when the agent draws), and a reset env starts afresh.

Speed (``scripts/bench_scenario.py --drive-only``: ``narrow-road drive --episodes 10000 --json`` of this
tree beside d41a375's, fresh processes, the same JSON; 2 runs at load 2.5-3.3, best CPU s per pair,
start-up included): careful vs grid:study 17.9 -> 4.9 s, mixed 10.6 -> 4.5, pusher 7.2 -> 3.6, yielder
9.3 -> 4.6; ``fidelity`` 4.9 -> 3.8 per pair.  Where it came from: one batch per 10,000 episodes instead of
ten (a step's fixed cost is ~1,500 numpy calls: 95 steps instead of ten chunks x 95), no long tail (the
batch shrinks), no deep copy of the study humans per env, the scripted drivers' and the generators' resets
in bulk, no per-step trace unless ``--out`` asks for it.
Then (2026-12-17 afternoon): :func:`keep_heap` (glibc keeps the 160 KB temporaries in its heap: vs mixed
5.73 -> 4.50 CPU s median beside a2c58c0, 3 alternating runs at load 3.1; system time 0.64 -> 0.13 s), the
batch shrinking at 3/4 instead of 1/2, the pilots' generators of an agent that never draws made only if
read, a seeded env's first draw computed from its seed (:func:`~.seeding.first_integers63`), no cyclic
garbage collection during the run: beside a2c58c0 (both byte-compiled, load 2.9-4.3) grid:study 1.11x,
mixed 1.16x, pusher 1.26x, yielder 1.36x per CPU-s (``bench_scenario.py --drive-only``'s docstring).
A wider batch is still the faster one: 10,000 episodes vs mixed (in-process, no start-up) in one batch
3.9-4.4 CPU s, streamed through 8,192 / 4,096 / 2,048 envs 4.7 / 5.1 / 6.5 (before keep_heap: one batch 5.4,
1,024 / 512 envs 11.8 / 17.2): a step's ~1,500 numpy calls cost ~6-8 ms whatever the width, and beyond
that ~8.6 us per env and step.
"""
from __future__ import annotations

import gc
import math
import sys

import numpy as np

from narrow_road.grid.rules import AGENT, HUMAN, STAY
from narrow_road.scenario.batched.config import scene_from_config
from narrow_road.scenario.batched.seeding import generators
from narrow_road.scenario.batched.sim import FIRST_NAMES, KIND_TOM, OUTCOME_CODES, BatchPilot, PolicyRunner
from narrow_road.scenario.policies import resolve_agent

WIDTH = 16384           # envs stepped at once: a step's fixed cost (~1,500 numpy calls) spread over many envs
MIN_WIDTH = 64          # a batch is not shrunk below this (the fixed cost dominates there)
SHRINK = 0.5            # the batch shrinks to its running episodes once they are at most this share of it


# glibc's malloc: a block of at least M_MMAP_THRESHOLD bytes is its own mmap (fresh zeroed pages: a page fault
# per 4 KiB when written, and munmap when freed), and a heap whose free top exceeds M_TRIM_THRESHOLD is given
# back to the system.  A step at 10,000 envs makes thousands of (2, N) float temporaries of 160 KB; with the
# defaults (128 KiB, adjusted as blocks are freed) they keep being mapped and unmapped or trimmed and regrown:
# ~0.5 s of system time in 10,000 episodes vs mixed.  These values (32 MiB: the top of glibc's own dynamic
# threshold; 128 MiB of free heap kept) keep them in the heap.  Only where the C library is glibc.
_M_TRIM_THRESHOLD, _M_MMAP_THRESHOLD = -1, -3
_HEAP = {"mmap": 32 << 20, "trim": 128 << 20}
_heap_set: list = []


def keep_heap() -> bool:
    """Tune glibc's malloc (once per process) for the scene's many large temporaries; True if it is glibc
    and the values were taken.  Memory only: the same arithmetic, the same results."""
    if _heap_set:
        return _heap_set[0]
    ok = False
    if sys.platform.startswith("linux"):
        try:
            import ctypes
            libc = ctypes.CDLL(None)
            mallopt = getattr(libc, "mallopt", None)
            if mallopt is not None and getattr(libc, "gnu_get_libc_version", None) is not None:
                ok = bool(mallopt(_M_MMAP_THRESHOLD, _HEAP["mmap"])) & bool(mallopt(_M_TRIM_THRESHOLD, _HEAP["trim"]))
        except (OSError, AttributeError):
            ok = False
    _heap_set.append(ok)
    return ok


class _PilotGenerators:
    """The pilots' generators (env i's: ``default_rng([seed, 1])`` of its episode's seed) for an agent that
    draws nothing (its runner calls it once for the batch: ``PolicyRunner.mode == "batched"``), made when
    first read - all the unmade ones at once, in bulk - instead of at every reset (~12 us each).  A generator
    made later is the same generator: nothing draws from it before it is read."""

    def __init__(self, n: int):
        self.seed: list = [None] * n
        self.gen: list = [None] * n

    def start(self, slots: list, seeds: list) -> None:
        for i, s in zip(slots, seeds):
            self.seed[i] = s
            self.gen[i] = None

    def __getitem__(self, i: int) -> np.random.Generator:
        g = self.gen[i]
        if g is None:
            todo = [j for j, (s, h) in enumerate(zip(self.seed, self.gen)) if h is None and s is not None]
            for j, h in zip(todo, generators([[self.seed[j], 1] for j in todo])):
                self.gen[j] = h
            g = self.gen[i]
        return g

    def __len__(self) -> int:
        return len(self.seed)

    def keep(self, live: list) -> "_PilotGenerators":
        out = _PilotGenerators(0)
        out.seed, out.gen = [self.seed[i] for i in live], [self.gen[i] for i in live]
        return out


class _Details:
    """Each env's trace (one entry per grid step: time, both cells, the ego's and the human's manoeuvre) and
    states (both cells after reset and after every step) of its running episode, in arrays."""

    def __init__(self, width: int, max_steps: int):
        self.cells = np.zeros((width, max_steps + 2, 2), np.int16)      # cells and manoeuvres are small ints
        self.tick_t = np.zeros((width, max_steps + 2))
        self.tick = np.zeros((width, max_steps + 2, 4), np.int16)
        self.n_ticks = np.zeros(width, np.int64)

    def compact(self, keep: np.ndarray) -> None:
        self.cells, self.tick_t, self.tick = self.cells[keep], self.tick_t[keep], self.tick[keep]
        self.n_ticks = self.n_ticks[keep]

    def rows(self, i: int, steps: int) -> tuple[list, list]:
        k = int(self.n_ticks[i])
        trace = [(t, *c) for t, c in zip(self.tick_t[i, :k].tolist(), self.tick[i, :k].tolist())]
        return trace, [tuple(c) for c in self.cells[i, :steps + 1].tolist()]


def drive_batched(agent, driver: str, preset_name: str = "passing-place", seeds=None, *, driver_params=None,
                  scenario: dict | None = None, chunk: int = WIDTH, progress=None, details: bool = True) -> list[dict]:
    """Rows of ``run_episode`` for every seed (in order), at most ``chunk`` episodes stepped at once;
    ``progress(k)`` as episodes finish; ``details=False`` leaves out the per-step trace and states (rows for
    summaries: ``trace`` and ``states`` are empty)."""
    seeds = [int(s) for s in seeds]
    E = len(seeds)
    if E == 0:
        return []
    keep_heap()
    # no cyclic garbage collection while the rows, generators and descriptions pile up (~300 collections,
    # ~0.13 s of 10,000 episodes vs mixed, finding nothing: none of them is in a cycle); restored after
    was_on = gc.isenabled()
    gc.disable()
    try:
        return _drive(agent, driver, preset_name, seeds, driver_params, scenario, chunk, progress, details)
    finally:
        if was_on:
            gc.enable()


def _drive(agent, driver, preset_name, seeds, driver_params, scenario, chunk, progress, details) -> list[dict]:
    E = len(seeds)
    W = max(1, min(int(chunk), E))
    config = {"preset": preset_name, "driver": driver, "driver_params": driver_params or {}, "scenario": scenario or {}}
    sc, ref = scene_from_config(W, config, reference=False)     # no highway-env
    grid, cfg = sc.grid, sc.cfg
    policy = resolve_agent(agent, grid)
    pilot = BatchPilot(sc, AGENT, PolicyRunner(policy, grid, AGENT, W))
    rows: list = [None] * E
    episode = np.full(W, -1, np.int64)          # the episode (index into seeds) each env runs, -1: none
    # the pilots' generators: made at each reset, or when first read for an agent that never draws
    rngs = _PilotGenerators(W) if pilot.runner.mode == "batched" else [None] * W
    next_tick = np.zeros(W)
    deferred = np.zeros(W, np.int64)
    braking = np.zeros(W, np.int64)
    det = _Details(W, sc.max_steps) if details else None
    queued = 0                                  # seeds started so far

    def start(slots: np.ndarray) -> None:
        nonlocal queued
        k = len(slots)
        eps = np.arange(queued, queued + k)
        queued += k
        ss = [seeds[e] for e in eps.tolist()]
        sc.reset_envs(slots, ss)
        if isinstance(rngs, _PilotGenerators):
            rngs.start(slots.tolist(), ss)
        else:
            for i, g in zip(slots.tolist(), generators([[s, 1] for s in ss])):
                rngs[i] = g
        pilot.reset_envs(slots, rngs)
        episode[slots] = eps
        next_tick[slots] = 0.0
        deferred[slots] = 0
        braking[slots] = 0
        if det is not None:
            det.n_ticks[slots] = 0
            det.cells[slots, 0] = sc.cur_cells()[slots]

    def finish(ended: np.ndarray) -> None:
        """The rows of the episodes that just ended in envs ``ended`` (each value read as a Python float
        or int, as run_episode's row holds them)."""
        el = ended.tolist()
        outcome, first = sc.outcome[ended].tolist(), sc.first[ended].tolist()
        scores, time = sc.scores[ended].tolist(), sc.time[ended].tolist()
        arrived, arrival = sc.arrived[ended].tolist(), sc.arrival_time[ended].tolist()
        gaps = sc.min_gap[ended].tolist()
        epochs, steps = pilot.epochs[ended].tolist(), sc.steps[ended].tolist()
        dfr, brk, eps = deferred[ended].tolist(), braking[ended].tolist(), episode[ended].tolist()
        toms = (sc.kind[ended] == KIND_TOM).tolist()
        for q, i in enumerate(el):
            desc = dict(sc.descriptions[i])
            if toms[q]:
                desc["belief"] = round(float(1 / (1 + np.exp(-sc.logit[i]))), 4)
            arr = arrived[q]
            at = [arrival[q][k] if arr[k] else None for k in (AGENT, HUMAN)]
            mg = gaps[q]
            trace, states = det.rows(i, steps[q]) if det is not None else ([], [])
            e = eps[q]
            rows[e] = {
                "seed": seeds[e], "outcome": OUTCOME_CODES[outcome[q]], "first": FIRST_NAMES[first[q]],
                "agent_score": scores[q][AGENT], "human_score": scores[q][HUMAN],
                "time": time[q], "time_to_pass": max(at) if all(arr) else None,
                "agent_time": at[0], "human_time": at[1], "min_gap": mg if math.isfinite(mg) else None,
                "driver": desc, "epochs": epochs[q],
                "trace": trace, "states": states,
                "deferred_steps": dfr[q], "braking_steps": brk[q],
                "n": grid.n, "bays": grid.bays, "preset": cfg.preset,
            }
        episode[ended] = -1

    start(np.arange(W))
    while True:
        run = ~sc.done
        if not run.any():
            break
        a, _ = pilot.decide(run, rngs)
        tick = np.flatnonzero(run & (sc.time >= next_tick - 1e-9))
        if det is not None and len(tick):
            cur = sc.cur_cells()
            k = det.n_ticks[tick]
            det.tick_t[tick, k] = sc.time[tick]
            det.tick[tick, k, 0] = cur[tick, 0]
            det.tick[tick, k, 1] = cur[tick, 1]
            det.tick[tick, k, 2] = a[tick]
        next_tick[tick] += cfg.grid_step
        sc.step(np.where(run, a, STAY))
        deferred += run & sc.deferred[:, AGENT]
        braking += run & sc.braking[:, AGENT]
        if det is not None:
            r = np.flatnonzero(run)
            det.cells[r, sc.steps[r]] = sc.cur_cells()[r]
            det.tick[tick, det.n_ticks[tick], 3] = sc.exec_human[tick]
            det.n_ticks[tick] += 1
        ended = np.flatnonzero(run & sc.done)
        if not len(ended):
            continue
        finish(ended)
        if progress:
            progress(len(ended))
        more = min(len(ended), E - queued)
        if more:
            start(ended[:more])
        elif queued == E:
            live = np.flatnonzero(episode >= 0)
            if len(live) and len(live) <= SHRINK * sc.n and sc.n > MIN_WIDTH:
                # few episodes left: shrink the batch to them (their states taken along, unchanged)
                sc.compact(live)
                pilot.compact(live)
                rngs = rngs.keep(live.tolist()) if isinstance(rngs, _PilotGenerators) else \
                    [rngs[i] for i in live.tolist()]
                episode, next_tick = episode[live], next_tick[live]
                deferred, braking = deferred[live], braking[live]
                if det is not None:
                    det.compact(live)
    ref.close()
    return rows


__all__ = ["drive_batched", "WIDTH"]
