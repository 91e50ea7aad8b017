"""The evaluation engine: any agent against any human population for N episodes, vectorised.

:func:`run_episodes` plays ``episodes`` games at once: every running game advances one step together
through :func:`narrow_road.grid.rules.advance_inplace` (the rules of ``advance``, without the copy), each policy acting on the whole batch.  It returns an
:class:`EvalResult` with

* ``episodes`` - per-episode arrays (scores, outcome, steps, who got through first), always;
* ``dataset`` - the games as a :class:`narrow_road.data.records.Dataset` (positions before each move,
  actions, scores, outcome; ``extra`` holds who got through first and the participant type when the
  humans policy says it), when ``record=True``; ``None`` on the record-less fast path;
* ``summary`` - :class:`Summary`: mean agent score, human score and welfare each with a 95% t-interval,
  collision / timeout (deadlock) rates with Wilson intervals, mean steps, and who got through first.

Random numbers: ``np.random.SeedSequence(seed)`` is spawned into four independent streams - the
humans' participant draws (``reset``), the humans' per-move noise (``act``), the agent's ``reset`` and
the agent's ``act``.  So two agents evaluated on one population with one seed meet *the same
participants* (common random numbers), whatever the agents draw themselves.

Speed: recording uses preallocated ``(max_steps, B)`` arrays.  Games that have finished are dropped
from the batch (the batch is compacted once half of its rows have finished) *if* both policies
allow it: a policy allows it by having ``batch_independent = True`` (its action for a game depends only
on that game's observation - e.g. tables, solved MDPs, Laplace models) or a ``compact(keep)`` method
that keeps only the given rows of its per-episode state.  Otherwise every step acts on the full batch.
Scripted populations (:class:`narrow_road.humans.populations.Population`) read the players' position
facts from per-velocity-state tables (the index is computed once per step and shared with tabulated
players); the same probabilities and draws as computing them from the observation.

"Who got through first" (``first``): ``agent`` if the agent reached its destination before the human,
``human`` if the human arrived while the agent was still on its way, ``both`` if they arrived in the
same step, ``none`` if neither arrived (a collision or a timeout before any arrival).
"""
from __future__ import annotations

from dataclasses import asdict, dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from narrow_road.experiments.chain import chain_applies, run_chain
from narrow_road.experiments.tabulate import maybe_tabulate
from narrow_road.grid.rules import (AGENT, ARRIVED, COLLISION, FIRST_AGENT, FIRST_BOTH, FIRST_HUMAN, FIRST_NAMES,
                                    FIRST_NONE, HUMAN, OUTCOME_NAMES, RUNNING, TIMEOUT, GameState, GridConfig,
                                    advance_inplace, initial_state)
from narrow_road.grid.states import velocity_index_fast
from narrow_road.policy import Policy, is_batch_independent, observe
from narrow_road.stats import MeanCI, RateCI, mean_ci, wilson_ci

if TYPE_CHECKING:       # the annotations' Dataset (imported where games are recorded: _to_dataset)
    from narrow_road.data.records import Dataset

COMPACT_DIV = 2   # compact the batch once more than 1/COMPACT_DIV of its rows have finished


class EngineError(ValueError):
    """Bad arguments to the engine (episodes, seed, policy output); the message says which."""


@dataclass
class Episodes:
    """Per-episode results, index = episode number."""

    agent_score: np.ndarray      # (B,) float
    human_score: np.ndarray      # (B,) float
    outcome: np.ndarray          # (B,) int outcome code (rules.ARRIVED / COLLISION / TIMEOUT)
    steps: np.ndarray            # (B,) int moves played
    first: np.ndarray            # (B,) int FIRST_* code
    agent_home_t: np.ndarray     # (B,) int step the agent arrived (-1: never)

    @property
    def welfare(self) -> np.ndarray:
        return self.agent_score + self.human_score

    def __len__(self):
        return len(self.agent_score)


