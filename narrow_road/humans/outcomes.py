"""Exact outcome frequencies of a Markov agent against a step-dependent human model (for fitting).

The outcome-aware fits of :mod:`narrow_road.humans.conditional` match, per training agent, the study's
collision rate, mean scores and mean length against what the model *predicts*.  Simulating those
predictions is noisy and not differentiable, so this module computes them exactly: the game's state is
the velocity state (both cells and both previous cells; the agent is parked once it stands on its
destination) plus the step, the reachable velocity states of a 2 x 6 board are only 530, and the
distribution over them is pushed forward one step at a time (``cfg.max_steps`` steps, the engine's cap)
under the agent's action probabilities (fixed) and the human's (a torch tensor, so the expected outcomes
are differentiable in the model's parameters).  The per-transition rewards follow
:func:`narrow_road.grid.rules.advance_inplace` exactly (built from its joint move tables);
``tests/test_humans_conditional.py`` checks the result against the engine.
"""
from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from narrow_road.grid.rules import AGENT, HUMAN, N_ACTIONS, NONE, STAY, GridConfig, joint_tables
from narrow_road.grid.states import reachable_velocity_states, state_index
from narrow_road.policy import Observation, Policy

MOMENTS = ("collision", "agent_score", "human_score", "steps", "human_first")


@lru_cache(maxsize=8)
def universe(cfg: GridConfig):
    """(agent, human, agent_prev, human_prev) cells of every reachable running state (parked agent
    included), sorted by velocity index, and the index of the start state among them."""
    a, h, ap, hp = (np.asarray(x, np.int64) for x in reachable_velocity_states(cfg, include_parked=True))
    idx = state_index(cfg, a, h, ap, hp, velocity=True)
    a0, h0 = cfg.start
    start = int(np.searchsorted(idx, state_index(cfg, a0, h0, NONE, NONE, velocity=True)))
    return a, h, ap, hp, idx, start


def agent_probs_on(cfg: GridConfig, agent: Policy, rng: np.random.Generator | None = None) -> np.ndarray:
    """(U, 4) the agent's action probabilities in every state of :func:`universe` (a parked agent stays).
    Uses ``action_probs`` where the policy has it, else one ``act`` (a deterministic policy)."""
    a, h, ap, hp, _, _ = universe(cfg)
    U = len(a)
    rng = np.random.default_rng(0) if rng is None else rng
    agent.reset(cfg, AGENT, U, rng)
    obs = Observation(cfg, AGENT, a, h, ap, hp, np.zeros(U, np.int64), np.ones(U, bool))
    p = agent.action_probs(obs)
    if p is None:
        act = np.asarray(agent.act(obs, rng), np.int64)
        p = np.zeros((U, N_ACTIONS))
        p[np.arange(U), act] = 1.0
    p = np.where(cfg.legal[AGENT, a], np.asarray(p, float), 0.0)
    parked = a == cfg.goal[AGENT]
    p[parked] = 0.0
    p[parked, STAY] = 1.0
    s = p.sum(axis=1, keepdims=True)
    if (s <= 0).any():
        raise ValueError(f"agent {getattr(agent, 'name', agent)!r} gives no legal action in some state")
    return p / s


