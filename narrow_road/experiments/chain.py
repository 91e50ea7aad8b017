"""The engine's Markov-chain fast path: a deterministic tabulated agent against a tabulated human.

When the agent is deterministic and tabulated (:mod:`narrow_road.experiments.tabulate`) and the human's
move is a fixed distribution of (its participant type, the step, the velocity state), a game is a
Markov chain: the next state, both players' score increments, the outcome and the agent's arrival
depend only on (type, state, human action).  Those tables are built once by calling
:func:`narrow_road.grid.rules.advance` itself on every reachable state and every human action - so the
rules are exactly the rules - and the episodes are then stepped with a handful of gathers per step.

Humans it plays:

* a :class:`~narrow_road.experiments.tabulate.Tabulated` human (a Laplace model, a table, a rule):
  one type, no dependence on the step;
* a *typed* human: a policy offering ``chain_tables(cfg)`` -> ``(pos, cum, last)`` (``pos`` maps a dense
  velocity index to a row of the tables, -1 outside; ``cum[g, t, row]`` the cumulative legal
  probabilities :func:`narrow_road.policy.sample_legal` would compute for a game of type ``g`` at step
  ``min(t, T - 1)``; ``last[row]`` the last legal action), or None when it cannot, and
  ``chain_groups()`` -> each game's type after ``reset`` (the study model,
  :meth:`narrow_road.humans.ensemble.HumansEnsemble.chain_tables`: the per-game type is drawn once
  per episode by the policy's own ``reset``).

The chain's state is ``(type, reachable velocity state)`` numbered densely (a few thousand states, so
every table sits in cache), premultiplied by 4 so that ``state * 4 + human action`` is one add (the human's
thresholds, the same for its four codes, are indexed by ``code >> 2``).  The
sampling thresholds are the cumulative sums with every threshold at or beyond the last legal action
set to 2, which is ``min(#(cum < u), last legal)`` - sample_legal's guard against rounding - without a
second gather.  Both scores accumulate as one complex number per game (real: agent, imaginary: human;
componentwise float additions, so exactly the two sums).

:func:`run_chain` reproduces the engine's general loop (``narrow_road.experiments.engine.run_general``)
record-less, draw for draw (the same human uniforms per step and the same compaction schedule, which the
engine passes in as ``compact_div``), so it returns the same per-episode arrays (tested); the engine
chooses between the two functions (:func:`chain_applies`).  This module sits below the engine and never
imports it.
"""
from __future__ import annotations

import numpy as np

from narrow_road.experiments.tabulate import Tabulated
from narrow_road.grid.rules import (AGENT, HUMAN, NONE, RUNNING, TIMEOUT, GameState,
                                    GridConfig, advance)
from narrow_road.grid.states import reachable_velocity_states, state_index

_CACHE: dict = {}
# the human side's part of the tables, which does not depend on the agent: an ensemble's thresholds, laid out
# over the chain's states (keyed by the very chain_tables it gave)
_HUMAN: dict = {}


def chain_applies(agent, humans, cfg: GridConfig) -> bool:
    """The agent tabulated, deterministic and legal wherever the game can go; the human tabulated or typed
    (module doc) with a distribution at every reachable state."""
    if not (isinstance(agent, Tabulated) and agent.deterministic):
        return False
    if not isinstance(humans, Tabulated) and not callable(getattr(humans, "chain_tables", None)):
        return False
    return _tables(cfg, agent, humans) is not None


