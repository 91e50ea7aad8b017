"""The engine's Markov-chain fast path: a deterministic tabulated agent against a tabulated human.

When both players are tabulated (:mod:`narrow_road.experiments.tabulate`) and the agent is
deterministic, a game is a Markov chain on the velocity state: the next state, both players' score
increments, the outcome and the agent's arrival depend only on (state, human action).  Those tables are
built once by calling :func:`narrow_road.grid.rules.advance` itself on every reachable state and every
human action - so the rules are exactly the rules - and the episodes are then stepped with a handful of
gathers per step.

:func:`run_chain` reproduces the engine's general loop (``narrow_road.experiments.engine.run_general``)
record-less, draw for draw (the same human uniforms per step and the same compaction schedule, which the
engine passes in as ``compact_div``), so it returns the same per-episode arrays; the engine chooses between
the two functions (:func:`chain_applies`).  This module sits below the engine and never imports it.
"""
from __future__ import annotations

import numpy as np

from narrow_road.experiments.tabulate import Tabulated
from narrow_road.grid.rules import (AGENT, HUMAN, NONE, RUNNING, TIMEOUT, GameState,
                                    GridConfig, advance)
from narrow_road.grid.states import n_states, reachable_velocity_states, state_index

_CACHE: dict = {}


def chain_applies(agent, humans, cfg: GridConfig) -> bool:
    """Both players tabulated, the agent deterministic and legal wherever the game can go."""
    if not (isinstance(agent, Tabulated) and isinstance(humans, Tabulated) and agent.deterministic):
        return False
    return _tables(cfg, agent, humans) is not None


def _tables(cfg: GridConfig, agent, humans):
    key = (id(agent), id(humans))
    hit = _CACHE.get(key)
    if hit is not None and hit[0] is agent and hit[1] is humans:
        return hit[2]
    a, h, ap, hp = reachable_velocity_states(cfg, include_parked=True)
    K = len(a)
    N = n_states(cfg, True)
    idx = state_index(cfg, a, h, ap, hp, velocity=True)
    act = agent.action[idx]
    parked = a == cfg.goal[AGENT]
    act = np.where(parked, 1, act)
    if (act < 0).any() or not cfg.legal[AGENT, a, np.clip(act, 0, 3)].all():
        _CACHE[key] = (agent, humans, None)
        return None
    if humans.deterministic:
        hact = humans.action[idx]
        if (hact < 0).any() or not cfg.legal[HUMAN, h, np.clip(hact, 0, 3)].all():
            _CACHE[key] = (agent, humans, None)
            return None
    # every (state, human action) pair through the rules
    rep = np.repeat(np.arange(K), 4)
    k = np.tile(np.arange(4), K)
    s = GameState(agent=a[rep], human=h[rep], agent_prev=ap[rep], human_prev=hp[rep],
                  t=np.zeros(4 * K, np.int64), agent_score=np.zeros(4 * K), human_score=np.zeros(4 * K),
                  agent_home=parked[rep].copy(), outcome=np.zeros(4 * K, np.int64),
                  agent_home_t=np.full(4 * K, NONE, np.int64))
    big = cfg.with_(max_steps=10**9)
    nxt = advance(big, s, act[rep], k, illegal="stay")   # illegal human actions are never drawn
    dummy = N                                             # absorbing row for finished games
    T_next = np.full(4 * (N + 1), dummy, np.int64)
    T_code = np.zeros(4 * (N + 1), np.int8)
    T_da = np.zeros(4 * (N + 1))
    T_dh = np.zeros(4 * (N + 1))
    T_arr = np.zeros(4 * (N + 1), bool)
    jk = idx[rep] * 4 + k
    running = nxt.outcome == RUNNING
    T_next[jk] = np.where(running, state_index(cfg, nxt.agent, nxt.human, nxt.agent_prev, nxt.human_prev,
                                               velocity=True), dummy)
    T_code[jk] = nxt.outcome
    T_da[jk] = nxt.agent_score
    T_dh[jk] = nxt.human_score
    T_arr[jk] = nxt.agent_home & ~s.agent_home
    T_ev = (T_code.astype(np.int8) | (T_arr.astype(np.int8) << 2)).astype(np.int8)   # events: code | arrival<<2
    tables = {"next": T_next, "code": T_code, "da": T_da, "dh": T_dh, "arr": T_arr, "ev": T_ev, "dummy": dummy,
              "start": int(state_index(cfg, *cfg.start, NONE, NONE, velocity=True))}
    if humans.deterministic:
        ha = np.full(N + 1, 1, np.int64)
        ha[:N] = np.where(humans.action >= 0, humans.action, 1)
        tables["human_action"] = ha
    else:
        cum = np.full((4, N + 1), 2.0)
        cum[:, :N] = humans.cum
        last = np.zeros(N + 1, np.int64)
        last[:N] = humans.last_legal
        tables["cum"], tables["last"] = cum, last
    _CACHE.clear()          # one pair at a time: the tables are a few MB
    _CACHE[key] = (agent, humans, tables)
    return tables