@dataclass
class Chain:
    """Transition structure of one agent on one board: for every (state u, agent action x, human
    action y): the next state's position in the universe (-1 when the game ends), and the immediate
    rewards / events."""

    cfg: GridConfig
    agent_p: np.ndarray       # (U, 4)
    dest: np.ndarray          # (U, 4, 4) int, -1 = game over after this move
    crash: np.ndarray         # (U, 4, 4) float 0/1
    r_agent: np.ndarray       # (U, 4, 4)
    r_human: np.ndarray       # (U, 4, 4)
    human_first: np.ndarray   # (U, 4, 4) float: the human arrives while the agent is still on its way
    start: int

    @classmethod
    def build(cls, cfg: GridConfig, agent_p: np.ndarray) -> "Chain":
        a, h, _, _, idx, start = universe(cfg)
        U, C = len(a), cfg.n_cells
        J_a, J_h, J_c = joint_tables(cfg)
        x = np.arange(N_ACTIONS)[None, :, None]
        y = np.arange(N_ACTIONS)[None, None, :]
        j = ((a[:, None, None] * C + h[:, None, None]) * 4 + x) * 4 + y
        a_to, h_to, crash = J_a[j], J_h[j], J_c[j]
        home = (a == cfg.goal[AGENT])[:, None, None]
        legal = (a_to >= 0) & (h_to >= 0) & (~home | (x == STAY))   # a parked agent only stays
        a_to, h_to = np.where(legal, a_to, 0), np.where(legal, h_to, 0)
        ok = legal & ~crash
        a_arr = ok & ~home & (a_to == cfg.goal[AGENT])
        h_arr = ok & (h_to == cfg.goal[HUMAN])
        home_after = home | a_arr
        r_h = np.where(legal, cfg.step + cfg.collision * crash + cfg.arrival * h_arr, 0.0)
        credit = h_arr & ~home_after
        r_a = np.where(legal, cfg.step * ~home + cfg.collision * crash + cfg.arrival * a_arr
                       + credit * (cfg.step * cfg.remaining[AGENT, a_to] + cfg.arrival), 0.0)
        cont = ok & ~h_arr
        nxt = state_index(cfg, a_to, h_to, np.broadcast_to(a[:, None, None], a_to.shape),
                          np.broadcast_to(h[:, None, None], a_to.shape), velocity=True)
        pos = np.searchsorted(idx, nxt)
        pos = np.minimum(pos, U - 1)
        if (cont & (idx[pos] != nxt)).any():  # pragma: no cover - the universe is closed under the rules
            raise RuntimeError("a reachable state left the universe")
        dest = np.where(cont, pos, -1)
        # illegal agent moves have probability 0; illegal human moves get probability 0 from the model
        return cls(cfg, agent_p, dest, crash.astype(float), r_a, r_h, credit.astype(float), start)

    def moments(self, human_p: np.ndarray) -> dict[str, float]:
        """:meth:`moments_torch` in numpy (no gradients): ``human_p`` (T, U, 4)."""
        U = len(self.agent_p)
        dest = self.dest.reshape(-1)
        cont = dest >= 0
        m = np.zeros(U)
        m[self.start] = 1.0
        out = dict.fromkeys(MOMENTS, 0.0)
        ev = {"collision": self.crash.reshape(-1), "agent_score": self.r_agent.reshape(-1),
              "human_score": self.r_human.reshape(-1), "human_first": self.human_first.reshape(-1)}
        T = human_p.shape[0]
        for t in range(self.cfg.max_steps):
            ph = human_p[min(t, T - 1)]
            J = (m[:, None, None] * self.agent_p[:, :, None] * ph[:, None, :]).reshape(-1)
            out["steps"] += m.sum()
            for k, v in ev.items():
                out[k] += float(J @ v)
            m = np.bincount(dest[cont], J[cont], minlength=U)
        out["timeout"] = float(m.sum())      # still running after the engine's cap
        return out

    def moments_torch(self, human_p):
        """Expected outcomes (dict of scalar tensors, keys :data:`MOMENTS` and ``timeout``) when the human plays
        ``human_p``: a torch tensor (T, U, 4) of its action probabilities at step t (T >= 1; the last
        row is reused beyond it)."""
        import torch  # torch is heavy to import: loaded only when used
        U = len(self.agent_p)
        dt = human_p.dtype
        pa = torch.as_tensor(self.agent_p, dtype=dt)
        dest = torch.as_tensor(self.dest.reshape(-1))
        cont = dest >= 0
        dest_c = dest[cont]
        crash = torch.as_tensor(self.crash.reshape(-1), dtype=dt)
        ra = torch.as_tensor(self.r_agent.reshape(-1), dtype=dt)
        rh = torch.as_tensor(self.r_human.reshape(-1), dtype=dt)
        hf = torch.as_tensor(self.human_first.reshape(-1), dtype=dt)
        m = torch.zeros(U, dtype=dt)
        m = m.index_put((torch.tensor([self.start]),), torch.ones(1, dtype=dt))
        out = {k: torch.zeros((), dtype=dt) for k in MOMENTS}
        T = human_p.shape[0]
        for t in range(self.cfg.max_steps):
            ph = human_p[min(t, T - 1)]
            J = (m[:, None, None] * pa[:, :, None] * ph[:, None, :]).reshape(-1)
            out["steps"] = out["steps"] + m.sum()
            out["collision"] = out["collision"] + (J * crash).sum()
            out["agent_score"] = out["agent_score"] + (J * ra).sum()
            out["human_score"] = out["human_score"] + (J * rh).sum()
            out["human_first"] = out["human_first"] + (J * hf).sum()
            m = torch.zeros(U, dtype=dt).index_add(0, dest_c, J[cont])
        out["timeout"] = m.sum()             # the probability the game is still running after the cap
        return out