def _human_thresholds(cfg: GridConfig, humans, idx: np.ndarray, h: np.ndarray):
    """(T, 3, G, K + 1) sampling thresholds at the K reachable states (module doc) in the layout
    :func:`run_chain` reads - ``[t, i, g, r]``: the i-th threshold of participant kind ``g`` at step ``t`` in
    reachable state ``r``, the last column the finished state (2.0: it stays put) - or ``("det", actions)``
    for a deterministic tabulated human, or None when the human cannot be played by the chain."""
    if isinstance(humans, Tabulated):
        if humans.deterministic:
            hact = humans.action[idx]
            if (hact < 0).any() or not cfg.legal[HUMAN, h, np.clip(hact, 0, 3)].all():
                return None
            return ("det", hact)
        cum = humans.cum[:, idx].T[None, None]           # (1, 1, K, 4)
        last = humans.last_legal[idx]
        if not humans.known[idx].all():
            return None
    else:
        got = humans.chain_tables(cfg)
        if got is None:
            return None
        hit = _HUMAN.get("thr")     # the same tables (copies of one model share them): the same thresholds
        if hit is not None and hit[0] is got and hit[1] == cfg:
            return hit[2]
        pos, cum, last = got
        p = pos[idx]
        if (p < 0).any():
            return None
        if len(p) == cum.shape[2] and (p == np.arange(len(p))).all():    # the rows are the reachable states
            cum, last = np.asarray(cum, float), np.asarray(last)
        else:
            cum, last = np.asarray(cum, float)[:, :, p], np.asarray(last)[p]
    G, T, K = cum.shape[0], cum.shape[1], len(last)
    thr = np.empty((T, 3, G, K + 1))
    thr[..., K] = 2.0                                    # finished: k = 0 (stay put in the absorbing state)
    thr[..., :K] = cum[..., :3].transpose(1, 3, 0, 2)
    # never below u: at most the last legal action
    np.copyto(thr[..., :K], 2.0, where=(np.arange(3)[:, None] >= last[None, :])[None, :, None, :])
    if not isinstance(humans, Tabulated):
        _HUMAN["thr"] = (got, cfg, thr)
    return thr


def _tables(cfg: GridConfig, agent, humans):
    key = (id(agent), id(humans))
    hit = _CACHE.get(key)
    if hit is not None and hit[0] is agent and hit[1] is humans:
        return hit[2]
    a, h, ap, hp = reachable_velocity_states(cfg, include_parked=True)
    K = len(a)
    idx = state_index(cfg, a, h, ap, hp, velocity=True)
    act = agent.action[idx]
    parked = a == cfg.goal[AGENT]
    act = np.where(parked, 1, act)
    thr = None
    if not ((act < 0).any() or not cfg.legal[AGENT, a, np.clip(act, 0, 3)].all()):
        thr = _human_thresholds(cfg, humans, idx, h)
    if thr is None:
        _CACHE[key] = (agent, humans, None)
        return None
    # local numbering: reachable state r in 0..K-1, K = finished (absorbing)
    local = np.full(int(idx.max()) + 1, K, np.int64)
    local[idx] = np.arange(K)
    # every (state, human action) pair through the rules
    rep = np.repeat(np.arange(K), 4)
    k = np.tile(np.arange(4), K)
    s = GameState(agent=a[rep], human=h[rep], agent_prev=ap[rep], human_prev=hp[rep],
                  t=np.zeros(4 * K, np.int64), agent_score=np.zeros(4 * K), human_score=np.zeros(4 * K),
                  agent_home=parked[rep].copy(), outcome=np.zeros(4 * K, np.int64),
                  agent_home_t=np.full(4 * K, NONE, np.int64))
    big = cfg.with_(max_steps=10**9)
    nxt = advance(big, s, act[rep], k, illegal="stay")   # illegal human actions are never drawn
    running = nxt.outcome == RUNNING
    nidx = state_index(cfg, nxt.agent, nxt.human, nxt.agent_prev, nxt.human_prev, velocity=True)
    n_loc = np.where(running, local[np.minimum(nidx, len(local) - 1)], K)
    if (running & ((nidx >= len(local)) | (n_loc == K))).any():     # cannot happen: reachable is closed
        _CACHE[key] = (agent, humans, None)
        return None
    arr = nxt.agent_home & ~s.agent_home
    ev = (nxt.outcome.astype(np.int8) | (arr.astype(np.int8) << 2)).astype(np.int8)  # code | arrival<<2
    det = isinstance(thr, tuple)
    G = 1 if det else thr.shape[2]
    S = K + 1                                            # states per type (the last: finished)
    # tiled over the types: state (g, r) is g * S + r, its code 4 * (g * S + r)
    base = (np.arange(G) * S)[:, None]                   # (G, 1)
    next4 = np.zeros((G, S, 4), np.int64)
    next4[:, :K] = 4 * (base[:, :, None] + n_loc.reshape(K, 4)[None])
    next4[:, K] = 4 * (base + K)                         # finished stays finished
    ev_t = np.zeros((G, S, 4), np.int8)
    ev_t[:, :K] = ev.reshape(K, 4)
    sc_t = np.zeros((G, S, 4), complex)
    sc_t[:, :K] = (nxt.agent_score + 1j * nxt.human_score).reshape(K, 4)
    finished = np.zeros((G, S), bool)
    finished[:, K] = True
    start = int(local[state_index(cfg, *cfg.start, NONE, NONE, velocity=True)])
    tables = {"next": next4.ravel(), "ev": ev_t.ravel(), "score": sc_t.ravel(), "finished": finished.ravel(),
              "start4": 4 * (np.arange(G) * S + start), "groups": G}
    if det:
        ha = np.ones((G, S, 4), np.int64)                # indexed by the state code (4 * state)
        ha[:, :K, :] = thr[1][None, :, None]
        tables["human_action"] = ha.ravel()
    else:
        tables["thresholds"] = thr.reshape(thr.shape[0], 3, -1)   # indexed by the state (its code >> 2); read only
    _CACHE.clear()          # one pair at a time
    _CACHE[key] = (agent, humans, tables)
    return tables


