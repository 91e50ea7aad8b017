"""Seeded random play of a GridRoad-v0 env, logged step by step (for tests comparing two code paths)."""
from __future__ import annotations

import numpy as np


def random_play_log(env, seed: int, episodes: int) -> list:
    """Reset with ``seed + episode``; act a random legal action (and an illegal one about 10% of the time);
    log the first observation and humans of each episode and every step's result."""
    rng = np.random.default_rng(seed)
    log = []
    for ep in range(episodes):
        obs, info = env.reset(seed=seed + ep)
        log.append((tuple(obs), info["humans"]))
        done = False
        while not done:
            legal = np.flatnonzero(info["action_mask"])
            a = int(rng.choice(legal)) if rng.random() < 0.9 else int(rng.integers(4))  # some illegal picks
            obs, r, term, trunc, info = env.step(a)
            done = term or trunc
            log.append((tuple(obs), r, term, trunc, info["outcome"], info["illegal"], info["agent_score"],
                        info["human_score"], info["t"]))
    return log