def timeout_torch(chain: "Chain", human_p):
    """P(timeout) of each of K human models against ``chain``'s agent: ``human_p`` a torch tensor
    (K, T, U, 4); a (K,) tensor.  The mass still running after ``cfg.max_steps`` steps of
    :meth:`Chain.moments_torch`, all K at once and nothing else (what the no-timeout prior needs)."""
    import torch  # torch is heavy to import: loaded only when used
    K, T, U = human_p.shape[0], human_p.shape[1], len(chain.agent_p)
    dt = human_p.dtype
    pa = torch.as_tensor(chain.agent_p, dtype=dt)[None, :, :, None]
    dest = torch.as_tensor(chain.dest.reshape(-1))
    cont = torch.nonzero(dest >= 0).reshape(-1)       # integer indices: a cheap backward (index_add)
    dest_c = dest[cont]
    m = torch.zeros(K, U, dtype=dt)
    m[:, chain.start] = 1.0
    for t in range(chain.cfg.max_steps):
        J = (m[:, :, None, None] * pa * human_p[:, min(t, T - 1), :, None, :]).reshape(K, -1)
        m = torch.zeros(K, U, dtype=dt).index_add(1, dest_c, J.index_select(1, cont))
    return m.sum(dim=1)


class TimeoutChains:
    """P(timeout) of K human models against several agents at once, and its exact gradient (numpy).

    The same chain as :func:`timeout_torch`: the state distribution ``m_t`` pushed forward through
    ``cfg.max_steps`` steps, here only over the states each agent can reach from the start (the rest
    never carry mass), one nonzero of the step matrix per (state, agent move, human move) the agent
    plays.  The gradient is the adjoint recursion backward: with ``lam_S`` the weight of the mass still
    running at the cap, ``lam_t(u) = sum_(x, y) pa(u, x) p_t(u, y) lam_{t+1}(u')`` and
    ``d / dp_t(u, y) = m_t(u) sum_x pa(u, x) lam_{t+1}(u')`` (``u'`` the next state).

    The human's probabilities are given on :attr:`states` only (universe positions, sorted), laid out
    as a matrix product gives them: ``human_p`` (T, L, K, 4) = (step, state, model, move), L =
    len(states); step t >= T reads row T - 1."""

    def __init__(self, chains: list["Chain"]):
        if not chains:
            raise ValueError("no agents")
        self.cfg = chains[0].cfg
        self.n, U = len(chains), len(chains[0].agent_p)
        reach = []
        for c in chains:   # the states that can carry mass: reachable from the start against this agent
            live = (c.dest >= 0) & (c.agent_p[:, :, None] > 0)
            r = np.zeros(U, bool)
            r[c.start] = True
            while True:
                nxt = r.copy()
                nxt[c.dest[r][live[r]]] = True
                if (nxt == r).all():
                    break
                r = nxt
            reach.append(r)
        self.states = np.flatnonzero(np.any(reach, axis=0))
        loc = np.full(U, -1)
        loc[self.states] = np.arange(len(self.states))
        src, dst, ploc, py, vals, probe, starts, off = [], [], [], [], [], [], [], 0
        for i, (c, r) in enumerate(zip(chains, reach)):
            mass = np.full(U, -1)                      # this agent's mass index of each reachable state
            mass[r] = off + np.arange(r.sum())
            u, x, y = np.nonzero((c.dest >= 0) & (c.agent_p[:, :, None] > 0) & r[:, None, None])
            src.append(mass[u]), dst.append(mass[c.dest[u, x, y]]), vals.append(c.agent_p[u, x])
            ploc.append(loc[u]), py.append(y)
            probe.append(np.full(r.sum(), i)), starts.append(mass[c.start])
            off += int(r.sum())
        self.src, self.dst, self.ploc, self.py, self.vals = (np.concatenate(v) for v in (src, dst, ploc, py, vals))
        self.probe = np.concatenate(probe)
        self.starts = np.array(starts)
        self.M = off
        self._kidx: dict = {}

    def _idx(self, K: int):
        """Flat indices for K models, nonzeros laid out (model, nonzero): into the (K, M) mass, each
        nonzero's destination and source; into a step's (L, K, 4) probabilities, its entry; the values."""
        if K not in self._kidx:
            k = np.arange(K)[:, None]
            self._kidx[K] = ((k * self.M + self.dst[None]).ravel(), (k * self.M + self.src[None]).ravel(),
                             ((self.ploc[None] * K + k) * N_ACTIONS + self.py[None]).ravel(), np.tile(self.vals, K))
        return self._kidx[K]

    def forward(self, human_p: np.ndarray):
        """(P (n, K): each agent's P(timeout) under each model, the state :meth:`backward` needs)."""
        T, _, K, _ = human_p.shape
        S, M = self.cfg.max_steps, self.M
        to_dst, from_src, p_at, vals = self._idx(K)
        A = human_p.reshape(T, -1)[:, p_at] * vals                          # (T, K nnz)
        m = np.zeros(K * M)
        m[(np.arange(K)[:, None] * M + self.starts[None]).ravel()] = 1.0
        Ms = np.empty((S, len(from_src)))
        for t in range(S):
            np.take(m, from_src, out=Ms[t])
            m = np.bincount(to_dst, Ms[t] * A[min(t, T - 1)], minlength=K * M)
        P = np.zeros((self.n, K))
        np.add.at(P, self.probe, m.reshape(K, M).T)
        return P, (A, Ms)

    def backward(self, human_p: np.ndarray, state, seed: np.ndarray) -> np.ndarray:
        """(T, L, K, 4): the gradient of ``sum_(i, k) seed[i, k] P_i(model k)`` in ``human_p``."""
        A, Ms = state
        T, _, K, _ = human_p.shape
        S, M = self.cfg.max_steps, self.M
        to_dst, from_src, p_at, vals = self._idx(K)
        lam = np.asarray(seed, float).T[:, self.probe].ravel()               # (K M)
        G = np.zeros((T, len(from_src)))
        for t in range(S - 1, -1, -1):
            ti = min(t, T - 1)
            Lg = lam.take(to_dst)
            G[ti] += Ms[t] * Lg
            lam = np.bincount(from_src, A[ti] * Lg, minlength=K * M)
        W = human_p[0].size
        idx = (np.arange(T)[:, None] * W + p_at[None]).ravel()
        return np.bincount(idx, (G * vals).ravel(), minlength=T * W).reshape(human_p.shape)


