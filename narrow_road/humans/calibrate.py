"""Calibration: fit a population's mixture weights and per-type parameters to people's moves by maximum likelihood.

The data are the *human* moves of a :class:`~narrow_road.data.records.Dataset` (e.g. the study export read by
:func:`narrow_road.data.study.read_export`).  Each game is played by one participant, so the likelihood is a
mixture over participants *per game*::

    log L = sum_games log sum_k w_k prod_t p_k(a_t | h_t; theta_k)

where ``p_k`` is player type k's exact :meth:`~narrow_road.humans.players.Player.action_probs` fed the
logged positions step by step (:func:`game_loglik`; all moves at once for the shipped types, each distinct
(parameters, velocity state, internal state) scored once on the per-state tables - the same numbers).  :func:`fit_population` maximises it by EM: the E-step
computes each game's responsibility of each component, the M-step sets the weights to the mean
responsibilities and re-fits each component's parameters by bounded L-BFGS-B on the responsibility-weighted
log-likelihood (finite differences batched into one vectorised evaluation; integer parameters - the level-k
``k`` - by profiling every value).  Fitted components have point parameters.

:func:`held_out_table` scores the fit out of sample: k-fold by game (the folds of
:func:`narrow_road.humans.laplace.fold_assignment`), side by side with the paper's Laplace models with and
without velocity and the uniform model, as mean held-out log-likelihood per move and per game.

:func:`simulate_dataset` plays a humans policy against an agent policy with the grid rules and records the
games - used to check that calibration recovers the parameters of a population it generated data from.
"""
from __future__ import annotations

import math
from contextlib import nullcontext
from dataclasses import dataclass, field

import numpy as np

from narrow_road.blas import one_blas_thread
from narrow_road.data.records import Dataset, GameRecord
from narrow_road.humans.laplace import LaplaceModel, fold_assignment, game_states
from narrow_road.humans.players import (TYPES, Player, PlayerSpecError, Pusher, TheoryOfMind, features, make_player,
                                       state_tables)
from narrow_road.humans.populations import Population
from narrow_road.grid.rules import (AGENT, HUMAN, NONE, OUTCOME_NAMES, GridConfig, advance,
                                    initial_state)
from narrow_road.policy import Observation, Policy, observe
from narrow_road.humans.players import Pusher, TabFeatures, TheoryOfMind, _Ctx
from narrow_road.grid.states import state_index

DEFAULT_TYPES = ("yielder", "pusher", "reactive", "tom", "level-k", "uniform")
_FLOOR = 1e-300
# the fast ways, on by default (scripts/bench_humans.py --human-ll turns them off to time the old way):
_tabulated = True     # score each distinct (parameters, state) once on the state tables (_game_loglik_tab)
_blas_one = True      # fit_population holds BLAS to one thread


class CalibrationError(ValueError):
    """Data or options that calibration cannot work with; the message says what."""


# ---- trajectories ------------------------------------------------------------------------

@dataclass
class Trajectories:
    """Padded ``(G, T)`` arrays of the games' positions before each move and one side's actions."""

    cfg: GridConfig
    side: int
    me: np.ndarray
    other: np.ndarray
    actions: np.ndarray
    mask: np.ndarray
    game_ids: list[str]
    _rows: tuple | None = field(default=None, repr=False, compare=False)   # cache of :func:`_flat_rows`

    @property
    def games(self) -> int:
        return len(self.game_ids)

    @property
    def moves(self) -> np.ndarray:
        """(G,) number of moves of each game."""
        return self.mask.sum(axis=1)

    def subset(self, idx) -> "Trajectories":
        idx = np.asarray(idx)
        return Trajectories(self.cfg, self.side, self.me[idx], self.other[idx], self.actions[idx],
                            self.mask[idx], [self.game_ids[i] for i in idx])

    def tile(self, m: int) -> "Trajectories":
        """The games repeated ``m`` times (block-wise), to score m parameter sets in one pass."""
        r = lambda x: np.tile(x, (m, 1))  # noqa: E731
        out = Trajectories(self.cfg, self.side, r(self.me), r(self.other), r(self.actions),
                           r(self.mask), self.game_ids * m)
        if self._rows is not None:     # the tiled rows are the blocks' rows, game indices shifted per block
            g, t, j, a = self._rows[:4]
            G = self.games
            out._rows = (np.concatenate([g + b * G for b in range(m)]), np.tile(t, m), np.tile(j, m),
                         np.tile(a, m)) + tuple(self._rows[4:5]) + tuple(np.tile(x, m) for x in self._rows[5:])
        return out

    def observation(self, t: int) -> Observation:
        me_prev = self.me[:, t - 1] if t else np.full(self.games, NONE)
        other_prev = self.other[:, t - 1] if t else np.full(self.games, NONE)
        return Observation(self.cfg, self.side, self.me[:, t], self.other[:, t], me_prev, other_prev,
                           np.full(self.games, t, dtype=np.int64), self.mask[:, t])


