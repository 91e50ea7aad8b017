"""Game records: the toolkit's in-memory form of one played game, shared by every reader and writer.

A :class:`GameRecord` holds the positions *before* each move and the actions taken, exactly like the
study's log (``log[k] = {"red": "from: a3, action: right", "blue": ...}``), in the cell and action codes
of :mod:`narrow_road.grid.rules`.  A :class:`Dataset` is a list of records plus the entries a reader
skipped, each with its id and reason, so nothing is lost silently.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from narrow_road.grid.rules import GridConfig


@dataclass
class GameRecord:
    game_id: str
    behavior: str | None            # the agent the human played against (study name or SPEC)
    agent_cells: np.ndarray         # (T,) agent cell before each move
    human_cells: np.ndarray         # (T,) human cell before each move
    agent_actions: np.ndarray       # (T,) agent action code of each move
    human_actions: np.ndarray       # (T,) human action code of each move
    agent_score: float | None = None
    human_score: float | None = None
    outcome: str | None = None      # 'arrived' | 'collision' | 'timeout' | None (unknown / partial)
    n: int = 6                      # grid columns
    bays: tuple[int, ...] | None = None
    survey: dict = field(default_factory=dict)   # e.g. {"aggressively_value": 5.0, ...}
    extra: dict = field(default_factory=dict)    # anything else worth keeping (win, steps, population...)

    @property
    def steps(self) -> int:
        return len(self.agent_actions)

    @property
    def scored(self) -> bool:
        return self.agent_score is not None and self.human_score is not None

    @property
    def cfg(self) -> GridConfig:
        return GridConfig(n=self.n, bays=self.bays)


@dataclass
class Skipped:
    game_id: str
    reason: str


@dataclass
class Dataset:
    games: list[GameRecord]
    skipped: list[Skipped] = field(default_factory=list)
    source: str = ""

    def __len__(self):
        return len(self.games)

    def __iter__(self):
        return iter(self.games)

    def scored(self) -> "Dataset":
        return Dataset([g for g in self.games if g.scored], self.skipped, self.source)

    def by_behavior(self, behaviors) -> "Dataset":
        keep = set(behaviors)
        return Dataset([g for g in self.games if g.behavior in keep], self.skipped, self.source)

    def behaviors(self) -> list[str]:
        return sorted({g.behavior for g in self.games if g.behavior is not None})

    def scores(self) -> tuple[np.ndarray, np.ndarray]:
        """(agent scores, human scores) of the scored games."""
        s = [g for g in self.games if g.scored]
        return np.array([g.agent_score for g in s], float), np.array([g.human_score for g in s], float)