def timeout_grad(chain: "Chain", human_p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """P(timeout) of each of K human models against ``chain``'s agent and its exact gradient in their
    action probabilities, in numpy (:class:`TimeoutChains` of one agent): ``human_p`` (K, T, U, 4) ->
    (P (K,), dP_k / dhuman_p[k] (K, T, U, 4))."""
    tc = TimeoutChains([chain])
    hp = np.ascontiguousarray(human_p[:, :, tc.states].transpose(1, 2, 0, 3))
    P, st = tc.forward(hp)
    grad = np.zeros_like(human_p, dtype=float)
    grad[:, :, tc.states] = tc.backward(hp, st, np.ones((1, human_p.shape[0]))).transpose(2, 0, 1, 3)
    return P[0], grad


def real_moments(games) -> dict[str, tuple[float, float]]:
    """(mean, standard error) of each of :data:`MOMENTS` over scored game records."""
    games = [g for g in games if g.scored]
    if not games:
        raise ValueError("no scored games")
    cols = {
        "collision": [g.outcome == "collision" for g in games],
        "agent_score": [g.agent_score for g in games],
        "human_score": [g.human_score for g in games],
        "steps": [g.steps for g in games],
        "human_first": [_human_first(g) for g in games],
    }
    out = {}
    for k, v in cols.items():
        v = np.asarray(v, float)
        se = v.std(ddof=1) / np.sqrt(len(v)) if len(v) > 1 else np.inf
        if k in ("collision", "human_first"):   # binomial standard error, kept off zero
            p = (v.sum() + 0.5) / (len(v) + 1.0)
            se = np.sqrt(p * (1 - p) / len(v))
        out[k] = (float(v.mean()), float(max(se, 1e-3)))
    return out


def _human_first(g) -> bool:
    """The human arrived while the agent was still on its way (the agent never stood on a1)."""
    if g.outcome != "arrived":
        return False
    cfg = g.cfg
    cells = np.asarray(g.agent_cells, np.int64)
    acts = np.asarray(g.agent_actions, np.int64)
    last = cfg.move[AGENT, cells[-1], acts[-1]] if len(cells) else NONE
    reached = (cells == cfg.goal[AGENT]).any() or last == cfg.goal[AGENT]
    return not reached


__all__ = ["MOMENTS", "universe", "agent_probs_on", "Chain", "real_moments", "timeout_torch", "timeout_grad", "TimeoutChains"]
