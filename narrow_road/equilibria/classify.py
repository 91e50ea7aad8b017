"""Which human trajectories follow a strategy of the paper's Theorem (the Nash-equilibrium figure).

A game's human trajectory is *consistent* with a strategy when every move the human made is one
the strategy allows in the position before that move (:func:`narrow_road.equilibria.theorem.allowed`,
B's "may either" choices included; the human's previous position is part of the observation).
Each game is labelled ``careful`` (consistent with B only), ``aggressive`` (A only), ``both``
(possible when the agent never came near) or ``neither``; games without a move are left out.
Counts come with 95% Wilson intervals.
"""
from __future__ import annotations

from collections import defaultdict
from dataclasses import dataclass, field

import numpy as np

from narrow_road.data.records import Dataset
from narrow_road.equilibria.theorem import allowed
from narrow_road.grid.rules import HUMAN, NONE
from narrow_road.policy import Observation

LABELS = ("careful", "aggressive", "both", "neither")


@dataclass
class Rate:
    label: str
    count: int
    n: int
    rate: float
    low: float
    high: float


@dataclass
class TrajectoryReport:
    labels: dict[str, str]                 # game id -> label
    n_games: int
    excluded: list[str]                    # games without moves
    rates: list[Rate]                      # per label, plus consistent-with-careful / -aggressive
    first_violation: dict[str, dict] = field(default_factory=dict)  # game id -> where B and A fail

    def rate(self, label: str) -> Rate:
        for r in self.rates:
            if r.label == label:
                return r
        raise KeyError(f"no rate {label!r}; have {[r.label for r in self.rates]}")


def wilson(k: int, n: int, z: float = 1.959963984540054) -> tuple[float, float, float]:
    """(rate, low, high) of the Wilson score interval; NaNs when n = 0."""
    if n == 0:
        return float("nan"), float("nan"), float("nan")
    p = k / n
    denom = 1 + z * z / n
    centre = (p + z * z / (2 * n)) / denom
    half = z * np.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / denom
    return float(p), float(max(0.0, centre - half)), float(min(1.0, centre + half))


def move_consistency(game) -> tuple[np.ndarray, np.ndarray, Observation]:
    """Per move of ``game``: (allowed by B, allowed by A, the human's observations)."""
    cfg = game.cfg
    a = np.asarray(game.agent_cells, np.int64)
    h = np.asarray(game.human_cells, np.int64)
    ap = np.concatenate([[NONE], a[:-1]])
    hp = np.concatenate([[NONE], h[:-1]])
    T = len(a)
    obs = Observation(cfg, HUMAN, h, a, hp, ap, np.arange(T), np.ones(T, bool))
    act = np.asarray(game.human_actions, np.int64)
    rows = np.arange(T)
    return allowed("B", obs)[rows, act], allowed("A", obs)[rows, act], obs


def classify_trajectories(dataset: Dataset, *, scored_only: bool = True) -> TrajectoryReport:
    """Label every human trajectory of ``dataset`` (its scored games unless ``scored_only=False``)."""
    games = [g for g in dataset.games if g.scored or not scored_only]
    labels, excluded, where = {}, [], {}
    for g in games:
        if g.steps == 0:
            excluded.append(g.game_id)
            continue
        okB, okA, obs = move_consistency(g)
        b, a = bool(okB.all()), bool(okA.all())
        labels[g.game_id] = "both" if (a and b) else "careful" if b else "aggressive" if a else "neither"
        info = {}
        for name, ok in (("careful", okB), ("aggressive", okA)):
            if not ok.all():
                k = int(np.argmin(ok))
                info[name] = {"move": k, "human": int(obs.me[k]), "agent": int(obs.other[k]),
                              "action": int(g.human_actions[k])}
        where[g.game_id] = info
    n = len(labels)
    counts = defaultdict(int)
    for lab in labels.values():
        counts[lab] += 1
    rates = [Rate(lab, counts[lab], n, *wilson(counts[lab], n)) for lab in LABELS]
    for name, incl in (("consistent-careful", ("careful", "both")), ("consistent-aggressive", ("aggressive", "both")),
                       ("consistent-any", ("careful", "aggressive", "both"))):
        k = sum(counts[x] for x in incl)
        rates.append(Rate(name, k, n, *wilson(k, n)))
    return TrajectoryReport(labels, n, excluded, rates, where)


__all__ = ["classify_trajectories", "TrajectoryReport", "Rate", "LABELS", "wilson", "move_consistency"]