@dataclass
class Summary:
    """One agent against one population: the scores' and rates' 95% intervals, mean steps, who got through first."""

    agent: str
    humans: str
    episodes: int
    seed: int | None
    agent_score: MeanCI
    human_score: MeanCI
    welfare: MeanCI
    collision_rate: RateCI
    timeout_rate: RateCI
    mean_steps: float
    first: dict[str, float]            # fraction of episodes per FIRST_NAMES

    def to_dict(self) -> dict:
        """Nested plain dict (JSON-ready): each score as {mean, low, high, n, sd}, each rate as {rate, low,
        high, k, n}."""
        d = asdict(self)
        return d

    def rows(self) -> list[dict]:
        """One row per measure: measure, mean (or rate), 95% interval, n - the table form."""
        out = [{"measure": m, "value": c.mean, "low": c.low, "high": c.high, "n": c.n}
               for m, c in (("agent score", self.agent_score), ("human score", self.human_score),
                            ("welfare", self.welfare))]
        out += [{"measure": m, "value": c.rate, "low": c.low, "high": c.high, "n": c.n}
                for m, c in (("collision rate", self.collision_rate), ("timeout rate", self.timeout_rate))]
        out.append({"measure": "mean steps", "value": self.mean_steps, "low": None, "high": None,
                    "n": self.episodes})
        out += [{"measure": f"first through: {k}", "value": v, "low": None, "high": None, "n": self.episodes}
                for k, v in self.first.items()]
        return out

    def to_frame(self):
        """The table form as a pandas DataFrame indexed by measure (pandas is imported on demand)."""
        import pandas as pd  # pandas is heavy to import: loaded only when used
        return pd.DataFrame(self.rows()).set_index("measure")

    def table(self) -> str:
        """The summary as a small plain-text table (what ``print(summary)`` shows)."""
        head = f"{self.agent} vs {self.humans}: {self.episodes} episodes, seed {self.seed} (95% intervals)"
        lines = [head, f"{'measure':<22} {'value':>10}  95% interval"]
        for r in self.rows():
            v = r["value"]
            rate = r["measure"].endswith("rate") or r["measure"].startswith("first")
            fmt = (lambda x: f"{x:.4f}") if rate else (lambda x: f"{x:.3f}")
            ci = "" if r["low"] is None else f"[{fmt(r['low'])}, {fmt(r['high'])}]"
            lines.append(f"{r['measure']:<22} {fmt(v):>10}  {ci:<22}".rstrip())
        return "\n".join(lines)

    __str__ = table

    def __repr__(self):
        a, h, w = self.agent_score, self.human_score, self.welfare
        return (f"Summary({self.agent} vs {self.humans}, {self.episodes} episodes, seed {self.seed}: agent "
                f"{a.mean:.3f} [{a.low:.3f}, {a.high:.3f}], human {h.mean:.3f} [{h.low:.3f}, {h.high:.3f}], "
                f"welfare {w.mean:.3f}, collisions {self.collision_rate.rate:.4f}, "
                f"timeouts {self.timeout_rate.rate:.4f})")

    def _repr_html_(self):
        return self.to_frame()._repr_html_()

    def row(self) -> dict:
        """Flat dict for tables / CSV."""
        return {
            "agent": self.agent, "humans": self.humans, "episodes": self.episodes, "seed": self.seed,
            "agent_score": self.agent_score.mean, "agent_low": self.agent_score.low,
            "agent_high": self.agent_score.high,
            "human_score": self.human_score.mean, "human_low": self.human_score.low,
            "human_high": self.human_score.high,
            "welfare": self.welfare.mean, "welfare_low": self.welfare.low, "welfare_high": self.welfare.high,
            "collision_rate": self.collision_rate.rate, "timeout_rate": self.timeout_rate.rate,
            "mean_steps": self.mean_steps,
            **{f"first_{k}": v for k, v in self.first.items()},
        }


@dataclass
class EvalResult:
    """An evaluation: its summary, the per-episode arrays, the games when recorded."""

    summary: Summary
    episodes: Episodes
    dataset: Dataset | None = None
    meta: dict = field(default_factory=dict)

    def __repr__(self):
        games = "no dataset" if self.dataset is None else f"{len(self.dataset.games)} games recorded"
        return f"EvalResult({self.summary!r}, {len(self.episodes)} episodes, {games})"

    def __str__(self):
        return str(self.summary)


def spawn_streams(seed: int) -> dict[str, np.random.Generator]:
    """The four independent generator streams of one evaluation (see module doc)."""
    if seed is None or isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise EngineError(f"seed must be a non-negative integer, got {seed!r}")
    ss = np.random.SeedSequence(int(seed))
    h_reset, h_act, a_reset, a_act = ss.spawn(4)
    return {"humans_reset": np.random.default_rng(h_reset), "humans_act": np.random.default_rng(h_act),
            "agent_reset": np.random.default_rng(a_reset), "agent_act": np.random.default_rng(a_act)}