def run_chain(cfg: GridConfig, agent, humans, B: int, rng_humans: np.random.Generator, compact: bool = True,
              compact_div: int = 2):
    """(agent score, human score, outcome, steps, agent arrival step) arrays of B episodes; the batch is
    compacted once more than 1/``compact_div`` of its rows have finished (the engine's schedule)."""
    tb = _tables(cfg, agent, humans)
    T = cfg.max_steps
    f_agent, f_human = np.zeros(B), np.zeros(B)
    f_outcome = np.zeros(B, np.int64)
    f_steps = np.zeros(B, np.int64)
    f_home = np.full(B, -1, np.int64)
    j = np.full(B, tb["start"], np.int64)
    sa, sh = np.zeros(B), np.zeros(B)
    home = np.full(B, -1, np.int64)
    code_b = np.zeros(B, np.int8)
    steps_b = np.zeros(B, np.int64)
    idx = np.arange(B)
    dummy = tb["dummy"]
    stochastic = "cum" in tb
    if stochastic:
        c0, c1, c2, c3 = tb["cum"]
        last = tb["last"]
    nxt_t, da_t, dh_t, ev_t = tb["next"], tb["da"], tb["dh"], tb["ev"]
    nd = 0                        # finished rows in the current batch
    for t in range(T):
        n = len(j)
        if stochastic:
            # sample_legal's inverse CDF; the 4th threshold is implied by the min with the last legal action
            u = rng_humans.random(n)
            k = (c0[j] < u).view(np.int8).astype(np.int64)
            k += c1[j] < u
            k += c2[j] < u
            np.minimum(k, last[j], out=k)
        else:
            k = tb["human_action"][j]
        jk = j * 4
        jk += k
        sa += da_t[jk]
        sh += dh_t[jk]
        ev = ev_t[jk]
        nz = np.flatnonzero(ev)
        if len(nz):
            e = ev[nz]
            arr = (e & 4) != 0
            home[nz[arr]] = t + 1
            c = e & 3
            fin = c != 0
            code_b[nz[fin]] = c[fin]
            steps_b[nz[fin]] = t + 1
            nd += int(fin.sum())
        j = nxt_t[jk]
        if t == T - 1:
            break
        if nd == n:
            break
        if compact and nd * compact_div > n:
            done = j == dummy
            r = idx[done]
            f_agent[r], f_human[r], f_outcome[r], f_steps[r], f_home[r] = (
                sa[done], sh[done], code_b[done], steps_b[done], home[done])
            keep = ~done
            j, sa, sh, home, code_b, steps_b, idx = (x[keep] for x in (j, sa, sh, home, code_b, steps_b, idx))
            nd = 0
    # still running at the cap: timeouts
    still = j != dummy
    code_b = code_b.astype(np.int64)
    code_b[still] = TIMEOUT
    steps_b[still] = T
    f_agent[idx], f_human[idx], f_outcome[idx], f_steps[idx], f_home[idx] = sa, sh, code_b, steps_b, home
    return f_agent, f_human, f_outcome, f_steps, f_home


__all__ = ["run_chain", "chain_applies"]
