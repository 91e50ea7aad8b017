"""Exact best responses and exploitability of strategy pairs in the grid game.

A *fixed* policy on one side becomes part of the environment; the other side's problem is then an
MDP over the game graph (:mod:`narrow_road.equilibria.game`), scored in the game's own terms:

* the agent side is scored like the web game: -1 per move until it arrives, +30 on arrival, then
  parked (still an obstacle) at no cost; when the human arrives first the agent is credited its
  remaining shortest path and +30; a collision costs -100 (also with a parked agent);
* the human side: -1 per move, +30 on arrival (the game ends), -100 on a collision.

``semantics="paper"`` scores the paper's game instead (a finished player leaves the board, the
other plays on, nobody is credited; see :mod:`narrow_road.equilibria.game`).

Undiscounted, over a finite horizon (a game that reaches it ends as a timeout with no further
score); every state is treated as the start of a subgame with the full horizon to go, and backward
induction over the horizon is exact.  The default horizon, :func:`default_horizon`, is
``max(cfg.max_steps, 200)``: the Theorem is about the uncapped game, and with the simulation's cap
of 50 steps, waiting out the cap (-50) would beat a certain collision (-100) in deadlocked
subgames - an artefact of the cap, not of the game.  Pass ``horizon=cfg.max_steps`` for the game
exactly as simulated.

:func:`best_response` returns the optimal values and actions against the fixed side.
:func:`exploitability` takes a strategy pair and, for each side, measures the best-response value
minus the strategy's own value at the start, plus every state where a one-shot deviation (one
different action, then back to the strategy) gains - the subgame-perfection check of the paper's
Theorem.  Policies are asked once for every node of the graph with ``t = 0``, so they must be
stationary (rules, tables, solved MDPs and human models are); stochastic policies must provide
:meth:`Policy.action_probs`, otherwise :meth:`Policy.act` is taken as their deterministic choice.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from narrow_road.grid.rules import AGENT, HUMAN, SIDES, GridConfig, action_label
from narrow_road.equilibria.game import GameGraph, game_graph, node_code
from narrow_road.planning.query import action_distribution
from narrow_road.policy import Policy

TOL = 1e-9
LONG_HORIZON = 200


MAX_HORIZON = 100_000   # backward induction is horizon x states; the default is 200


def default_horizon(cfg: GridConfig) -> int:
    return max(int(cfg.max_steps), LONG_HORIZON)


def check_horizon(cfg: GridConfig, horizon) -> int:
    """The horizon to solve for: None = the default (200); an integer in 1..MAX_HORIZON, else ValueError
    (0 is not read as "the default")."""
    if horizon is None:
        return default_horizon(cfg)
    if isinstance(horizon, bool) or not isinstance(horizon, (int, np.integer)):
        raise ValueError(f"horizon must be an integer, got {horizon!r}")
    if not 1 <= horizon <= MAX_HORIZON:
        raise ValueError(f"horizon must be in 1..{MAX_HORIZON} steps (default {default_horizon(cfg)}), "
                         f"got {horizon}")
    return int(horizon)


def policy_probs(g: GameGraph, policy: Policy, side: int, seed: int = 0) -> np.ndarray:
    """(S, 4) action distribution of ``policy`` playing ``side`` at every node of ``g``.

    Asked through :func:`narrow_road.planning.query.action_distribution` (so a Laplace human model
    works as well as any Policy): ``action_probs`` where given, else ``act`` once (one-hot)."""

    rng = np.random.default_rng(seed)
    p = action_distribution(policy, g.cfg, side, g.agent, g.human, g.agent_prev, g.human_prev, rng=rng)
    p = np.asarray(p, dtype=float)
    if p.shape != (g.n, 4):
        raise ValueError(f"{policy!r} returned action probabilities of shape {p.shape}, expected {(g.n, 4)}")
    done = g.done(side)
    p = np.where(done[:, None], np.eye(4)[1][None, :], p)      # a finished player's action is moot: stay
    legal = g.legal[side]
    if np.any((p > 1e-12) & ~legal):
        i = int(np.flatnonzero(((p > 1e-12) & ~legal).any(axis=1))[0])
        raise ValueError(f"{policy!r} puts probability on an illegal {SIDES[side]} action in state {g.key(i)}")
    s = p.sum(axis=1, keepdims=True)
    if np.any(np.abs(s - 1) > 1e-6):
        raise ValueError(f"{policy!r} action probabilities do not sum to 1")
    return p


def _side_view(g: GameGraph, side: int, fixed_probs: np.ndarray):
    """``side``'s MDP with the other side fixed: expected reward r (S, 4) of each own action and one
    sparse (S, S) successor matrix per own action (rows sum to the probability the game goes on)."""
    import scipy.sparse as sp  # scipy is heavy to import: loaded on first use
    r = g.reward[side]                      # (S, a_agent, a_human)
    nxt = g.nxt
    if side == HUMAN:                       # put the deciding side's action first
        r, nxt = r.transpose(0, 2, 1), nxt.transpose(0, 2, 1)
    w = np.broadcast_to(fixed_probs[:, None, :], nxt.shape)
    S = g.n
    P = []
    for x in range(4):
        m = (nxt[:, x, :] >= 0) & (w[:, x, :] > 0)
        rows = np.broadcast_to(np.arange(S)[:, None], m.shape)[m]
        P.append(sp.csr_matrix((w[:, x, :][m], (rows, nxt[:, x, :][m])), shape=(S, S)))
    return (r * w).sum(axis=2), P


def _backup(V, P):
    """(S, 4) expected next value of each own action."""
    return np.stack([Px @ V for Px in P], axis=1)


@dataclass
class BestResponse:
    side: int
    horizon: int
    value: np.ndarray        # (S,) optimal value with the full horizon to go
    q: np.ndarray            # (S, 4) action values (illegal: -inf)
    action: np.ndarray       # (S,) an optimal action
    graph: GameGraph = field(repr=False)

    @property
    def start_value(self) -> float:
        return float(self.value[0])

    def policy(self) -> "BestResponsePolicy":
        """The best response as a playable Policy of its side."""
        return BestResponsePolicy(self)


class BestResponsePolicy(Policy):
    """Plays a :class:`BestResponse`'s optimal action in every state of its game graph (stationary:
    the first action with the full horizon to go).  States outside the graph get stay."""

    def __init__(self, br: BestResponse):
        self.br, self.name = br, f"best-response-{SIDES[br.side]}"
        g = br.graph
        code = g.code
        self._order = np.argsort(code)
        self._codes = code[self._order]

    def act(self, obs, rng=None) -> np.ndarray:
        if obs.side != self.br.side:
            raise ValueError(f"this best response plays the {SIDES[self.br.side]} side")
        cfg = self.br.graph.cfg
        if cfg.n != obs.cfg.n or cfg.bays != obs.cfg.bays:
            raise ValueError(f"best response computed for n={cfg.n} bays={cfg.bays}, asked on n={obs.cfg.n}")
        code = node_code(cfg, obs.agent, obs.human, obs.agent_prev, obs.human_prev,
                         np.asarray(obs.agent) == cfg.goal[AGENT], np.asarray(obs.human) == cfg.goal[HUMAN])
        pos = np.clip(np.searchsorted(self._codes, code), 0, len(self._codes) - 1)
        found = self._codes[pos] == code
        a = self.br.action[self._order[pos]]
        return np.where(found, a, 1).astype(np.int64)


def best_response(cfg: GridConfig, fixed_policy: Policy, fixed_side: int, *, horizon: int | None = None,
                  graph: GameGraph | None = None, semantics: str = "web") -> BestResponse:
    """The other side's exact best response to ``fixed_policy`` playing ``fixed_side``
    (``semantics``: "web" game scoring, or the "paper"'s game, see :mod:`narrow_road.equilibria.game`)."""
    if fixed_side not in (AGENT, HUMAN):
        raise ValueError(f"fixed_side must be AGENT (0) or HUMAN (1), got {fixed_side!r}")
    g = graph or game_graph(cfg, semantics)
    side = 1 - fixed_side
    H = check_horizon(cfg, horizon)
    r, P = _side_view(g, side, policy_probs(g, fixed_policy, fixed_side))
    legal = _legal(g, side)
    V = np.zeros(g.n)
    Q = np.zeros((g.n, 4))
    for _ in range(H):
        Q = np.where(legal, r + _backup(V, P), -np.inf)
        newV = Q.max(axis=1)
        if np.array_equal(newV, V):     # converged: more horizon changes nothing
            break
        V = newV
    return BestResponse(side, H, V, Q, Q.argmax(axis=1), g)


def _legal(g: GameGraph, side: int) -> np.ndarray:
    return g.legal[side]     # a finished player (parked agent) has stay only


def evaluate_pair(g: GameGraph, p_agent: np.ndarray, p_human: np.ndarray, horizon: int):
    """Exact values (2, S) of both sides when both play the given action distributions,
    and each side's one-shot-deviation action values (2, S, 4)."""
    import scipy.sparse as sp  # scipy is heavy to import: loaded on first use
    V = np.zeros((2, g.n))
    Q = np.zeros((2, g.n, 4))
    probs = (p_agent, p_human)
    for side in (AGENT, HUMAN):
        r, P = _side_view(g, side, probs[1 - side])
        mine = probs[side]
        r_pi = (r * mine).sum(axis=1)
        P_pi = sum(sp.diags(mine[:, x]) @ P[x] for x in range(4)).tocsr()
        v = np.zeros(g.n)
        prev = v
        for _ in range(horizon):
            new = r_pi + P_pi @ v
            prev, v = v, new
            if np.array_equal(prev, v):
                break
        V[side] = v
        Q[side] = np.where(_legal(g, side), r + _backup(prev, P), -np.inf)
    return V, Q


def reach_probability(g: GameGraph, p_agent: np.ndarray, p_human: np.ndarray, horizon: int) -> np.ndarray:
    """(S,) positive exactly where the pair's play visits the node within the horizon (the value
    is the largest probability of being there at any one step)."""
    import scipy.sparse as sp  # scipy is heavy to import: loaded on first use
    joint = p_agent[:, :, None] * p_human[:, None, :]      # finished sides already play stay
    m = (g.nxt >= 0) & (joint > 0)
    rows = np.broadcast_to(np.arange(g.n)[:, None, None], m.shape)[m]
    MT = sp.csr_matrix((joint[m], (g.nxt[m], rows)), shape=(g.n, g.n))   # transposed step matrix
    seen = np.zeros(g.n)
    cur = np.zeros(g.n)
    cur[0] = 1.0
    for _ in range(horizon):
        seen = np.maximum(seen, cur)
        cur = MT @ cur
        if ((cur > 0) <= (seen > 0)).all():     # no new node: the support only repeats from here
            break
    return seen


@dataclass
class Deviation:
    side: str
    state: str                 # study table key (+ " parked")
    on_path: bool              # visited by the pair's own play
    strategy_action: str
    strategy_value: float      # the strategy's value in this state
    better_action: str
    deviation_value: float     # value of the better action once, then the strategy
    gain: float


@dataclass
class SideReport:
    side: str
    strategy: str
    value: float               # the strategy's expected score at the start, against the other
    best_response: float       # the best response's expected score at the start
    exploitability: float      # best_response - value (>= 0)
    max_subgame_gain: float    # largest best-response gain over all reachable subgames
    deviations: list[Deviation]          # one-shot deviations that gain (at most max_deviations)
    subgame_gains: list[Deviation]       # states where the full best response gains (its first action)
    n_deviations: int = 0                # states with a profitable one-shot deviation (all of them)
    n_subgame_gains: int = 0             # states where the best response gains (all of them)


@dataclass
class Exploitability:
    agent_strategy: str
    human_strategy: str
    horizon: int
    n_states: int
    agent: SideReport
    human: SideReport
    semantics: str = "web"

    @property
    def is_equilibrium(self) -> bool:
        """No profitable deviation for either side in any subgame (a subgame perfect equilibrium)."""
        return not self.agent.deviations and not self.human.deviations

    @property
    def is_nash(self) -> bool:
        """No profitable deviation from the start."""
        return self.agent.exploitability <= 1e-7 and self.human.exploitability <= 1e-7


def exploitability(cfg: GridConfig, agent_policy: Policy, human_policy: Policy, *, horizon: int | None = None,
                   agent_name: str | None = None, human_name: str | None = None,
                   max_deviations: int = 50, semantics: str = "web") -> Exploitability:
    """Best-response value minus the strategy's value, for each side of the pair, with deviations.

    ``agent_policy`` plays the agent, ``human_policy`` the human.  Deviations are the states (every
    reachable subgame, on the pair's path first) where one different action, followed by the
    strategy, scores more than the strategy's own action; at most ``max_deviations`` per side.
    """
    g = game_graph(cfg, semantics)
    H = check_horizon(cfg, horizon)
    pa = policy_probs(g, agent_policy, AGENT)
    ph = policy_probs(g, human_policy, HUMAN)
    V, Q = evaluate_pair(g, pa, ph, H)
    onpath = reach_probability(g, pa, ph, H) > 0
    names = {AGENT: agent_name or getattr(agent_policy, "name", "agent"),
             HUMAN: human_name or getattr(human_policy, "name", "human")}
    reports = {}
    for side, fixed_p, mine in ((AGENT, ph, pa), (HUMAN, pa, ph)):
        fixed = human_policy if side == AGENT else agent_policy
        br = best_response(cfg, fixed, 1 - side, horizon=H, graph=g)
        gain_state = br.value - V[side]
        qbest = Q[side].max(axis=1)
        one_shot = qbest - V[side]
        bad = np.flatnonzero(one_shot > 1e-7)
        n_bad = len(bad)
        bad = bad[np.lexsort((-one_shot[bad], ~onpath[bad]))][:max_deviations]
        devs = []
        for i in bad:
            my = int(np.argmax(mine[i]))
            b = int(np.argmax(Q[side][i]))
            devs.append(Deviation(SIDES[side], g.key(i), bool(onpath[i]), action_label(side, my),
                                  float(V[side][i]), action_label(side, b), float(Q[side][i, b]),
                                  float(one_shot[i])))
        sub = np.flatnonzero(gain_state > 1e-7)
        n_sub = len(sub)
        sub = sub[np.lexsort((-gain_state[sub], ~onpath[sub]))][:max_deviations]
        subs = [Deviation(SIDES[side], g.key(i), bool(onpath[i]), action_label(side, int(np.argmax(mine[i]))),
                          float(V[side][i]), action_label(side, int(br.action[i])), float(br.value[i]),
                          float(gain_state[i])) for i in sub]
        reports[side] = SideReport(SIDES[side], names[side], float(V[side][0]), br.start_value,
                                   float(br.start_value - V[side][0]), float(max(gain_state.max(), 0.0)),
                                   devs, subs, n_bad, n_sub)
    return Exploitability(names[AGENT], names[HUMAN], H, g.n, reports[AGENT], reports[HUMAN], semantics)


__all__ = ["best_response", "BestResponse", "BestResponsePolicy", "exploitability", "Exploitability", "SideReport", "Deviation",
           "policy_probs", "evaluate_pair", "reach_probability", "TOL"]