def _can_compact(p: Policy) -> bool:
    return is_batch_independent(p) or callable(getattr(p, "compact", None))


def _compact(p: Policy, keep: np.ndarray) -> None:
    if not is_batch_independent(p):
        p.compact(keep)


def _participants(humans: Policy, batch: int) -> list | None:
    """Per-episode participant description, if the humans policy offers one.

    Looks for ``participant_types()`` (or ``participants``) giving one entry per episode."""
    for attr in ("participant_types", "participants"):
        v = getattr(humans, attr, None)
        if v is None:
            continue
        try:
            v = v() if callable(v) else v
            v = list(v)
        except Exception:  # noqa: BLE001 - optional metadata must never break an evaluation
            return None
        if len(v) == batch:
            return [x if isinstance(x, (str, int, float, dict)) else str(x) for x in v]
    return None


def _name(p: Policy, given: str | None) -> str:
    return given or getattr(p, "spec", None) or getattr(p, "name", None) or type(p).__name__


def _check_actions(a, n: int, who: str) -> np.ndarray:
    a = np.asarray(a)
    if a.shape != (n,):
        raise EngineError(f"{who} policy returned actions of shape {a.shape}, expected ({n},)")
    return a


BYTES_PER_EPISODE = 640          # per-game state, results and the players' per-game parameters (measured ~0.5 KB)


def available_memory() -> int:
    """Bytes of memory available now (MemAvailable of /proc/meminfo), else 8 GB."""
    try:
        with open("/proc/meminfo") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    return 8 * 2**30


def check_memory(episodes: int, max_steps: int, record: bool) -> int:
    """Estimate the memory of one batched run and refuse one that cannot fit, before any work."""
    est = int(episodes) * (BYTES_PER_EPISODE + (6 * int(max_steps) if record else 0))
    avail = available_memory()
    if est > 0.8 * avail:
        raise EngineError(f"{episodes} episodes in one run need about {est / 2**30:.1f} GB of memory "
                          f"({avail / 2**30:.1f} GB available): use fewer episodes (or several runs with "
                          f"different seeds)")
    return est


def run_episodes(cfg: GridConfig, agent: Policy, humans: Policy, episodes: int, seed: int,
                 record: bool = True, *, agent_name: str | None = None, humans_name: str | None = None,
                 illegal: str = "raise", compact: bool = True, tabulate: bool = True,
                 streams: dict | None = None, first_episode: int = 0, id_width: int | None = None) -> EvalResult:
    """Play ``episodes`` games of ``agent`` (agent side) against ``humans`` (human side).

    ``record=False`` is the fast path for sweeps: no dataset, only per-episode arrays and the summary.
    ``compact=False`` forces full-batch steps (for checking that compaction changes nothing but speed
    and the order of random draws).  ``tabulate``: play declared-Markov policies (tables, solved MDPs,
    Laplace models, position rules) from a dense table of their choices (:mod:`.tabulate`); same games,
    faster.  Record-less runs of a deterministic tabulated agent against a tabulated human, or a typed one
    (a participant type per game, a distribution per type, step and state: the study model), go through
    the Markov-chain path (:mod:`.chain`), which returns the same episodes.

    ``streams`` (default ``spawn_streams(seed)``), ``first_episode`` and ``id_width`` are for the chunked
    engine (:mod:`.streaming`): a chunk's own generators, and its games' ids numbered from
    ``first_episode`` with ``id_width`` digits."""
    if isinstance(episodes, bool) or not isinstance(episodes, (int, np.integer)) or episodes < 1:
        raise EngineError(f"episodes must be a positive integer, got {episodes!r}")
    check_memory(episodes, cfg.max_steps, record)
    B = int(episodes)
    rng = spawn_streams(seed) if streams is None else streams
    a_name, h_name = _name(agent, agent_name), _name(humans, humans_name)
    if tabulate:
        agent, humans = maybe_tabulate(agent, cfg, AGENT), maybe_tabulate(humans, cfg, HUMAN)
    agent.reset(cfg, AGENT, B, rng["agent_reset"])
    humans.reset(cfg, HUMAN, B, rng["humans_reset"])
    participants = _participants(humans, B) if record else None
    do_compact = compact and _can_compact(agent) and _can_compact(humans)
    # the Markov-chain path plays record-less runs of a deterministic tabulated agent against a tabulated
    # or typed human (same episodes); everything else goes through the general loop
    chain = not record and tabulate and do_compact == compact and chain_applies(agent, humans, cfg)
    rec = None
    if chain:
        f_agent, f_human, f_outcome, f_steps, f_home_t = run_chain(
            cfg, agent, humans, B, rng["humans_act"], compact=do_compact, compact_div=COMPACT_DIV)
    else:
        # both players look up the velocity-state index (tabulated players; populations' state tables)
        share_index = tabulate and agent.reads_velocity_index and humans.reads_velocity_index
        (f_agent, f_human, f_outcome, f_steps, f_home_t), rec = run_general(
            cfg, agent, humans, B, rng["agent_act"], rng["humans_act"], record=record, illegal=illegal,
            compact=do_compact, share_index=share_index)

    first = first_through(f_outcome, f_steps, f_home_t)
    ep = Episodes(f_agent, f_human, f_outcome, f_steps, first, f_home_t)
    summary = summarize(ep, agent=a_name, humans=h_name, seed=seed)
    ds = None
    if record:
        ds = _to_dataset(cfg, ep, *rec, a_name, h_name, seed, participants, first_episode=first_episode,
                         id_width=id_width)
    return EvalResult(summary, ep, ds, {"compacted": do_compact, "chain": chain, "tabulated": [
        type(p).__name__ == "Tabulated" for p in (agent, humans)]})


