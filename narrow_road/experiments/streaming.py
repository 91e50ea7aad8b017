"""The engine in chunks: any number of episodes at constant memory, on one process, many, or a Ray cluster.

:func:`evaluate_stream` plays ``episodes`` games of an agent against a population as consecutive
*chunks* of ``chunk`` episodes (default :data:`DEFAULT_CHUNK`, a million), each one call of
:func:`narrow_road.experiments.engine.run_episodes`.  Nothing per episode outlives its chunk: a chunk's
episodes are folded into a :class:`SummaryStream` - exact, mergeable statistics (distinct-value counts of
the three scores, :class:`narrow_road.stats.ValueCounts`; outcome, first-through and step
counts) from which the summary and the comparisons (:func:`~narrow_road.stats.compare_counts`:
Welch, Mann-Whitney and the bootstrap on the distinct values) are computed exactly as from the episodes
themselves - and, with ``on_chunk``, handed to a writer (``narrow-road evaluate --out`` streams the games
to a :class:`narrow_road.data.io.DatasetWriter`).

Same seed, same result.  Chunk ``k`` draws from its own generators: chunk 0 from
``spawn_streams(seed)`` - so an evaluation of at most one chunk is exactly ``run_episodes(..., seed)`` - and
chunk ``k >= 1`` from ``SeedSequence(seed, spawn_key=(4, k))`` spawned the same way (never overlapping
chunk 0's four streams).  The summary is a function of the per-chunk counts, which are merged as integers,
so the result depends on ``(seed, chunk)`` only: not on the number of workers, the order chunks finish in,
or whether they ran on a Ray cluster (tested).  The chunk size is part of the experiment's definition: a
different ``chunk`` gives every episode different random numbers (the same distribution; results agree
within their intervals), exactly as a different seed would.  This is what can be guaranteed: the engine
draws each step's noise for a whole batch from one generator, so splitting a batch differently changes
which game gets which draw.

Memory: one chunk's arrays (tens of MB at a million episodes) plus the counts (a few hundred distinct
values); 1e8 episodes run at the 1e6 rate in flat RSS (``scripts/bench_evaluate.py`` measures it).
"""
from __future__ import annotations

import copy
import math
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from narrow_road.experiments.engine import EngineError, EvalResult, Episodes, Summary, run_episodes, spawn_streams
from narrow_road.experiments.tabulate import maybe_tabulate
from narrow_road.grid.rules import AGENT, COLLISION, FIRST_NAMES, HUMAN, TIMEOUT, GridConfig
from narrow_road.policy import Policy
from narrow_road.registry import make_agent, make_humans
from narrow_road.stats import ValueCounts, mean_ci_counts, wilson_ci
from narrow_road.stats import compare_to_baseline

DEFAULT_CHUNK = 1_000_000
# memory is flat in the episodes, time is not: 1e11 episodes is days of CPU even on a cluster; a count
# beyond it is refused at once (a typo or a fuzzed value) instead of running for months
MAX_EPISODES = 10**11
MEASURES = ("agent", "human", "welfare")


def chunk_streams(seed: int, k: int) -> dict[str, np.random.Generator]:
    """The four generator streams of chunk ``k`` of an evaluation seeded ``seed`` (module doc)."""
    if k == 0:
        return spawn_streams(seed)
    spawn_streams(seed)       # validates the seed
    h_reset, h_act, a_reset, a_act = np.random.SeedSequence(int(seed), spawn_key=(4, int(k))).spawn(4)
    return {"humans_reset": np.random.default_rng(h_reset), "humans_act": np.random.default_rng(h_act),
            "agent_reset": np.random.default_rng(a_reset), "agent_act": np.random.default_rng(a_act)}


def chunks(episodes: int, chunk: int) -> list[tuple[int, int, int]]:
    """``(k, first episode, size)`` of every chunk."""
    if isinstance(episodes, bool) or not isinstance(episodes, (int, np.integer)) or episodes < 1:
        raise EngineError(f"episodes must be a positive integer, got {episodes!r}")
    if episodes > MAX_EPISODES:
        raise EngineError(f"{episodes} episodes is more than one evaluation runs (at most {MAX_EPISODES:.0e}, "
                          f"days of CPU): run several evaluations with different seeds")
    if isinstance(chunk, bool) or not isinstance(chunk, (int, np.integer)) or chunk < 1:
        raise EngineError(f"chunk must be a positive integer, got {chunk!r}")
    return [(k, s, min(chunk, episodes - s)) for k, s in enumerate(range(0, int(episodes), int(chunk)))]