def _groups(humans, B: int) -> np.ndarray:
    if isinstance(humans, Tabulated):
        return np.zeros(B, np.int64)
    g = np.asarray(humans.chain_groups(), np.int64)
    if g.shape != (B,):
        raise ValueError(f"chain_groups() gave {g.shape} types for a batch of {B}")
    return g


def run_chain(cfg: GridConfig, agent, humans, B: int, rng_humans: np.random.Generator, compact: bool = True,
              compact_div: int = 2):
    """(agent score, human score, outcome, steps, agent arrival step) arrays of B episodes of the reset
    ``humans``; the batch is compacted once more than 1/``compact_div`` of its rows have finished (the
    engine's schedule).  Events (an arrival, the end of a game) are written to the episodes' results as
    they happen, so a compaction carries only each row's state, scores and episode number."""
    tb = _tables(cfg, agent, humans)
    T = cfg.max_steps
    f_score = np.zeros(B, complex)
    f_outcome = np.zeros(B, np.int64)
    f_steps = np.zeros(B, np.int64)
    f_home = np.full(B, -1, np.int64)
    j4 = tb["start4"][_groups(humans, B)]
    sc = np.zeros(B, complex)
    idx = np.arange(B)
    finished = tb["finished"]
    stochastic = "thresholds" in tb
    if stochastic:
        thr = tb["thresholds"]
        t_last = thr.shape[0] - 1
    else:
        ha = tb["human_action"]
    nxt_t, sc_t, ev_t = tb["next"], tb["score"], tb["ev"]
    nd = 0                        # finished rows in the current batch
    for t in range(T):
        n = len(j4)
        if stochastic:
            # sample_legal's inverse CDF (the thresholds hold its last-legal guard, module doc)
            c0, c1, c2 = thr[min(t, t_last)]
            u = rng_humans.random(n)
            j = j4 >> 2
            k = (c0[j] < u).view(np.int8)
            k = k + (c1[j] < u).view(np.int8)
            k += (c2[j] < u).view(np.int8)
            jk = j4 + k
        else:
            jk = j4 + ha[j4]
        sc += sc_t[jk]
        ev = ev_t[jk]
        nz = np.flatnonzero(ev)
        if len(nz):
            e = ev[nz]
            rows = idx[nz]
            f_home[rows[(e & 4) != 0]] = t + 1
            c = e & 3
            fin = c != 0
            f_outcome[rows[fin]] = c[fin]
            f_steps[rows[fin]] = t + 1
            nd += int(np.count_nonzero(fin))
        j4 = nxt_t[jk]
        if t == T - 1:
            break
        if nd == n:
            break
        if compact and nd * compact_div > n:
            done = finished[j4 >> 2]
            f_score[idx[done]] = sc[done]
            keep = ~done
            j4, sc, idx = j4[keep], sc[keep], idx[keep]
            nd = 0
    f_score[idx] = sc
    still = idx[~finished[j4 >> 2]]             # still running at the cap: timeouts
    f_outcome[still] = TIMEOUT
    f_steps[still] = T
    return f_score.real.copy(), f_score.imag.copy(), f_outcome, f_steps, f_home


__all__ = ["run_chain", "chain_applies"]
