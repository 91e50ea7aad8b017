"""Tiny policies for the recording tests (the real agents and populations live elsewhere)."""
from __future__ import annotations

import numpy as np

from narrow_road.grid.rules import ADVANCE, DOWN, STAY, UP
from narrow_road.policy import Policy, sample_legal


class Always(Policy):
    """Plays one fixed action (stay where it is illegal)."""

    def __init__(self, action: int):
        self.action, self.name = action, f"always-{action}"

    def act(self, obs, rng):
        return np.where(obs.legal[:, self.action], self.action, STAY)


class Script(Policy):
    """Plays ``actions[t]`` at step t (then stay)."""

    name = "script"

    def __init__(self, actions):
        self.actions = list(actions)

    def act(self, obs, rng):
        t = int(obs.t[0])
        return np.full(len(obs.me), self.actions[t] if t < len(self.actions) else STAY)


class RandomLegal(Policy):
    """Uniform over legal actions; reports made-up action values [0, 1, 2, 3]."""

    name = "random-legal"

    def act(self, obs, rng):
        return sample_legal(obs.legal, None, rng)

    def action_values(self, obs):
        return np.tile(np.arange(4.0), (len(obs.me), 1))


class FailAt(Policy):
    """Advances, then raises at step ``t_fail`` (a crashing policy)."""

    name = "fail-at"

    def __init__(self, t_fail: int):
        self.t_fail = t_fail

    def act(self, obs, rng):
        if int(obs.t.max()) >= self.t_fail:
            raise RuntimeError(f"policy crashed at step {self.t_fail}")
        return np.where(obs.legal[:, ADVANCE], ADVANCE, STAY)


__all__ = ["Always", "Script", "RandomLegal", "FailAt", "ADVANCE", "DOWN", "STAY", "UP"]
