"""Rerun recordings of grid-game rollouts: the board, both players, moves, scores, action values.

:func:`record_grid_episodes` plays ``episodes`` games of an agent policy against a humans policy
(batched, with :func:`narrow_road.grid.rules.advance`, random streams spawned from ``seed`` as the
evaluation engine spawns them) and logs each game into the stream it is given, step by step, so a
run that fails mid-game still leaves everything up to the failure in the file.  Episodes are played and
written in chunks of ``chunk`` (default :data:`CHUNK`) games, each chunk's rows sent to the file when its
games end, so memory stays flat however many episodes a file holds.

Layout (see :mod:`narrow_road.recording.blueprint`); episodes are separated by entity-path prefix
``episode/<k>/`` and each one's ``step`` timeline restarts at 0, so episodes play side by side (one
tab each) and their score curves can be overlaid:

* ``world/board/road``, ``world/board/bays`` (static): road cells ``a1..an`` (row 0, y = 0) and
  pull-over cells ``b<c>`` only where a bay is (row 1, y = 1); x = column (0-based).
* ``episode/<k>/scene/agent`` (blue) and ``episode/<k>/scene/human`` (red): Points2D with a label
  naming the cell, one row per step ``t = 0..T`` (the position after ``t`` moves).
* ``episode/<k>/series/scores/agent|human``: each side's running web-game score, steps ``0..T``.
* ``episode/<k>/log/moves``: one TextLog per move, logged at the step of the state it was chosen
  in (``0..T-1``): both actions in study labels (left|right|stay|down|up) and the cells.
* ``episode/<k>/decision/values``: BarChart of ``agent.action_values`` (order advance, stay, down,
  up; illegal actions NaN), steps ``0..T-1``, only when the policy has values.
* ``episode/<k>/log/outcome``: one TextLog at step ``T``: outcome and both scores;
* ``episode/<k>/log/participant``: one TextLog at step 0 naming the drawn human participant (type and
  parameters), when the humans policy says (``participant_types()``, as populations do).
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np
import rerun as rr

from narrow_road.grid.rules import (
    AGENT, HUMAN, N_ACTIONS, OUTCOME_NAMES, GameState, GridConfig, action_label, advance, cell_name,
    initial_state,
)
from narrow_road.policy import Policy, observe
from narrow_road.recording.blueprint import WORLD, episode_path
from narrow_road.recording.columns import ColumnBuffer, log_style

# study colours: the human's red circle, the agent's blue circle
HUMAN_RED = (220, 40, 40)
AGENT_BLUE = (40, 90, 230)
ROAD_GREY = (90, 90, 90)
BAY_GREEN = (70, 140, 70)
PLAYER_RADIUS = 0.3
BAR_X = np.arange(N_ACTIONS, dtype=float)    # the action-value bars at x = 0..3 (the view names them)


@dataclass(frozen=True)
class EpisodeSummary:
    """How one recorded episode ended."""

    episode: int
    steps: int
    outcome: str
    agent_score: float
    human_score: float
    participant: str = ""   # the humans policy's drawn participant, when it says (populations)


def participants(humans: Policy, batch: int) -> list[str] | None:
    """One text per episode describing the drawn participant, if the humans policy offers
    ``participant_types()`` (or ``participants``) with one entry per episode, as the engine reads it."""
    for attr in ("participant_types", "participants"):
        v = getattr(humans, attr, None)
        if v is None:
            continue
        try:
            v = list(v() if callable(v) else v)
        except Exception:  # optional metadata never breaks a recording
            return None
        if len(v) != batch:
            return None
        out = []
        for x in v:
            if isinstance(x, dict):
                kind = x.get("type", "")
                rest = ", ".join(f"{k}={val:.3g}" if isinstance(val, float) else f"{k}={val}"
                                 for k, val in x.items() if k not in ("type", "component"))
                out.append(f"{kind}({rest})" if rest else str(kind))
            else:
                out.append(str(x))
        return out
    return None


def spawn_streams(seed: int) -> dict[str, np.random.Generator]:
    """The evaluation engine's four independent streams of ``seed`` (same spawn order)."""
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ValueError(f"seed must be a non-negative integer, got {seed!r}")
    h_reset, h_act, a_reset, a_act = np.random.SeedSequence(int(seed)).spawn(4)
    return {"humans_reset": np.random.default_rng(h_reset), "humans_act": np.random.default_rng(h_act),
            "agent_reset": np.random.default_rng(a_reset), "agent_act": np.random.default_rng(a_act)}


