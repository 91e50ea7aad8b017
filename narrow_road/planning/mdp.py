"""A generic tabular MDP with sparse transitions, and its solvers.

:class:`TabularMDP` holds ``S`` states and ``A`` (= 4) actions: one ``(S*A, S)`` CSR matrix ``P`` whose
row ``s*A + a`` is the (possibly sub-stochastic) distribution of the next state after action ``a`` in
``s`` - missing mass means the episode ended on that step - the expected immediate reward ``R``
``(S, A)``, a legal-action mask, a terminal mask with each terminal state's fixed value, ``gamma`` and
the start state.  The Bellman optimality equation it defines is

    V(s) = max_{a legal} R(s, a) + gamma * sum_s' P(s' | s, a) V(s')      (s not terminal)
    V(s) = terminal_value(s)                                             (s terminal)

:func:`solve` solves it with

* ``"vi"``  - synchronous value iteration: one sparse mat-vec per sweep;
* ``"vi-inplace"`` - in-place (Gauss-Seidel) value iteration by *ordered block sweeps*: the states
  are grouped into blocks (by default the breadth-first layers from the start, swept from the
  farthest layer back to the start); each block is updated with the values already updated in
  this sweep;
* ``"exact"`` - policy iteration with exact policy evaluation by a sparse LU solve
  (``scipy.sparse.linalg.splu``), warm-started from a few in-place sweeps.

Two exact speed-ups (on by default, see :func:`solve`): each action's self-loop ("both stay") is
folded into it in closed form, which leaves the optimal values unchanged; and an MDP whose blocks
form a DAG (``blocks_dag``: block i leads only to earlier blocks and itself - the grid game's
progress levels, :func:`narrow_road.planning.build.progress_blocks`) is solved in one pass over the
blocks, each to the end (``exact``: policy iteration inside the block; ``vi-inplace``: in-place
iteration of the block to ``tol``).  ``order="sweep", self_loops="keep"`` gives the plain sweeps.
All three agree to 1e-6 (tests/test_planning_solvers.py).  Illegal actions get Q = -inf.
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

N_A = 4
METHODS = ("exact", "vi", "vi-inplace")


class MDPError(ValueError):
    """An inconsistent MDP or solver request; the message names the field."""


@dataclass
class TabularMDP:
    P: "scipy.sparse.csr_matrix"     # (S*A, S) row s*A+a -> next-state distribution
    R: np.ndarray                    # (S, A) expected immediate reward
    legal: np.ndarray                # (S, A) bool
    gamma: float
    start: int = 0
    terminal: np.ndarray | None = None        # (S,) bool
    terminal_value: np.ndarray | None = None  # (S,) value of terminal states (0 where None)
    blocks: list[np.ndarray] | None = None    # sweep order of vi-inplace (default: reverse BFS layers)
    blocks_dag: bool = False                  # True: block i only leads to blocks < i and itself
    info: dict = field(default_factory=dict)  # builder's extras (cells of each state, reward kind...)

    def __post_init__(self):
        import scipy.sparse as sp  # scipy is heavy to import: loaded on first use
        self.R = np.asarray(self.R, dtype=np.float64)
        if self.R.ndim != 2:
            raise MDPError(f"R must be (S, A), got shape {self.R.shape}")
        S, A = self.R.shape
        self.legal = np.asarray(self.legal, dtype=bool)
        if self.legal.shape != (S, A):
            raise MDPError(f"legal must have shape {(S, A)}, got {self.legal.shape}")
        if not sp.issparse(self.P):
            self.P = sp.csr_matrix(self.P)
        self.P = sp.csr_matrix(self.P, dtype=np.float64)
        if self.P.shape != (S * A, S):
            raise MDPError(f"P must have shape {(S * A, S)} (rows s*A+a), got {self.P.shape}")
        if not (0.0 < float(self.gamma) <= 1.0):
            raise MDPError(f"gamma must be in (0, 1], got {self.gamma!r}")
        self.gamma = float(self.gamma)
        if not 0 <= int(self.start) < S:
            raise MDPError(f"start state {self.start} out of range 0..{S - 1}")
        self.terminal = np.zeros(S, bool) if self.terminal is None else np.asarray(self.terminal, bool)
        tv = np.zeros(S) if self.terminal_value is None else np.asarray(self.terminal_value, np.float64)
        self.terminal_value = np.where(self.terminal, tv, 0.0)
        nonterm_no_action = ~self.terminal & ~self.legal.any(axis=1)
        if nonterm_no_action.any():
            raise MDPError(f"state {int(np.flatnonzero(nonterm_no_action)[0])} is not terminal but has no legal action")
        rs = np.asarray(self.P.sum(axis=1)).ravel()
        if (rs > 1 + 1e-9).any() or (self.P.data < -1e-15).any():
            raise MDPError("P rows must be (sub-)probability distributions")

    @property
    def n_states(self) -> int:
        return self.R.shape[0]

    @property
    def n_actions(self) -> int:
        return self.R.shape[1]

    @classmethod
    def from_per_action(cls, P_list, R, legal, gamma, **kw) -> "TabularMDP":
        """Build from one (S, S) sparse matrix per action."""
        import scipy.sparse as sp  # scipy is heavy to import: loaded on first use
        A = len(P_list)
        S = P_list[0].shape[0]
        stacked = sp.vstack([sp.csr_matrix(p) for p in P_list]).tocsr()   # row a*S + s
        perm = (np.arange(A)[None, :] * S + np.arange(S)[:, None]).ravel()   # row s*A+a <- a*S+s
        return cls(stacked[perm], R, legal, gamma, **kw)

    def P_action(self, a: int) -> "scipy.sparse.csr_matrix":
        """(S, S) transitions of action ``a``."""
        return self.P[a::self.n_actions]

    def q_values(self, V: np.ndarray) -> np.ndarray:
        """(S, A) one-step look-ahead values; -inf for illegal actions."""
        Q = self.R + self.gamma * (self.P @ V).reshape(self.R.shape)
        return np.where(self.legal, Q, -np.inf)

    def layers(self) -> list[np.ndarray]:
        """Breadth-first layers of the states from the start (unreachable states last, one block)."""
        import scipy.sparse as sp  # scipy is heavy to import: loaded on first use
        S = self.n_states
        adj = sp.csr_matrix((np.ones(self.P.nnz, bool), self.P.indices, self.P.indptr), shape=self.P.shape)
        # state -> state adjacency: collapse the A rows of each state
        rows = np.repeat(np.arange(self.P.shape[0]) // self.n_actions, np.diff(adj.indptr))
        G = sp.csr_matrix((np.ones(len(rows), bool), (rows, adj.indices)), shape=(S, S))
        level = np.full(S, -1)
        front = np.array([self.start])
        level[self.start] = 0
        d = 0
        out = []
        while len(front):
            out.append(front)
            d += 1
            nxt = np.unique(G[front].indices)
            nxt = nxt[level[nxt] < 0]
            level[nxt] = d
            front = nxt
        rest = np.flatnonzero(level < 0)
        if len(rest):
            out.append(rest)
        return out


@dataclass
class Solution:
    """A solved MDP: optimal values V (S,), Q (S, A) (-inf illegal), greedy policy (S,) (ties to the
    lowest action code), sweeps / policy-iteration steps, last change, wall time."""

    V: np.ndarray
    Q: np.ndarray
    policy: np.ndarray
    method: str
    iterations: int
    delta: float
    seconds: float
    converged: bool = True

    def start_value(self, mdp: TabularMDP) -> float:
        return float(self.V[mdp.start])


def _greedy(mdp: TabularMDP, V: np.ndarray):
    Q = mdp.q_values(V)
    Q[mdp.terminal] = np.where(mdp.legal[mdp.terminal], mdp.terminal_value[mdp.terminal, None], -np.inf)
    pol = np.argmax(Q, axis=1)
    return Q, pol


def _prepared(mdp: TabularMDP, eliminate: bool):
    """(Rn, Pn) with V <- max_a Rn + Pn V the Bellman update.  ``eliminate``: fold each action's
    self-loop into it exactly - Q(s,a) = R + g p V(s) + g O  has, for fixed O, the fixed point
    (R + g O) / (1 - g p), and the max of such increasing maps with slope < 1 is fixed at the max of
    their fixed points, so the optimal V is unchanged while loops of "stay" cost no sweeps."""
    import scipy.sparse as sp  # scipy is heavy to import: loaded on first use
    key = ("_prep", eliminate)
    if key in mdp.info:
        return mdp.info[key]
    S, A = mdp.R.shape
    neg = np.where(mdp.legal, 0.0, -np.inf)
    P = mdp.P
    if not eliminate:
        out = (mdp.R + neg, (mdp.gamma * P).tocsr())
    else:
        rows = np.repeat(np.arange(S * A), np.diff(P.indptr))
        own = P.indices == rows // A
        p_self = np.zeros(S * A)
        np.add.at(p_self, rows[own], P.data[own])
        with np.errstate(divide="ignore", invalid="ignore"):
            c = 1.0 / (1.0 - mdp.gamma * p_self)
        data = np.where(own, 0.0, P.data * mdp.gamma * c[rows])
        Pn = sp.csr_matrix((data, P.indices.copy(), P.indptr.copy()), shape=P.shape)
        Pn.eliminate_zeros()
        with np.errstate(invalid="ignore"):
            Rn = mdp.R * c.reshape(S, A) + neg
        out = (np.where(mdp.legal, Rn, -np.inf), Pn)
    mdp.info[key] = out
    return out


def _vi_sync(mdp, V, tol, max_iter, eliminate=True):
    term, tv = mdp.terminal, mdp.terminal_value
    Rn, Pn = _prepared(mdp, eliminate)
    shape = Rn.shape
    has_term = bool(term.any())
    delta = np.inf
    it = 0
    for it in range(1, max_iter + 1):
        Vn = (Rn + (Pn @ V).reshape(shape)).max(axis=1)
        if has_term:
            Vn[term] = tv[term]
        delta = float(np.max(np.abs(Vn - V))) if len(V) else 0.0
        V = Vn
        if delta < tol:
            break
    return V, it, delta


def _blocks(mdp: TabularMDP, eliminate: bool = True):
    key = ("_blocks", eliminate)
    cache = mdp.info.get(key)
    if cache is not None:
        return cache
    order = mdp.blocks if mdp.blocks is not None else mdp.layers()[::-1]
    Rn, Pn = _prepared(mdp, eliminate)
    A = mdp.n_actions
    blocks = []
    for b in order:
        b = np.asarray(b, np.int64)
        b = b[~mdp.terminal[b]]
        if not len(b):
            continue
        rows = (b[:, None] * A + np.arange(A)).ravel()
        blocks.append((b, Pn[rows], Rn[b]))
    mdp.info[key] = blocks
    return blocks


def _vi_inplace(mdp, V, tol, max_iter, eliminate=True):
    blocks = _blocks(mdp, eliminate)
    V = V.copy()
    V[mdp.terminal] = mdp.terminal_value[mdp.terminal]
    delta, it = np.inf, 0
    for it in range(1, max_iter + 1):
        delta = 0.0
        for b, Pb, Rb in blocks:
            vb = (Rb + (Pb @ V).reshape(Rb.shape)).max(axis=1)
            d = float(np.max(np.abs(vb - V[b])))
            if d > delta:
                delta = d
            V[b] = vb
        if delta < tol:
            break
    return V, it, delta


_DENSE_BLOCK = 64   # blocks up to this size are solved batched and dense; larger ones by sparse LU


@dataclass
class _Stage:
    """Blocks that do not lead into each other, solved together: padded to (k blocks, m states)."""

    states: np.ndarray      # (n,) global state ids
    slot: np.ndarray        # (n,) flat padded position q*m + p
    k: int
    m: int
    c_base: np.ndarray      # (k, m, A) rewards, -inf for illegal / padding (padding: 0 for action 0)
    out: tuple              # (flat row index into (k, m, A), column, value) of entries leaving the stage
    M: object               # dense (k, m*A, m) in-block transitions, or a list of sparse blocks


def _dag_stages(mdp: TabularMDP, eliminate: bool) -> list[_Stage]:
    import scipy.sparse as sp  # scipy is heavy to import: loaded on first use
    key = ("_dag", eliminate)
    if key in mdp.info:
        return mdp.info[key]
    Rn, Pn = _prepared(mdp, eliminate)
    S, A = mdp.R.shape
    blocks = [b[~mdp.terminal[b]] for b in (np.asarray(x, np.int64) for x in mdp.blocks)]
    blocks = [b for b in blocks if len(b)]
    blk = np.full(S, -1)
    pos = np.zeros(S, np.int64)
    for i, b in enumerate(blocks):
        if (blk[b] >= 0).any():
            raise MDPError("a state appears in two blocks")
        blk[b] = i
        pos[b] = np.arange(len(b))
    if ((blk < 0) & ~mdp.terminal).any():
        raise MDPError(f"state {int(np.flatnonzero((blk < 0) & ~mdp.terminal)[0])} is in no block")
    rows = np.repeat(np.arange(S * A), np.diff(Pn.indptr))
    cols, vals = Pn.indices, Pn.data
    rb, cb = blk[rows // A], blk[cols]
    keep = rb >= 0
    rows, cols, vals, rb, cb = rows[keep], cols[keep], vals[keep], rb[keep], cb[keep]
    nB = len(blocks)
    # which blocks each block leads into (other than itself); group consecutive independent blocks
    edge = (rb != cb) & (cb >= 0)
    if (cb[edge] > rb[edge]).any():
        raise MDPError("blocks_dag is set but a block leads into a later block")
    e = np.unique(rb[edge] * nB + cb[edge])
    tgt_of = np.split(e % nB, np.searchsorted(e // nB, np.arange(1, nB)))
    stage_of = np.zeros(nB, np.int64)
    cur, members = 0, set()
    for j in range(nB):
        if members.intersection(tgt_of[j].tolist()):
            cur += 1
            members = set()
        stage_of[j] = cur
        members.add(j)
    order = np.argsort(stage_of[rb], kind="stable")
    rows, cols, vals, rb, cb = rows[order], cols[order], vals[order], rb[order], cb[order]
    bounds = np.searchsorted(stage_of[rb], np.arange(cur + 2))
    stages = []
    for st in range(cur + 1):
        ids = np.flatnonzero(stage_of == st)
        sizes = np.array([len(blocks[j]) for j in ids])
        k, m = len(ids), int(sizes.max())
        q_of = np.zeros(nB, np.int64)
        q_of[ids] = np.arange(k)
        states = np.concatenate([blocks[j] for j in ids])
        slot = q_of[blk[states]] * m + pos[states]
        c_base = np.full((k * m, A), -np.inf)
        c_base[:, 0] = 0.0
        c_base[slot] = Rn[states]
        sl = slice(bounds[st], bounds[st + 1])
        r, c, v, rbs, cbs = rows[sl], cols[sl], vals[sl], rb[sl], cb[sl]
        srow = q_of[rbs] * m + pos[r // A]          # padded row state
        flat_row = srow * A + r % A
        inside = cbs == rbs
        out = (flat_row[~inside], c[~inside], v[~inside])
        if m <= _DENSE_BLOCK:
            M = np.zeros((k, m * A, m))
            np.add.at(M, (q_of[rbs[inside]], pos[r[inside] // A] * A + r[inside] % A, pos[c[inside]]), v[inside])
        else:
            M = []
            for j in ids:
                sel = inside & (rbs == j)
                M.append(sp.csr_matrix((v[sel], (pos[r[sel] // A] * A + r[sel] % A, pos[c[sel]])),
                                       shape=(m * A, m)))
        stages.append(_Stage(states, slot, k, m, c_base.reshape(k, m, A), out, M))
    mdp.info[key] = stages
    return stages


def _stage_exact(st: _Stage, c: np.ndarray, tol: float, max_iter: int = 1000):
    """Policy iteration on all blocks of a stage at once (batched dense solves)."""
    k, m, A = c.shape
    pol = np.argmax(c, axis=2)
    M4 = st.M.reshape(k, m, A, m)
    kk = np.arange(k)[:, None]
    ii = np.arange(m)[None, :]
    eye = np.eye(m)
    it = 0
    for it in range(1, max_iter + 1):
        Vb = np.linalg.solve(eye - M4[kk, ii, pol], c[kk, ii, pol][:, :, None])[:, :, 0]
        Q = c + (st.M @ Vb[:, :, None]).reshape(k, m, A)
        cur = Q[kk, ii, pol]
        better = Q.max(axis=2) > cur + tol * np.maximum(1.0, np.abs(cur))
        if not better.any():
            break
        pol = np.where(better, np.argmax(Q, axis=2), pol)
    return Vb, it


def _sparse_block_exact(M, c, tol, max_iter=1000):
    """Policy iteration on one block with sparse LU (blocks too large to batch densely)."""
    from scipy.sparse.linalg import splu  # scipy is heavy to import: loaded on first use
    import scipy.sparse as sp  # scipy is heavy to import: loaded on first use
    nb, A = c.shape
    pol = np.argmax(c, axis=1)
    ar = np.arange(nb)
    for it in range(1, max_iter + 1):
        Vb = splu((sp.identity(nb, format="csc") - M[ar * A + pol]).tocsc()).solve(c[ar, pol])
        Q = c + (M @ Vb).reshape(nb, A)
        cur = Q[ar, pol]
        better = Q.max(axis=1) > cur + tol * np.maximum(1.0, np.abs(cur))
        if not better.any():
            return Vb, it
        pol = np.where(better, np.argmax(Q, axis=1), pol)
    return Vb, max_iter


def _solve_dag(mdp, V, method, tol, max_iter, eliminate):
    """One pass over the stages in order, each solved to the end (exact PI, or in-place VI to tol)."""
    V = V.copy()
    V[mdp.terminal] = mdp.terminal_value[mdp.terminal]
    A = mdp.n_actions
    total, delta = 0, 0.0
    for st in _dag_stages(mdp, eliminate):
        k, m = st.k, st.m
        fr, oc, ov = st.out
        c = st.c_base + np.bincount(fr, weights=ov * V[oc], minlength=k * m * A).reshape(k, m, A)
        dense = not isinstance(st.M, list)
        if method == "exact" and dense:
            Vb, it = _stage_exact(st, c, tol)
        elif method == "exact":
            Vb = np.zeros((k, m))
            it = 0
            for q in range(k):
                Vb[q], i = _sparse_block_exact(st.M[q], c[q], tol)
                it = max(it, i)
        else:
            Vb = np.zeros(k * m)
            Vb[st.slot] = np.where(np.isfinite(V[st.states]), V[st.states], 0.0)
            Vb = Vb.reshape(k, m)
            d, it = np.inf, 0
            while d >= tol and it < max_iter:
                it += 1
                if dense:
                    MV = (st.M @ Vb[:, :, None]).reshape(k, m, A)
                else:
                    MV = np.stack([(st.M[q] @ Vb[q]).reshape(m, A) for q in range(k)])
                Vn = (c + MV).max(axis=2)
                d = float(np.max(np.abs(Vn - Vb)))
                Vb = Vn
            delta = max(delta, d)
        total = max(total, it)
        V[st.states] = Vb.reshape(-1)[st.slot]
    return V, total, delta


def policy_values(mdp: TabularMDP, policy: np.ndarray) -> np.ndarray:
    """Exact values of a deterministic policy (S,) by one sparse LU solve."""
    from scipy.sparse.linalg import splu  # scipy is heavy to import: loaded on first use
    import scipy.sparse as sp  # scipy is heavy to import: loaded on first use
    S, A = mdp.R.shape
    rows = np.arange(S) * A + policy
    Ppi = mdp.P[rows]
    r = mdp.R[np.arange(S), policy]
    term = mdp.terminal
    if term.any():
        keep = sp.diags((~term).astype(float))
        Ppi = keep @ Ppi
        r = np.where(term, mdp.terminal_value, r)
    M = (sp.identity(S, format="csc") - mdp.gamma * Ppi).tocsc()
    try:
        return splu(M).solve(r)
    except RuntimeError as e:  # singular: gamma = 1 with a policy that never ends
        raise MDPError(f"policy evaluation is singular ({e}); use gamma < 1") from None


def _policy_iteration(mdp, V, max_iter, tol):
    Q, pol = _greedy(mdp, V)
    it = 0
    delta = np.inf
    for it in range(1, max_iter + 1):
        V = policy_values(mdp, pol)
        Q, new = _greedy(mdp, V)
        # keep the current action unless another is better by more than round-off
        nt = ~mdp.terminal
        cur = np.where(nt, Q[np.arange(len(pol)), pol], 0.0)
        best = np.where(nt, Q.max(axis=1), 0.0)
        better = best > cur + tol * np.maximum(1.0, np.abs(cur))
        delta = float(np.max(best - cur)) if len(cur) else 0.0
        if not better.any():
            return V, pol, it, delta
        pol = np.where(better, new, pol)
    return V, pol, it, delta


def solve(mdp: TabularMDP, method: str = "exact", *, tol: float | None = None, max_iter: int | None = None,
          v0: np.ndarray | str | None = None, self_loops: str = "eliminate",
          order: str = "auto") -> Solution:
    """Solve ``mdp`` (see module doc).  ``tol``: stop when no value changes by more than it in a
    sweep (vi / vi-inplace; default 1e-10) or the policy-improvement threshold (exact; 1e-12).
    ``v0``: start values, an (S,) array, ``"R"`` (max legal R, the study's start) or None (zeros).
    ``self_loops``: ``"eliminate"`` (default: fold self-transitions into each action exactly, see
    :func:`_prepared`; same fixed point, far fewer sweeps) or ``"keep"`` (plain sweeps, as the study).
    ``order``: ``"auto"`` - when the MDP declares ``blocks_dag`` (each block leads only to earlier
    blocks and itself, as the grid game's progress levels do), solve block by block in one pass:
    ``exact`` by policy iteration inside each block, ``vi-inplace`` by in-place iteration of each
    block to ``tol``; ``"sweep"`` - repeated full sweeps over all blocks (the study's way)."""
    if self_loops not in ("eliminate", "keep"):
        raise MDPError(f"self_loops must be 'eliminate' or 'keep', got {self_loops!r}")
    elim = self_loops == "eliminate"
    if order not in ("auto", "sweep"):
        raise MDPError(f"order must be 'auto' or 'sweep', got {order!r}")
    dag = order == "auto" and mdp.blocks is not None and mdp.blocks_dag
    if method not in METHODS:
        raise MDPError(f"unknown solver method {method!r} (expected one of {', '.join(METHODS)})")
    t0 = time.perf_counter()
    S = mdp.n_states
    if v0 is None:
        V = np.zeros(S)
    elif isinstance(v0, str):
        if v0 != "R":
            raise MDPError(f"v0 must be an array, 'R' or None, got {v0!r}")
        V = np.where(mdp.legal, mdp.R, -np.inf).max(axis=1)
        V = np.where(np.isfinite(V), V, 0.0)
    else:
        V = np.asarray(v0, np.float64).copy()
        if V.shape != (S,):
            raise MDPError(f"v0 must have shape ({S},), got {V.shape}")
    V = np.where(mdp.terminal, mdp.terminal_value, V)
    converged = True
    if method == "vi":
        tol = 1e-10 if tol is None else tol
        max_iter = 100_000 if max_iter is None else max_iter
        V, it, delta = _vi_sync(mdp, V, tol, max_iter, elim)
        converged = delta < tol
    elif method == "vi-inplace":
        tol = 1e-10 if tol is None else tol
        max_iter = 100_000 if max_iter is None else max_iter
        if dag:
            V, it, delta = _solve_dag(mdp, V, "vi-inplace", tol, max_iter, elim)
        else:
            V, it, delta = _vi_inplace(mdp, V, tol, max_iter, elim)
        converged = delta < tol
    elif dag:
        V, it, delta = _solve_dag(mdp, V, "exact", 1e-12 if tol is None else tol, 0, elim)
    else:
        # warm start: a few ordered in-place sweeps usually give the optimal policy already
        V, _, _ = _vi_inplace(mdp, V, 1e-6, 8, elim)
        V, pol, it, delta = _policy_iteration(mdp, V, 1000 if max_iter is None else max_iter,
                                              1e-12 if tol is None else tol)
    Q, pol = _greedy(mdp, V)
    return Solution(V, Q, pol, method, it, float(delta), time.perf_counter() - t0, bool(converged))
