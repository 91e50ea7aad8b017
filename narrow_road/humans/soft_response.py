"""The KL-regularised RL human: its own score plus closeness to a behaviour-cloned anchor, solved exactly.

A human that maximises ``E[own score] - lam * KL(pi || pi_anchor)`` (per move) against an agent has the
closed-form soft-optimal policy of a finite-horizon soft Bellman recursion over (step, velocity state):

    Q_t(s, a) = E_agent[ r_human(s, a, x) + V_{t+1}(s') ],
    V_t(s)    = lam * log sum_a pi_anchor(a | s, t) exp(Q_t(s, a) / lam),
    pi_t(a | s) proportional to pi_anchor(a | s, t) exp(Q_t(s, a) / lam),

what policy-gradient training with a KL bonus (``HumanSide-v0`` with an anchor) converges to, computed
here exactly on the 530 reachable states of the study's board (:mod:`narrow_road.humans.outcomes`)
instead of trained.  ``lam`` large = the anchor; small = the best response.  The human does not know
which agent it faces: it responds to the training games' agents as played, averaged state by state
(weighted by their numbers of games).  The anchor is a one-type conditional model
(:mod:`narrow_road.humans.conditional`).

Saved as JSON (``format: narrow-road/soft-response-humans``): the anchor's JSON, ``lam`` and the averaged
agent's action probabilities on the universe; the policy table is recomputed at load.
"""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from narrow_road.data.records import Dataset
from narrow_road.files import write_atomic
from narrow_road.grid.rules import HUMAN, N_ACTIONS, GridConfig
from narrow_road.grid.states import state_index
from narrow_road.humans.conditional import (ConditionalHumans, ConditionalModelError, FitConfig, _export_tables,
                                            fit_conditional, masked_softmax, played_agent_probs)
from narrow_road.humans.features import human_features
from narrow_road.humans.outcomes import Chain, universe
from narrow_road.policy import Observation, Policy, sample_legal

FORMAT = "narrow-road/soft-response-humans"


def anchor_table(cfg: GridConfig, anchor: ConditionalHumans) -> np.ndarray:
    """(T, U, 4) the anchor's action probabilities at every step and state of the universe."""
    if anchor.k != 1 or anchor.uses_history:
        raise ConditionalModelError("the soft response needs a one-type Markov anchor")
    ua, uh, uap, uhp, _, _ = universe(cfg)
    T, U = cfg.max_steps, len(ua)
    X = human_features(cfg, np.tile(ua, T), np.tile(uh, T), np.tile(uap, T), np.tile(uhp, T),
                       np.repeat(np.arange(T), U))
    return masked_softmax((X @ anchor.theta[0]).reshape(T, U, N_ACTIONS), cfg.legal[HUMAN, uh][None])


def soft_response(cfg: GridConfig, anchor_p: np.ndarray, agent_p: np.ndarray, lam: float) -> np.ndarray:
    """(T, U, 4) the soft-optimal policy (module doc) against an agent with probabilities agent_p (U, 4)."""
    chain = Chain.build(cfg, agent_p)
    T, U = anchor_p.shape[:2]
    V = np.zeros(U + 1)                       # V[U] = 0 stands for "game over"
    dest = np.where(chain.dest >= 0, chain.dest, U)
    out = np.empty_like(anchor_p)
    legal = anchor_p > 0
    for t in range(T - 1, -1, -1):
        Q = np.einsum("ux,uxy->uy", agent_p, chain.r_human + V[dest])
        z = np.where(legal[t], Q / lam + np.log(np.where(legal[t], anchor_p[t], 1.0)), -np.inf)
        m = z.max(axis=1, keepdims=True)
        e = np.exp(z - m)
        s = e.sum(axis=1, keepdims=True)
        out[t] = e / s
        V[:U] = lam * (m[:, 0] + np.log(s[:, 0]))
    return out