def log_board(stream: rr.RecordingStream, cfg: GridConfig) -> None:
    """The static 2 x n board: road cells and the pull-over cells that exist."""
    cols = np.arange(cfg.n)
    half = [[0.47, 0.47]]
    stream.log(f"{WORLD}/board/road", rr.Boxes2D(
        centers=np.stack([cols, np.zeros(cfg.n)], axis=1), half_sizes=half * cfg.n,
        labels=[cell_name(cfg, int(c)) for c in cols], colors=[ROAD_GREY], show_labels=True, draw_order=1.0,
    ), static=True)
    bays = np.flatnonzero(cfg.bay_mask)
    if len(bays):
        stream.log(f"{WORLD}/board/bays", rr.Boxes2D(
            centers=np.stack([bays, np.ones(len(bays))], axis=1), half_sizes=half * len(bays),
            labels=[cell_name(cfg, int(cfg.cell(c, 1))) for c in bays], colors=[BAY_GREEN],
            show_labels=True, draw_order=1.0,
        ), static=True)


def _xy(cfg: GridConfig, cell: int) -> list[float]:
    return [float(cfg.col[cell]), float(cfg.row[cell])]


def _move_text(cfg: GridConfig, t: int, s0: GameState, s1: GameState, k: int, a: int, h: int,
               vals: np.ndarray | None) -> str:
    if s0.agent_home[k]:
        agent = f"agent parked at {cell_name(cfg, int(s0.agent[k]))}"
    else:
        agent = (f"agent {action_label(AGENT, a)} "
                 f"({cell_name(cfg, int(s0.agent[k]))}->{cell_name(cfg, int(s1.agent[k]))})")
    human = (f"human {action_label(HUMAN, h)} "
             f"({cell_name(cfg, int(s0.human[k]))}->{cell_name(cfg, int(s1.human[k]))})")
    text = f"step {t}: {agent}, {human}"
    if vals is not None:
        text += "; values " + " ".join(
            f"{action_label(AGENT, i)}={v:.2f}" for i, v in enumerate(vals) if np.isfinite(v))
    return text


def _log_state(buf: ColumnBuffer, cfg: GridConfig, s: GameState, k: int, t: int, first: int = 0) -> None:
    ep, at = episode_path(first + k), {"step": t}
    for who, cells in (("agent", s.agent), ("human", s.human)):
        c = int(cells[k])
        buf.add(f"{ep}/scene/{who}", rr.Points2D, at, positions=_xy(cfg, c), labels=f"{who} {cell_name(cfg, c)}")
    buf.add(f"{ep}/series/scores/agent", rr.Scalars, at, scalars=float(s.agent_score[k]))
    buf.add(f"{ep}/series/scores/human", rr.Scalars, at, scalars=float(s.human_score[k]))


def _summary(s: GameState, k: int, who: list[str] | None = None) -> EpisodeSummary:
    return EpisodeSummary(k, int(s.t[k]), OUTCOME_NAMES[int(s.outcome[k])],
                          float(s.agent_score[k]), float(s.human_score[k]), who[k] if who else "")


CHUNK = 500       # episodes played (and held) at once


def chunk_streams(seed: int, k: int) -> dict[str, np.random.Generator]:
    """The engine's streams of chunk ``k`` (:func:`narrow_road.experiments.streaming.chunk_streams`:
    chunk 0 = :func:`spawn_streams`, chunk k >= 1 from ``SeedSequence(seed, spawn_key=(4, k))``)."""
    if k == 0:
        return spawn_streams(seed)
    spawn_streams(seed)
    h_reset, h_act, a_reset, a_act = np.random.SeedSequence(int(seed), spawn_key=(4, int(k))).spawn(4)
    return {"humans_reset": np.random.default_rng(h_reset), "humans_act": np.random.default_rng(h_act),
            "agent_reset": np.random.default_rng(a_reset), "agent_act": np.random.default_rng(a_act)}


