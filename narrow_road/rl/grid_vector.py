"""GridRoad-v0's native vector env: N games as numpy arrays, the same episodes as N single envs.

``gymnasium.make_vec("narrow_road/GridRoad-v0", num_envs=N, vectorization_mode="vector_entry_point")``
gives :class:`GridRoadVectorEnv`.  Each game is one integer, its velocity state ``j`` (agent, human and
both previous cells; :func:`narrow_road.grid.states.state_index`), plus its step and scores.  A step is a
few ``take``s from flat tables (:func:`moves`: the single env's tabulated rules,
:func:`narrow_road.rl.grid_env.step_table`, spread over every velocity state and joint action, so the next
state, both score changes, the reward, the outcome and the illegal flag are each one gather), the human's
move, and the observation and the mask gathered from per-state tables.  A finished game's state becomes a
*sentinel* whose every step leads to the start with nothing scored: gymnasium's autoreset (``autoreset_mode
= NEXT_STEP``: the step after an episode ends resets that env, ignoring its action, with reward 0) is part
of the same gathers.  When the agent arrives first it parks and the human's drive is played out within the
step (as the single env does): on arrays over those games, the last few in Python scalars - or, for a
deterministic table human and whole-number rewards (``beta`` 0 or 1), read from a table of every parked
state's wait played out once (:meth:`GridRoadVectorEnv._parked_outcomes`).  What HumanSide-v0's vector env
shares with this one (the board, generators, action checks, one move of every game) is
:class:`GridVectorBase`.  From
``reset(seed=s)`` it returns exactly what ``SyncVectorEnv`` over single :class:`~narrow_road.rl.grid_env.
GridRoadEnv` envs seeded ``s + i`` returns - observations, rewards, terminations, truncations and infos (with
``participant``, each env's drawn human batched as gymnasium batches a dict: a dict of arrays with their
``_key`` masks) - step for step (``tests/test_rl_grid_vector.py``).  It takes the single env's arguments,
``config=`` too.  The infos' ``_key`` masks, ``humans`` and (for a Markov human) ``participant``'s arrays
are shared read-only arrays.

The human.  Each env keeps its own generator (gymnasium's PCG64 from ``s + i``), drawn exactly as the
single env draws it:

* a Markov human (tables, Laplace models, rules; :func:`narrow_road.rl.grid_env.human_table`) is played
  from the table for all envs at once; a stochastic one takes one uniform per move from each env's
  generator (with numba installed - the ``fast`` extra - its whole step is one compiled loop,
  :mod:`narrow_road.rl.grid_kernel`, the same arithmetic; ``GridRoadVectorEnv.KERNEL = False`` keeps numpy).  Uniforms are drawn ahead in blocks per env (:class:`RowStreams`: ``random(K)`` is the
  same numbers as K calls of ``random()``), so a step costs no Python call per env - the fast path
  (``scripts/bench_rl.py`` (c));
* the local uniform-random human likewise (one uniform per move);
* an ensemble of tabled models (the default ``study``: :class:`EnsembleTables`) reads each game's member
  (and type) from one table with one uniform per move; its resets draw every resetting game's member and
  type at once from the same uniforms the single env's reset takes (:class:`EnsembleDraws`);
* any other human (populations: a participant drawn per episode, with per-game state) plays each env's
  game through its own copy's batch-1 path (``act_index`` with that env's generator): the same games,
  one Python call per env and move.  :class:`RowStreams` hands the exact generator state to such calls
  (PCG64 ``advance`` past the uniforms already used), so draws of any kind interleave correctly.
"""
from __future__ import annotations

import sys
from bisect import bisect_left
from dataclasses import dataclass
from functools import lru_cache

import gymnasium as gym
import numpy as np
from gymnasium.utils import seeding
from gymnasium.vector.utils import batch_space

from narrow_road.grid import rules
from narrow_road.grid.rules import AGENT, HUMAN, N_ACTIONS, STAY, GridConfig
from narrow_road.experiments.tabulate import Tabulated
from narrow_road.humans.conditional import ConditionalHumans
from narrow_road.humans.ensemble import HumansEnsemble
from narrow_road.policy import Observation, Policy, shared_copies
from narrow_road.rl import grid_kernel
from narrow_road.rl.grid_env import GridEnvConfigError, GridRoadEnv, drawn_participant, step_table

BLOCK = 256          # uniforms drawn ahead per env
OUT_POOL_MIN = 256   # info["outcome"] arrays reused from a pool from this many envs on (_outcome_array)


def _topped_up(st: "RowStreams", i: int, p: int, p0: int, cap: int, end: int) -> tuple[int, int, int, int]:
    """A parked wait's bookkeeping when game ``i``'s block of uniforms ran out at flat position ``p``: the
    block topped up (:meth:`RowStreams._fill_at`) and the wait's positions moved with it - (p, p0, cap, lim)."""
    p2 = st._fill_at(i, p)
    d = p2 - p
    cap += d
    return p2, p0 + d, cap, (cap if cap < end else end)