def trajectories(games, side: int = HUMAN, cfg: GridConfig | None = None) -> Trajectories:
    """Trajectories of ``side``'s moves in ``games`` (a Dataset or a list of GameRecords).

    All games must share one grid; games without moves are left out.  An action the rules do not allow
    from its cell raises :class:`CalibrationError` naming the game and move."""
    games = [g for g in (games.games if isinstance(games, Dataset) else games) if g.steps > 0]
    if not games:
        raise CalibrationError("no games with moves to calibrate on")
    cfg = cfg or games[0].cfg
    for g in games:
        if g.n != cfg.n or (tuple(g.bays) if g.bays is not None else None) != cfg.bays:
            raise CalibrationError(f"game {g.game_id}: grid n={g.n} bays={g.bays} differs from "
                                   f"n={cfg.n} bays={cfg.bays} of the others")
    G, T = len(games), max(g.steps for g in games)
    me = np.zeros((G, T), np.int64)
    other = np.zeros((G, T), np.int64)
    act = np.zeros((G, T), np.int64)
    mask = np.zeros((G, T), bool)
    for i, g in enumerate(games):
        mine = g.human_cells if side == HUMAN else g.agent_cells
        theirs = g.agent_cells if side == HUMAN else g.human_cells
        a = g.human_actions if side == HUMAN else g.agent_actions
        n = g.steps
        me[i, :n], other[i, :n], act[i, :n] = mine, theirs, a
        me[i, n:], other[i, n:] = mine[n - 1], theirs[n - 1]
        mask[i, :n] = True
        ok = cfg.legal[side, me[i, :n], np.clip(act[i, :n], 0, 3)] & (act[i, :n] >= 0) & (act[i, :n] <= 3)
        if not ok.all():
            t = int(np.flatnonzero(~ok)[0])
            raise CalibrationError(f"game {g.game_id}: move {t} ({int(act[i, t])}) is illegal from cell {int(me[i, t])}")
    return Trajectories(cfg, side, me, other, act, mask, [g.game_id for g in games])


def game_loglik(type_name: str, params: dict, traj: Trajectories) -> np.ndarray:
    """(G,) log-likelihood of each game's moves under player type ``type_name`` with ``params``
    (scalars, or (G,) arrays for one parameter set per game).

    Games are played longest first and finished ones dropped from the batch (``Player.compact``),
    so a few long games do not make every game pay for their length."""
    G = traj.games
    player = make_player(type_name)
    if _stateless(player):
        if _tabulated and state_tables(traj.cfg, traj.side) is not None:
            return _game_loglik_tab(player, params, traj)
        return _game_loglik_flat(player, params, traj)
    lengths = traj.moves
    order = np.argsort(-lengths, kind="stable")
    params = {k: (np.asarray(v, float)[order] if np.ndim(v) else v) for k, v in params.items()}
    me, other, act = traj.me[order], traj.other[order], traj.actions[order]
    lens = lengths[order]
    player.reset(traj.cfg, traj.side, G, None, params=params)
    ll = np.zeros(G)
    n = G
    T = int(lens.max()) if G else 0
    for t in range(T):
        m = int((lens > t).sum())
        if m < n:
            player.compact(np.arange(m))
            n = m
        prev_me = me[:n, t - 1] if t else np.full(n, NONE)
        prev_other = other[:n, t - 1] if t else np.full(n, NONE)
        obs = Observation(traj.cfg, traj.side, me[:n, t], other[:n, t], prev_me, prev_other,
                          np.full(n, t, dtype=np.int64), np.ones(n, bool))
        p = player.action_probs(obs)
        ll[:n] += np.log(np.maximum(p[np.arange(n), act[:n, t]], _FLOOR))
    out = np.empty(G)
    out[order] = ll
    return out


