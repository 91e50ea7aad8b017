"""Exact expected web-game scores of any agent policy against a human model (the paper's prediction).

The two players define a Markov chain on the game's running states (with velocity: both cells and
both previous cells; the agent may be parked on its destination).  :func:`evaluate` enumerates the
states reached from the start with positive probability (breadth-first, each layer's new states
queried in one batch: ``action_probs`` of a stochastic policy, else ``act`` once, one-hot), and scores
every step exactly like :func:`narrow_road.grid.rules.advance`: the human pays ``step`` per step and
gets ``arrival`` on arrival; the agent pays ``step`` until it arrives (+``arrival``) and then parks; when
the human arrives first the agent is credited ``step * remaining(agent) + arrival``; a collision costs
both ``collision``.  Expected totals are then a sparse linear solve ``(I - Q) x = r``.

Infinite games: if some reached state cannot end (a loop both policies keep to with probability 1),
``(I - Q)`` is singular and the uncapped expectation is minus infinity.  Then (or when ``horizon`` is
given) the chain is iterated for ``horizon`` steps (default ``cfg.max_steps``, the simulator's step cap),
which is exact for the capped game, and the probability of reaching the cap is ``timeout_prob``.

Policies are asked with ``t = 0`` (see :mod:`narrow_road.planning.query`): exact for Markov policies
of the state; a policy with memory is evaluated as its Markov restriction.  ``velocity=False``
evaluates on position pairs, asking with NONE previous cells - exact only for policies that ignore
the previous cells (the paper's "prediction without velocity").
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from narrow_road.grid.rules import AGENT, HUMAN, N_ACTIONS, NONE, GridConfig
from narrow_road.grid.states import n_states, state_index
from narrow_road.planning.build import successors
from narrow_road.planning.query import action_distribution


@dataclass
class Prediction:
    """Expected scores of one game (web-game scoring).  ``horizon`` None: uncapped, exact;
    an int: the game capped at that many steps (``timeout_prob`` is the mass reaching the cap)."""

    agent_score: float
    human_score: float
    welfare: float
    collision_prob: float
    arrival_prob: float          # the human reached its destination
    timeout_prob: float
    expected_steps: float
    states: int
    horizon: int | None
    velocity: bool

    @property
    def agent(self):
        return self.agent_score

    @property
    def human(self):
        return self.human_score


MAX_HORIZON = 100_000   # steps of the iterated chain (each a sparse product)


def _enumerate(cfg, agent_policy, human_model, velocity, rng):
    """BFS over positive-probability transitions.  Returns per-state cells and the (K, 4, 4) joint
    action probabilities plus the successor bookkeeping."""
    ga, gh = cfg.goal
    a0, h0 = cfg.start
    N = n_states(cfg, velocity)
    use_dense = N <= 20_000_000
    seen = np.zeros(N, bool) if use_dense else None
    seen_set = set() if not use_dense else None
    cur = (np.array([a0]), np.array([h0]), np.array([NONE]), np.array([NONE]))
    k0 = int(state_index(cfg, a0, h0, NONE, NONE, velocity=velocity))
    if use_dense:
        seen[k0] = True
    else:
        seen_set.add(k0)
    layers = []
    while len(cur[0]):
        a, h, ap, hp = cur
        home = a == ga
        pa = np.zeros((len(a), N_ACTIONS))
        q = ~home
        if q.any():
            pa[q] = action_distribution(agent_policy, cfg, AGENT, a[q], h[q], ap[q], hp[q], rng)
        pa[home, 1] = 1.0  # parked: stay
        ph = action_distribution(human_model, cfg, HUMAN, a, h, ap, hp, rng)
        s = successors(cfg, a, h, agent_parked=home)
        p = pa[:, :, None] * ph[:, None, :] * s.valid
        layers.append((a, h, ap, hp, home, s, p))
        cont = (p > 0) & ~s.crash & ~s.h_arr
        na, nh = s.a2[cont], s.h2[cont]
        if velocity:
            nap = np.broadcast_to(a[:, None, None], cont.shape)[cont]
            nhp = np.broadcast_to(h[:, None, None], cont.shape)[cont]
        else:
            nap = nhp = np.full(len(na), NONE)
        idx = state_index(cfg, na, nh, nap, nhp, velocity=velocity)
        idx, first = np.unique(idx, return_index=True)
        if use_dense:
            new = ~seen[idx]
            seen[idx[new]] = True
        else:
            new = np.array([i not in seen_set for i in idx.tolist()], bool)
            seen_set.update(idx[new].tolist())
        f = first[new]
        cur = (na[f], nh[f], nap[f], nhp[f])
    return layers


def evaluate(cfg: GridConfig, agent_policy, human_model, velocity: bool = True, *,
             horizon: int | None = None, rng: np.random.Generator | None = None) -> Prediction:
    """Exact expected scores of ``agent_policy`` (agent side) against ``human_model`` (human side)."""
    from scipy.sparse.linalg import splu  # scipy is heavy to import: loaded on first use
    import scipy.sparse as sp  # scipy is heavy to import: loaded on first use
    rng = np.random.default_rng(0) if rng is None else rng
    layers = _enumerate(cfg, agent_policy, human_model, velocity, rng)
    cat = lambda i: np.concatenate([L[i] for L in layers])  # noqa: E731
    a, h, ap, hp, home = (cat(i) for i in range(5))
    p = np.concatenate([L[6] for L in layers])
    s_a2 = np.concatenate([L[5].a2 for L in layers])
    s_h2 = np.concatenate([L[5].h2 for L in layers])
    crash = np.concatenate([L[5].crash for L in layers])
    h_arr = np.concatenate([L[5].h_arr for L in layers])
    K = len(a)
    keys = state_index(cfg, a, h, ap, hp, velocity=velocity)
    order = np.argsort(keys)
    skeys = keys[order]

    ga = cfg.goal[0]
    step, arr, coll = cfg.step, cfg.arrival, cfg.collision
    rem_a = cfg.remaining[AGENT]
    ok = ~crash
    a_arr = ok & ~home[:, None, None] & (s_a2 == ga)
    credit = h_arr & ~(home[:, None, None] | a_arr)
    r_h = step + coll * crash + arr * h_arr
    r_a = (step * ~home)[:, None, None] + coll * crash + arr * a_arr + credit * (step * rem_a[np.maximum(s_a2, 0)] + arr)
    rA = (p * r_a).sum(axis=(1, 2))
    rH = (p * r_h).sum(axis=(1, 2))
    pc = (p * crash).sum(axis=(1, 2))
    parr = (p * h_arr).sum(axis=(1, 2))

    cont = (p > 0) & ~crash & ~h_arr
    K3 = np.broadcast_to(np.arange(K)[:, None, None], cont.shape)[cont]
    na, nh = s_a2[cont], s_h2[cont]
    if velocity:
        nk = state_index(cfg, na, nh, np.broadcast_to(a[:, None, None], cont.shape)[cont],
                         np.broadcast_to(h[:, None, None], cont.shape)[cont], velocity=True)
    else:
        nk = state_index(cfg, na, nh, velocity=False)
    col = order[np.searchsorted(skeys, nk)]
    Q = sp.csr_matrix((p[cont], (K3, col)), shape=(K, K))
    exit_p = 1.0 - np.asarray(Q.sum(axis=1)).ravel()
    R = np.stack([rA, rH, pc, parr, np.ones(K)], axis=1)

    if horizon is None and _terminates(Q, exit_p):
        M = (sp.identity(K, format="csc") - Q).tocsc()
        x = splu(M).solve(R)[0]
        out, timeout, used = x, 0.0, None
    else:
        H = int(cfg.max_steps if horizon is None else horizon)
        if not 1 <= H <= MAX_HORIZON:
            raise ValueError(f"horizon must be in 1..{MAX_HORIZON} steps, got {horizon!r}")
        d = np.zeros(K)
        d[0] = 1.0
        out = np.zeros(5)
        QT = Q.T.tocsr()
        for _ in range(H):
            out += d @ R
            d = QT @ d
        timeout, used = float(d.sum()), H
    return Prediction(float(out[0]), float(out[1]), float(out[0] + out[1]), float(out[2]), float(out[3]),
                      float(timeout), float(out[4]), K, used, velocity)


def _terminates(Q: "scipy.sparse.csr_matrix", exit_p: np.ndarray) -> bool:
    """True iff every state can reach an exit (then I - Q is invertible)."""
    from scipy.sparse.csgraph import breadth_first_order  # scipy is heavy to import: loaded on first use
    import scipy.sparse as sp  # scipy is heavy to import: loaded on first use
    K = Q.shape[0]
    exits = np.flatnonzero(exit_p > 1e-12)
    if not len(exits):
        return False
    # reverse reachability from the exits: add a super-source node K pointing at every exit
    QT = Q.T.tocsr()
    src = sp.csr_matrix((np.ones(len(exits)), (np.full(len(exits), K), exits)), shape=(K + 1, K + 1))
    G = sp.bmat([[QT, None], [None, sp.csr_matrix((1, 1))]]).tocsr() + src
    reach = breadth_first_order(G, K, directed=True, return_predecessors=False)
    return len(reach) == K + 1
