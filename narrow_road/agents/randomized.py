"""Random agents: the study's kind (one fixed random table) and a fresh coin flip every move.

``random`` is what the study played: a *deterministic* policy whose action in each state was drawn
once at random.  Here the table covers every velocity state of the dense index
(:func:`narrow_road.grid.states.state_index`, a superset of the reachable ones), and each state's
action is drawn uniformly among the player's legal actions by a generator seeded with ``seed``, so
the same seed gives the same table on every machine.  (The study's own random table is available
as ``table:EXPORT#randomBehavior``.)

``fresh-random`` draws a new uniform legal action at every move from the ``rng`` the game passes
in; :meth:`FreshRandomPolicy.action_probs` gives the uniform distribution for exact evaluation.
"""
from __future__ import annotations

import numpy as np

from narrow_road.grid.rules import AGENT, GridConfig
from narrow_road.grid.states import n_states, state_index
from narrow_road.policy import Observation, Policy, sample_legal
from narrow_road.registry import register_agent


def random_table(cfg: GridConfig, side: int, seed: int = 0) -> np.ndarray:
    """(n_states(velocity),) action codes: one uniform legal action per state, from ``seed``.

    The state index is taken from the side's own view (``me``, ``other``, ``me_prev``,
    ``other_prev``); states whose ``me`` cell does not exist get ``stay``.
    """
    rng = np.random.default_rng(seed)
    S = n_states(cfg, velocity=True)
    u = rng.random(S)
    me = np.arange(S) // (S // cfg.n_cells)          # leading component of the index
    legal = cfg.legal[side, me]                       # (S, 4)
    n_legal = legal.sum(axis=1)
    k = np.minimum((u * np.maximum(n_legal, 1)).astype(np.int64), np.maximum(n_legal - 1, 0))
    order = np.cumsum(legal, axis=1) - 1              # rank of each legal action
    pick = np.argmax(legal & (order == k[:, None]), axis=1)
    return np.where(n_legal > 0, pick, 1).astype(np.int64)


class RandomTablePolicy(Policy):
    """One fixed random table (the study's ``random`` agent), seeded."""

    def __init__(self, cfg: GridConfig | None = None, seed: int = 0):
        self.name = "random"
        self.seed = int(seed)
        self.cfg = cfg
        self.side = AGENT
        self._tables: dict[tuple, np.ndarray] = {}

    def table(self, cfg: GridConfig, side: int) -> np.ndarray:
        key = (cfg, side)
        if key not in self._tables:
            self._tables[key] = random_table(cfg, side, self.seed)
        return self._tables[key]

    def act(self, obs: Observation, rng: np.random.Generator | None = None) -> np.ndarray:
        idx = state_index(obs.cfg, obs.me, obs.other, obs.me_prev, obs.other_prev, velocity=True)
        return self.table(obs.cfg, obs.side)[idx]

    def action_probs(self, obs: Observation) -> np.ndarray:
        a = self.act(obs)
        p = np.zeros((len(a), 4))
        p[np.arange(len(a)), a] = 1.0
        return p


class FreshRandomPolicy(Policy):
    """A new uniformly random legal action at every move."""

    name = "fresh-random"

    def act(self, obs: Observation, rng: np.random.Generator) -> np.ndarray:
        if rng is None:
            raise ValueError("fresh-random needs the game's np.random.Generator to act")
        return sample_legal(obs.legal, None, rng)

    def action_probs(self, obs: Observation) -> np.ndarray:
        legal = obs.legal.astype(float)
        return legal / legal.sum(axis=1, keepdims=True)


def random_agent(cfg: GridConfig | None = None, seed: int = 0, **kw) -> RandomTablePolicy:
    if kw:
        raise TypeError(f"random takes only seed=, got {sorted(kw)}")
    return RandomTablePolicy(cfg, seed=seed)


def fresh_random_agent(cfg: GridConfig | None = None, **kw) -> FreshRandomPolicy:
    if kw:
        raise TypeError(f"fresh-random takes no options, got {sorted(kw)}")
    return FreshRandomPolicy()


__all__ = ["random_table", "RandomTablePolicy", "FreshRandomPolicy", "random_agent", "fresh_random_agent"]


def _register():
    register_agent("random", "the study's kind of random agent: one fixed random table (seed=0)")(random_agent)
    register_agent("fresh-random", "a new uniformly random legal action every move")(fresh_random_agent)


_register()