def _stateless(player) -> bool:
    """A type whose moves can be scored all at once: its move probabilities depend on the current
    observation and its parameters only, or on an *additive* per-game state (the pusher's standoff count,
    the theory-of-mind belief's log-odds) that :func:`_fold_state` rebuilds step by step exactly."""
    if type(player) in (Pusher, TheoryOfMind):
        return True
    return isinstance(player, Player) and not type(player).STATE and type(player)._update is Player._update


def _fold_state(player, obs: Observation, g: np.ndarray, t: np.ndarray, G: int) -> None:
    """Set an additive-state type's per-row state to what the step-by-step loop holds at each row's step:
    the per-step increments of its ``_update`` (computed for every row at once) added game by game in
    step order, starting from the state ``_init_state`` gave (the same additions in the same order)."""
    if type(player) not in (Pusher, TheoryOfMind):
        return
    name = "standoff" if isinstance(player, Pusher) else "logit"
    f = features(obs)
    before = np.array(getattr(player, name), float, copy=True)
    setattr(player, name, np.zeros(len(g)))
    player._update(f, np.ones(len(g), bool))                  # each row's increment from a zero state
    inc = np.asarray(getattr(player, name), float)
    first = np.zeros(G, np.int64)
    first[g[::-1]] = np.arange(len(g))[::-1]                  # each game's first row (its step 0)
    acc = before[first].copy()
    T = int(t.max()) + 1 if len(t) else 0
    grid = np.zeros((G, T))
    grid[g, t] = inc
    out = np.empty(len(g))
    order = np.argsort(t, kind="stable")
    bounds = np.searchsorted(t[order], np.arange(T + 1))
    for s in range(T):
        acc = acc + grid[:, s]
        rows = order[bounds[s]:bounds[s + 1]]
        out[rows] = acc[g[rows]]
    setattr(player, name, out)
    player._seen_t = t.astype(np.int64).copy()                # the update of each row's step is done



def _flat_rows(traj: Trajectories) -> tuple:
    """(g, t, j, a, ju, jinv) of every move of ``traj`` in game, then step order: game, step, velocity
    state index from the moving side's perspective (:func:`narrow_road.grid.states.state_index`, previous
    cells NONE at step 0), action; the distinct state indices and each move's among them.  Cached on
    ``traj`` (a fit scores the same games hundreds of times)."""
    if traj._rows is None:
        g, t = np.nonzero(traj.mask)
        prev = t > 0
        tm1 = np.maximum(t - 1, 0)
        me, other = traj.me[g, t], traj.other[g, t]
        mp = np.where(prev, traj.me[g, tm1], NONE)
        op = np.where(prev, traj.other[g, tm1], NONE)
        if traj.side == AGENT:
            j = state_index(traj.cfg, me, other, mp, op, velocity=True)
        else:
            j = state_index(traj.cfg, other, me, op, mp, velocity=True)
        traj._rows = (g, t, np.asarray(j, np.int64), traj.actions[g, t])
    if len(traj._rows) == 4:
        ju, jinv = np.unique(traj._rows[2], return_inverse=True)
        traj._rows = traj._rows + (ju, jinv.reshape(-1))
    return traj._rows


def _param_groups(params: dict, G: int) -> tuple[np.ndarray, dict]:
    """Games with equal parameter values share a group: (group of each game (G,), params per group:
    scalars as given, arrays one value per group)."""
    arr = [k for k, v in params.items() if np.ndim(v)]
    if not arr:
        return np.zeros(G, np.int64), dict(params)
    code = np.zeros(G, np.int64)
    for k in arr:            # mixed-radix code of the per-parameter value ranks (exact float equality)
        u, inv = np.unique(np.broadcast_to(np.asarray(params[k], float), (G,)), return_inverse=True)
        code = code * len(u) + inv.reshape(-1)
    _, first, grp = np.unique(code, return_index=True, return_inverse=True)
    out = dict(params)
    for k in arr:
        out[k] = np.broadcast_to(np.asarray(params[k], float), (G,))[first]
    return grp.reshape(-1), out


