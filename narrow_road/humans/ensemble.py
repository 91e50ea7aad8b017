"""Ensembles of human models: every game draws one member model (by weight) and plays it all game.

:class:`HumansEnsemble` is a :class:`~narrow_road.policy.Policy` for the human side.  At ``reset`` each
game of the batch draws its member with one ``rng.random()`` per game, then every member is reset on the
whole batch (so members that keep per-game history see every step of every game) and ``action_probs`` is
the drawn member's exact distribution.  A member that cannot play the board (a behaviour-cloned player,
whose features one-hot the study board's columns, on another road) sits out: the others share its weight.  The predicted outcome frequencies of an ensemble are the
weighted means of its members' (a participant population made of the members' people).

Saved as JSON (``format: narrow-road/humans-ensemble``): the weights and each member's own JSON object
(a conditional model of :mod:`narrow_road.humans.conditional`, a behaviour-cloned player of
:mod:`narrow_road.humans.bc`, a soft response of :mod:`narrow_road.humans.soft_response`), and a ``meta`` object; nothing in a file can run code.
"""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from narrow_road import model_format_module
from narrow_road.data import safejson
from narrow_road.files import write_atomic
from narrow_road.grid.rules import HUMAN, GridConfig
from narrow_road.grid.states import decode_index, n_states, state_index
from narrow_road.humans.conditional import (FEATURES_FIELD, FORMAT as COND_FORMAT, LAPSE_FIELD, LAPSE_VARIANT,
                                            ConditionalHumans)
from narrow_road.humans.outcomes import universe
from narrow_road.policy import Observation, Policy, is_batch_independent, sample_legal

FORMAT = "narrow-road/humans-ensemble"
# the other formats a member may have, read by their modules (imported on first use: narrow_road.MODEL_FORMATS)
BC_FORMAT, SOFT_FORMAT, ADAPTIVE_FORMAT = ("narrow-road/bc-player", "narrow-road/soft-response-humans",
                                           "narrow-road/adaptive-humans")


def legal_cumsum(P: np.ndarray, legal: np.ndarray) -> np.ndarray:
    """``cumsum(q / q.sum(-1))`` with ``q = where(legal, P, 0)`` over the last axis (of length 4) - the
    arithmetic :func:`narrow_road.policy.sample_legal` does per drawn row, here for every row of a (..., 4)
    table at once, to the bit: numpy sums a row of four left to right, ``((q0 + q1) + q2) + q3``, and the
    cumulative sum is the running sum in place (tests/test_engine_chain.py checks it against numpy's
    ``sum`` / ``cumsum``).  One table-sized array instead of three (7 MB each for the 13-node ``study``)."""
    q = np.where(legal, P, 0.0)
    tot = q[..., 0] + q[..., 1]
    tot += q[..., 2]
    tot += q[..., 3]
    q /= tot[..., None]
    q[..., 1] += q[..., 0]
    q[..., 2] += q[..., 1]
    q[..., 3] += q[..., 2]
    return q


class EnsembleError(ValueError):
    """An ensemble that cannot be built or loaded; the message says what and where."""


def _universe_obs(cfg: GridConfig) -> Observation:
    ua, uh, uap, uhp, _, _ = universe(GridConfig(n=cfg.n, bays=cfg.bays))
    U = len(ua)
    return Observation(cfg, HUMAN, uh, ua, uhp, uap, np.zeros(U, np.int64), np.ones(U, bool))


class _OneDraw:
    """A game's one uniform drawn ahead, handed to act_index as its generator (one ``random()`` call)."""

    def __init__(self, u: float):
        self.u = u

    def random(self) -> float:
        u, self.u = self.u, None
        if u is None:
            raise RuntimeError("a move drawn ahead drew twice")
        return u


class PosedGames:
    """Batch-of-one games of one ensemble given only by their classes (:meth:`HumansEnsemble.classes_of`),
    as the sequence :meth:`HumansEnsemble.act_indices` reads: item ``k`` is one scratch copy of the ensemble
    (sharing its tables, :func:`~narrow_road.policy.shared_copies`) posed as game k - its member and that
    member's participant type, all that :meth:`HumansEnsemble.act_index` reads of a game whose members are
    conditional models without history (:meth:`HumansEnsemble.reset_draws`).  Each item is posed when it is
    taken, so use it before taking the next."""

    __slots__ = ("scratch", "member", "types")

    def __init__(self, scratch: "HumansEnsemble", member: np.ndarray, types: np.ndarray):
        self.scratch, self.member, self.types = scratch, member, types

    def __len__(self) -> int:
        return len(self.member)

    def __getitem__(self, k) -> "HumansEnsemble":
        s = self.scratch
        mi = int(self.member[k])
        s.member = np.array([mi], np.int64)
        s.members[mi].type = np.array([int(self.types[k])], np.int64)
        return s


