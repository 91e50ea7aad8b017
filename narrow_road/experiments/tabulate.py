"""Tabulating Markov policies: the engine's fast path for tables, solved MDPs and Laplace models.

A policy whose move depends only on the velocity state ``(agent, human, agent_prev, human_prev)`` - a
study table, a solved MDP, a Laplace human model, a position rule - can be asked once for its action
distribution on every state the game can reach, and then played by a dense lookup: one index
computation and one gather per step (deterministic) or three (stochastic, sampled by inverse CDF).

:class:`Tabulated` draws exactly as :func:`narrow_road.policy.sample_legal` does (one uniform per game
per step, the same cumulative sums), so a Laplace model played tabulated gives the same games as the
model's own ``act`` with the same generator.  A state outside the table (not reachable under the rules)
is handed to the wrapped policy itself.

Which policies are Markov is declared, not guessed: ``markov = True`` on the class, or membership of
:data:`KNOWN_MARKOV` (the toolkit's own table / solved / model / rule classes).
"""
from __future__ import annotations

import numpy as np

from narrow_road.grid.rules import AGENT, N_ACTIONS, GridConfig
from narrow_road.grid.states import n_states, reachable_velocity_states, state_index, velocity_index_fast
from narrow_road.policy import Observation, Policy

KNOWN_MARKOV = {
    "narrow_road.agents.table.TablePolicy",
    "narrow_road.humans.laplace.LaplaceModel",
    "narrow_road.planning.policy.SolvedPolicy",
    "narrow_road.agents.rule_based.RulePolicy",
    "narrow_road.agents.randomized.RandomTablePolicy",
}


def is_markov(p: Policy) -> bool:
    flag = getattr(p, "markov", None)
    if flag is not None:
        return bool(flag)
    cls = type(p)
    return f"{cls.__module__}.{cls.__qualname__}" in KNOWN_MARKOV


def _states(cfg: GridConfig):
    return reachable_velocity_states(cfg, include_parked=True)


class Tabulated(Policy):
    """``policy`` played from a dense table over the reachable velocity states (see module doc)."""

    batch_independent = True
    reads_velocity_index = True

    def __init__(self, policy: Policy, cfg: GridConfig, side: int, rng_for_build=None):
        self.inner, self.cfg, self.side = policy, cfg, side
        self.name = getattr(policy, "name", type(policy).__name__)
        a, h, ap, hp = _states(cfg)
        K = len(a)
        policy.reset(cfg, side, K, np.random.default_rng(0) if rng_for_build is None else rng_for_build)
        me, other = (a, h) if side == AGENT else (h, a)
        mp, op = (ap, hp) if side == AGENT else (hp, ap)
        obs = Observation(cfg, side, me, other, mp, op, np.zeros(K, np.int64), np.ones(K, bool))
        legal = cfg.legal[side, me]
        probs = policy.action_probs(obs)
        if probs is None:
            act = np.asarray(policy.act(obs, np.random.default_rng(0)), np.int64)
            probs = np.zeros((K, N_ACTIONS))
            probs[np.arange(K), act] = 1.0
        probs = np.asarray(probs, float)
        N = n_states(cfg, True)
        idx = state_index(cfg, a, h, ap, hp, velocity=True)
        self.known = np.zeros(N, bool)
        self.known[idx] = True
        self.deterministic = bool(np.all(probs.max(axis=1) == 1.0))
        if self.deterministic:
            self.action = np.full(N, -1, np.int64)
            self.action[idx] = probs.argmax(axis=1)
        else:
            # exactly sample_legal's arithmetic
            p = np.where(legal, probs, 0.0)
            p = p / p.sum(axis=1, keepdims=True)
            cum = np.cumsum(p, axis=1)
            self.cum = np.full((N_ACTIONS, N), 2.0)
            self.cum[:, idx] = cum.T
            self.last_legal = np.zeros(N, np.int64)
            self.last_legal[idx] = 3 - np.argmax(legal[:, ::-1], axis=1)

    def reset(self, cfg, side, batch, rng):
        if (cfg.n, cfg.bays) != (self.cfg.n, self.cfg.bays) or side != self.side:
            raise ValueError(f"tabulated policy built for n={self.cfg.n} bays={self.cfg.bays} side {self.side}, "
                             f"asked for n={cfg.n} bays={cfg.bays} side {side}")
        self.inner.reset(cfg, side, batch, rng)
        super().reset(cfg, side, batch, rng)

    def act(self, obs: Observation, rng: np.random.Generator) -> np.ndarray:
        j = obs.velocity_index
        if j is None:
            j = velocity_index_fast(self.cfg.n_cells, obs.agent, obs.human, obs.agent_prev, obs.human_prev)
        if self.deterministic:
            out = self.action[j]
            if out.min(initial=0) < 0 and ((out < 0) & obs.active).any():
                return self._fallback(obs, out, rng)
            return out
        u = rng.random(len(j))
        c = self.cum
        out = (c[0, j] < u).view(np.int8).astype(np.int64)
        out += c[1, j] < u
        out += c[2, j] < u
        out += c[3, j] < u
        np.minimum(out, self.last_legal[j], out=out)
        unknown = ~self.known[j]
        if unknown.any():
            out[unknown] = -1
            return self._fallback(obs, out, rng)
        return out

    def _fallback(self, obs, out, rng):
        """Rows outside the table: finished games play stay (ignored by the rules); a running game
        in an unlisted state asks the wrapped policy."""
        out = out.copy()
        out[(out < 0) & ~np.asarray(obs.active, bool)] = 1
        miss = out < 0
        if not miss.any():
            return out
        sub = Observation(obs.cfg, obs.side, obs.me[miss], obs.other[miss], obs.me_prev[miss],
                          obs.other_prev[miss], np.asarray(obs.t)[miss], np.asarray(obs.active)[miss])
        out[miss] = self.inner.act(sub, rng)
        return out

    def action_probs(self, obs):
        return self.inner.action_probs(obs)


def maybe_tabulate(policy: Policy, cfg: GridConfig, side: int) -> Policy:
    """A :class:`Tabulated` copy of ``policy`` if it is declared Markov, else ``policy`` itself."""
    if isinstance(policy, Tabulated) or not is_markov(policy):
        return policy
    return Tabulated(policy, cfg, side)


__all__ = ["Tabulated", "maybe_tabulate", "is_markov", "KNOWN_MARKOV"]