def _game_loglik_tab(player, params: dict, traj: Trajectories) -> np.ndarray:
    """:func:`game_loglik` of a stateless or additive-state type, with the same numbers as
    :func:`_game_loglik_flat`: a move's probability depends only on the game's parameters, its velocity
    state and (additive-state types) the state value, so each distinct (parameters, state index, state
    value) is scored once on the :func:`~narrow_road.humans.players.state_tables` (the same elementwise
    operations as the per-move path) and gathered back per move; the moves' log-probabilities are then
    summed per game in step order as before."""
    cfg, side, G = traj.cfg, traj.side, traj.games
    tab = state_tables(cfg, side)
    g, t, j, act, ju, jinv = _flat_rows(traj)
    M, J = len(g), len(ju)
    if M == 0:
        return np.zeros(G)
    grp, gparams = _param_groups(params, G)
    ng = int(grp.max()) + 1
    stateful = type(player) in (Pusher, TheoryOfMind)
    state = None
    if stateful:
        name = "standoff" if type(player) is Pusher else "logit"
        # each game's state before its first move (as _init_state sets it), then the additive steps
        # summed step by step (a sequential cumulative sum: the same additions in the same order)
        player.reset(cfg, side, ng, None, params=gparams)
        before = np.asarray(getattr(player, name), float)[grp]
        inc = 0.0 + (tab["standoff_step"] if name == "standoff" else tab["tom_llr"]).take(j)
        grid = np.zeros((G, int(t.max()) + 1))
        grid[g, t] = inc
        grid[:, 0] = before + grid[:, 0]
        np.cumsum(grid, axis=1, out=grid)
        state = grid[g, t]
        su, sinv = np.unique(state, return_inverse=True)
        key = (grp[g] * J + jinv) * len(su) + sinv.reshape(-1)
        _, first, inv = np.unique(key, return_index=True, return_inverse=True)
        rj, rgrp, inv = j[first], grp[g[first]], inv.reshape(-1)
    elif ng * J <= M:          # every (group, distinct state) once
        rj, rgrp, inv = np.tile(ju, ng), np.repeat(np.arange(ng), J), grp[g] * J + jinv
    else:                      # (nearly) one parameter set per game: every move once
        rj, rgrp, inv = j, grp[g], np.arange(M)
    prm = {k: (v[rgrp] if np.ndim(v) else v) for k, v in gparams.items()}
    player.reset(cfg, side, len(rj), None, params=prm)
    if stateful:
        setattr(player, name, state[first])
    p = player._probs(_Ctx(cfg, side), TabFeatures(tab, rj))
    lp = np.log(np.maximum(p, _FLOOR))
    return np.bincount(g, weights=lp[inv, act], minlength=G)


def _game_loglik_flat(player, params: dict, traj: Trajectories) -> np.ndarray:
    """:func:`game_loglik` of a stateless type: every move of every game in one batch (rows in game, then
    step order, so each game's log-probabilities are summed in the order of the step-by-step loop)."""
    g, t = np.nonzero(traj.mask)
    M = len(g)
    prm = {k: (np.asarray(v, float)[g] if np.ndim(v) else v) for k, v in params.items()}
    prev = t > 0
    tm1 = np.maximum(t - 1, 0)
    me_prev = np.where(prev, traj.me[g, tm1], NONE)
    other_prev = np.where(prev, traj.other[g, tm1], NONE)
    obs = Observation(traj.cfg, traj.side, traj.me[g, t], traj.other[g, t], me_prev, other_prev,
                      t.astype(np.int64), np.ones(M, bool))
    player.reset(traj.cfg, traj.side, M, None, params=prm)
    _fold_state(player, obs, g, t, traj.games)
    p = player.action_probs(obs)
    lp = np.log(np.maximum(p[np.arange(M), traj.actions[g, t]], _FLOOR))
    return np.bincount(g, weights=lp, minlength=traj.games)