class HumansEnsemble(Policy):
    """Per-game mixture of human models (see module doc)."""

    batch_independent = False
    reads_velocity_index = True

    def __init__(self, members: list[Policy], weights=None, *, name: str = "ensemble", meta: dict | None = None):
        if not members:
            raise EnsembleError("an ensemble needs at least one member")
        w = np.full(len(members), 1.0 / len(members)) if weights is None else np.asarray(weights, float)
        if w.shape != (len(members),) or (w < 0).any() or not np.isfinite(w).all() or w.sum() <= 0:
            raise EnsembleError(f"ensemble weights must be {len(members)} non-negative numbers, got {np.asarray(weights).tolist()}")
        self.members, self.weights = list(members), w / w.sum()
        self.name, self.meta = name, dict(meta or {})
        self.member = np.zeros(0, np.int64)

    def reset(self, cfg: GridConfig, side: int, batch: int, rng: np.random.Generator) -> None:
        if side != HUMAN:
            raise EnsembleError(f"{self.name} plays the human side only")
        super().reset(cfg, side, batch, rng)
        self.playing, errors = [], []
        for i, m in enumerate(self.members):
            try:
                m.reset(cfg, side, batch, rng)
                self.playing.append(i)
            except ValueError as e:   # a member that cannot play this board (e.g. BC on another length)
                errors.append(f"{getattr(m, 'name', i)}: {e}")
        if not self.playing:
            raise EnsembleError(f"{self.name}: no member can play n={cfg.n} bays={cfg.bays} ({'; '.join(errors)})")
        self.unplayable = errors
        w = np.zeros(len(self.members))
        w[self.playing] = self.weights[self.playing]
        cw = np.cumsum(w / w.sum())
        self.member = np.minimum(np.searchsorted(cw, rng.random(batch) * cw[-1], side="right"),
                                 len(self.members) - 1)

    def compact(self, keep) -> None:
        self.member = self.member[keep]
        for i in getattr(self, "playing", range(len(self.members))):
            m = self.members[i]
            if not is_batch_independent(m):
                m.compact(keep)

    def participant_types(self) -> list[str]:
        return [getattr(self.members[i], "name", f"member{i}") for i in self.member]

    def action_probs(self, obs: Observation) -> np.ndarray:
        B = len(obs.me)
        playing = getattr(self, "playing", None) or list(range(len(self.members)))
        probs = {i: self._member_probs(i, obs) for i in playing}
        if len(self.member) != B:   # no drawn participants for this batch: the population average
            w = self.weights[playing] / self.weights[playing].sum()
            return sum(wi * probs[i] for wi, i in zip(w, playing))
        out = np.empty((B, 4))
        for i, p in probs.items():
            rows = self.member == i
            out[rows] = p[rows]
        return out

    def _member_probs(self, i: int, obs: Observation) -> np.ndarray:
        """Member i's probabilities; a member whose probabilities depend on the velocity state alone
        (``velocity_markov``) is read from a table over the reachable states, built once per board."""
        m = self.members[i]
        if not getattr(m, "velocity_markov", False):
            return m.action_probs(obs)
        cfg = obs.cfg
        cache = self.__dict__.setdefault("_tab_cache", {})
        key = (i, cfg.n, cfg.bays)
        if key not in cache:
            ua, uh, uap, uhp, idx, _ = universe(GridConfig(n=cfg.n, bays=cfg.bays))
            U = len(ua)
            o = Observation(cfg, HUMAN, uh, ua, uhp, uap, np.zeros(U, np.int64), np.ones(U, bool))
            pos = np.full(n_states(cfg, True), -1, np.int64)
            pos[idx] = np.arange(U)
            cache[key] = (pos, np.asarray(m.action_probs(o), float))
        pos, P = cache[key]
        vi = obs.velocity_index
        if vi is None:
            vi = state_index(cfg, obs.agent, obs.human, obs.agent_prev, obs.human_prev, velocity=True)
        p = pos[vi]
        if (p >= 0).all():
            return P[p]
        return m.action_probs(obs)

    def act(self, obs: Observation, rng: np.random.Generator) -> np.ndarray:
        return sample_legal(obs.legal, self.action_probs(obs), rng)

    # ---- one game at a time (GridRoad-v0's batch-1 path) ---------------------------------------
    def act_index(self, j: int, t: int, rng: np.random.Generator) -> int:
        """One move of a batch-of-one game from its velocity state index ``j`` and step ``t``: the same
        move as :meth:`act` on that observation (the same probabilities, the same single draw), read from
        per-member cumulative tables built once per board (the Markov members: a behaviour-cloned player,
        a conditional model without history); anything else goes through :meth:`act`."""
        cfg = self.cfg
        i = int(self.member[0]) if len(self.member) == 1 else -1
        tab = self._cum_table(i, cfg) if i >= 0 else None
        if tab is None:
            a, h, ap, hp = (np.array([int(x)]) for x in decode_index(cfg, j, velocity=True))
            return int(self.act(Observation(cfg, HUMAN, h, a, hp, ap, np.array([t]), np.ones(1, bool)), rng)[0])
        pos, cum, last = tab
        four = cum.ndim == 4               # a conditional model: (types, steps, states, 4)
        typ = int(self.members[i].type[0]) if four else -1
        tt = min(t, cum.shape[1] - 1) if four else -1
        # the table's row at (type, step, j) as Python floats (the same comparisons as on its float64 row),
        # memoised beside the tables and shared by the env copies like them: a move reads one dict entry
        # instead of half a dozen numpy scalars; False marks a state off the table
        rows = self.__dict__.setdefault("_row_cache", {})
        rkey = (i, cfg.n, cfg.bays, typ, tt, j)
        row = rows.get(rkey)
        if row is None:
            p = pos[j] if 0 <= j < len(pos) else -1
            row = ((cum[typ, tt, p] if four else cum[p]).tolist(), int(last[p])) if p >= 0 else False
            rows[rkey] = row
        if row is False:
            # a state off the member's table (the continuous road's lifted cells can be states the grid
            # game never reaches): a Markov member's move there depends on (state, step, type) alone, so
            # its cumulative row - sample_legal's arithmetic on this very batch-of-one act's probabilities
            # - is kept in a cache the env copies share; the draw is act's single rng.random()
            key = (i, cfg.n, cfg.bays, self.game_class()[1], int(j), int(t))
            memo = self.__dict__.setdefault("_off_cache", {})
            row = memo.get(key)
            if row is None:
                a, h, ap, hp = (np.array([int(x)]) for x in decode_index(cfg, j, velocity=True))
                obs = Observation(cfg, HUMAN, h, a, hp, ap, np.array([t]), np.ones(1, bool))
                legal = obs.legal
                q = np.where(legal, self.action_probs(obs), 0.0)
                tot = float(q.sum())
                if tot > 0:
                    row = (np.cumsum(q / tot, axis=1)[0].tolist(), int(3 - np.argmax(legal[0, ::-1])))
                else:      # no legal move (a cell off the board): action 0, as sample_legal plays it
                    row = ([1.0] * 4, 0)
                memo[key] = row
        c, lst = row
        u = rng.random()
        return min(int(c[0] < u) + int(c[1] < u) + int(c[2] < u) + int(c[3] < u), lst)

    def draws_one(self) -> bool:
        """Whether every :meth:`act_index` of this reset batch-of-one game draws exactly one
        ``rng.random()`` (its member is Markov: act_index reads the member's cumulative table or the
        off-table row), so a caller may draw the game's uniforms ahead (:meth:`act_indices`' ``draws``)."""
        i = self.game_class()[0]
        return i >= 0 and self._cum_table(i, self.cfg) is not None

    def reset_draws(self, cfg: GridConfig) -> int | None:
        """How many uniforms a batch-of-one :meth:`reset` on ``cfg`` draws, where that is all it draws and
        every game it can draw then moves by one uniform (:meth:`draws_one`); None otherwise.  It holds when
        every member is a conditional model without history: each draws its participant type with one
        ``rng.random()`` if it has several types, then the ensemble draws the member with one more - so
        many games' resets can be done at once from their uniforms (:meth:`classes_of`), no copy reset."""
        for m in self.members:
            if type(m).reset is not ConditionalHumans.reset or m.uses_history or self._cum_table(
                    self.members.index(m), cfg) is None:
                return None
        return sum(1 for m in self.members if m.k > 1) + 1

    def classes_of(self, u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(member, type) of :meth:`game_class` for M batch-of-one resets whose uniforms are the rows of
        ``u`` (M, :meth:`reset_draws`): the arithmetic of :meth:`reset` and the members' resets, row by row."""
        u = np.asarray(u, float)
        M = len(u)
        types = []
        col = 0
        for m in self.members:                  # each member's reset, in order (ConditionalHumans.reset)
            if m.k == 1:
                types.append(np.zeros(M, np.int64))
                continue
            cw = np.cumsum(m.weights)
            types.append(np.minimum(np.searchsorted(cw, u[:, col] * cw[-1], side="right"), m.k - 1))
            col += 1
        cw = np.cumsum(self.weights / self.weights.sum())    # every member plays (reset_draws)
        member = np.minimum(np.searchsorted(cw, u[:, col] * cw[-1], side="right"), len(self.members) - 1)
        typ = np.stack(types)[member, np.arange(M)] if M else np.zeros(0, np.int64)
        return member.astype(np.int64), typ.astype(np.int64)

    def game_class(self) -> tuple[int, int]:
        """(member, type) of a reset batch-of-one game: the member it plays and that member's drawn
        participant type (-1 where there is none: a batch of several games, a member without types)."""
        i = int(self.member[0]) if len(self.member) == 1 else -1
        typ = getattr(self.members[i], "type", None) if i >= 0 else None
        return i, (int(typ[0]) if typ is not None and len(typ) == 1 else -1)

    @staticmethod
    def act_indices(games, member: np.ndarray, types: np.ndarray, j: np.ndarray, t: np.ndarray,
                    rngs, draws: np.ndarray | None = None) -> np.ndarray:
        """:meth:`act_index` of many batch-of-one games at once: ``games[k]`` (reset copies of one ensemble
        sharing its caches, :func:`~narrow_road.policy.shared_copies`) at velocity state ``j[k]`` and step
        ``t[k]`` with ``rngs[k]``, its class ``(member[k], types[k])`` from :meth:`game_class`.  The same
        moves and the same single draw per game; the table lookups are vectorised per member, a state off
        a member's table is read from act_index's shared cache or made by act_index itself.  ``draws``
        (optional): each game's next uniform, drawn ahead by the caller from that game's generator - only
        for games whose every move is one ``rng.random()`` (:meth:`draws_one`) - used instead of ``rngs``
        (then unused).  ``games`` and ``rngs`` are sequences indexed by position."""
        out = np.empty(len(games), np.int64)
        slow = np.ones(len(games), bool)
        if not len(games):
            return out
        cfg = games[0].cfg
        # np.unique with counts: the plain form imports numpy.ma (~50 ms) on first use
        for mi in np.unique(member, return_counts=True)[0].tolist():
            if mi < 0:
                continue
            sel = np.flatnonzero(member == mi)
            tab = games[int(sel[0])]._cum_table(mi, cfg)
            if tab is None:
                continue
            pos, cum, last = tab
            jj = j[sel]
            inside = (jj >= 0) & (jj < len(pos))
            p = np.where(inside, pos[np.where(inside, jj, 0)], -1)
            ok = p >= 0
            if cum.ndim == 4:
                ok &= types[sel] >= 0
            sel, p = sel[ok], p[ok]
            if not len(sel):
                continue
            c = cum[types[sel], np.minimum(t[sel], cum.shape[1] - 1), p] if cum.ndim == 4 else cum[p]
            u = (draws[sel] if draws is not None else np.array([rngs[k].random() for k in sel.tolist()]))[:, None]
            a = (c[:, 0:1] < u).astype(np.int64) + (c[:, 1:2] < u) + (c[:, 2:3] < u) + (c[:, 3:4] < u)
            out[sel] = np.minimum(a[:, 0], last[p])
            slow[sel] = False
        ks = np.flatnonzero(slow)
        if not len(ks):
            return out
        # the rest: a state off its member's table, whose row act_index keeps in the copies' shared cache
        # (read here for all at once, moved as act_index moves: one uniform against the row) or makes
        # (the games share one cache: a row act_index makes here serves the games after it)
        memo = games[int(ks[0])].__dict__.get("_off_cache")
        kl, ml, tl, jl, sl = ks.tolist(), member[ks].tolist(), types[ks].tolist(), j[ks].tolist(), t[ks].tolist()
        hits, rows = [], []
        for q, (k, mi) in enumerate(zip(kl, ml)):
            row = memo.get((mi, cfg.n, cfg.bays, tl[q], jl[q], sl[q])) if mi >= 0 and memo is not None else None
            if row is None:
                rng = rngs[k] if draws is None else _OneDraw(float(draws[k]))
                g = games[k]
                out[k] = g.act_index(jl[q], sl[q], rng)
                if memo is None:
                    memo = g.__dict__.get("_off_cache")
            else:
                hits.append(k)
                rows.append(row)
        if hits:
            cl = np.array([r[0] for r in rows])
            lst = np.array([r[1] for r in rows], np.int64)
            u = draws[hits] if draws is not None else np.array([rngs[k].random() for k in hits])
            a = (cl[:, 0] < u).astype(np.int64) + (cl[:, 1] < u) + (cl[:, 2] < u) + (cl[:, 3] < u)
            out[hits] = np.minimum(a, lst)
        return out

    def _cum_table(self, i: int, cfg: GridConfig):
        """(map velocity index -> universe position, cumulative normalised legal probabilities, last legal
        action per position) of member ``i`` on ``cfg`` - :func:`sample_legal`'s arithmetic done once per
        state - or None for a member that is not Markov in the velocity state (and step)."""
        cache = self.__dict__.setdefault("_cum_cache", {})
        key = (i, cfg.n, cfg.bays)
        if key in cache:
            return cache[key]
        m = self.members[i]
        out = None
        if isinstance(m, ConditionalHumans) and not m.uses_history:
            pos, P = m._tables(cfg)                          # (K, T, U, 4)
        elif getattr(m, "velocity_markov", False):
            self._member_probs(i, _universe_obs(cfg))        # fills _tab_cache
            pos, P = self._tab_cache[(i, cfg.n, cfg.bays)]  # (U, 4)
        else:
            pos = None
        if pos is not None:
            uh = universe(GridConfig(n=cfg.n, bays=cfg.bays))[1]
            legal = cfg.legal[HUMAN, uh]
            out = (pos, legal_cumsum(P, legal), 3 - np.argmax(legal[:, ::-1], axis=1))
        cache[key] = out
        return out

    # ---- the engine's Markov-chain path (narrow_road.experiments.chain) -------------------------
    def chain_tables(self, cfg: GridConfig):
        """``(pos, cum, last)`` of the whole ensemble for the engine's chain path, or None: ``cum[g, t, row]``
        the cumulative legal probabilities (:func:`sample_legal`'s arithmetic, from :meth:`_cum_table`) of
        participant kind ``g`` - every type of every playing member, in order - at step ``min(t, T - 1)``.
        Only conditional members without history qualify: their ``action_probs`` reads these very tables
        for every running game, so the chain draws the same moves as :meth:`act`; any other member (a BC
        player, a soft response) leaves the ensemble to the engine's general loop."""
        playing = getattr(self, "playing", None)
        if not playing:
            return None
        cache = self.__dict__.setdefault("_chain_cache", {})    # shared by shared_copies (built once)
        key = (tuple(playing), cfg.n, cfg.bays)
        if key not in cache:
            cache[key] = self._chain_tables(playing, cfg)
        return cache[key]

    def _chain_tables(self, playing, cfg: GridConfig):
        tabs = []
        for i in playing:
            m = self.members[i]
            if not isinstance(m, ConditionalHumans) or m.uses_history:
                return None
            tab = self._cum_table(i, cfg)
            if tab is None or tab[1].ndim != 4:
                return None
            tabs.append(tab)
        pos, _, last = tabs[0]
        if any(not np.array_equal(t[0], pos) for t in tabs[1:]):
            return None
        T = max(t[1].shape[1] for t in tabs)
        blocks = [np.concatenate([c, np.repeat(c[:, -1:], T - c.shape[1], axis=1)], axis=1)
                  if c.shape[1] < T else c for _, c, _ in tabs]      # past its last step a table stays put
        # one member (the shipped study): its table as it is, not a 7 MB copy (nothing writes into either)
        return pos, blocks[0] if len(blocks) == 1 else np.concatenate(blocks), last

    def chain_groups(self) -> np.ndarray:
        """Each game's participant kind (the row of :meth:`chain_tables`) after :meth:`reset`."""
        g = np.zeros(len(self.member), np.int64)
        off = 0
        for i in self.playing:
            m = self.members[i]
            rows = self.member == i
            g[rows] = off + (m.type[rows] if m.k > 1 else 0)
            off += m.k
        return g

    def game_loglik(self, games, cfg: GridConfig | None = None) -> np.ndarray:
        """(G,) log-likelihood of each game's human moves under the ensemble (a member per game)."""
        L = []
        for m in self.members:
            if hasattr(m, "game_loglik"):
                L.append(m.game_loglik(games, cfg))
            else:
                # a member without its own game_loglik is a BC player or a soft response: bc is loaded
                L.append(model_format_module(BC_FORMAT).policy_game_loglik(m, games, cfg or games[0].cfg))
        L = np.stack(L) + np.log(np.maximum(self.weights, 1e-300))[:, None]
        mx = L.max(axis=0)
        return mx + np.log(np.exp(L - mx).sum(axis=0))

    # ---- persistence -----------------------------------------------------------------------
    def to_json(self) -> dict:
        return {"format": FORMAT, "name": self.name,
                "members": [{"weight": float(w), "model": m.to_json()} for w, m in zip(self.weights, self.members)],
                "meta": self.meta}

    def save(self, path) -> Path:
        return write_atomic(path, json.dumps(self.to_json(), indent=1) + "\n")

    @classmethod
    def from_json(cls, d, where: str = "ensemble", cfg: GridConfig | None = None) -> "HumansEnsemble":
        if not isinstance(d, dict) or d.get("format") != FORMAT:
            got = d.get("format") if isinstance(d, dict) else type(d).__name__
            raise EnsembleError(f"{where}: not a narrow-road humans ensemble file (expected \"format\": "
                                f"\"{FORMAT}\", got {got!r})")
        members, weights = [], []
        raw = d.get("members")
        if not isinstance(raw, list) or not raw:
            raise EnsembleError(f"{where}: 'members' must be a non-empty list")
        for i, e in enumerate(raw):
            if not isinstance(e, dict) or "model" not in e or "weight" not in e:
                raise EnsembleError(f"{where}: member {i} must be an object with 'weight' and 'model'")
            members.append(model_from_json(e["model"], f"{where}: member {i}"))
            weights.append(e["weight"])
        meta = d.get("meta") or {}
        if not isinstance(meta, dict):
            raise EnsembleError(f"{where}: 'meta' must be an object")
        return cls(members, weights, name=str(d.get("name") or "ensemble"), meta=meta)


def model_from_json(d, where: str, cfg: GridConfig | None = None) -> Policy:
    """A human model from its JSON object, by its ``format`` (conditional, adaptive, BC player, soft
    response or ensemble)."""
    fmt = d.get("format") if isinstance(d, dict) else None
    if fmt == COND_FORMAT:
        if LAPSE_FIELD in d or FEATURES_FIELD in d:     # the trait model with a lapse / its feature reading
            return model_format_module(LAPSE_VARIANT).LapseHumans.from_json(d, where)
        return ConditionalHumans.from_json(d, where)
    if fmt == BC_FORMAT:
        try:
            return model_format_module(fmt).bc_from_json(d, where, cfg)
        except (KeyError, TypeError, ValueError) as e:
            raise EnsembleError(f"{where}: bad BC player ({e})") from None
    if fmt == FORMAT:
        return HumansEnsemble.from_json(d, where, cfg)
    if fmt == SOFT_FORMAT:
        return model_format_module(fmt).SoftResponseHumans.from_json(d, where)
    if fmt == ADAPTIVE_FORMAT:
        return model_format_module(fmt).AdaptiveHumans.from_json(d, where)
    raise EnsembleError(f"{where}: unknown human model format {fmt!r} (expected {COND_FORMAT!r}, "
                        f"{BC_FORMAT!r} or {FORMAT!r})")


def load_humans_file(path, cfg: GridConfig | None = None) -> Policy:
    """Any human model JSON of the formats above."""
    path = Path(path)
    if not path.exists():
        raise EnsembleError(f"model file {path} does not exist")
    try:
        d = safejson.load_file(path, "human model JSON file")
    except safejson.JSONFileError as e:
        raise EnsembleError(f"model file is not valid JSON: {e}") from None
    return model_from_json(d, str(path), cfg)


__all__ = ["HumansEnsemble", "PosedGames", "EnsembleError", "model_from_json", "load_humans_file", "FORMAT"]
