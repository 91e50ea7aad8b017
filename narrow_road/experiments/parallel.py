"""Process-parallel evaluation across populations and seeds.

A :class:`Task` is one :func:`~narrow_road.experiments.engine.run_episodes` call, described by SPEC
strings (or picklable Policy objects) so a worker process can build it.  :func:`run_tasks` runs a list of
tasks inline (``workers=1``) or on a :class:`concurrent.futures.ProcessPoolExecutor`; every task is
self-contained and seeded, so the results are identical whatever the number of workers, and come back
in the order of the tasks.
"""
from __future__ import annotations

import copy
import multiprocessing as mp
import sys
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass, field
from typing import Callable

from narrow_road.experiments.engine import EvalResult, run_episodes
from narrow_road.grid.rules import GridConfig


@dataclass(frozen=True)
class Task:
    agent: object                 # agent SPEC string or a Policy
    humans: object                # humans SPEC string or a Policy
    episodes: int
    seed: int
    record: bool = False
    cfg: GridConfig = field(default_factory=GridConfig)
    agent_name: str | None = None
    humans_name: str | None = None


def _build(x, maker, cfg):
    if isinstance(x, str):
        return maker(x, cfg)
    return copy.deepcopy(x)     # a fresh copy per task: no state leaks between tasks


def run_task(task: Task) -> EvalResult:
    from narrow_road.registry import make_agent, make_humans

    agent = _build(task.agent, make_agent, task.cfg)
    humans = _build(task.humans, make_humans, task.cfg)
    a_name = task.agent_name or (task.agent if isinstance(task.agent, str) else None)
    h_name = task.humans_name or (task.humans if isinstance(task.humans, str) else None)
    return run_episodes(task.cfg, agent, humans, task.episodes, task.seed, record=task.record,
                        agent_name=a_name, humans_name=h_name)


def _context():
    # fork is cheap, but unsafe once torch has started threads; forkserver then
    return mp.get_context("forkserver" if "torch" in sys.modules else "fork")


def run_tasks(tasks: list[Task], workers: int = 1,
              progress: Callable[[int, Task], None] | None = None) -> list[EvalResult]:
    """Run ``tasks``; ``progress(i, task)`` is called as each finishes.  Results in task order."""
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
        raise ValueError(f"workers must be a positive integer, got {workers!r}")
    tasks = list(tasks)
    out: list[EvalResult | None] = [None] * len(tasks)
    if workers == 1 or len(tasks) <= 1:
        for i, t in enumerate(tasks):
            out[i] = run_task(t)
            if progress:
                progress(i, t)
        return out
    with ProcessPoolExecutor(max_workers=min(workers, len(tasks)), mp_context=_context()) as ex:
        futs = {ex.submit(run_task, t): i for i, t in enumerate(tasks)}
        for f in as_completed(futs):
            i = futs[f]
            out[i] = f.result()
            if progress:
                progress(i, tasks[i])
    return out


def grid_tasks(agents: list, populations: list, seeds: list[int], episodes: int, *, record: bool = False,
               cfg: GridConfig | None = None) -> list[Task]:
    """Every (agent, population, seed) combination, agent-major."""
    cfg = cfg or GridConfig()
    return [Task(a, p, episodes, s, record, cfg) for a in agents for p in populations for s in seeds]


__all__ = ["Task", "run_task", "run_tasks", "grid_tasks"]