# ---- fitting -----------------------------------------------------------------------------

@dataclass
class Component:
    type: str
    weight: float
    params: dict[str, float]

    def spec(self) -> dict:
        return {"type": self.type, "weight": self.weight, "params": dict(self.params)}


@dataclass
class FitResult:
    components: list[Component]
    log_likelihood: float            # total over the games
    games: int
    moves: int
    iterations: int
    history: list[float] = field(default_factory=list)

    @property
    def ll_per_move(self) -> float:
        return self.log_likelihood / self.moves if self.moves else math.nan

    def population(self, name: str = "calibrated", description: str = "", meta: dict | None = None) -> Population:
        m = {"log_likelihood": self.log_likelihood, "games": self.games, "moves": self.moves,
             "ll_per_move": self.ll_per_move, "iterations": self.iterations, **(meta or {})}
        return Population([c.spec() for c in self.components], name,
                          description or "fitted by maximum likelihood (narrow_road.humans.calibrate)", m)

    def game_loglik(self, traj: Trajectories) -> np.ndarray:
        """(G,) mixture log-likelihood of each game of ``traj`` under the fitted population."""
        return mixture_loglik(self.components, traj)


def mixture_loglik(components: list[Component], traj: Trajectories) -> np.ndarray:
    from scipy.special import logsumexp  # scipy is heavy to import: loaded on first use
    L = np.stack([game_loglik(c.type, c.params, traj) for c in components], axis=1)
    w = np.array([c.weight for c in components])
    return logsumexp(L + np.log(np.maximum(w, 1e-300)), axis=1)


def _free_params(type_name: str, fixed: dict):
    cont = [p for p in TYPES[type_name].params() if not p.integer and p.name not in fixed]
    ints = [p for p in TYPES[type_name].params() if p.integer and p.name not in fixed]
    return cont, ints


def fit_type(type_name: str, traj: Trajectories, resp: np.ndarray | None = None, init: dict | None = None,
             fixed: dict | None = None, maxiter: int = 60, profile: bool = True) -> tuple[dict, float]:
    """Maximise ``sum_g resp_g * loglik_g`` over one type's parameters (bounded).  Returns
    (params, objective).  ``fixed`` parameters are held; integer ones are profiled over their range
    (``profile=False``: held at their ``init`` values)."""
    from scipy.optimize import minimize  # scipy is heavy to import: loaded on first use
    fixed = dict(fixed or {})
    cls = TYPES[type_name]
    resp = np.ones(traj.games) if resp is None else np.asarray(resp, float)
    init = {p.name: p.default for p in cls.params()} | dict(init or {})
    if not profile:
        fixed = {p.name: float(init[p.name]) for p in cls.params() if p.integer} | fixed
    cont, ints = _free_params(type_name, fixed)
    # keep only the games that matter (responsibility not negligible)
    keep = np.flatnonzero(resp > 1e-6 * max(resp.max(), 1e-300))
    tr, rw = traj.subset(keep), resp[keep]
    if len(keep) == 0:
        return {p.name: float(init[p.name]) for p in cls.params()} | fixed, 0.0
    int_grid = [dict()]
    for p in ints:
        int_grid = [g | {p.name: float(v)} for g in int_grid for v in range(int(p.lo), int(p.hi) + 1)]
    best = None
    lo = np.array([p.lo for p in cont])
    hi = np.array([p.hi for p in cont])
    span = np.maximum(hi - lo, 1e-9)
    for ig in int_grid:
        base = fixed | ig
        if not cont:
            val = float((rw * game_loglik(type_name, base, tr)).sum())
            cand = (base, val)
        else:
            d = len(cont)
            h = 1e-4 * span
            tiled = tr.tile(d + 1)
            G = tr.games

            def fg(x):
                X = np.repeat(x[None, :], d + 1, axis=0)
                # forward differences, stepping backwards at the upper bound
                step = np.where(x + h <= hi, h, -h)
                X[1:] += np.diag(step)
                params = base | {p.name: np.repeat(X[:, j], G) for j, p in enumerate(cont)}
                ll = game_loglik(type_name, params, tiled).reshape(d + 1, G) @ rw
                return -ll[0], -(ll[1:] - ll[0]) / step

            x0 = np.clip(np.array([float(init[p.name]) for p in cont]), lo, hi)
            r = minimize(fg, x0, jac=True, method="L-BFGS-B", bounds=list(zip(lo, hi)),
                         options={"maxiter": maxiter})
            cand = (base | {p.name: float(v) for p, v in zip(cont, r.x)}, -float(r.fun))
        if best is None or cand[1] > best[1]:
            best = cand
    return best


