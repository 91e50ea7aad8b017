"""The one policy interface: a batched ``act`` over many games at once.

Rules, tables, solved MDPs, scripted human-like players and neural networks all implement
:class:`Policy`.  A policy plays one *side* (``AGENT`` or ``HUMAN``, see :mod:`narrow_road.grid.rules`)
chosen at :meth:`Policy.reset`; it sees an :class:`Observation` of every game in the batch in
absolute board cells (``me``/``other`` name the cells from its own side) and returns one action
code per game.  Actions of finished games are ignored by the rules.
"""
from __future__ import annotations

import copy
from dataclasses import dataclass

import numpy as np

from narrow_road.grid.rules import AGENT, HUMAN, NONE, GameState, GridConfig


@dataclass
class Observation:
    """What a player sees of B games: its own and the other's cell and previous cell, the step."""

    cfg: GridConfig
    side: int
    me: np.ndarray
    other: np.ndarray
    me_prev: np.ndarray
    other_prev: np.ndarray
    t: np.ndarray
    active: np.ndarray
    # optional: the dense velocity-state index of each game (grid.states.state_index), when the caller
    # has computed it once for both players (the engine does for policies with reads_velocity_index)
    velocity_index: np.ndarray | None = None

    @property
    def agent(self):
        return self.me if self.side == AGENT else self.other

    @property
    def human(self):
        return self.other if self.side == AGENT else self.me

    @property
    def agent_prev(self):
        return self.me_prev if self.side == AGENT else self.other_prev

    @property
    def human_prev(self):
        return self.other_prev if self.side == AGENT else self.me_prev

    @property
    def legal(self) -> np.ndarray:
        """(B, 4) legal-action mask of this side."""
        return self.cfg.legal[self.side, self.me]

    def gap(self) -> np.ndarray:
        """Columns between the two players along my direction of travel (negative once passed)."""
        cm, co = self.cfg.col[self.me], self.cfg.col[self.other]
        return (co - cm) if self.side == HUMAN else (cm - co)


def observe(cfg: GridConfig, s: GameState, side: int, active: np.ndarray | None = None,
            velocity_index: np.ndarray | None = None) -> Observation:
    """What ``side`` sees of the games ``s``; ``active`` (default ``~s.done``) and ``velocity_index`` may
    be passed in when the caller has them for both sides."""
    active = ~s.done if active is None else active
    if side == AGENT:
        return Observation(cfg, AGENT, s.agent, s.human, s.agent_prev, s.human_prev, s.t, active, velocity_index)
    return Observation(cfg, HUMAN, s.human, s.agent, s.human_prev, s.agent_prev, s.t, active, velocity_index)


class Policy:
    """Base class.  Subclasses override :meth:`act` (and :meth:`reset` when they keep per-episode
    state or draw per-participant parameters).  Every random draw uses the ``rng`` passed in."""

    name: str = "policy"
    reads_velocity_index: bool = False   # act uses Observation.velocity_index when it is given

    def reset(self, cfg: GridConfig, side: int, batch: int, rng: np.random.Generator) -> None:
        self.cfg, self.side, self.batch = cfg, side, batch

    def act(self, obs: Observation, rng: np.random.Generator) -> np.ndarray:  # pragma: no cover
        raise NotImplementedError

    def action_probs(self, obs: Observation) -> np.ndarray | None:
        """(B, 4) probability of each action, for stochastic policies that can say it (used by exact
        policy evaluation and likelihoods).  None means: deterministic, ask :meth:`act`."""
        return None

    def action_values(self, obs: Observation) -> np.ndarray | None:
        """(B, 4) values of each action where the policy has them (solved MDPs), else None."""
        return None

    def __repr__(self):
        return f"<{type(self).__name__} {self.name}>"


# policies known to act on each game from its observation alone (no per-episode state); a class can say
# so itself with ``batch_independent = True``
KNOWN_BATCH_INDEPENDENT = {
    "narrow_road.agents.table.TablePolicy",
    "narrow_road.humans.laplace.LaplaceModel",
    "narrow_road.planning.policy.SolvedPolicy",
    "narrow_road.agents.rule_based.RulePolicy",
    "narrow_road.agents.randomized.RandomTablePolicy",
    "narrow_road.agents.randomized.FreshRandomPolicy",
}