@dataclass
class SummaryStream:
    """Mergeable, exact statistics of a set of episodes (module doc): ``add`` a chunk, ``merge`` two,
    ``summary()`` the :class:`~narrow_road.experiments.engine.Summary`, ``counts[measure]`` for the
    comparisons."""

    agent: str = "agent"
    humans: str = "humans"
    seed: int | None = None
    n: int = 0
    counts: dict[str, ValueCounts] = field(default_factory=lambda: {m: ValueCounts.empty() for m in MEASURES})
    outcomes: np.ndarray = field(default_factory=lambda: np.zeros(4, np.int64))
    firsts: np.ndarray = field(default_factory=lambda: np.zeros(len(FIRST_NAMES), np.int64))
    steps: int = 0

    def add(self, ep: Episodes) -> "SummaryStream":
        self.n += len(ep)
        for m, x in zip(MEASURES, (ep.agent_score, ep.human_score, ep.welfare)):
            self.counts[m] = self.counts[m].merge(ValueCounts.of(x))
        self.outcomes += np.bincount(ep.outcome, minlength=4)[:4]
        self.firsts += np.bincount(ep.first, minlength=len(FIRST_NAMES))
        self.steps += int(ep.steps.sum())
        return self

    def merge(self, other: "SummaryStream") -> "SummaryStream":
        out = copy.copy(self)
        out.n = self.n + other.n
        out.counts = {m: self.counts[m].merge(other.counts[m]) for m in MEASURES}
        out.outcomes = self.outcomes + other.outcomes
        out.firsts = self.firsts + other.firsts
        out.steps = self.steps + other.steps
        return out

    def summary(self, level: float = 0.95) -> Summary:
        B = self.n
        return Summary(
            agent=self.agent, humans=self.humans, episodes=B, seed=self.seed,
            agent_score=mean_ci_counts(self.counts["agent"], level),
            human_score=mean_ci_counts(self.counts["human"], level),
            welfare=mean_ci_counts(self.counts["welfare"], level),
            collision_rate=wilson_ci(int(self.outcomes[COLLISION]), B, level),
            timeout_rate=wilson_ci(int(self.outcomes[TIMEOUT]), B, level),
            mean_steps=self.steps / B if B else math.nan,
            first={name: float(self.firsts[i] / B) if B else math.nan for i, name in enumerate(FIRST_NAMES)})

    def to_dict(self) -> dict:
        return {"agent": self.agent, "humans": self.humans, "seed": self.seed, "n": self.n,
                "counts": {m: c.to_dict() for m, c in self.counts.items()},
                "outcomes": self.outcomes.tolist(), "firsts": self.firsts.tolist(), "steps": self.steps}

    @classmethod
    def from_dict(cls, d: dict) -> "SummaryStream":
        return cls(d["agent"], d["humans"], d["seed"], int(d["n"]),
                   {m: ValueCounts.from_dict(c) for m, c in d["counts"].items()},
                   np.asarray(d["outcomes"], np.int64), np.asarray(d["firsts"], np.int64), int(d["steps"]))


@dataclass
class StreamResult:
    """What a streaming evaluation keeps: the summary and the statistics it was computed from."""

    summary: Summary
    stream: SummaryStream
    meta: dict = field(default_factory=dict)

    @property
    def counts(self) -> dict[str, ValueCounts]:
        return self.stream.counts

    def __repr__(self):
        return f"StreamResult({self.summary!r}, chunks={self.meta.get('chunks')})"


@dataclass(frozen=True)
class ChunkJob:
    """One chunk, self-contained (picklable: SPEC strings or Policy objects) for a worker process."""

    cfg: GridConfig
    agent: object
    humans: object
    seed: int
    k: int
    first: int
    size: int
    record: bool = False
    agent_name: str | None = None
    humans_name: str | None = None
    id_width: int | None = None


def _policy(x, maker, cfg, side):
    if isinstance(x, str):
        p = maker(x, cfg)
    else:
        p = copy.deepcopy(x)       # a fresh copy per job: nothing leaks between chunks in a worker
    return maybe_tabulate(p, cfg, side)


def run_chunk(job: ChunkJob, agent: Policy | None = None, humans: Policy | None = None) -> EvalResult:
    """Play one chunk (building its policies from the job unless given)."""
    if agent is None:
        agent = _policy(job.agent, make_agent, job.cfg, AGENT)
    if humans is None:
        humans = _policy(job.humans, make_humans, job.cfg, HUMAN)
    return run_episodes(job.cfg, agent, humans, job.size, job.seed, record=job.record,
                        agent_name=job.agent_name, humans_name=job.humans_name,
                        streams=chunk_streams(job.seed, job.k), first_episode=job.first, id_width=job.id_width)


def _chunk_stream(job: ChunkJob) -> SummaryStream:
    """A worker's answer: the chunk's statistics only (a few KB, whatever the chunk size)."""
    r = run_chunk(job)
    return SummaryStream(r.summary.agent, r.summary.humans, job.seed).add(r.episodes)