def run_general(cfg: GridConfig, agent: Policy, humans: Policy, B: int, rng_agent: np.random.Generator,
                rng_humans: np.random.Generator, *, record: bool, illegal: str, compact: bool,
                share_index: bool):
    """The general loop: every running game advances one step together, each policy acting on the batch
    (both already reset for ``B`` games).  Returns the final (agent score, human score, outcome, steps,
    agent arrival step) arrays and, with ``record``, the ``(T, B)`` position and action arrays."""
    T = cfg.max_steps
    rec = None
    if record:
        rec = (np.empty((T, B), np.int16), np.empty((T, B), np.int16), np.empty((T, B), np.int8),
               np.empty((T, B), np.int8))
        rec_a, rec_h, rec_aa, rec_ha = rec
    # final results, written as episodes leave the batch
    f_agent = np.zeros(B)
    f_human = np.zeros(B)
    f_outcome = np.zeros(B, np.int64)
    f_steps = np.zeros(B, np.int64)
    f_home_t = np.full(B, -1, np.int64)
    s: GameState = initial_state(cfg, B)
    idx = np.arange(B)            # original episode number of each batch row
    for t in range(T):
        active = ~s.done                   # computed once for both sides, as is the shared state index
        vi = velocity_index(cfg, s) if share_index else None
        oa, oh = observe(cfg, s, AGENT, active, vi), observe(cfg, s, HUMAN, active, vi)
        n = len(idx)
        aa = _check_actions(agent.act(oa, rng_agent), n, "agent")
        ha = _check_actions(humans.act(oh, rng_humans), n, "humans")
        if record:
            run = s.outcome == RUNNING
            if run.all():
                rec_a[t, idx], rec_h[t, idx] = s.agent, s.human
                rec_aa[t, idx], rec_ha[t, idx] = np.where(s.agent_home, 1, aa), ha
            else:
                r = idx[run]
                rec_a[t, r], rec_h[t, r] = s.agent[run], s.human[run]
                rec_aa[t, r] = np.where(s.agent_home[run], 1, aa[run])
                rec_ha[t, r] = ha[run]
        s = advance_inplace(cfg, s, aa, ha, illegal=illegal)
        if t == T - 1:
            break
        done = s.outcome != RUNNING
        nd = int(done.sum())
        if nd == n:
            break
        if compact and nd * COMPACT_DIV > n:
            _store(s, idx, done, f_agent, f_human, f_outcome, f_steps, f_home_t)
            keep = np.flatnonzero(~done)
            s = GameState(**{k: v[keep] for k, v in s.__dict__.items()})
            idx = idx[keep]
            _compact(agent, keep)
            _compact(humans, keep)
    _store(s, idx, None, f_agent, f_human, f_outcome, f_steps, f_home_t)
    return (f_agent, f_human, f_outcome, f_steps, f_home_t), rec


def velocity_index(cfg: GridConfig, s: GameState) -> np.ndarray:
    """Dense velocity-state index of every game (:func:`narrow_road.grid.states.state_index`)."""
    return velocity_index_fast(cfg.n_cells, s.agent, s.human, s.agent_prev, s.human_prev)