class SoftResponseHumans(Policy):
    """The KL-regularised soft best response (module doc) as a human-side Policy."""

    batch_independent = True

    def __init__(self, cfg: GridConfig, anchor: ConditionalHumans, lam: float, agent_p, *,
                 name: str = "soft-response", meta: dict | None = None):
        if not np.isfinite(lam) or lam <= 0:
            raise ConditionalModelError(f"lam must be a positive number, got {lam!r}")
        ua = universe(cfg)[0]
        agent_p = np.asarray(agent_p, float)
        if agent_p.shape != (len(ua), N_ACTIONS):
            raise ConditionalModelError(f"agent probabilities must have shape ({len(ua)}, 4), got {agent_p.shape}")
        self.model_cfg, self.anchor, self.lam, self.agent_p = cfg, anchor, float(lam), agent_p
        self.name, self.meta = name, dict(meta or {})
        self.table = soft_response(cfg, anchor_table(cfg, anchor), agent_p, self.lam)
        self._idx = universe(cfg)[4]

    def reset(self, cfg, side, batch, rng):
        if side != HUMAN:
            raise ConditionalModelError(f"{self.name} plays the human side only")
        if (cfg.n, cfg.bays) != (self.model_cfg.n, self.model_cfg.bays):
            raise ConditionalModelError(f"{self.name} was fitted on n={self.model_cfg.n} bays={self.model_cfg.bays}; "
                                        f"cannot play n={cfg.n} bays={cfg.bays}")
        super().reset(cfg, side, batch, rng)

    def action_probs(self, obs: Observation) -> np.ndarray:
        cfg = self.model_cfg
        i = state_index(cfg, obs.agent, obs.human, obs.agent_prev, obs.human_prev, velocity=True)
        pos = np.minimum(np.searchsorted(self._idx, i), len(self._idx) - 1)
        hit = self._idx[pos] == i
        t = np.minimum(np.asarray(obs.t, np.int64), self.table.shape[0] - 1)
        p = self.table[t, pos]
        if not hit.all():   # a state outside the reachable universe (cannot happen in a game): the anchor
            p = np.where(hit[:, None], p, self.anchor.action_probs(obs))
        return p

    def act(self, obs: Observation, rng: np.random.Generator) -> np.ndarray:
        return sample_legal(obs.legal, self.action_probs(obs), rng)

    def to_json(self) -> dict:
        return {"format": FORMAT, "name": self.name, "lam": self.lam, "anchor": self.anchor.to_json(),
                "agent_probs": np.round(self.agent_p, 8).tolist(), "meta": self.meta}

    def save(self, path) -> Path:
        return write_atomic(path, json.dumps(self.to_json()) + "\n")

    @classmethod
    def from_json(cls, d, where: str = "model") -> "SoftResponseHumans":
        if not isinstance(d, dict) or d.get("format") != FORMAT:
            raise ConditionalModelError(f"{where}: not a soft-response humans file (expected \"format\": \"{FORMAT}\")")
        try:
            anchor = ConditionalHumans.from_json(d["anchor"], f"{where}: anchor")
            return cls(anchor.model_cfg, anchor, float(d["lam"]), np.asarray(d["agent_probs"], float),
                       name=str(d.get("name") or "soft-response"), meta=d.get("meta") or {})
        except (KeyError, TypeError, ValueError) as e:
            if isinstance(e, ConditionalModelError):
                raise
            raise ConditionalModelError(f"{where}: bad or missing field ({e})") from None


def fit_soft_response(dataset: Dataset, cfg: GridConfig, lam: float, rng=None, ridge: float = 1.0,
                      name: str = "soft-response") -> SoftResponseHumans:
    """Anchor = a one-type conditional model of the scored games; the agent = their agents as played,
    averaged state by state with weights = numbers of games."""
    games = [g for g in dataset.games if g.scored]
    anchor = fit_conditional(games, cfg, FitConfig(1, ridge), rng)
    tables = _export_tables(dataset)
    by: dict = {}
    for g in games:
        by.setdefault(g.behavior, []).append(g)
    P = sum(len(gs) * played_agent_probs(gs, cfg, tables.get(b)) for b, gs in by.items()) / len(games)
    return SoftResponseHumans(cfg, anchor, lam, P, name=name,
                              meta={"fitted_on": {"games": len(games), "behaviors": sorted(k for k in by if k)},
                                    "fit": {"lam": lam, "ridge": ridge}})


__all__ = ["SoftResponseHumans", "fit_soft_response", "soft_response", "anchor_table", "FORMAT"]
