"""Process-parallel evaluation across populations and seeds.

A :class:`Task` is one :func:`~narrow_road.experiments.engine.run_episodes` call, described by SPEC
strings (or picklable Policy objects) so a worker process can build it.  :func:`run_tasks` runs a list of
tasks inline (``workers=1``) or on a :class:`concurrent.futures.ProcessPoolExecutor`; every task is
self-contained and seeded, so the results are identical whatever the number of workers, and come back
in the order of the tasks.

:func:`make_executor` gives the chunked engine (:mod:`narrow_road.experiments.streaming`) somewhere to run
its chunks: a process pool, or a Ray cluster through :class:`RayExecutor` (``"local"`` starts
one bound to 127.0.0.1; the sweeps, :mod:`narrow_road.experiments.sweep`, run their cells on it too).  Both have ``map(fn, items)`` yielding ``(index, result, error)`` as items finish
and ``close()``.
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
from narrow_road.registry import make_agent, make_humans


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


class ProcessExecutor:
    """``map`` over ``workers`` processes (the same interface as :class:`RayExecutor`): ``workers=1`` runs
    the items inline in this process; more, a process pool (fork, or forkserver once torch is loaded).
    An item's error is yielded with its index (the caller decides: the evaluation raises it, a sweep
    reports the cell and goes on); an interrupt drops the queued items without waiting for running ones."""

    def __init__(self, workers: int):
        if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
            raise ValueError(f"workers must be a positive integer, got {workers!r}")
        self.workers = workers

    def map(self, fn, items: list):
        """Yield ``(index, result, error)`` as items finish (error None on success)."""
        items = list(items)
        if self.workers == 1 or len(items) <= 1:
            for i, x in enumerate(items):
                try:
                    r = fn(x)
                except Exception as e:  # noqa: BLE001 - yielded to the caller with its index
                    yield i, None, e
                else:
                    yield i, r, None
            return
        ex = ProcessPoolExecutor(max_workers=min(self.workers, len(items)), mp_context=_context())
        futs = {ex.submit(fn, x): i for i, x in enumerate(items)}
        stopped = False
        try:
            for f in as_completed(futs):
                e = f.exception()
                yield futs[f], (None if e else f.result()), e
        except BaseException:
            stopped = True      # interrupted: drop the queued items, do not wait for the running ones
            raise
        finally:
            ex.shutdown(wait=not stopped, cancel_futures=True)

    def close(self):
        pass


class ExecutorError(ValueError):
    """An executor that cannot start (Ray asked for but not installed); one line saying what to do."""


def check_ray_address(address: str, timeout: float = 3.0) -> None:
    """Fail fast, in one line, when nothing listens at a Ray cluster's ``HOST:PORT`` (or
    ``ray://HOST:PORT``): ``ray.init`` itself retries an unreachable address for minutes.  ``auto`` (the
    cluster this machine's ``ray start`` made) is left to Ray."""
    import socket
    if address == "auto":
        return
    hostport = address.removeprefix("ray://")
    host, sep, port = hostport.rpartition(":")
    if not sep or not host or not port.isdigit() or not 0 < int(port) < 65536:
        raise ExecutorError(f"Ray address {address!r} is not HOST:PORT, ray://HOST:PORT, 'auto' or 'local'")
    try:
        socket.create_connection((host.strip("[]"), int(port)), timeout=timeout).close()
    except OSError as e:
        raise ExecutorError(f"no Ray cluster answers at {hostport} ({e.strerror or e}); start one with "
                            "`ray start --head` there, or use --ray-address local") from None


class RayExecutor:
    """Cells as Ray tasks: ``address="local"`` starts a local Ray instance (``workers`` CPUs), any other
    address joins that cluster (``ray.init(address=...)``)."""

    def __init__(self, address: str, workers: int = 1):
        try:
            import ray  # the optional extra narrow-road[ray], heavy: loaded only for a Ray run
        except ImportError:
            raise ExecutorError("--ray-address needs Ray: pip install 'narrow-road[ray]' (or pip install ray); "
                             "or run without --ray-address for local processes") from None
        self.ray = ray
        self._started = False
        if not ray.is_initialized():
            kw = dict(include_dashboard=False, log_to_driver=False, configure_logging=False)
            if address == "local":
                # a private local instance whose every server requires a random token that only this
                # process (and the workers it starts) knows: Ray 2.61's GCS and raylet listen on all
                # interfaces whatever address is asked (0.0.0.0 is compiled in), so the token is what
                # keeps other machines out (a client without it is refused; measured)
                import os
                import secrets
                os.environ.setdefault("RAY_AUTH_MODE", "token")
                os.environ.setdefault("RAY_AUTH_TOKEN", secrets.token_hex(32))
                ray.init(num_cpus=max(int(workers), 1), **kw)
            else:
                check_ray_address(address)
                ray.init(address=address, **kw)
            self._started = True

    def map(self, fn, items: list):
        ray = self.ray
        remote = ray.remote(num_cpus=1, max_retries=0)(fn)
        refs = {remote.remote(x): i for i, x in enumerate(items)}
        pending = list(refs)
        try:
            while pending:
                done, pending = ray.wait(pending, num_returns=1)
                for ref in done:
                    try:
                        yield refs[ref], ray.get(ref), None
                    except Exception as e:  # noqa: BLE001 - RayTaskError wraps the cell's error
                        yield refs[ref], None, getattr(e, "cause", None) or e
        except BaseException:
            for ref in pending:
                ray.cancel(ref, force=True)
            raise

    def close(self):
        if self._started:
            self.ray.shutdown()


def make_executor(workers: int = 1, ray_address: str | None = None):
    """A Ray executor when ``ray_address`` is given (``"local"`` or ``HOST:PORT``), else a process pool."""
    if ray_address:
        return RayExecutor(ray_address, workers)
    return ProcessExecutor(workers)


__all__ = ["Task", "run_task", "run_tasks", "grid_tasks", "ProcessExecutor", "RayExecutor", "ExecutorError",
           "make_executor", "check_ray_address"]
