"""Small hand-written policies for the engine's tests (not shipped): always-advance, uniform random,
a fixed dense table (deterministic) and a dense probability table (a Laplace-like stochastic model)."""
from __future__ import annotations

import numpy as np

from narrow_road.grid.rules import ADVANCE, STAY
from narrow_road.grid.states import n_states, state_index
from narrow_road.policy import Policy, sample_legal


class AlwaysAdvance(Policy):
    name = "always-advance"
    batch_independent = True

    def act(self, obs, rng):
        return np.where(obs.legal[:, ADVANCE], ADVANCE, STAY)


class UniformRandom(Policy):
    name = "uniform"
    batch_independent = True

    def act(self, obs, rng):
        return sample_legal(obs.legal, None, rng)


class DenseTable(Policy):
    """Deterministic: a random legal action per velocity state, fixed by a seed at construction."""
    batch_independent = True

    def __init__(self, cfg, side, seed, name="dense-table"):
        self.name = name
        rng = np.random.default_rng(seed)
        N = n_states(cfg, True)
        a, h, ap, hp = np.unravel_index(np.arange(N), (cfg.n_cells, cfg.n_cells, cfg.n_cells + 1, cfg.n_cells + 1))
        me = a if side == 0 else h
        legal = cfg.legal[side, me]
        self.table = sample_legal(legal, rng.random((N, 4)) + 0.05, rng)

    def lookup(self, a, h, ap, hp, cfg):
        return int(self.table[state_index(cfg, a, h, ap, hp, velocity=True)])

    def act(self, obs, rng):
        return self.table[state_index(obs.cfg, obs.agent, obs.human, obs.agent_prev, obs.human_prev, velocity=True)]


class DenseModel(Policy):
    """Stochastic human model: fixed action probabilities per velocity state."""
    batch_independent = True

    def __init__(self, cfg, side, seed, name="dense-model"):
        self.name = name
        rng = np.random.default_rng(seed)
        N = n_states(cfg, True)
        a, h, ap, hp = np.unravel_index(np.arange(N), (cfg.n_cells, cfg.n_cells, cfg.n_cells + 1, cfg.n_cells + 1))
        me = a if side == 0 else h
        p = np.where(cfg.legal[side, me], rng.random((N, 4)) ** 2 + 0.02, 0)
        self.probs = p / p.sum(1, keepdims=True)
        self.cum = np.cumsum(self.probs, axis=1)

    def act(self, obs, rng):
        i = state_index(obs.cfg, obs.agent, obs.human, obs.agent_prev, obs.human_prev, velocity=True)
        return sample_legal(obs.legal, self.probs[i], rng)


class Participants(Policy):
    """A stateful population: per episode a patience drawn at reset; advances unless the other is within
    reach and patience is not used up, then stays.  Exposes participant_types()."""

    name = "patience"

    def reset(self, cfg, side, batch, rng):
        super().reset(cfg, side, batch, rng)
        self.patience = rng.integers(0, 4, size=batch)
        self.waited = np.zeros(batch, int)

    def participant_types(self):
        return [f"patience-{p}" for p in self.patience]

    def act(self, obs, rng):
        near = np.abs(obs.gap()) <= 1
        wait = near & (self.waited < self.patience) & obs.active
        self.waited += wait
        noise = rng.random(len(obs.me)) < 0.05
        a = np.where(wait, STAY, ADVANCE)
        a = np.where(noise, STAY, a)
        return np.where(obs.legal[np.arange(len(a)), a], a, STAY)