def record_grid_episodes(stream: rr.RecordingStream, cfg: GridConfig, agent: Policy, humans: Policy,
                         episodes: int, seed: int, *, illegal: str = "raise",
                         progress: Callable[[int], None] | None = None, chunk: int = CHUNK) -> list[EpisodeSummary]:
    """Play ``episodes`` grid games and log them as they go (board once, then ``episode/0..K-1``), ``chunk``
    games at a time; a policy that fails mid-game leaves every step logged so far.

    Random numbers follow the chunked evaluation engine (:mod:`narrow_road.experiments.streaming`): chunk
    ``c`` (episodes ``c*chunk ..``) draws from the engine's streams of chunk ``c``, so episode ``k`` of a
    recording is that chunk's episode in ``run_episodes(cfg, agent, humans, n, seed, compact=False,
    streams=chunk_streams(seed, c))`` - with at most ``chunk`` episodes, simply ``run_episodes(cfg, agent,
    humans, K, seed, compact=False)`` (the same participants and moves).  ``illegal`` is passed to :func:`~narrow_road.grid.rules.advance`.  ``progress(m)`` is called
    with the number of episodes that ended at each step.  Returns each episode's summary.
    """
    if episodes < 1:
        raise ValueError(f"episodes must be >= 1, got {episodes}")
    if chunk < 1:
        raise ValueError(f"chunk must be >= 1, got {chunk}")
    log_board(stream, cfg)
    out: list[EpisodeSummary] = []
    for c, first in enumerate(range(0, episodes, chunk)):
        n = min(chunk, episodes - first)
        rng = chunk_streams(seed, c)
        agent.reset(cfg, AGENT, n, rng["agent_reset"])
        humans.reset(cfg, HUMAN, n, rng["humans_reset"])
        who = participants(humans, n)
        stream.set_time("step", sequence=0)
        for k in range(n):
            ep = episode_path(first + k)
            if who:
                stream.log(f"{ep}/log/participant", rr.TextLog(f"human participant: {who[k]}"))
            for name, colour in (("agent", AGENT_BLUE), ("human", HUMAN_RED)):
                log_style(stream, f"{ep}/scene/{name}", rr.Points2D, radii=[PLAYER_RADIUS], colors=[colour],
                          show_labels=True, draw_order=10.0)
                stream.log(f"{ep}/series/scores/{name}", rr.SeriesLines(colors=[colour], names=[name]),
                           static=True)
        buf = ColumnBuffer(stream)
        try:
            s = _play(stream, buf, cfg, agent, humans, n, rng, who, illegal, progress, first)
        finally:  # a failing policy: send every row buffered so far
            buf.flush()
        stream.flush()           # this chunk's rows to the file before the next chunk is played
        out += [_replace_episode(_summary(s, k, who), first + k) for k in range(n)]
    return out


def _replace_episode(e: EpisodeSummary, k: int) -> EpisodeSummary:
    from dataclasses import replace
    return replace(e, episode=k)


def _play(stream, buf: ColumnBuffer, cfg: GridConfig, agent: Policy, humans: Policy, episodes: int, rng,
          who, illegal: str, progress, first: int = 0) -> GameState:
    """Play one chunk of ``episodes`` games (recorded as episodes ``first ..``)."""
    s = initial_state(cfg, episodes)
    t = 0
    for k in range(episodes):
        _log_state(buf, cfg, s, k, 0, first)
    while not s.done.all():
        oa, oh = observe(cfg, s, AGENT), observe(cfg, s, HUMAN)
        vals = agent.action_values(oa)
        a = np.asarray(agent.act(oa, rng["agent_act"]), dtype=np.int64)
        h = np.asarray(humans.act(oh, rng["humans_act"]), dtype=np.int64)
        if a.shape != (episodes,) or h.shape != (episodes,):
            raise ValueError(f"policies must return ({episodes},) actions, got agent {a.shape}, human {h.shape}")
        if vals is not None:
            vals = np.where(cfg.legal[AGENT, s.agent], np.asarray(vals, dtype=float).reshape(episodes, N_ACTIONS),
                            np.nan)
        s1 = advance(cfg, s, a, h, illegal=illegal)
        running = np.flatnonzero(~s.done)
        stream.set_time("step", sequence=t)
        for k in running:
            v = None if vals is None else vals[k]
            if v is not None:  # a tensor per row: logged row by row
                stream.log(f"{episode_path(first + k)}/decision/values",
                           rr.BarChart(v, color=AGENT_BLUE, abscissa=BAR_X))
            buf.add(f"{episode_path(first + k)}/log/moves", rr.TextLog, {"step": t},
                    text=_move_text(cfg, t, s, s1, int(k), int(a[k]), int(h[k]), v), level="INFO")
        t += 1
        ended = 0
        for k in running:
            _log_state(buf, cfg, s1, int(k), t, first)
            if s1.done[k]:
                ended += 1
                out = _summary(s1, int(k), who)
                level = "WARN" if out.outcome in ("collision", "timeout") else "INFO"
                buf.add(f"{episode_path(first + k)}/log/outcome", rr.TextLog, {"step": t}, level=level,
                        text=f"{out.outcome} after {out.steps} steps: agent {out.agent_score:g}, "
                             f"human {out.human_score:g}")
                buf.flush(episode_path(first + k))
        s = s1
        if progress is not None and ended:
            progress(ended)
    return s


__all__ = ["record_grid_episodes", "chunk_streams", "CHUNK", "log_board", "participants", "EpisodeSummary", "HUMAN_RED", "AGENT_BLUE"]