def _store(s, idx, rows, f_agent, f_human, f_outcome, f_steps, f_home_t):
    """Write the results of the batch rows ``rows`` (a mask; None: every row) to their episodes."""
    if rows is None:
        r, rows = idx, slice(None)
    else:
        rows = np.flatnonzero(rows)
        r = idx[rows]
    f_agent[r] = s.agent_score[rows]
    f_human[r] = s.human_score[rows]
    f_outcome[r] = s.outcome[rows]
    f_steps[r] = s.t[rows]
    f_home_t[r] = s.agent_home_t[rows]


def first_through(outcome, steps, agent_home_t) -> np.ndarray:
    """FIRST_* code per episode from the outcome, the final step and the agent's arrival step."""
    outcome, steps, home = map(np.asarray, (outcome, steps, agent_home_t))
    h_arr = outcome == ARRIVED
    a_arr = home >= 0
    first = np.full(len(outcome), FIRST_NONE, np.int64)
    first[a_arr & (~h_arr | (home < steps))] = FIRST_AGENT
    first[a_arr & h_arr & (home == steps)] = FIRST_BOTH
    first[h_arr & ~a_arr] = FIRST_HUMAN
    return first


def summarize(ep: Episodes, *, agent: str = "agent", humans: str = "humans", seed=None,
              level: float = 0.95) -> Summary:
    """The summary numbers of a set of episodes."""
    B = len(ep)
    counts = np.bincount(ep.first, minlength=len(FIRST_NAMES))
    return Summary(
        agent=agent, humans=humans, episodes=B, seed=seed,
        agent_score=mean_ci(ep.agent_score, level), human_score=mean_ci(ep.human_score, level),
        welfare=mean_ci(ep.welfare, level),
        collision_rate=wilson_ci(int((ep.outcome == COLLISION).sum()), B, level),
        timeout_rate=wilson_ci(int((ep.outcome == TIMEOUT).sum()), B, level),
        mean_steps=float(ep.steps.mean()) if B else float("nan"),
        first={name: float(counts[i] / B) if B else float("nan") for i, name in enumerate(FIRST_NAMES)},
    )


def _to_dataset(cfg, ep, rec_a, rec_h, rec_aa, rec_ha, a_name, h_name, seed, participants, *,
                first_episode: int = 0, id_width: int | None = None) -> Dataset:
    # the game records (data.records: ~4 ms of start-up, 3 dataclasses) only when games are recorded: a plain
    # `narrow-road evaluate` against a scripted population loads nothing else of it (tests/test_layers.py:
    # LAZY_FOR_STARTUP)
    from narrow_road.data.records import Dataset, GameRecord
    games = []
    outcome_names = [OUTCOME_NAMES[o] for o in ep.outcome.tolist()]
    firsts = [FIRST_NAMES[f] for f in ep.first.tolist()]
    steps = ep.steps.tolist()
    a_sc, h_sc = ep.agent_score.tolist(), ep.human_score.tolist()
    # one transpose per array: per-episode rows are then contiguous slices
    ra, rh = np.ascontiguousarray(rec_a.T), np.ascontiguousarray(rec_h.T)
    raa, rha = np.ascontiguousarray(rec_aa.T), np.ascontiguousarray(rec_ha.T)
    width = id_width or len(str(first_episode + len(ep) - 1))
    for i in range(len(ep)):
        T = steps[i]
        e = first_episode + i
        extra = {"first": firsts[i], "humans": h_name, "seed": seed, "episode": e}
        if participants is not None:
            extra["participant"] = participants[i]
        games.append(GameRecord(
            game_id=f"{a_name}-s{seed}-{e:0{width}d}", behavior=a_name,
            agent_cells=ra[i, :T].astype(np.int64), human_cells=rh[i, :T].astype(np.int64),
            agent_actions=raa[i, :T].astype(np.int64), human_actions=rha[i, :T].astype(np.int64),
            agent_score=a_sc[i], human_score=h_sc[i], outcome=outcome_names[i],
            n=cfg.n, bays=cfg.bays, extra=extra))
    return Dataset(games, [], source=f"simulated: {a_name} vs {h_name}, seed {seed}")


__all__ = ["run_episodes", "run_general", "EvalResult", "Episodes", "Summary", "summarize", "spawn_streams",
           "first_through", "EngineError"]