class RowStreams:
    """One numpy Generator per row, with uniforms drawn ahead in blocks (module doc).

    :meth:`uniform` takes the next uniform of each given row; :meth:`generator` returns row ``i``'s
    Generator positioned exactly after the uniforms taken so far (for draws of any other kind), and drops
    that row's block.  Row ``i``'s block is ``buf[i, ptr(i):]`` (written at the end of the row, so its next
    uniform is at flat position ``at[i] = i * block + ptr(i)`` and an all-rows draw is one gather); a block
    running low is topped up from the generator, its unused uniforms moved in front of the new ones, the
    block size doubling from ``block / 4`` up to ``block``.  A row whose generator was handed out starts
    again from ``FIRST`` (its game is likely to draw from it again soon: a reset).  The generator is put back
    by PCG64's ``advance`` over the 2^128 cycle: back past the block's unused uniforms."""

    FIRST = 16

    def __init__(self, gens: list[np.random.Generator], block: int = BLOCK):
        for g in gens:
            if not isinstance(g.bit_generator, np.random.PCG64):
                raise TypeError("RowStreams needs PCG64 generators (gymnasium's np_random)")
        self.gens = gens
        self.K = int(block)
        n = len(gens)
        self.buf = np.zeros((n, self.K))
        self._flat = self.buf.reshape(-1)
        self._base = np.arange(n) * self.K
        # at = base + K: no uniforms left in the block, and the generator itself is where the row's stream is
        self.at = self._base + self.K
        self.size = np.full(n, max(self.K // 8, 1), np.int64)     # the last block's size (doubled at a fill)
        # no row has fewer than this many uniforms left in its block (a lower bound kept without looking):
        # an all-rows draw looks for rows to top up only when it reaches 0
        self.budget = 0

    def ptr(self, i: int) -> int:
        """Row ``i``'s next uniform's position in its row of :attr:`buf` (``block``: none left)."""
        return self.at.item(i) - i * self.K

    def _fill_at(self, i: int, a: int, full: bool = False) -> int:
        """Top row ``i``'s block up, its next uniform at flat position ``a``: its unused uniforms move to the
        front of the new block, followed by the next ``k`` of its generator (the block size, doubling up to
        what fits; ``full``: all that fits).  Returns the next uniform's new flat position."""
        K = self.K
        p = a - i * K
        r = K - p
        k = K - r if full else min(2 * self.size.item(i), K - r)
        if k <= 0:
            return a
        self.size[i] = k
        s = K - k - r
        row = self.buf[i]
        if r:
            row[s:s + r] = row[p:].copy()
        self.gens[i].random(out=row[K - k:])
        return i * K + s

    def _fill(self, i: int, full: bool = False) -> None:
        """:meth:`_fill_at` of row ``i`` at its position :attr:`at`."""
        self.at[i] = self._fill_at(i, self.at.item(i), full)

    def uniform(self, rows: np.ndarray | None = None) -> np.ndarray:
        """The next uniform of each row of ``rows`` (None: every row)."""
        if rows is None:
            if self.budget <= 0:
                self._refill()
            u = self._flat.take(self.at, mode="clip")
            self.at += 1
            self.budget -= 1
            return u
        a = self.at[rows]
        end = self._base[rows] + self.K
        if np.count_nonzero(a >= end):
            for i in rows[a >= end].tolist():
                if self.ptr(i) >= self.K:
                    self._fill(i)     # the block was used up: the generator is right after it
            a = self.at[rows]
        self.at[rows] = a + 1
        self.budget -= 1
        return self._flat.take(a)

    def advance(self, rows: np.ndarray, m: int) -> np.ndarray:
        """Take the next ``m`` uniforms of each row of ``rows``: their flat positions in :attr:`_flat` (the
        first of each row's ``m``; the others follow it)."""
        if self.budget < m:
            a = self.at[rows]
            low = a + m > self._base[rows] + self.K
            if np.count_nonzero(low):
                for i in rows[low].tolist():
                    while self.ptr(i) + m > self.K:
                        self._fill(i)
        a = self.at[rows]
        self.at[rows] = a + m
        self.budget -= m
        return a

    def uniforms(self, rows: np.ndarray, m: int) -> np.ndarray:
        """The next ``m`` uniforms of each row of ``rows``, as ``(len(rows), m)`` (row ``r``'s in order)."""
        return self._flat.take(self.advance(rows, m)[:, None] + np.arange(m))

    def _refill(self) -> None:
        """Top up every row with less than half a block left; the budget is then the fewest uniforms any row
        has left (rows drift apart, so topping up early keeps these passes rare)."""
        K = self.K
        left = self._base + K - self.at
        rows = (left < K // 2).nonzero()[0]
        buf, gens = self.buf, self.gens
        for i, r in zip(rows.tolist(), left.take(rows).tolist()):     # _fill(i, full=True), inlined
            row = buf[i]
            if r:
                row[:r] = row[K - r:]            # r < K / 2: the unused uniforms do not overlap their new place
            gens[i].random(out=row[r:])
        if len(rows):
            self.at[rows] = self._base.take(rows)
            self.size[rows] = K - left.take(rows)
        self.budget = int((self._base + K - self.at).min())

    def uniform_one(self, i: int) -> float:
        """The next uniform of row ``i`` (a Python float)."""
        a = self.at.item(i)
        if a >= (i + 1) * self.K:
            self._fill(i)
            a = self.at.item(i)
        self.at[i] = a + 1
        left = (i + 1) * self.K - a - 1
        if left < self.budget:
            self.budget = left
        return self._flat.item(a)

    def taken(self, i: int, a: int) -> None:
        """Row ``i``'s uniforms were read straight from :attr:`_flat` up to flat position ``a`` (exclusive; the
        caller topped it up with :meth:`_fill` when its block ran out): keep that as its position."""
        self.at[i] = a
        left = (i + 1) * self.K - a
        if left < self.budget:
            self.budget = left

    def unuse(self, rows: np.ndarray) -> None:
        """Give back the uniform just taken by each row of ``rows`` (it is the row's next one again)."""
        self.at[rows] -= 1

    def _sync(self, i: int) -> None:
        """Put row i's generator right after the uniforms taken from its block (and drop the block)."""
        bg = self.gens[i].bit_generator
        saved = bg.state
        bg.advance((1 << 128) - (self.K - self.ptr(i)))     # back past the unused uniforms
        st = bg.state                  # advance() drops the buffered 32-bit half; doubles never touch it
        st["has_uint32"], st["uinteger"] = saved["has_uint32"], saved["uinteger"]
        bg.state = st
        self.at[i] = (i + 1) * self.K
        self.size[i] = max(min(self.FIRST, self.K) // 2, 1)
        self.budget = 0

    def generator(self, i: int) -> np.random.Generator:
        if self.ptr(i) < self.K:
            self._sync(i)
        return self.gens[i]


@dataclass(frozen=True)
class EnsembleTables:
    """A :class:`~narrow_road.humans.ensemble.HumansEnsemble`'s per-member cumulative tables in one array:
    class ``q`` (a member, or a member's type) has ``steps[q]`` rows of ``U`` states from ``offset[q]``, one
    for every step up to the cap (a member's last step row repeated), each with the values at and after the
    state's last legal action set to 2: the move is the number of a row's values below the uniform."""

    cum: np.ndarray            # (rows, 4)
    offset: np.ndarray
    steps: np.ndarray
    U: int
    pos: np.ndarray            # velocity state (+ sentinel) -> universe position, -1 outside
    last: np.ndarray           # (U,) last legal action
    classes: dict              # (member, type or -1) -> q

    def draw_one(self, streams: "RowStreams", i: int, q: int, j: int, t: int) -> int:
        """The move of game ``i`` (class ``q``) at state ``j``, step ``t`` from its member's table with one
        uniform of its generator, as ``act_index`` draws it; -1 (nothing drawn) when there is no table."""
        p = self.pos.item(j)
        if q < 0 or p < 0:
            return -1
        row = (min(t, self.steps.item(q) - 1) * self.U + self.offset.item(q) + p) * 4
        u = streams.uniform_one(i)
        c = self.cum
        a = (c.item(row) < u) + (c.item(row + 1) < u) + (c.item(row + 2) < u) + (c.item(row + 3) < u)
        return min(a, self.last.item(p))

    def class_of(self, policy) -> int:
        """The class of a reset batch-1 ensemble's game (-1: no table, the game asks act_index)."""
        if len(policy.member) != 1:
            return -1
        i = int(policy.member[0])
        q = self.classes.get((i, -1))
        if q is None:
            typ = getattr(policy.members[i], "type", None)
            q = self.classes.get((i, int(typ[0]))) if typ is not None and len(typ) == 1 else None
        return -1 if q is None else q


def _ensemble_tables(policy, cfg: GridConfig, S: int) -> EnsembleTables | None:
    """:class:`EnsembleTables` of a humans ensemble with a batch-1 ``act_index`` over cumulative tables, else
    None (the human is played through each env's own copy)."""
    if not (callable(getattr(policy, "_cum_table", None)) and callable(getattr(policy, "act_index", None))
            and hasattr(policy, "members")):
        return None
    parts, classes, offs, steps = [], {}, [], []
    pos = last = None
    n = 0
    for i in range(len(policy.members)):
        try:
            tab = policy._cum_table(i, cfg)
        except Exception:  # noqa: BLE001 - a member that cannot play this board: its games ask act_index
            tab = None
        if tab is None:
            continue
        p, cum, lst = tab
        if pos is None:
            pos, last = np.asarray(p), np.asarray(lst)
        elif not (np.array_equal(pos, p) and np.array_equal(last, lst)):
            return None
        U = cum.shape[-2]
        blocks = [(k, cum[k]) for k in range(cum.shape[0])] if cum.ndim == 4 else [(-1, cum[None])]
        for k, b in blocks:                   # b: (T, U, 4)
            if not (np.diff(b, axis=-1) >= 0).all():
                return None                   # not cumulative sums: the clipped rows below would not count right
            # every step up to the cap (and the cap itself, a finished game's) has a row: the last one repeated
            b = np.concatenate([b, np.repeat(b[-1:], max(cfg.max_steps + 1 - b.shape[0], 0), axis=0)])
            b = np.where(np.arange(4) >= np.asarray(lst)[:, None], 2.0, b)   # min(count, last) as a count
            classes[(i, k)] = len(offs)
            offs.append(n)
            steps.append(b.shape[0])
            parts.append(b.reshape(-1, 4))
            n += b.shape[0] * U
    if not parts or len(pos) != S:
        return None
    return EnsembleTables(np.concatenate(parts), np.array(offs, np.int64), np.array(steps, np.int64), U,
                          np.append(pos, -1).astype(np.int64), last.astype(np.int64), classes)


def _fits(arr, v) -> bool:
    """Whether ``v`` goes into ``arr`` as gymnasium's ``_add_info`` would have made it (same dtype rule)."""
    if not isinstance(arr, np.ndarray) or isinstance(v, (dict, np.ndarray)):
        return False
    if type(v) in (int, float, bool) or isinstance(v, np.number):
        return arr.dtype == np.dtype(type(v))
    return arr.dtype == object


def _copy_info(d: dict) -> dict:
    """A batched info dict with its arrays copied (each step hands out its own)."""
    return {k: _copy_info(v) if isinstance(v, dict) else v.copy() for k, v in d.items()}


def _frozen(a: np.ndarray) -> np.ndarray:
    a.flags.writeable = False
    return a


PROBE_SEED = 2024


def quiet(fn, draws: int = 0) -> bool:
    """Whether ``fn(rng)`` takes exactly ``draws`` uniforms from ``rng`` (0: nothing)."""
    g, twin = np.random.default_rng(PROBE_SEED), np.random.default_rng(PROBE_SEED)
    fn(g)
    if draws:
        twin.random(draws)
    return g.bit_generator.state == twin.bit_generator.state


@dataclass(frozen=True)
class EnsembleDraws:
    """How a batch-1 :meth:`~narrow_road.humans.ensemble.HumansEnsemble.reset` draws, done for many games at
    once from their generators' uniforms: every playing member is reset in turn (a conditional model of
    several types draws its type with one uniform, any other member nothing), then the member is drawn with
    one uniform; the game's class in the :class:`EnsembleTables` follows."""

    typed: tuple               # (member, cumulative type weights, class of each type) per typed member, in order
    member_cw: np.ndarray      # the playing members' cumulative weights
    plain: np.ndarray          # member -> its class when it has no types (-1: typed)
    names: np.ndarray          # member -> its name (info["participant"]["type"])

    def draw(self, streams: RowStreams, rows: np.ndarray) -> tuple[np.ndarray, np.ndarray | None]:
        """(class, member) of each game of ``rows``, drawn as their resets draw them: each game's uniforms
        (one per typed member, then the member's) taken at once; member None: the ensemble has one member
        (its uniform is drawn all the same)."""
        cw = self.member_cw
        if len(cw) == 1 and len(self.typed) == 1 and self.typed[0][1][-1] == 1.0:
            # one typed member (the default study): its type's uniform, then the member's (drawn, unused);
            # u < 1 = the last cumulative weight, so the type is inside without a clip
            a = streams.advance(rows, 2)
            _, tw, cls = self.typed[0]
            return cls.take(np.searchsorted(tw, streams._flat.take(a), side="right")), None
        u = streams.uniforms(rows, len(self.typed) + 1)
        types = [(i, np.minimum(np.searchsorted(cw, u[:, c] * cw[-1], side="right"), len(cls) - 1), cls)
                 for c, (i, cw, cls) in enumerate(self.typed)]
        if len(cw) == 1:
            if types:
                return types[0][2].take(types[0][1]), None
            return np.full(len(rows), self.plain[0]), None
        member = np.minimum(np.searchsorted(cw, u[:, -1] * cw[-1], side="right"), len(cw) - 1)
        q = self.plain.take(member)
        for i, typ, cls in types:
            sel = member == i
            q[sel] = cls.take(typ[sel])
        return q, member


def _ensemble_draws(policy, tabs: EnsembleTables, cfg: GridConfig, reach: np.ndarray) -> EnsembleDraws | None:
    """:class:`EnsembleDraws` of a humans ensemble whose every playing member (and type) has a table covering
    every reachable state, and whose members draw at reset as :class:`EnsembleDraws` says; else None (each
    game is reset through its own copy)."""
    if type(policy) is not HumansEnsemble or not (tabs.pos.take(reach[reach < len(tabs.pos) - 1]) >= 0).all():
        return None
    policy.reset(cfg, HUMAN, 1, np.random.default_rng(0))
    M = len(policy.members)
    if len(policy.playing) != M:          # a member that cannot play the board: its reset raised (after drawing?)
        return None
    plain = np.full(M, -1, np.int64)
    typed = []
    for i in policy.playing:
        m = policy.members[i]
        k = int(getattr(m, "k", 1)) if isinstance(m, ConditionalHumans) else 1
        if not quiet(lambda g, m=m: m.reset(cfg, HUMAN, 1, g), 1 if k > 1 else 0):
            return None
        if k > 1:
            cls = [tabs.classes.get((i, t)) for t in range(k)]
            if None in cls:
                return None
            typed.append((i, np.cumsum(m.weights), np.array(cls, np.int64)))
        else:
            q = tabs.classes.get((i, -1), tabs.classes.get((i, 0)) if isinstance(m, ConditionalHumans) else None)
            if q is None:
                return None
            plain[i] = q
    policy.reset(cfg, HUMAN, 1, np.random.default_rng(0))
    w = np.zeros(M)
    w[policy.playing] = policy.weights[policy.playing]
    names = np.empty(M, dtype=object)
    names[:] = [str(getattr(m, "name", f"member{i}")) for i, m in enumerate(policy.members)]
    return EnsembleDraws(tuple(typed), np.cumsum(w / w.sum()), plain, names)


PARKED = 4                     # step-table outcome code: running, the agent parked (the human drives on)
TAIL = 12                      # play-outs of at most this many games run in Python scalars
FUSED_MAX = 1 << 21            # largest step table over the velocity state (n <= 7 columns); else pair-level


@dataclass(frozen=True)
class Moves:
    """The game's step as flat tables (see :func:`moves`), keyed ``k = (last * L + base) * 16 + aa * 4 + ha``:
    ``base`` the velocity state ``j`` (``fused``) or its cell pair ``j // (c+1)^2``, ``last`` whether the step
    is the cap's last.  ``S`` (the number of velocity states) is the *sentinel* state of a finished game: any
    step from it leads to the start with nothing scored, which is how a finished game restarts."""

    fused: bool
    S: int
    c1sq: int
    loff: int                  # 16 * the number of bases (with the sentinel)
    to: np.ndarray             # next velocity state (fused) or next cell pair
    prev: np.ndarray | None    # per pair: the previous-cells part of the velocity index after a move from it
    d_agent: np.ndarray
    d_human: np.ndarray
    code: np.ndarray           # int8 outcome: RUNNING, ARRIVED, COLLISION, TIMEOUT or PARKED
    illegal: np.ndarray
    j0: int                    # the start's velocity state


@lru_cache(maxsize=8)
def moves(cfg: GridConfig, fused_max: int = FUSED_MAX) -> Moves:
    """:class:`Moves` of ``cfg`` from the single env's :func:`~narrow_road.rl.grid_env.step_table` (itself
    tabulated from :func:`rules.advance`), with the agent parked exactly when it is on its destination (a
    running game's agent is there only once it has arrived)."""
    c = cfg.n_cells
    c1 = c + 1
    c1sq = c1 * c1
    P = c * c
    S = P * c1sq
    tb = step_table(cfg)
    cols = {k: np.asarray(getattr(tb, k)) for k in ("a_to", "h_to", "d_agent", "d_human", "outcome", "home",
                                                     "illegal")}
    L, p, aa, ha = (x.ravel() for x in np.meshgrid(np.arange(2), np.arange(P), np.arange(4), np.arange(4),
                                                    indexing="ij"))
    a, h = p // c, p % c
    k = tb.key(a, h, (a == cfg.goal[AGENT]).astype(np.int64), aa, ha, L)
    shape = (2, P, 16)
    pt = (cols["a_to"][k] * c + cols["h_to"][k]).reshape(shape)
    da, dh = cols["d_agent"][k].reshape(shape), cols["d_human"][k].reshape(shape)
    code = cols["outcome"][k].astype(np.int8)
    code[(code == rules.RUNNING) & cols["home"][k]] = PARKED
    code, ill = code.reshape(shape), cols["illegal"][k].astype(bool).reshape(shape)
    a0, h0 = cfg.start
    p0 = a0 * c + h0

    def sentinel(x, v):                                   # (2, P, 16) -> (2, P + 1, 16), last base = v
        return np.concatenate([x, np.full((2, 1, 16), v, x.dtype)], axis=1)
    pt, da, dh, code, ill = sentinel(pt, p0), sentinel(da, 0.0), sentinel(dh, 0.0), sentinel(code, 0), \
        sentinel(ill, False)
    prev = np.append((np.arange(P) // c + 1) * c1 + np.arange(P) % c + 1, 0)   # (a + 1, h + 1) as previous cells
    j0 = p0 * c1sq
    if 2 * (S + 1) * 16 <= fused_max:
        pj = np.minimum(np.arange(S + 1) // c1sq, P)      # the sentinel S -> pair P
        to = pt[:, pj, :] * c1sq + prev[pj][None, :, None]
        return Moves(True, S, c1sq, (S + 1) * 16, to.ravel(), None, da[:, pj, :].ravel(), dh[:, pj, :].ravel(),
                     code[:, pj, :].ravel(), ill[:, pj, :].ravel(), j0)
    return Moves(False, S, c1sq, (P + 1) * 16, pt.ravel(), prev, da.ravel(), dh.ravel(), code.ravel(), ill.ravel(),
                 j0)


@dataclass(frozen=True)
class MarkovTable:
    """A Markov player's moves over the velocity states and the sentinel ``S`` (:class:`Moves`), played for
    all games at once: ``action[j]`` (deterministic) or ``cum4[j]``, the cumulative probabilities of its
    first three actions with those at and after its last legal action set to 2 (never below a uniform) and a
    fourth column of 2, so that :func:`~narrow_road.policy.sample_legal`'s draw is the number of them below
    the game's uniform (:func:`count_below`); ``known[j]`` False: the state is outside the table (the
    policy itself is asked)."""

    deterministic: bool
    action: np.ndarray | None
    cum4: np.ndarray | None
    known: np.ndarray

    @classmethod
    def build(cls, deterministic: bool, action=None, cum=None, last=None, known=None) -> "MarkovTable":
        """From a table's columns over the ``S`` velocity states (``cum``: the four cumulative sums)."""
        known = np.append(np.asarray(known, bool), True)
        if deterministic:
            return cls(True, np.append(np.asarray(action, np.int64), 0), None, known)
        c4 = np.array([cum[0], cum[1], cum[2], np.full(len(cum[0]), 2.0)], float)     # c4 < u never counts
        c4[np.arange(4)[:, None] >= np.asarray(last, np.int64)[None, :]] = 2.0
        return cls(False, None, np.ascontiguousarray(np.append(c4.T, [[2.0] * 4], axis=0)), known)

    @classmethod
    def of(cls, tab: Tabulated) -> "MarkovTable":
        if tab.deterministic:
            return cls.build(True, tab.action, known=tab.known)
        return cls.build(False, cum=tab.cum, last=tab.last_legal, known=tab.known)

    def draw(self, streams: RowStreams, rows: np.ndarray | None, j: np.ndarray, pend: np.ndarray | None):
        """The moves at states ``j`` of the games ``rows`` (None: all); ``pend``: games (of all) that restart
        now - they draw nothing (their move is ignored)."""
        if self.deterministic:
            return self.action.take(j)
        u = streams.uniform(rows)
        a = count_below(self.cum4.take(j, axis=0), u)
        if pend is not None:
            streams.unuse(pend)
        return a

    def draw_one(self, streams: RowStreams, i: int, j: int) -> int:
        """:meth:`draw` of one game (row ``i``) in Python scalars."""
        if self.deterministic:
            return self.action.item(j)
        u = streams.uniform_one(i)
        c = self.cum4
        return (c.item(4 * j) < u) + (c.item(4 * j + 1) < u) + (c.item(4 * j + 2) < u)


def count_below(rows: np.ndarray, u: np.ndarray) -> np.ndarray:
    """How many of each row's 4 values are below that row's uniform (int64): one compare over the (n, 4)
    rows, each row's 4 bools read as one 32-bit word and its set bits counted (a sum over the short axis
    costs several times more)."""
    return np.bitwise_count(np.less(rows, u[:, None]).view(np.uint32)).reshape(-1).astype(np.int64)


def reward_column(reward: np.ndarray, scores: np.ndarray) -> int | None:
    """The column of ``scores`` (per key: the agent's and the human's score changes) that ``reward`` equals
    bit for bit - beta 1 or 0, where ``beta * d_agent + (1 - beta) * d_human`` is one of them exactly - so a
    step copies that column of its scores' gather instead of gathering the rewards too; None: neither."""
    for c in range(scores.shape[1]):
        col = scores[:, c]
        if np.array_equal(col, reward) and np.array_equal(np.signbit(col), np.signbit(reward)):
            return c
    return None


def check_num_envs(num_envs) -> int:
    if isinstance(num_envs, bool) or not isinstance(num_envs, (int, np.integer)) or num_envs < 1:
        raise GridEnvConfigError(f"num_envs must be a positive integer, got {num_envs!r}")
    return int(num_envs)


class GridVectorBase(gym.vector.VectorEnv):
    """What the grid game's native vector envs share (GridRoad-v0's :class:`GridRoadVectorEnv`, HumanSide-v0's
    :class:`narrow_road.rl.human_vector.HumanSideVectorEnv`): the board's :class:`Moves`, each velocity
    state's cells, one generator per env (:class:`RowStreams`, seeded as ``SyncVectorEnv`` seeds its envs),
    action checks and step-table keys.  A finished game sits in the sentinel state until the next step
    restarts it (gymnasium's ``NEXT_STEP`` autoreset)."""

    metadata = {"autoreset_mode": gym.vector.AutoresetMode.NEXT_STEP, "render_modes": []}

    def _board(self, num_envs: int, cfg: GridConfig, observation_space, action_space) -> None:
        N = self.num_envs = check_num_envs(num_envs)
        self.cfg = cfg
        self.single_observation_space, self.single_action_space = observation_space, action_space
        self.observation_space = batch_space(observation_space, N)
        self.action_space = batch_space(action_space, N)
        self.render_mode = None
        c = cfg.n_cells
        c1 = c + 1
        mv = self._mv = moves(cfg, FUSED_MAX)
        self._last_t = cfg.max_steps - 1
        # per velocity state (+ the sentinel S): cells and previous cells + 1
        jj = np.arange(mv.S + 1)
        hp, rest = jj % c1 - 1, jj // c1
        ap, pair = rest % c1 - 1, np.minimum(rest // c1, c * c)
        self._j_agent, self._j_human = np.minimum(pair // c, c - 1), pair % c
        self._j_agent_prev1, self._j_human_prev1 = ap + 1, hp + 1
        self._terminal = np.array([False, True, True, False, False])
        self._outcome_names = np.array(rules.OUTCOME_NAMES + ("running",), dtype=object)
        self._running_name = self._outcome_names[rules.RUNNING]
        self._all_running = np.full(N, self._running_name, dtype=object)
        # [array, the rows not "running"] (_outcome_array); None: each step copies
        self._out_pool: list | None = [] if N >= OUT_POOL_MIN else None
        self._out_free = None
        self._true = _frozen(np.ones(N, bool))
        self._rows = np.arange(N)
        self.streams = None
        self._block = BLOCK

    def _seed_streams(self, seed) -> None:
        """Each env's generator as ``reset(seed=...)`` of its single env sets it (``seed + i`` or a list);
        without a seed the generators go on (fresh ones at the first reset)."""
        N = self.num_envs
        if seed is None:
            seeds = [None] * N
        elif isinstance(seed, (int, np.integer)):
            seeds = [int(seed) + i for i in range(N)]
        else:
            seeds = list(seed)
        if len(seeds) != N:
            raise ValueError(f"seed list of length {len(seeds)} for num_envs={N}")
        if self.streams is None or any(s is not None for s in seeds):
            old = self.streams
            gens = [seeding.np_random(s)[0] if s is not None or old is None else old.generator(i)
                    for i, s in enumerate(seeds)]
            self.streams = RowStreams(gens, self._block)

    def _actions(self, actions, pend: np.ndarray | None) -> np.ndarray:
        """The actions as an int64 array, checked as the single env checks them (0..3, integers); games
        that restart now (``pend``) ignore theirs.  It may be the caller's own array: never written to."""
        N = self.num_envs
        a = actions
        if type(a) is not np.ndarray or a.dtype != np.int64 or a.shape != (N,):
            acts = np.asarray(actions)
            if acts.size != N:
                raise ValueError(f"expected {N} actions, got shape {acts.shape}")
            acts = acts.reshape(N)
            if acts.dtype.kind not in "iu":
                if acts.dtype.kind == "f" and np.all(acts == np.floor(acts)):
                    acts = acts.astype(np.int64)
                else:
                    raise ValueError(f"actions must be integers in 0..3 (advance, stay, down, up), got {actions!r}")
            a = acts.astype(np.int64)
        if np.count_nonzero(a >> 2):              # out of 0..3: an error unless the game restarts now
            bad = (a < 0) | (a >= N_ACTIONS)
            if pend is not None:
                bad[pend] = False
            if bad.any():
                env = int(np.flatnonzero(bad)[0])
                raise ValueError(f"action must be in 0..3 (advance, stay, down, up), got {a[env]!r} for env {env}")
            a = a.copy()
            a[pend] = 0
        return a

    def _alloc(self):
        N = self.num_envs
        self.j = np.full(N, self._mv.j0, np.int64)          # each game's velocity state (S: finished)
        self._seen = self.j                                 # ... as last observed (a finished game's last)
        self.t = np.zeros(N, np.int64)
        self.outcome = np.zeros(N, np.int8)
        self._sc = np.zeros((N, 2))                         # both scores (the lean step keeps them together)
        self.agent_score, self.human_score = self._sc[:, 0], self._sc[:, 1]
        self._pending = None                                # games that ended at the last step
        self._tbound = 0                                    # no running game's step is above this

    def _outcomes(self, oc: np.ndarray) -> np.ndarray:
        """info["outcome"]: the outcome names (an object array; all "running" but the games just ended)."""
        done = self._pending
        if done is None:
            return self._outcome_array(None, None)
        return self._outcome_array(done, oc.take(done))

    def _outcome_array(self, done: np.ndarray | None, codes: np.ndarray | None) -> np.ndarray:
        """info["outcome"]: all "running" but the games ``done``, whose names are those of ``codes``.  A fresh
        object array costs a reference count per env (an object copy is most of a cheap step's info), so an
        array handed out at an earlier step is written over when nothing holds it any more - CPython's
        reference count says so: it is the count of an array only the pool and this frame hold, measured when
        the array joined the pool - and a new one is made only while every array of the pool (up to three) is
        still held (a caller keeps the last step's info while it calls the next).  Below ``OUT_POOL_MIN``
        envs each step copies."""
        pool = self._out_pool
        if pool is None:                     # few envs: a copy costs less than looking for a free array
            out = self._all_running.copy()
            if done is not None and len(done):
                out[done] = self._outcome_names.take(codes, mode="clip")
            return out
        for slot in pool:
            out = slot[0]
            if sys.getrefcount(out) == self._out_free:
                if slot[1] is not None:
                    out[slot[1]] = self._running_name
                break
        else:
            out = self._all_running.copy()
            slot = [out, None]
            if len(pool) < 3:
                pool.append(slot)
                # the count of an array held by the pool and this frame only, measured as the loop above
                # measures it (whatever the interpreter counts for a local)
                self._out_free = sys.getrefcount(out)
        if done is not None and len(done):
            out[done] = self._outcome_names.take(codes, mode="clip")
            slot[1] = done
        else:
            slot[1] = None
        return out

    def _reset_rows(self, rows: np.ndarray) -> None:          # pragma: no cover - each env says
        raise NotImplementedError

    def _advance(self, a2: np.ndarray, pend: np.ndarray | None):
        """One move of every game with joint actions ``a2 = 4 * agent's + human's`` (``pend``: games that
        restart now, from the sentinel, resetting their players): (keys, next states, rewards, agent and human
        scores, outcome codes, steps) - new arrays, the env's state untouched but for the restarted players."""
        mv = self._mv
        j, t = self.j, self.t
        k = self._keys(j, a2, t)
        jn = self._to(k, j)
        rew = self._reward.take(k)
        agent_score = self.agent_score + mv.d_agent.take(k)
        human_score = self.human_score + mv.d_human.take(k)
        oc = mv.code.take(k)
        t = t + 1
        if pend is not None:                         # restarted from the sentinel: a new game
            agent_score[pend] = human_score[pend] = 0.0
            t[pend] = 0
            self._reset_rows(pend)
        return k, jn, rew, agent_score, human_score, oc, t

    def _finish(self, jn, agent_score, human_score, oc, t, done: np.ndarray) -> None:
        """Keep the step's results as the games' state; the games ``done`` wait in the sentinel state."""
        self.t, self.agent_score, self.human_score, self.outcome = t, agent_score, human_score, oc
        self._seen = jn
        if len(done):
            self.j = jn.copy()
            self.j[done] = self._mv.S
            self._pending = done
        else:
            self.j = jn
            self._pending = None

    def reset(self, *, seed=None, options=None):
        self._seed_streams(seed)
        self._alloc()
        self._reset_rows(self._rows)
        return self._obs(self.j), self._infos(np.zeros(self.num_envs, bool), self.outcome)

    def close_extras(self, **kwargs):
        self.proto.close()

    def _keys(self, j: np.ndarray, a2: np.ndarray, t: np.ndarray) -> np.ndarray:
        """Step-table keys of states ``j``, joint actions ``a2 = 4 * agent's + human's``, steps ``t``."""
        mv = self._mv
        k = j * 16 if mv.fused else (j // mv.c1sq) * 16
        k += a2
        if t.max(initial=0) >= self._last_t:
            k += (t >= self._last_t) * mv.loff
        return k

    def _to(self, k: np.ndarray, j: np.ndarray) -> np.ndarray:
        mv = self._mv
        if mv.fused:
            return mv.to.take(k)
        p = j // mv.c1sq
        return mv.to.take(k) * mv.c1sq + mv.prev.take(p)

    def _reachable(self) -> np.ndarray:
        """The velocity states of running games reachable from the start (any actions): where the players
        are asked to move."""
        mv = self._mv
        seen = np.zeros(mv.S + 1, bool)
        seen[mv.j0] = True
        front = np.array([mv.j0])
        a2 = np.arange(16)
        while len(front):
            j = np.repeat(front, 16)
            nxt = []
            for t in (0, self._last_t):
                k = self._keys(j, np.tile(a2, len(front)), np.full(len(j), t))
                code = mv.code.take(k)
                nxt.append(self._to(k, j)[(code == rules.RUNNING) | (code == PARKED)])
            nxt = np.unique(np.concatenate(nxt))
            front = nxt[~seen[nxt]]
            seen[front] = True
        return np.flatnonzero(seen)

    def _compact_states(self) -> tuple[np.ndarray, np.ndarray]:
        """The velocity states a game can be in - those running games reach, where their steps lead, the
        sentinel ``S`` last - in order, and each velocity state's place among them (-1: none): the lean
        steps' compact states."""
        mv = self._mv
        run = self._reachable()
        k = (np.arange(2)[:, None, None] * mv.loff + run[None, :, None] * 16 + np.arange(16)[None, None, :]).ravel()
        states = np.unique(np.concatenate([run, self._to(k, np.repeat(run, 16)[None, :].repeat(2, 0).ravel()),
                                           [mv.S]]))
        r_of_j = np.full(mv.S + 1, -1, np.int64)
        r_of_j[states] = np.arange(len(states))
        return states, r_of_j

    def _observation(self, side: int, j: np.ndarray | int, t) -> Observation:
        """The batch-1 Observation of state ``j`` at step ``t`` from ``side``'s view (a policy asked itself)."""
        j = int(j)
        a, h = self._j_agent.item(j), self._j_human.item(j)
        ap, hp = self._j_agent_prev1.item(j) - 1, self._j_human_prev1.item(j) - 1
        me, other, mp, op = (a, h, ap, hp) if side == AGENT else (h, a, hp, ap)
        return Observation(self.cfg, side, np.array([me]), np.array([other]), np.array([mp]), np.array([op]),
                           np.array([int(t)]), np.ones(1, bool))


class GridRoadVectorEnv(GridVectorBase):
    """``num_envs`` GridRoad-v0 games as arrays (module doc); ``kwargs`` are :class:`GridRoadEnv`'s."""

    KERNEL = True      # a stochastic table human's step compiled when numba is installed (rl/grid_kernel.py)

    def __init__(self, num_envs: int = 1, **kwargs):
        N = check_num_envs(num_envs)
        kwargs.pop("render_mode", None)
        self.proto = env = GridRoadEnv(**kwargs)         # validates the arguments; spaces, tables, the human
        self._board(N, env.cfg, env.observation_space, env.action_space)
        self.beta, self.obs_type = env.beta, env.obs_type
        self.humans_spec = env.humans_spec
        cfg = self.cfg
        c = cfg.n_cells
        mv = self._mv
        S = mv.S
        self._reward = self.beta * mv.d_agent + (1.0 - self.beta) * mv.d_human   # the single env's arithmetic
        self._obs_tab = np.stack([self._j_agent, self._j_human, self._j_agent_prev1, self._j_human_prev1],
                                 axis=1).astype(np.int64)
        masks = np.concatenate([cfg.legal[AGENT].astype(np.int8), np.array([[0, 1, 0, 0]], np.int8)])  # row c: parked
        self._mask_tab = masks[np.where(np.arange(S + 1) == S, c, self._j_agent)]
        # the human
        ht = env._htab
        self._mode = "uniform" if env._uniform else "table" if ht is not None else "each"
        self._check_known = False
        self._parked = None
        if self._mode == "table":
            self._htab = MarkovTable.build(ht.deterministic, ht.action, (ht.c0, ht.c1, ht.c2, ht.c3), ht.last,
                                           ht.known)
            self._check_known = not self._htab.known[self._reachable()].all()
            if self._htab.deterministic and not self._check_known:
                self._parked = self._parked_outcomes()
        elif self._mode == "uniform":
            hl = [cfg.legal_actions(HUMAN, x) for x in range(c)]
            nl = np.array([max(len(x), 1) for x in hl], np.int64)
            hla = np.array([(x + [STAY] * 4)[:4] for x in hl], np.int64)
            self._nlegal = np.append(nl[self._j_human[:S]], 1)
            self._hlegal = np.append(hla[self._j_human[:S]].ravel(), [0, 0, 0, 0])
        self._ens = _ensemble_tables(env.human_policy, cfg, S) if self._mode == "each" else None
        self._ens_draws = None
        if self._ens is not None:
            self._mode = "ensemble"
            self._cls = np.full(N, -1, np.int64)
            self._ens_draws = _ensemble_draws(env.human_policy, self._ens, cfg, self._reachable())
        humans = env.config.get("humans")      # as given (kwargs or config=): a Policy object is copied per env
        # per-env copies of the human for the per-env path (and the rare table fallback)
        own = isinstance(humans, Policy) or self._mode == "each"
        self._pols = [env.human_policy] + (shared_copies(env.human_policy, N - 1) if own else
                                           [env.human_policy] * (N - 1))
        self._act_index = [None] * N
        self._pols_ready = False
        # info["participant"]: each env's drawn human (as the single env's info), batched by gymnasium's rule
        self._participants: list[dict] = [{"type": self.humans_spec}] * N
        self._participant_info: dict | None = None
        humans_arr = np.empty(N, dtype=object)
        humans_arr[:] = [self.humans_spec] * N
        self._humans_arr = _frozen(humans_arr)
        # uniforms drawn ahead per env: many for a Markov human; few when resets draw from the generator too
        self._block = int(min(max(BLOCK, (1 << 21) // N), 8 * BLOCK))
        self._lean = self._lean_tables()
        self._wait_tab = (self._wait_rows() if self._lean is not None and self._mode in ("table", "ensemble")
                          and not self._lean["fold"] else None)
        self._whole_tab = self._whole_waits() if self._wait_tab is not None and self._mode == "table" else None
        self._kernel = self._kernel_tables()
        self._alloc()

    def _lean_tables(self):
        """The tables of :meth:`_step_lean` (None: every step goes through the general path).  It plays a
        table human (its states all tabled), the local uniform human and an ensemble whose draws are
        :class:`EnsembleDraws`, on the fused step table.  Its states are *compact*: only the velocity states
        a game can be in (those running games reach, where they end, the sentinel last), renumbered ``r``, so
        every table it gathers from is a few hundred kB and stays in cache (the velocity-state tables are
        tens of MB, and a gather from them is mostly cache misses).  A deterministic human's move is folded
        into the step tables (key ``(last * R + r) * 4 + agent's action``), so a step is the agent's action
        and one gather per column; otherwise the key is ``(last * R + r) * 16 + 4 * agent's + human's``."""
        mv, mode = self._mv, self._mode
        if not mv.fused or self._check_known or (mode == "ensemble" and self._ens_draws is None) \
                or mode not in ("table", "uniform", "ensemble"):
            return None
        states, r_of_j = self._compact_states()
        R = len(states)
        fold = mode == "table" and self._htab.deterministic
        if fold:                                    # per (last, r, agent's action): the human's move folded in
            L, r, aa = (x.ravel() for x in np.meshgrid(np.arange(2), np.arange(R), np.arange(4), indexing="ij"))
            k = L * mv.loff + states[r] * 16 + aa * 4 + np.maximum(self._htab.action.take(states[r]), 0)
        else:
            L, r, aa = (x.ravel() for x in np.meshgrid(np.arange(2), np.arange(R), np.arange(16), indexing="ij"))
            k = L * mv.loff + states[r] * 16 + aa
        to = r_of_j.take(mv.to.take(k))
        to[to < 0] = R - 1            # from where a game ends (never stepped from: it waits in the sentinel)
        # per key: the next state, the outcome code, the illegal flag and one row of both score changes and
        # the reward (one gather for the three)
        tabs = {"to": to, "code": mv.code.take(k), "illegal": mv.illegal.take(k), "reward": self._reward.take(k),
                "scores": np.stack([mv.d_agent.take(k), mv.d_human.take(k)], axis=1),
                "fold": fold, "stride": 4 if fold else 16, "shift": 2 if fold else 4, "loff": R * (4 if fold else 16),
                "j": states, "j_list": states.tolist(), "r_of_j": r_of_j, "r0": int(r_of_j[mv.j0]), "R": R,
                "obs": self._obs_tab.take(states, axis=0), "mask": self._mask_tab.take(states, axis=0)}
        if self._parked is not None:
            tabs["ppos"] = self._parked[0].take(states)
            if fold:
                self._fold_waits(tabs, mv, states, r_of_j)
        tabs["reward_col"] = reward_column(tabs["reward"], tabs["scores"])
        if mode == "table" and not fold:
            tabs["cumT"] = np.ascontiguousarray(self._htab.cum4[states, :3].T)     # (3, R)
            tabs["cum_rows"] = [tuple(r) for r in self._htab.cum4[states, :3].tolist()]     # for the waits
        elif mode == "uniform":
            tabs["nlegal"] = self._nlegal.take(states)
            tabs["hlegal"] = self._hlegal.reshape(-1, 4).take(states, axis=0).ravel()
        elif mode == "ensemble":
            e = self._ens
            pos = e.pos.take(states)
            tabs["pos"] = np.where(pos >= 0, pos, 0)        # the sentinel's row: any (its move is ignored)
            tabs["cum_all"] = np.ascontiguousarray(e.cum)  # (rows, 4): a game's row is one cache line
            self._qoff = np.zeros(self.num_envs, np.int64)  # each game's class's first row (per episode)
        return tabs

    def _kernel_tables(self):
        """:func:`narrow_road.rl.grid_kernel.table_step` and its wait tables - per (last step of the cap,
        compact state, human's move) the move's next state, score changes, reward and outcome code, from
        :meth:`_wait_rows` - for a stochastic table human or an ensemble (the default study) on the lean
        step with cell observations, when numba is installed; else None (the numpy step).  The kernel tops
        no block up: the step first refills every block with less than half left, which leaves each game
        more uniforms than a step and its wait can take (``max_steps + 1``) when half a block holds that
        many - else (tiny blocks) :meth:`step` takes the numpy step."""
        tb = self._lean
        if not (self.KERNEL and tb is not None and self._mode in ("table", "ensemble") and not tb["fold"]
                and self._wait_tab is not None and self.obs_type == "cells"):
            return None
        fn = grid_kernel.table_step()
        if fn is None:
            return None
        R = tb["R"]
        rows = [mv for part in self._wait_tab for _, moves in part for mv in moves]    # (2, R, 4) moves in order
        assert len(rows) == 2 * R * 4
        cols = list(zip(*rows))
        if self._mode == "ensemble":
            human = (True, tb["cum_all"], self._ens.U, tb["pos"], np.zeros((3, 1)))
        else:
            human = (False, np.zeros((1, 4)), 0, np.zeros(1, np.int64), tb["cumT"])
        return (fn, np.array(cols[0], np.int64), np.array(cols[1], float), np.array(cols[2], float),
                np.array(cols[3], float), np.array(cols[4], np.int8)) + human

    def _step_kernel(self, actions):
        """:meth:`_step_lean` for a stochastic table human or an ensemble as one compiled loop
        (:meth:`_kernel_tables`): the same results; the ensemble's reset draws, the outcome names, the copies
        and the info dict as there."""
        tb = self._lean
        N = self.num_envs
        pend = self._pending
        fn, w_to, w_da, w_dh, w_dr, w_code, ens, cum_all, U, pos, cumT = self._kernel
        a = actions                  # a table human's: checked in the kernel if already as _actions returns it
        if ens or type(a) is not np.ndarray or a.dtype != np.int64 or a.shape != (N,) or not a.flags.c_contiguous:
            a = np.ascontiguousarray(self._actions(actions, pend))  # ensemble: checked before its reset draws
        restart = self._restart
        if pend is not None:
            restart[pend] = True
            if ens:                  # their members and types drawn (as _step_lean, before their next move)
                self._reset_rows(pend)
        st = self.streams
        if st.budget < self.cfg.max_steps + 2:
            st._refill()
        qoff = self._qoff if ens else self._restart_qoff
        r, t, sc, rew = np.empty(N, np.int64), np.empty(N, np.int64), np.empty((N, 2)), np.empty(N)
        term, trunc, illegal = np.empty(N, bool), np.empty(N, bool), np.empty(N, bool)
        obs, mask, oc = np.empty((N, 4), np.int64), np.empty((N, 4), np.int8), np.empty(N, np.int8)
        rc = tb["reward_col"]
        res = fn(self._r, self.t, self._sc, a, restart, st.at, st._flat, st._base, st.K, cumT, ens, cum_all, U,
                 qoff, pos, tb["to"],
                 tb["scores"], -1 if rc is None else rc, tb["reward"], tb["code"], tb["illegal"], tb["loff"],
                 self._last_t, w_to, w_da, w_dh, w_dr, w_code, tb["obs"], tb["mask"], tb["R"],
                 r, t, sc, rew, term, trunc, illegal, obs, mask, oc, self._ended)
        if pend is not None:
            restart[pend] = False
        if res < 0:                  # an action outside 0..3: _actions says which, as the numpy step does
            self._actions(actions, pend)
            raise AssertionError("unreachable: the kernel and _actions disagree on an action")
        ne, st.budget = divmod(res, st.K + 1)
        agent_score, human_score = sc[:, 0], sc[:, 1]
        self._r, self.t, self._sc, self.outcome = r, t, sc, oc
        self.agent_score, self.human_score = agent_score, human_score
        if ne:
            nz = self._ended[:ne].copy()
            self._pending = nz
            out = self._outcome_array(nz, oc.take(nz))
        else:
            self._pending = None
            out = self._outcome_array(None, None)
        return obs, rew, term, trunc, self._info_dict(mask, illegal, out)

    def _fold_waits(self, tabs: dict, mv: Moves, states: np.ndarray, r_of_j: np.ndarray) -> None:
        """A deterministic human with whole-number rewards: the parked agent's wait folded into the step
        tables too.  A step whose agent parks (never one at the cap's last step) leads, with ``dt`` = 1 + the
        wait's length, to where the wait ends, scoring the step and the wait (whole numbers: any order gives
        the same sums) - the wait as from step 0 (:meth:`_parked_outcomes`), which is the wait from any step
        that ends it before the cap; a game whose wait reaches the cap is put right from the unfolded tables
        (:meth:`_unfold_waits`)."""
        pos, T, fj, ft, fda, fdh, frw, fcode = self._parked
        for name in ("to", "code", "scores", "reward"):
            tabs[name + "_u"] = tabs[name].copy()
        code = tabs["code"]
        w = np.flatnonzero(code == PARKED)                       # keys (all with last = 0) whose agent parks
        q = pos.take(states.take(tabs["to"].take(w))) * T        # their waits from step 0
        dt = np.ones(len(code), np.int64)
        dt[w] = 1 + ft.take(q)
        to = tabs["to"]
        to[w] = r_of_j.take(fj.take(q))
        code[w] = fcode.take(q)
        tabs["scores"][w] += np.stack([fda.take(q), fdh.take(q)], axis=1)
        tabs["reward"][w] += frw.take(q)
        tabs["dt"] = dt

    def _unfold_waits(self, rows: np.ndarray, k: np.ndarray, t0: np.ndarray, jn, t, sc, rew, oc) -> None:
        """The games ``rows`` (keys ``k``, steps ``t0`` before the step) whose folded wait reached the cap:
        their step and wait from the unfolded tables and the exact table of waits."""
        tb = self._lean
        pos, T, fj, ft, fda, fdh, frw, fcode = self._parked
        r1 = tb["to_u"].take(k)
        q = tb["ppos"].take(r1) * T + t0 + 1
        jn[rows] = tb["r_of_j"].take(fj.take(q))
        t[rows], oc[rows] = ft.take(q), fcode.take(q)
        s = self._sc[rows] + tb["scores_u"].take(k, axis=0)
        s[:, 0] += fda.take(q)
        s[:, 1] += fdh.take(q)
        sc[rows] = s
        rew[rows] = tb["reward_u"].take(k) + frw.take(q)

    def _alloc(self):
        super()._alloc()
        if getattr(self, "_lean", None) is not None:
            self._r = np.full(self.num_envs, self._lean["r0"], np.int64)    # each game's compact state
            self._inc = np.ones(self.num_envs, np.int64)                    # uniforms each game takes a step
            self._restart = np.zeros(self.num_envs, bool)                   # _step_kernel: games restarting
            self._ended = np.zeros(self.num_envs, np.int64)                 # ... and those that ended
            self._restart_qoff = np.zeros(1, np.int64)                      # (a table human: unused)

    def action_masks(self) -> np.ndarray:
        """(num_envs, 4) bool legal actions of every game now."""
        if self._lean is not None:
            return self._lean["mask"].take(self._r, axis=0).astype(bool)
        return self._mask_tab.take(self.j, axis=0).astype(bool)

    def reset(self, *, seed=None, options=None):
        out = super().reset(seed=seed, options=options)
        if self._lean is not None and not self._lean["fold"]:
            self.streams._refill()     # every game draws a uniform at every step: its first block drawn now
        return out

    def _step_lean(self, actions):
        """:meth:`step` for the humans :meth:`_lean_tables` plays: the same arithmetic as the general path
        (``_advance``, ``_finish``) in fewer, cheaper numpy calls: no reductions; gathers in ``mode="clip"``
        (every index is in range by construction, and numpy's default bounds check costs 2-3x the gather);
        the human's draw is one compare over its cumulative rows; both scores and the reward are one row."""
        tb = self._lean
        pend = self._pending
        a = self._actions(actions, pend)
        j, t = self._r, self.t                       # compact states (_lean_tables)
        k = j << tb["shift"]                          # j * stride
        if tb["fold"]:
            k += a
        else:
            k += a << 2
            mode = self._mode
            st = self.streams                        # RowStreams.uniform() of every row, inlined
            if st.budget <= 0:
                st._refill()
            at = st.at
            u = st._flat.take(at, mode="clip")
            if pend is None:
                at += 1
            else:                                    # the restarting games draw nothing (RowStreams.unuse)
                inc = self._inc
                inc[pend] = 0
                at += inc
                inc[pend] = 1
            st.budget -= 1
            if mode == "table":
                # the number of the state's first three cumulative values below u (the others are 2): one
                # gather of the (3, n) values from a (3, states) table and one contiguous compare with u
                # broadcast over the three rows (three per-column gathers and compares cost ~1.4x; a compare
                # over (n, 4) rows, broadcasting u along the short axis, several times more)
                b = np.less(tb["cumT"].take(j, axis=1, mode="clip"), u).view(np.uint8)
                h = b[0] + b[1]
                h += b[2]
                k += h
            elif mode == "uniform":
                h = u * tb["nlegal"].take(j, mode="clip")
                h = h.astype(np.int64)
                h += j * 4
                k += tb["hlegal"].take(h, mode="clip")
            else:
                e = self._ens
                r = t * e.U
                r += self._qoff
                r += tb["pos"].take(j, mode="clip")
                # the members' tables are megabytes (every class, step and state): one gather of each game's
                # row of four (one cache line) and three compares on its columns cost less than three gathers
                # from per-column tables (three cache misses a game)
                x = tb["cum_all"].take(r, axis=0, mode="clip")
                h = np.less(x[:, 0], u).view(np.uint8)
                h = h + np.less(x[:, 1], u).view(np.uint8)
                h += np.less(x[:, 2], u).view(np.uint8)
                k += h
        if self._tbound >= self._last_t:            # some game may be at the cap's last step
            last = t >= self._last_t
            if np.count_nonzero(last):
                k += last * tb["loff"]
            else:
                self._tbound = int(t.max())
        jn = tb["to"].take(k, mode="clip")
        sc = tb["scores"].take(k, axis=0, mode="clip")       # (n, 2): contiguous, so one add over both
        rc = tb["reward_col"]
        rew = sc[:, rc].copy() if rc is not None else tb["reward"].take(k, mode="clip")
        sc += self._sc
        oc = tb["code"].take(k, mode="clip")
        illegal = tb["illegal"].take(k, mode="clip")
        dt = tb.get("dt")
        if dt is None:
            tn = t + 1
        else:                                        # the parked agents' waits folded in (_fold_waits)
            tn = t + dt.take(k, mode="clip")
            cap = tn >= self.cfg.max_steps
            if np.count_nonzero(cap):
                rows = cap.nonzero()[0]
                rows = rows[tn.take(rows) - t.take(rows) > 1]
                if len(rows):
                    self._unfold_waits(rows, k.take(rows), t.take(rows), jn, tn, sc, rew, oc)
        t = tn
        self._tbound += 1
        if pend is not None:                         # restarted from the sentinel: a new game
            sc.view(np.complex128).reshape(-1)[pend] = 0.0     # both scores of a row as one item: a 1-d store
            t[pend] = 0
            if not self._pols_ready or self._mode == "ensemble":     # a table or uniform human: nothing to do
                self._reset_rows(pend)
        agent_score, human_score = sc[:, 0], sc[:, 1]
        nz = oc.nonzero()[0]
        ocz = None
        if len(nz):
            ocz = oc.take(nz, mode="clip")
            if dt is None:
                P = nz[ocz == PARKED]
                if len(P):
                    self._play_out_lean(P, jn, t, sc, rew, oc)
                    ocz = oc.take(nz, mode="clip")
        term = self._terminal.take(oc, mode="clip")
        trunc = oc == rules.TIMEOUT
        obs = tb["obs"].take(jn, axis=0, mode="clip") if self.obs_type == "cells" else tb["j"].take(jn, mode="clip")
        self.t, self._sc, self.outcome = t, sc, oc
        self.agent_score, self.human_score = agent_score, human_score
        if ocz is not None:
            jn[nz] = tb["R"] - 1
            self._pending = nz
            out = self._outcome_array(nz, ocz)
        else:
            self._pending = None
            out = self._outcome_array(None, None)
        self._r = jn
        return obs, rew, term, trunc, self._info_dict(tb["mask"].take(jn, axis=0, mode="clip"), illegal, out)

    def _play_out_lean(self, P: np.ndarray, jn, t, sc, rew, oc) -> None:
        """:meth:`_play_out` for :meth:`_step_lean` (compact states ``jn``, both scores in ``sc``): the
        deterministic human's table of waits, a few games in Python scalars, many on arrays."""
        tb = self._lean
        if self._parked is not None:
            _, T, fj, ft, fda, fdh, frw, fcode = self._parked
            q = tb["ppos"].take(jn.take(P)) * T + t.take(P)
            jn[P] = tb["r_of_j"].take(fj.take(q))
            t[P], oc[P] = ft.take(q), fcode.take(q)
            sc[P, 0] += fda.take(q)
            sc[P, 1] += fdh.take(q)
            rew[P] += frw.take(q)
            return
        if len(P) > TAIL:                   # the games' waits on arrays, over velocity states
            jv = tb["j"].take(jn, mode="clip")
            self._play_out(P, jv, t, sc[:, 0], sc[:, 1], rew, oc)
            jn[P] = tb["r_of_j"].take(jv.take(P))
            return
        if self._whole_tab is not None:
            return self._waits_whole(P, jn, t, sc, rew, oc)
        if self._wait_tab is not None:
            return self._waits_table(P, jn, t, sc, rew, oc)
        jl, r_of_j = tb["j_list"], tb["r_of_j"]
        for i in P.tolist():
            j, ti, a_s, h_s, rw, o = self._wait_one(i, jl[jn.item(i)], t.item(i), sc.item(i, 0), sc.item(i, 1),
                                                    rew.item(i))
            jn[i] = r_of_j.item(j)
            t[i] = ti
            sc[i, 0] = a_s
            sc[i, 1] = h_s
            rew[i] = rw
            oc[i] = o

    def _wait_rows(self) -> tuple[list, list]:
        """Per compact state (the lean step of a stochastic table human or an ensemble): the human's part - its
        three cumulative values (a tuple) or the state's place in the ensemble's tables - and per human's
        move the step with the agent staying - (next compact state, agent's and human's score changes,
        reward, outcome code) - before the cap's last step (the first list) and at it (the second):
        :meth:`_waits_table`'s data."""
        tb = self._lean
        R = tb["R"]
        k = (np.arange(2)[None, :, None] * tb["loff"] + np.arange(R)[:, None, None] * 16 + 4 * STAY
             + np.arange(4)[None, None, :]).reshape(R, 8)
        cols = [tb["to"].take(k).ravel().tolist(), tb["scores"][:, 0].take(k).ravel().tolist(),
                tb["scores"][:, 1].take(k).ravel().tolist(), tb["reward"].take(k).ravel().tolist(),
                tb["code"].take(k).ravel().tolist()]
        steps = list(zip(*cols))                       # (R * 8) tuples, state-major
        human = tb["cum_rows"] if self._mode == "table" else tb["pos"].tolist()
        return ([(c, tuple(steps[8 * r:8 * r + 4])) for r, c in enumerate(human)],
                [(c, tuple(steps[8 * r + 4:8 * r + 8])) for r, c in enumerate(human)])

    def _whole_waits(self):
        """:meth:`_waits_whole`'s data, when every score change and reward of the step tables is a whole number
        and every move that keeps the agent waiting changes them alike (``inc``): then a wait's sums are
        ``inc`` times its waiting moves plus its last move's, the same floats as adding move by move (whole
        numbers add exactly in any order).  Per compact state its cumulative values and, per human's move
        before the cap's last step, the next compact state if the wait goes on, else ``~e`` for the last
        move ``ends[e]`` (next state, agent's and human's score changes, reward, outcome code).  None
        otherwise (:meth:`_waits_table` adds move by move)."""
        tb = self._lean
        if not all(np.array_equal(x, np.round(x)) for x in (tb["scores"], tb["reward"])):
            return None
        before, _ = self._wait_tab
        incs = {mv[1:4] for _, moves in before for mv in moves if mv[4] == PARKED}
        if len(incs) > 1:
            return None
        ends, index, rows = [], {}, []
        for c, moves in before:
            nxt = []
            for mv in moves:
                if mv[4] == PARKED:
                    nxt.append(mv[0])
                else:
                    if mv not in index:
                        index[mv] = len(ends)
                        ends.append(mv)
                    nxt.append(~index[mv])
            rows.append((c, tuple(nxt)))
        return rows, ends, (incs.pop() if incs else (0.0, 0.0, 0.0))

    def _waits_whole(self, P: np.ndarray, jn, t, sc, rew, oc) -> None:
        """:meth:`_waits_table` for a stochastic table human with whole-number scores and rewards
        (:meth:`_whole_waits`): a move is one ``bisect_left`` and one lookup; the sums are added once at the
        wait's end; the games' values read and written through memoryviews (a numpy scalar store costs
        several times more).  The same draws and results."""
        rows, ends, (ia, ih, ir) = self._whole_tab
        _, at_cap = self._wait_tab
        st = self.streams
        K = st.K
        at, uniform = memoryview(st.at), memoryview(st._flat)
        mj, mt, mr, mo = memoryview(jn), memoryview(t), memoryview(rew), memoryview(oc)
        ms = memoryview(sc).cast("B").cast("d")
        last_t = self._last_t
        for i in P.tolist():
            r, p = mj[i], at[i]
            end = (i + 1) * K
            t0 = mt[i]
            p0 = p - t0                        # the move drawing the uniform at p is at step p - p0
            cap = p0 + last_t
            lim = cap if cap < end else end
            while True:
                if p >= lim:
                    if p >= end:               # the block ran out: topped up, the positions move
                        p, p0, cap, lim = _topped_up(st, i, p, p0, cap, end)
                        continue
                    c, moves = at_cap[r]       # the cap's last step: the game ends with it
                    r, da, dh, dr, o = moves[bisect_left(c, uniform[p])]
                    p += 1
                    break
                c, nxt = rows[r]
                x = nxt[bisect_left(c, uniform[p])]
                p += 1
                if x < 0:
                    r, da, dh, dr, o = ends[~x]
                    break
                r = x
            ti = p - p0
            w = ti - t0 - 1                    # the moves that kept the agent waiting
            at[i] = p                          # RowStreams.taken, inlined
            if end - p < st.budget:
                st.budget = end - p
            mj[i] = r
            mt[i] = ti
            ms[2 * i] += w * ia + da
            ms[2 * i + 1] += w * ih + dh
            mr[i] += w * ir + dr
            mo[i] = o

    def _waits_table(self, P: np.ndarray, jn, t, sc, rew, oc) -> None:
        """The parked agent's wait in the games ``P`` for a stochastic table human or an ensemble, in Python
        scalars (a few games a step): each move from the game's next uniform (its block in
        :attr:`RowStreams._flat`) and :meth:`_wait_rows` - the same draws and arithmetic as :meth:`_play_out`
        (the move is the number of the state's sorted cumulative values below the uniform: ``bisect_left``;
        an ensemble's from its game's class and step row, as :meth:`_wait_one` reads it).  A move's step is
        its uniform's place in the block (``p - p0``), so one bound per move covers both the block's end and
        the cap's last step."""
        before, at_cap = self._wait_tab
        st = self.streams
        at, K = st.at, st.K
        uniform = st._flat.item
        last_t = self._last_t
        ens = self._mode == "ensemble"
        if ens:
            cum = self._ens.cum.item
            U, qoff = self._ens.U, self._qoff
        for i in P.tolist():
            r, p = jn.item(i), at.item(i)
            a_s, h_s, rw = sc.item(i, 0), sc.item(i, 1), rew.item(i)
            end = (i + 1) * K
            p0 = p - t.item(i)                 # the move drawing the uniform at p is at step p - p0
            cap = p0 + last_t                  # ... and the cap's last step's from there on
            lim = cap if cap < end else end
            q = qoff.item(i) if ens else 0
            while True:
                if p >= lim:
                    if p >= end:               # the block ran out: topped up, the positions move
                        p, p0, cap, lim = _topped_up(st, i, p, p0, cap, end)
                        continue
                    c, moves = at_cap[r]       # the cap's last step: the game ends with it
                    u = uniform(p)
                    if ens:
                        x = 4 * ((p - p0) * U + q + c)
                        h = (cum(x) < u) + (cum(x + 1) < u) + (cum(x + 2) < u)
                    else:
                        h = bisect_left(c, u)
                    r, da, dh, dr, o = moves[h]
                    p += 1
                    a_s += da
                    h_s += dh
                    rw += dr
                    break
                c, moves = before[r]
                if ens:
                    u = uniform(p)
                    x = 4 * ((p - p0) * U + q + c)
                    r, da, dh, dr, o = moves[(cum(x) < u) + (cum(x + 1) < u) + (cum(x + 2) < u)]
                else:
                    r, da, dh, dr, o = moves[bisect_left(c, uniform(p))]
                p += 1
                a_s += da
                h_s += dh
                rw += dr
                if o != PARKED:
                    break
            at[i] = p                          # RowStreams.taken, inlined
            if end - p < st.budget:
                st.budget = end - p
            jn[i] = r
            t[i] = p - p0
            sc[i, 0] = a_s
            sc[i, 1] = h_s
            rew[i] = rw
            oc[i] = o

    # --- state ------------------------------------------------------------------------------
    def _reset_rows(self, rows: np.ndarray):
        if self._mode not in ("each", "ensemble"):     # a Markov or uniform human draws nothing at reset
            if not self._pols_ready:
                for p in {id(p): p for p in self._pols}.values():
                    p.reset(self.cfg, HUMAN, 1, np.random.default_rng(0))
                self._pols_ready = True
                for i in range(self.num_envs):     # a Markov human is the same participant in every game
                    self._participants[i] = drawn_participant(self._pols[i], self.humans_spec)
        elif self._ens_draws is not None:     # an ensemble's participants drawn for all those games at once
            q, member = self._ens_draws.draw(self.streams, rows)
            self._cls[rows] = q
            if self._lean is not None:
                self._qoff[rows] = self._ens.offset.take(q)
            sub = self._participant_info
            if member is None:           # one member: every game's participant is its name, for good
                if sub is None:
                    names = np.empty(self.num_envs, dtype=object)
                    names[:] = [self._ens_draws.names[0]] * self.num_envs
                    self._participant_info = {"type": _frozen(names), "_type": self._true}
            elif sub is None:
                self._participant_info = {"type": self._ens_draws.names.take(member), "_type": self._true.copy()}
            else:
                sub["type"][rows] = self._ens_draws.names.take(member)
        else:                        # the single env resets its human with its generator
            for i in rows.tolist():
                p = self._pols[i]
                p.reset(self.cfg, HUMAN, 1, self.streams.generator(i))
                self._act_index[i] = getattr(p, "act_index", None)
                self._participants[i] = drawn_participant(p, self.humans_spec)
                if self._ens is not None:
                    self._cls[i] = self._ens.class_of(p)
            self._update_participants(rows)

    def _update_participants(self, rows: np.ndarray) -> None:
        """Write the new participants of ``rows`` into the batched info in place (what gymnasium's
        ``_add_info`` over all envs gives, without a Python pass over every env at each reset); a key or a
        kind of value the batched info has no array for yet rebuilds it from scratch."""
        sub = self._participant_info
        if sub is None:
            return
        keys = [(k, sub[k], sub["_" + k]) for k in sub if not k.startswith("_")]
        off = False
        for i in rows.tolist():
            d = self._participants[i]
            for k, v in d.items():
                arr = sub.get(k)
                if arr is None or not _fits(arr, v):
                    self._participant_info = None        # rebuilt by the next _infos
                    return
            for k, arr, mask in keys:
                if k not in d and mask[i]:                 # a key this participant has not: masked off
                    arr[i] = None if arr.dtype == object else 0
                    mask[i] = False
                    off = True
            for k, v in d.items():
                sub[k][i] = v
                sub["_" + k][i] = True
        if not off:
            return
        for k in [k for k in sub if not k.startswith("_") and not sub["_" + k].any()]:
            del sub[k], sub["_" + k]              # no env has this key any more: as a fresh batch

    def _participants_info(self) -> dict:
        if self._participant_info is None:   # rebuilt only when a participant changed (a game restarted)
            sub: dict = {}
            for i, d in enumerate(self._participants):
                sub = self._add_info(sub, d, i)
            if self._mode not in ("each", "ensemble"):   # the same participants for good: shared, read-only
                sub = {k: _frozen(v) for k, v in sub.items()}
            self._participant_info = sub
        if self._mode not in ("each", "ensemble") or self._participant_info.get("_type") is self._true:
            return dict(self._participant_info)      # shared, read-only (a one-member ensemble's names too)
        return _copy_info(self._participant_info)

    def _infos(self, illegal, oc):
        """The batched info of the general step (:meth:`_info_dict`)."""
        return self._info_dict(self._mask_tab.take(self.j, axis=0), illegal, self._outcomes(oc))

    def _info_dict(self, mask, illegal, outcome) -> dict:
        """The batched info from the step's action masks, illegal flags and outcome names, with copies of the
        scores and steps (the ``_key`` masks and ``humans`` are shared read-only arrays: all True / the SPEC in
        every env); every step form returns this one."""
        t = self._true
        return {"action_mask": mask, "_action_mask": t, "illegal": illegal, "_illegal": t, "outcome": outcome,
                "_outcome": t, "agent_score": self.agent_score.copy(), "_agent_score": t,
                "human_score": self.human_score.copy(), "_human_score": t, "t": self.t.copy(), "_t": t,
                "humans": self._humans_arr, "_humans": t, "participant": self._participants_info(),
                "_participant": t}

    # --- the human ---------------------------------------------------------------------------
    def _human(self, rows: np.ndarray | None, j: np.ndarray, t: np.ndarray, pend: np.ndarray | None) -> np.ndarray:
        """The human's move in the games ``rows`` (None: all) at states ``j``, steps ``t``; ``pend``: rows (of
        all) that restart now - they draw nothing (their move is ignored)."""
        mode = self._mode
        if mode == "table":
            ha = self._htab.draw(self.streams, rows, j, pend)
            if self._check_known:
                miss = ~self._htab.known.take(j)
                if miss.any():
                    rows_ = self._rows if rows is None else rows
                    for r in np.flatnonzero(miss).tolist():
                        i = int(rows_[r])
                        if not self._htab.deterministic:
                            self.streams.unuse(np.array([i]))
                        ha[r] = self._policy_act(i, int(j[r]), int(t[r]))
            return ha
        if mode == "uniform":
            u = self.streams.uniform(rows)
            if pend is not None:
                self.streams.unuse(pend)
            k = (u * self._nlegal.take(j)).astype(np.int64)
            k += j * 4
            return self._hlegal.take(k)
        rows_ = self._rows if rows is None else rows
        if mode == "ensemble":
            return self._ensemble_human(rows, rows_, j, t, pend)
        out = np.zeros(len(rows_), np.int64)
        skip = set() if pend is None else set(pend.tolist())
        jl, tl = j.tolist(), t.tolist()
        for r, i in enumerate(rows_.tolist()):
            if i in skip:
                continue
            f = self._act_index[i]
            out[r] = f(jl[r], tl[r], self.streams.generator(i)) if f is not None else self._policy_act(i, jl[r], tl[r])
        return out

    def _ensemble_human(self, rows, rows_, j, t, pend) -> np.ndarray:
        """An ensemble's move in every game at once: each game's drawn member (and type) read from the
        members' cumulative tables with one uniform from its generator, as its ``act_index`` does; a game
        whose member or state has no table asks ``act_index`` itself."""
        e = self._ens
        q = self._cls if rows is None else self._cls[rows]
        p = e.pos.take(j)
        ok = (q >= 0) & (p >= 0)
        if pend is not None:
            ok[pend] = False
        u = self.streams.uniform(rows)
        qs = np.maximum(q, 0)
        ps = np.maximum(p, 0)
        row = np.minimum(t, e.steps.take(qs) - 1)
        row *= e.U
        row += e.offset.take(qs)
        row += ps
        ha = np.less(e.cum.take(row, axis=0), u[:, None]).sum(axis=1)
        np.minimum(ha, e.last.take(ps), out=ha)
        if not ok.all():
            bad = np.flatnonzero(~ok)
            self.streams.unuse(rows_[bad])
            skip = set() if pend is None else set(pend.tolist())
            for r in bad.tolist():
                i = int(rows_[r])
                if i not in skip:
                    ha[r] = self._act_index[i](int(j[r]), int(t[r]), self.streams.generator(i))
        return ha

    def _policy_act(self, i: int, j: int, t: int) -> int:
        """The single env's last resort: the human policy's batched ``act`` on a batch of one."""
        return int(self._pols[i].act(self._observation(HUMAN, j, t), self.streams.generator(i))[0])

    # --- stepping ------------------------------------------------------------------------------
    def _parked_outcomes(self):
        """For a deterministic table human and whole-number rewards: the parked agent's wait played out
        once for every reachable (parked state, step) - the final state and step, the outcome and the scores
        and reward the wait adds (whole numbers: the same sums in any order) - so a step reads it with one
        gather per column instead of playing the wait.  None when rewards are not whole numbers."""
        mv = self._mv
        if not (np.array_equal(self._reward, np.round(self._reward))
                and np.array_equal(mv.d_agent, np.round(mv.d_agent))
                and np.array_equal(mv.d_human, np.round(mv.d_human))):
            return None
        T = self.cfg.max_steps
        js = self._reachable()
        js = js[(js < mv.S) & (self._j_agent.take(js) == self.cfg.goal[AGENT])]
        pos = np.full(mv.S + 1, -1, np.int64)
        pos[js] = np.arange(len(js))
        j, t = np.repeat(js, T), np.tile(np.arange(T), len(js))
        da, dh, rw = np.zeros(len(j)), np.zeros(len(j)), np.zeros(len(j))
        code = np.full(len(j), PARKED, np.int8)
        run = np.arange(len(j))
        for _ in range(T):
            if not len(run):
                break
            jr = j[run]
            k = self._keys(jr, self._htab.action.take(jr) + 4 * STAY, t[run])
            j[run] = self._to(k, jr)
            t[run] += 1
            da[run] += mv.d_agent.take(k)
            dh[run] += mv.d_human.take(k)
            rw[run] += self._reward.take(k)
            code[run] = mv.code.take(k)
            run = run[code[run] == PARKED]
        return pos, T, j, t, da, dh, rw, code

    def _play_out(self, P: np.ndarray, j, t, agent_score, human_score, rew, oc) -> None:
        """The parked agent's wait (rows ``P``): the human drives on within this step, all those games at once
        on compact arrays (a game leaves them when it ends), written back once; the last few games (most
        waits are short, a few long) one at a time in plain Python, which is cheaper than numpy on so few."""
        mv = self._mv
        if self._parked is not None:
            pos, T, fj, ft, fda, fdh, frw, fcode = self._parked
            q = pos.take(j[P]) * T + t[P]
            j[P], t[P], oc[P] = fj.take(q), ft.take(q), fcode.take(q)
            agent_score[P] += fda.take(q)
            human_score[P] += fdh.take(q)
            rew[P] += frw.take(q)
            return
        jp, tp, ags, hs, rw = j[P], t[P], agent_score[P], human_score[P], rew[P]
        rows = P
        stay = 4 * STAY
        while len(rows) > TAIL:
            ha = self._human(rows, jp, tp, None)
            ha += stay
            k = self._keys(jp, ha, tp)
            jp = self._to(k, jp)
            tp += 1
            ags += mv.d_agent.take(k)      # 0 but for a collision (the human comes up into the parked agent)
            hs += mv.d_human.take(k)
            rw += self._reward.take(k)
            o = mv.code.take(k)
            go = o == PARKED
            if go.all():
                continue
            end = ~go
            er = rows[end]
            j[er], t[er], oc[er] = jp[end], tp[end], o[end]
            agent_score[er], human_score[er], rew[er] = ags[end], hs[end], rw[end]
            rows, jp, tp, ags, hs, rw = rows[go], jp[go], tp[go], ags[go], hs[go], rw[go]
        one = self._play_out_one if self._lean is None else self._wait_one
        for r, i in enumerate(rows.tolist()):
            j[i], t[i], agent_score[i], human_score[i], rew[i], oc[i] = one(
                i, jp.item(r), tp.item(r), ags.item(r), hs.item(r), rw.item(r))

    def _wait_chain(self) -> dict:
        """The parked agent's wait as Python data, for :meth:`_wait_one`: each reachable parked state ``j`` ->
        per (last step of the cap, human's move) the step's (next state, agent's and human's score changes,
        reward, outcome code); with a table human also the state's cumulative row."""
        mv = self._mv
        js = self._reachable()
        js = js[(js < mv.S) & (self._j_agent.take(js) == self.cfg.goal[AGENT])]
        k = (np.arange(2)[None, :, None] * mv.loff + js[:, None, None] * 16 + 4 * STAY
             + np.arange(4)[None, None, :]).reshape(len(js), 8)
        cols = [mv.to.take(k).tolist(), mv.d_agent.take(k).tolist(), mv.d_human.take(k).tolist(),
                self._reward.take(k).tolist(), mv.code.take(k).tolist()]
        chain = {}
        for r, jj in enumerate(js.tolist()):
            chain[jj] = [tuple(c[r][x] for c in cols) for x in range(8)]
        self._chain_cum = ({jj: tuple(self._htab.cum4[jj, :3].tolist()) for jj in js.tolist()}
                           if self._mode == "table" and not self._htab.deterministic else None)
        return chain

    def _wait_one(self, i: int, j: int, t: int, ags: float, hs: float, rw: float):
        """:meth:`_play_out_one` for the humans :meth:`_step_lean` plays: the wait read from
        :meth:`_wait_chain`'s Python data, the game's uniforms straight from its block (the same numbers and
        arithmetic)."""
        chain = self.__dict__.get("_chain")
        if chain is None:
            chain = self._chain = self._wait_chain()
        mode = self._mode
        st = self.streams
        flat = st._flat
        end = (i + 1) * st.K
        p = st.at.item(i)                 # the game's next uniform in flat
        last_t = self._last_t
        det = mode == "table" and self._htab.deterministic
        if mode == "table":
            cum, act = self._chain_cum, self._htab.action
        elif mode == "ensemble":
            e = self._ens
            cum, U, pos = e.cum, e.U, e.pos
            qoff = self._qoff.item(i)
        else:
            nlegal, hlegal = self._nlegal, self._hlegal
        while True:
            if det:
                ha = act.item(j)
            else:
                if p >= end:
                    p = st._fill_at(i, p)
                u = flat.item(p)
                p += 1
                if mode == "table":
                    c0, c1, c2 = cum[j]
                    ha = (c0 < u) + (c1 < u) + (c2 < u)
                elif mode == "ensemble":
                    r = 4 * (t * U + qoff + pos.item(j))
                    ha = (cum.item(r) < u) + (cum.item(r + 1) < u) + (cum.item(r + 2) < u)
                else:
                    ha = hlegal.item(4 * j + int(u * nlegal.item(j)))
            j, da, dh, dr, o = chain[j][ha + 4 if t >= last_t else ha]
            t += 1
            ags += da
            hs += dh
            rw += dr
            if o != PARKED:
                if not det:
                    st.taken(i, p)
                return j, t, ags, hs, rw, o

    def _play_out_one(self, i: int, j: int, t: int, ags: float, hs: float, rw: float):
        """:meth:`_play_out` of one game (row ``i``) in Python scalars: the same arithmetic, the same draws."""
        mv = self._mv
        to, da, dh, rew, code = mv.to, mv.d_agent, mv.d_human, self._reward, mv.code
        mode = self._mode
        while True:
            if mode == "table" and not self._check_known:
                ha = self._htab.draw_one(self.streams, i, j)
            else:
                ha = self._ens.draw_one(self.streams, i, self._cls.item(i), j, t) if mode == "ensemble" else -1
                if ha < 0:
                    ha = self._human(np.array([i]), np.array([j]), np.array([t]), None).item(0)
            p = j if mv.fused else j // mv.c1sq
            k = p * 16 + 4 * STAY + ha + (mv.loff if t >= self._last_t else 0)
            j = to.item(k) if mv.fused else to.item(k) * mv.c1sq + mv.prev.item(p)
            t += 1
            ags += da.item(k)
            hs += dh.item(k)
            rw += rew.item(k)
            o = code.item(k)
            if o != PARKED:
                return j, t, ags, hs, rw, o

    def _obs(self, j):
        if self.obs_type == "cells":
            return self._obs_tab.take(j, axis=0)
        return j.copy()

    def step(self, actions):
        if self._kernel is not None and self.streams.K >= 2 * (self.cfg.max_steps + 2):   # (_kernel_tables)
            return self._step_kernel(actions)
        if self._lean is not None:
            return self._step_lean(actions)
        pend = self._pending
        a2 = self._actions(actions, pend) * 4
        a2 += self._human(None, self.j, self.t, pend)
        k, jn, rew, agent_score, human_score, oc, t = self._advance(a2, pend)
        illegal = self._mv.illegal.take(k)
        if oc.max() == PARKED:
            self._play_out(np.flatnonzero(oc == PARKED), jn, t, agent_score, human_score, rew, oc)
        obs = self._obs(jn)
        term = self._terminal.take(oc)
        trunc = oc == rules.TIMEOUT
        self._finish(jn, agent_score, human_score, oc, t, np.flatnonzero(oc))
        return obs, rew, term, trunc, self._infos(illegal, oc)

__all__ = ["GridRoadVectorEnv", "GridVectorBase", "MarkovTable", "RowStreams", "BLOCK", "Moves", "moves",
           "check_num_envs"]