def is_batch_independent(p: Policy) -> bool:
    """True if ``p`` acts on each game from its own observation alone (no per-episode state), so a batch
    may drop finished games without telling it; otherwise a policy that keeps per-game state provides
    ``compact(keep)``.  Part of the policy interface: the engine, the batched scene and ensembles of
    policies all ask it."""
    flag = getattr(p, "batch_independent", None)
    if flag is not None:
        return bool(flag)
    cls = type(p)
    return f"{cls.__module__}.{cls.__qualname__}" in KNOWN_BATCH_INDEPENDENT


def sample_legal(legal: np.ndarray, probs: np.ndarray | None, rng: np.random.Generator) -> np.ndarray:
    """Draw one action per row from ``probs`` (B, 4) restricted to ``legal`` (B, 4); uniform if None.
    A row with no legal move or no probability on one (a state off the board's cells) plays action 0
    (ADVANCE); it draws its uniform all the same."""
    p = legal.astype(float) if probs is None else np.where(legal, probs, 0.0)
    tot = p.sum(axis=1, keepdims=True)
    none = tot[:, 0] <= 0
    if none.any():
        tot[none] = 1.0
    p = p / tot
    u = rng.random(len(p))[:, None]
    idx = (np.cumsum(p, axis=1) < u).sum(axis=1)
    last_legal = 3 - np.argmax(legal[:, ::-1], axis=1)  # guards against rounding past the end
    idx = np.minimum(idx, last_legal)
    if none.any():
        idx[none] = 0
    return idx


def as_action(action, n: int = 4, what: str = "action") -> int:
    """A discrete action given to an env's ``step``: a Python / numpy integer, or a one-element integer
    array (what SB3 passes), in ``0..n-1``.  A float (2.5), a string ('0'), a bool (True) or a bigger array
    is a ValueError naming the valid actions - never silently truncated to an int."""
    x = action
    if isinstance(x, np.ndarray):
        if x.size != 1 or not np.issubdtype(x.dtype, np.integer):
            raise ValueError(f"{what} must be one integer 0..{n - 1}, got an array of {x.dtype} with shape "
                             f"{x.shape}")
        x = x.reshape(-1)[0]
    if isinstance(x, (bool, np.bool_)) or not isinstance(x, (int, np.integer)):
        raise ValueError(f"{what} must be an integer 0..{n - 1} (advance, stay, down, up), got "
                         f"{type(action).__name__} {action!r:.40}")
    if not 0 <= x < n:
        raise ValueError(f"{what} must be in 0..{n - 1} (advance, stay, down, up), got {action!r}")
    return int(x)


CACHE_ATTRS = ("_tab_cache", "_cum_cache", "_off_cache", "_chain_cache")   # the humans' per-board derived tables (filled lazily)


def shared_copies(policy: Policy, n: int) -> list[Policy]:
    """``n`` deep copies of ``policy`` (per-game state of their own) that share its per-board table caches
    (dicts named ``*_cache``, keyed by board and derived from the parameters alone) and its ``meta`` (the
    fit's record: read only, and for `study` tens of kilobytes), so N envs build the tables of a human
    model once, not N times, and a copy costs well under a millisecond."""
    memo: dict = {}
    seen: set = set()

    def walk(o):
        if id(o) in seen or not isinstance(o, Policy):
            return
        seen.add(id(o))
        for name in CACHE_ATTRS:
            o.__dict__.setdefault(name, {})
        for k, v in o.__dict__.items():
            if (k.endswith("_cache") or k == "meta") and isinstance(v, dict):
                memo[id(v)] = v     # derived tables and the model's metadata: shared, never per game
            elif isinstance(v, (list, tuple)):
                for x in v:
                    walk(x)
            else:
                walk(v)
    walk(policy)
    return [copy.deepcopy(policy, dict(memo)) for _ in range(n)]


__all__ = ["Observation", "observe", "Policy", "is_batch_independent", "sample_legal", "NONE", "as_action",
           "shared_copies", "CACHE_ATTRS"]
