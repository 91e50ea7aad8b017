"""Shared helpers of the planning/models tests: scripted players and a small game simulator."""
from __future__ import annotations

import numpy as np

from narrow_road.data.records import Dataset, GameRecord
from narrow_road.grid.rules import (ADVANCE, AGENT, HUMAN, OUTCOME_NAMES, STAY, advance,
                                    initial_state)
from narrow_road.policy import Policy, observe


class Scripted(Policy):
    """A deterministic policy from a function of the observation."""

    def __init__(self, fn, name="scripted"):
        self.fn, self.name = fn, name

    def act(self, obs, rng):
        return np.asarray(self.fn(obs), dtype=np.int64)


always_advance = Scripted(lambda o: np.where(o.legal[:, ADVANCE], ADVANCE, STAY), "advance")
always_stay = Scripted(lambda o: np.full(len(o.me), STAY), "stay")


def simulate(cfg, agent, human, B, seed, behavior="sim"):
    """Play B games; returns (final GameState, Dataset of the games)."""
    rng = np.random.default_rng(seed)
    s = initial_state(cfg, B)
    agent.reset(cfg, AGENT, B, rng)
    human.reset(cfg, HUMAN, B, rng)
    hist = []
    while not s.done.all():
        run = ~s.done
        aa = agent.act(observe(cfg, s, AGENT), rng)
        ha = human.act(observe(cfg, s, HUMAN), rng)
        hist.append((s.agent.copy(), s.human.copy(), np.where(s.agent_home, STAY, aa), ha.copy(), run))
        s = advance(cfg, s, aa, ha)
    games = []
    for i in range(B):
        rows = [(a[i], h[i], x[i], y[i]) for a, h, x, y, r in hist if r[i]]
        ac, hc, xa, ya = (np.array(v) for v in zip(*rows))
        games.append(GameRecord(f"g{i}", behavior, ac, hc, xa, ya, float(s.agent_score[i]),
                                float(s.human_score[i]), OUTCOME_NAMES[s.outcome[i]], n=cfg.n, bays=cfg.bays))
    return s, Dataset(games)