def fit_population(data, types=DEFAULT_TYPES, *, max_iter: int = 25, tol: float = 1e-3,
                   init: list[Component] | None = None, fixed: dict | None = None,
                   progress=None) -> FitResult:
    """EM fit of a mixture of ``types`` (names of :data:`~narrow_road.humans.players.TYPES`; a name may
    repeat for several components of one type) to the moves in ``data`` (Trajectories or a Dataset:
    its human moves).  ``fixed``: {type: {param: value}} held during the fit.  ``progress(i, total, ll)`` is
    called after each EM iteration.  BLAS is held to one thread during the fit (:mod:`narrow_road.blas`:
    the L-BFGS-B steps on a few parameters otherwise spend most of the fit waking BLAS threads)."""
    with one_blas_thread() if _blas_one else nullcontext():
        return _fit_population(data, types, max_iter=max_iter, tol=tol, init=init, fixed=fixed, progress=progress)


def _fit_population(data, types, *, max_iter, tol, init, fixed, progress) -> FitResult:
    from scipy.special import logsumexp  # scipy is heavy to import: loaded on first use
    traj = data if isinstance(data, Trajectories) else trajectories(data)
    types = list(types)
    for t in types:
        if t not in TYPES:
            raise PlayerSpecError(f"unknown player type {t!r}; valid: {', '.join(TYPES)}")
    fixed = fixed or {}
    K = len(types)
    if init is None:
        comps = []
        for i, t in enumerate(types):
            pr = {p.name: p.default for p in TYPES[t].params()} | fixed.get(t, {})
            comps.append(Component(t, 1.0 / K, pr))
        # repeated types start apart: spread their first continuous parameter over its range
        for t in set(types):
            same = [i for i, x in enumerate(types) if x == t]
            cont, _ = _free_params(t, fixed.get(t, {}))
            if len(same) > 1 and cont:
                p = cont[0]
                for j, i in enumerate(same):
                    comps[i].params[p.name] = p.lo + (p.hi - p.lo) * (j + 1) / (len(same) + 1)
    else:
        comps = [Component(c.type, c.weight, dict(c.params)) for c in init]
    history = []
    G = traj.games
    prev = -np.inf
    it = 0
    for it in range(1, max_iter + 1):
        L = np.stack([game_loglik(c.type, c.params, traj) for c in comps], axis=1)
        lw = np.log(np.maximum([c.weight for c in comps], 1e-300))
        tot = logsumexp(L + lw, axis=1)
        ll = float(tot.sum())
        history.append(ll)
        resp = np.exp(L + lw - tot[:, None])
        w = resp.sum(axis=0) / G
        for k, c in enumerate(comps):
            c.weight = float(w[k])
            if TYPES[c.type].params() and w[k] * G > 1e-3:
                c.params, _ = fit_type(c.type, traj, resp[:, k], c.params, fixed.get(c.type),
                                       profile=(it == 1 or it % 5 == 0))
        if progress is not None:
            progress(it, max_iter, ll)
        if ll - prev < tol * G:
            break
        prev = ll
    final = float(mixture_loglik(comps, traj).sum())
    history.append(final)
    return FitResult(comps, final, G, int(traj.moves.sum()), it, history)


# ---- held-out comparison -----------------------------------------------------------------

@dataclass
class HeldOutRow:
    model: str
    ll_per_move: float      # pooled over held-out games: total LL / moves
    ll_per_game: float      # mean over held-out games
    moves: int
    games: int


def _laplace_game_ll(model, games: list[GameRecord]) -> np.ndarray:
    out = np.empty(len(games))
    for i, g in enumerate(games):
        a, h, ap, hp = game_states(g)
        p = model.action_probs(a, h, ap, hp)
        out[i] = np.log(np.maximum(p[np.arange(len(h)), np.asarray(g.human_actions)], _FLOOR)).sum()
    return out


