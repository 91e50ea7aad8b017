"""The agent's MDP: the grid game seen from the agent, with a human model inside the environment.

:func:`build_agent_mdp` enumerates the states reachable from the start (vectorised breadth-first
search over position pairs, then the velocity states that follow from them), asks the human model
once for P(human action | state) on all of them, and assembles a :class:`~narrow_road.planning.mdp.TabularMDP`
with the rules' move tables (``cfg.move``) and collision test (:func:`narrow_road.grid.rules.collides`:
a road / pull-over swap in one column is not a collision).  A state is ``(agent, human)`` without
velocity or ``(agent, human, agent_prev, human_prev)`` with velocity (previous cells ``NONE`` at the
start); the human model is queried with the previous cells (a non-velocity MDP queries with ``NONE``).
The agent's illegal actions are masked.  Both players move at once.

Rewards (``cfg.collision`` = -100, ``cfg.arrival`` = 30, ``cfg.step`` = -1 by default; remaining(X) is
X's shortest remaining path, ``cfg.remaining``):

``reward="paper"`` - the paper's Problem Specification, on transitions, gamma = 0.999:
  * collision: -100, the episode ends;
  * both arrive on the same step: 30, ends;
  * the agent arrives (the human has not): beta*30 + (1-beta)*(30 - remaining(human)), ends;
  * the human arrives (the agent has not): beta*(30 - remaining(agent)) + (1-beta)*30, ends;
  * any other step: -1.

``reward="seed"`` - the study's own implementation, reconstructed from its description; what it
changes against ``paper``:
  * rewards belong to *states* and are collected when the agent acts in the state: every
    non-terminal state carries -1 (so the start state's -1 is collected and each later reward is
    discounted one step more); a terminal state's value is its reward;
  * gamma = 0.995, and it is meant to be solved like the study did:
    ``solve(mdp, "vi-inplace", v0="R", tol=1e-4)`` (see :data:`SEED_SOLVE`);
  * terminal states: a collision (-100; one collision sink state), the agent on its destination with
    the human not (beta*30 + (1-beta)*(30 - remaining(human))), and both on their destinations
    (-1: "the agent's own later arrival scores -1");
  * the human's arrival does NOT end the episode and credits nobody: the human parks on its
    destination cell (an obstacle, it stays), the agent plays on at -1 per step until it arrives
    (scoring -1).  An agent waiting in the pull-over cell under the parked human can never get out,
    which is the paper's "beta = 0 agent ... achieves -1/(1-gamma)" remark.

States outside the MDP (the agent already parked, the human arrived in ``paper``, a state not
reachable by the rules) are handled by :class:`~narrow_road.planning.policy.SolvedPolicy`'s fallback.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from narrow_road.grid.rules import AGENT, HUMAN, N_ACTIONS, NONE, STAY, GridConfig, collides
from narrow_road.grid.states import state_index
from narrow_road.planning.beta import check_beta
from narrow_road.planning.mdp import TabularMDP
from narrow_road.planning.query import action_distribution

REWARDS = ("paper", "seed")
DEFAULT_GAMMA = {"paper": 0.999, "seed": 0.995}
SEED_SOLVE = {"method": "vi-inplace", "v0": "R", "tol": 1e-4, "self_loops": "keep", "order": "sweep"}


class BuildError(ValueError):
    """A request build_agent_mdp cannot honour (bad reward kind, model/representation mismatch)."""


@dataclass
class Successors:
    """All 16 joint-action outcomes of K states: arrays (K, 4, 4) indexed [state, agent act, human act]."""

    a2: np.ndarray
    h2: np.ndarray
    valid: np.ndarray
    crash: np.ndarray
    a_arr: np.ndarray
    h_arr: np.ndarray


def successors(cfg: GridConfig, a: np.ndarray, h: np.ndarray, human_parked: np.ndarray | None = None,
               agent_parked: np.ndarray | None = None) -> Successors:
    """Joint-action outcomes from cells ``a`` (agent) and ``h`` (human).  A parked player only stays."""
    a2 = np.broadcast_to(cfg.move[AGENT, a][:, :, None], (len(a), N_ACTIONS, N_ACTIONS))
    h2 = np.broadcast_to(cfg.move[HUMAN, h][:, None, :], (len(a), N_ACTIONS, N_ACTIONS))
    valid = (a2 >= 0) & (h2 >= 0)
    only_stay = np.zeros(N_ACTIONS, bool)
    only_stay[STAY] = True
    if human_parked is not None and human_parked.any():
        valid = valid & ~(human_parked[:, None, None] & ~only_stay[None, None, :])
    if agent_parked is not None and agent_parked.any():
        valid = valid & ~(agent_parked[:, None, None] & ~only_stay[None, :, None])
    A = a[:, None, None]
    H = h[:, None, None]
    crash = valid & collides(cfg, A, H, a2, h2)
    ga, gh = cfg.goal
    ok = valid & ~crash
    return Successors(a2, h2, valid, crash, ok & (a2 == ga), ok & (h2 == gh))


def reachable_pairs(cfg: GridConfig, reward: str = "paper") -> np.ndarray:
    """Dense indices ``agent * n_cells + human`` of the running position pairs reachable from the
    start (``paper``: neither has arrived; ``seed``: the agent has not arrived, the human may have
    and is then parked), in breadth-first order."""
    C = cfg.n_cells
    ga, gh = cfg.goal
    seen = np.zeros(C * C, bool)
    a0, h0 = cfg.start
    front = np.array([a0 * C + h0])
    seen[front] = True
    out = [front]
    while len(front):
        a, h = front // C, front % C
        parked = (h == gh) if reward == "seed" else None
        s = successors(cfg, a, h, human_parked=parked)
        cont = s.valid & ~s.crash & ~s.a_arr
        if reward == "paper":
            cont &= ~s.h_arr
        idx = np.unique((s.a2 * C + s.h2)[cont])
        front = idx[~seen[idx]]
        seen[front] = True
        if len(front):
            out.append(front)
    return np.concatenate(out)


def running_states(cfg: GridConfig, velocity: bool = True, reward: str = "paper"):
    """Cells (agent, human, agent_prev, human_prev) of the reachable running states, sorted by
    dense index; prev cells are NONE without velocity (and at the start)."""
    C = cfg.n_cells
    pairs = np.sort(reachable_pairs(cfg, reward))
    a, h = pairs // C, pairs % C
    if not velocity:
        none = np.full(len(a), NONE)
        return a, h, none, none.copy()
    gh = cfg.goal[1]
    parked = (h == gh) if reward == "seed" else None
    s = successors(cfg, a, h, human_parked=parked)
    cont = s.valid & ~s.crash & ~s.a_arr
    if reward == "paper":
        cont &= ~s.h_arr
    A = np.broadcast_to(a[:, None, None], cont.shape)[cont]
    H = np.broadcast_to(h[:, None, None], cont.shape)[cont]
    a0, h0 = cfg.start
    va = np.concatenate([[a0], s.a2[cont]])
    vh = np.concatenate([[h0], s.h2[cont]])
    vap = np.concatenate([[NONE], A])
    vhp = np.concatenate([[NONE], H])
    idx = state_index(cfg, va, vh, vap, vhp, velocity=True)
    _, first = np.unique(idx, return_index=True)
    return va[first], vh[first], vap[first], vhp[first]


def _csr_from_flat(n_rows, rows, cols, data, n_cols):
    """CSR from entries whose ``rows`` are non-decreasing (no duplicate (row, col) pairs)."""
    import scipy.sparse as sp  # scipy is heavy to import: loaded on first use
    indptr = np.zeros(n_rows + 1, np.int64)
    np.cumsum(np.bincount(rows, minlength=n_rows), out=indptr[1:])
    return sp.csr_matrix((data, cols, indptr), shape=(n_rows, n_cols))


def build_agent_mdp(cfg: GridConfig, human_model, beta: float = 1.0, velocity: bool = True,
                    reward: str = "paper", gamma: float | None = None) -> TabularMDP:
    """The agent's MDP against ``human_model`` (a LaplaceModel or any human-side Policy).  See the
    module doc for the two reward kinds.  ``info`` of the result holds the cells of every state,
    the sorted dense keys of the running states, and the build parameters."""
    import scipy.sparse as sp  # scipy is heavy to import: loaded on first use
    if reward not in REWARDS:
        raise BuildError(f"unknown reward {reward!r} (expected one of {', '.join(REWARDS)})")
    beta = check_beta(beta)
    gamma = DEFAULT_GAMMA[reward] if gamma is None else float(gamma)
    if not 0.0 < gamma <= 1.0:
        raise BuildError(f"gamma must be in (0, 1], got {gamma!r}")
    if not velocity and getattr(human_model, "velocity", False):
        raise BuildError("a velocity human model cannot be used in an MDP without velocity "
                         "(fit one with velocity=False / `fit --no-velocity`)")
    seed = reward == "seed"
    a, h, ap, hp = running_states(cfg, velocity, reward)
    K = len(a)
    ga, gh = cfg.goal
    keys = state_index(cfg, a, h, ap, hp, velocity=velocity)   # sorted by construction
    parked = (h == gh) if seed else np.zeros(K, bool)

    ph = np.zeros((K, N_ACTIONS))
    q = ~parked
    ph[q] = action_distribution(human_model, cfg, HUMAN, a[q], h[q], ap[q], hp[q])
    ph[parked, STAY] = 1.0

    s = successors(cfg, a, h, human_parked=parked)
    legal = cfg.legal[AGENT, a]
    p = np.where(s.valid, ph[:, None, :], 0.0) * legal[:, :, None]
    step, arr, coll = cfg.step, cfg.arrival, cfg.collision
    rem_a, rem_h = cfg.remaining[AGENT], cfg.remaining[HUMAN]
    K3 = np.broadcast_to(np.arange(K)[:, None, None], s.valid.shape)
    X3 = np.broadcast_to(np.arange(N_ACTIONS)[None, :, None], s.valid.shape)
    A3 = np.broadcast_to(a[:, None, None], s.valid.shape)
    H3 = np.broadcast_to(h[:, None, None], s.valid.shape)
    cont = (p > 0) & ~s.crash & ~s.a_arr & (~s.h_arr if not seed else True)
    nxt_a, nxt_h = s.a2[cont], s.h2[cont]
    if velocity:
        nxt_key = state_index(cfg, nxt_a, nxt_h, A3[cont], H3[cont], velocity=True)
    else:
        nxt_key = state_index(cfg, nxt_a, nxt_h, velocity=False)
    col = np.searchsorted(keys, nxt_key)
    rows = K3[cont] * N_ACTIONS + X3[cont]

    info = dict(kind="agent", cfg=cfg, velocity=velocity, reward=reward, beta=beta, gamma=gamma,
                n_running=K, keys=keys, cells=(a, h, ap, hp))
    if not seed:
        r = np.full(s.valid.shape, step)
        r = np.where(s.h_arr, beta * (arr + step * rem_a[np.maximum(s.a2, 0)]) + (1 - beta) * arr, r)
        r = np.where(s.a_arr, beta * arr + (1 - beta) * (arr + step * rem_h[np.maximum(s.h2, 0)]), r)
        r = np.where(s.a_arr & s.h_arr, arr, r)
        r = np.where(s.crash, coll, r)
        R = (p * r).sum(axis=2)
        P = _csr_from_flat(K * N_ACTIONS, rows, col, p[cont], K)
        return TabularMDP(P, R, legal, gamma, start=_start_index(cfg, keys, velocity), info=info,
                          blocks=progress_blocks(cfg, a, h), blocks_dag=True)

    # seed: explicit terminal states - arrival states after the running ones, then the collision sink
    arrive = (p > 0) & s.a_arr
    ta, th = s.a2[arrive], s.h2[arrive]
    if velocity:
        tkey = state_index(cfg, ta, th, A3[arrive], H3[arrive], velocity=True)
    else:
        tkey = state_index(cfg, ta, th, velocity=False)
    tkeys, tfirst = np.unique(tkey, return_index=True)
    T = len(tkeys)
    S = K + T + 1
    sink = S - 1
    crash = (p > 0) & s.crash
    all_rows = np.concatenate([rows, (K3[arrive] * N_ACTIONS + X3[arrive]), K3[crash] * N_ACTIONS + X3[crash]])
    all_cols = np.concatenate([col, K + np.searchsorted(tkeys, tkey), np.full(int(crash.sum()), sink)])
    all_p = np.concatenate([p[cont], p[arrive], p[crash]])
    order = np.argsort(all_rows, kind="stable")
    crash_p = sp.coo_matrix((all_p[order], (all_rows[order], all_cols[order])), shape=(S * N_ACTIONS, S)).tocsr()
    P = crash_p  # coo -> csr sums duplicates (several human moves into the sink)
    R = np.zeros((S, N_ACTIONS))
    R[:K] = np.where(legal, step, 0.0)
    term = np.zeros(S, bool)
    term[K:] = True
    tv = np.zeros(S)
    th_f = th[tfirst]
    tv[K:K + T] = np.where(th_f == gh, step, beta * arr + (1 - beta) * (arr + step * rem_h[th_f]))
    tv[sink] = coll
    L = np.zeros((S, N_ACTIONS), bool)
    L[:K] = legal
    info.update(terminal_keys=tkeys, terminal_cells=(ta[tfirst], th_f), sink=sink)
    return TabularMDP(P, R, L, gamma, start=_start_index(cfg, keys, velocity), terminal=term,
                      terminal_value=tv, info=info, blocks=progress_blocks(cfg, a, h), blocks_dag=True)


def progress_blocks(cfg: GridConfig, a: np.ndarray, h: np.ndarray) -> list[np.ndarray]:
    """States grouped by the columns both players have travelled, (agent progress, human progress),
    highest total first.  Neither progress ever decreases along a move, so each block leads only to
    itself and to earlier blocks (blocks of one total never lead into each other and are solved
    together): the MDP is solved exactly in one pass (see :func:`narrow_road.planning.mdp.solve`)."""
    pa, ph = cfg.progress(AGENT, a), cfg.progress(HUMAN, h)
    key = (pa + ph) * cfg.n * cfg.n + pa * cfg.n + ph
    order = np.argsort(-key, kind="stable")
    cuts = np.flatnonzero(np.diff(key[order])) + 1
    return np.split(order, cuts)


def _start_index(cfg, keys, velocity):
    a0, h0 = cfg.start
    k = state_index(cfg, a0, h0, NONE, NONE, velocity=velocity)
    return int(np.searchsorted(keys, k))