def evaluate_stream(cfg: GridConfig, agent, humans, episodes: int, seed: int, *, chunk: int = DEFAULT_CHUNK,
                    record: bool = False, on_chunk: Callable[[int, EvalResult], None] | None = None,
                    agent_name: str | None = None, humans_name: str | None = None,
                    executor=None, progress: Callable[[int, int], None] | None = None) -> StreamResult:
    """Evaluate ``agent`` against ``humans`` for ``episodes`` games in chunks (module doc).

    ``agent`` / ``humans``: SPEC strings or Policy objects.  ``on_chunk(k, result)`` is called with each
    chunk's :class:`EvalResult` in chunk order (its ``dataset`` holds the chunk's games when ``record``);
    ``progress(done, total)`` after each chunk.  ``executor``: an object with ``map(fn, items)`` yielding
    ``(index, result, error)`` - e.g. :func:`narrow_road.experiments.parallel.ray_executor` - runs the chunks
    there (record-less: workers send back statistics, not games); None plays them here, one after
    another, with policies built (and tabulated) once."""
    plan = chunks(episodes, chunk)
    spawn_streams(seed)
    a_name = agent_name or (agent if isinstance(agent, str) else None)
    h_name = humans_name or (humans if isinstance(humans, str) else None)
    width = len(str(int(episodes) - 1))
    jobs = [ChunkJob(cfg, agent, humans, int(seed), k, s, n, record, a_name, h_name, width) for k, s, n in plan]
    total = SummaryStream(seed=seed)
    if executor is not None:
        if record or on_chunk is not None:
            raise EngineError("a distributed evaluation returns statistics only (no record / on_chunk)")
        return _distributed({0: jobs}, executor, progress)[0]
    ap = _policy(agent, make_agent, cfg, AGENT)
    hp = _policy(humans, make_humans, cfg, HUMAN)
    meta = {}
    for i, job in enumerate(jobs):
        r = run_chunk(job, ap, hp)
        if i == 0:
            total.agent, total.humans = r.summary.agent, r.summary.humans
            meta = dict(r.meta)
        total.add(r.episodes)
        if on_chunk is not None:
            on_chunk(job.k, r)
        del r
        if progress:
            progress(i + 1, len(jobs))
    meta.update({"chunks": len(jobs), "chunk": int(chunk), "distributed": False})
    return StreamResult(total.summary(), total, meta)


def _distributed(jobs: dict, executor, progress=None) -> dict:
    """Run every chunk job of several evaluations (``{key: [ChunkJob, ...]}``) on ``executor`` at once;
    merge each evaluation's chunks in chunk order."""
    flat = [(key, job) for key, js in jobs.items() for job in js]
    parts: dict = {}
    for i, res, err in executor.map(_chunk_stream, [job for _, job in flat]):
        if err is not None:
            raise err
        parts[i] = res
        if progress:
            progress(len(parts), len(flat))
    out = {}
    for key, js in jobs.items():
        total = SummaryStream(seed=js[0].seed)
        mine = [i for i, (k, _) in enumerate(flat) if k == key]
        for i in mine:
            total = total.merge(parts[i])
        total.agent, total.humans = parts[mine[0]].agent, parts[mine[0]].humans
        out[key] = StreamResult(total.summary(), total, {"chunks": len(js), "chunk": js[0].size, "distributed": True})
    return out


def evaluate_many(cfg: GridConfig, agents: list, humans, episodes: int, seed: int, *, chunk: int = DEFAULT_CHUNK,
                  executor=None, progress: Callable[[int, int], None] | None = None) -> list[StreamResult]:
    """:func:`evaluate_stream` of several agents on one population and seed (common random numbers); with
    an ``executor`` every chunk of every agent is one job, so the agents run side by side."""
    if executor is None:
        out = []
        for i, a in enumerate(agents):
            out.append(evaluate_stream(cfg, a, humans, episodes, seed, chunk=chunk))
            if progress:
                progress(i + 1, len(agents))
        return out
    plan = chunks(episodes, chunk)
    spawn_streams(seed)
    width = len(str(int(episodes) - 1))
    jobs = {i: [ChunkJob(cfg, a, humans, int(seed), k, s, n, False, a if isinstance(a, str) else None,
                         humans if isinstance(humans, str) else None, width) for k, s, n in plan]
            for i, a in enumerate(agents)}
    res = _distributed(jobs, executor, progress)
    return [res[i] for i in range(len(agents))]


def compare_streams(results: dict[str, StreamResult], baseline: str, rng: np.random.Generator, *,
                    level: float = 0.95, n_boot: int = 2000):
    """Every agent against ``baseline`` on the three measures from the streams' counts (Holm over the family)."""
    groups = {name: dict(r.counts) for name, r in results.items()}
    return compare_to_baseline(groups, baseline, rng, measures=MEASURES, level=level, n_boot=n_boot)


__all__ = ["evaluate_stream", "SummaryStream", "StreamResult", "ChunkJob", "run_chunk", "chunk_streams", "chunks",
           "compare_streams", "evaluate_many", "DEFAULT_CHUNK"]