def held_out_table(dataset: Dataset, k: int = 5, types=DEFAULT_TYPES, rng: np.random.Generator | None = None,
                   *, max_iter: int = 25, laplace: bool = True, progress=None) -> list[HeldOutRow]:
    """k-fold held-out log-likelihood by game of the fitted population, the Laplace models (with and without
    velocity) and the uniform model, on the scored games.

    ``progress(fold, k)`` is called after each fold."""
    rng = np.random.default_rng(0) if rng is None else rng
    games = [g for g in dataset.games if g.scored and g.steps > 0]
    if len(games) < k:
        raise CalibrationError(f"{k}-fold cross-validation needs at least {k} scored games, got {len(games)}")
    fold = fold_assignment(len(games), k, rng)
    traj = trajectories(games)
    cfg = traj.cfg
    label = "population(" + ",".join(types) + ")"
    names = [label, "uniform"]
    if laplace:
        names += ["laplace-vel", "laplace"]
    ll = {n: np.empty(len(games)) for n in names}
    for f in range(k):
        tr, te = np.flatnonzero(fold != f), np.flatnonzero(fold == f)
        fit = fit_population(traj.subset(tr), types, max_iter=max_iter)
        ll[label][te] = fit.game_loglik(traj.subset(te))
        ll["uniform"][te] = game_loglik("uniform", {}, traj.subset(te))
        if laplace:
            train = Dataset([games[i] for i in tr])
            test = [games[i] for i in te]
            for vel, n in ((True, "laplace-vel"), (False, "laplace")):
                m = LaplaceModel.fit(train, velocity=vel, cfg=cfg)
                ll[n][te] = _laplace_game_ll(m, test)
        if progress is not None:
            progress(f + 1, k)
    moves = traj.moves
    return [HeldOutRow(n, float(v.sum() / moves.sum()), float(v.mean()), int(moves.sum()), len(games))
            for n, v in ll.items()]


# ---- simulation ---------------------------------------------------------------------------

def simulate_dataset(cfg: GridConfig, agent: Policy, humans: Policy, episodes: int,
                     rng: np.random.Generator, behavior: str = "simulated") -> Dataset:
    """Play ``episodes`` games of ``agent`` against ``humans`` with :func:`~narrow_road.grid.rules.advance`
    and record them (positions before each move, actions, scores, outcome).  A Population's drawn
    participant goes in each record's ``extra["participant"]``."""
    s = initial_state(cfg, episodes)
    agent.reset(cfg, AGENT, episodes, rng)
    humans.reset(cfg, HUMAN, episodes, rng)
    A, H, AA, HA = [], [], [], []
    running = []
    while not s.done.all() and len(A) < cfg.max_steps:
        oa, oh = observe(cfg, s, AGENT), observe(cfg, s, HUMAN)
        aa, ha = agent.act(oa, rng), humans.act(oh, rng)
        running.append(~s.done)
        A.append(s.agent.copy()), H.append(s.human.copy()), AA.append(aa), HA.append(ha)
        s = advance(cfg, s, aa, ha)
    A, H, AA, HA, R = map(np.array, (A, H, AA, HA, running))
    who = humans.participant_params() if hasattr(humans, "participant_params") else [None] * episodes
    games = []
    for i in range(episodes):
        n = int(R[:, i].sum())
        games.append(GameRecord(
            f"sim-{i:06d}", behavior, A[:n, i], H[:n, i], AA[:n, i], HA[:n, i],
            float(s.agent_score[i]), float(s.human_score[i]), OUTCOME_NAMES[int(s.outcome[i])],
            cfg.n, cfg.bays, extra={"participant": who[i]} if who[i] else {}))
    return Dataset(games, source="simulated")


__all__ = ["Trajectories", "trajectories", "game_loglik", "fit_type", "fit_population", "FitResult",
           "Component", "mixture_loglik", "held_out_table", "HeldOutRow", "simulate_dataset",
           "CalibrationError", "DEFAULT_TYPES"]
