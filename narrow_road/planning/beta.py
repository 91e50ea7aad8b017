"""The weight beta of the agent's own outcome: from data, or from a social-value-orientation angle.

The agent optimises ``beta * u(agent) + (1 - beta) * u(human)``.  The paper proposes

    beta = (1 - corr(R_agent, R_human)) / 2

over the final scores of the games of a dataset (Pearson correlation).  :func:`beta_report` gives it
for all scored games, with collisions excluded, and per agent played against (the paper's 0.13 does
not follow from the study data; this reports what the data gives).  :func:`beta_from_svo` maps a
social-value-orientation angle phi (degrees) to ``cos phi / (cos phi + sin phi)``.
Every beta accepted anywhere goes through :func:`check_beta` (finite, in [0, 1]).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from narrow_road.data.records import Dataset


class BetaError(ValueError):
    """A beta that cannot be computed or is out of range; the message says why."""


def check_beta(beta) -> float:
    """``beta`` as a float, or BetaError if it is not a number in [0, 1]."""
    try:
        b = float(beta)
    except (TypeError, ValueError):
        raise BetaError(f"beta must be a number in [0, 1], got {beta!r}") from None
    if not math.isfinite(b) or not 0.0 <= b <= 1.0:
        raise BetaError(f"beta must be in [0, 1], got {beta!r}")
    return b


def score_correlation(agent_scores, human_scores) -> float:
    """Pearson correlation of two score vectors; BetaError for < 2 games or zero variance."""
    x = np.asarray(agent_scores, np.float64).ravel()
    y = np.asarray(human_scores, np.float64).ravel()
    if x.shape != y.shape:
        raise BetaError(f"agent and human score vectors differ in length ({len(x)} vs {len(y)})")
    if len(x) < 2:
        raise BetaError(f"beta needs at least 2 scored games, got {len(x)}")
    if not (np.isfinite(x).all() and np.isfinite(y).all()):
        raise BetaError("scores must be finite numbers")
    dx, dy = x - x.mean(), y - y.mean()
    sx, sy = float(np.sqrt((dx * dx).sum())), float(np.sqrt((dy * dy).sum()))
    if sx == 0 or sy == 0:
        who = "agent" if sx == 0 else "human"
        raise BetaError(f"the {who} scores have zero variance over {len(x)} games: correlation undefined")
    return float(np.clip((dx * dy).sum() / (sx * sy), -1.0, 1.0))


def beta_from_scores(agent_scores, human_scores) -> float:
    """(1 - corr(R_agent, R_human)) / 2."""
    return (1.0 - score_correlation(agent_scores, human_scores)) / 2.0


def beta_from_svo(phi_degrees) -> float:
    """beta = cos(phi) / (cos(phi) + sin(phi)) for a social-value-orientation angle in [0, 90] degrees
    (0: individualist, beta 1; 45: prosocial, beta 0.5; 90: altruist, beta 0)."""
    try:
        phi = float(phi_degrees)
    except (TypeError, ValueError):
        raise BetaError(f"SVO angle must be a number of degrees, got {phi_degrees!r}") from None
    if not math.isfinite(phi) or not 0.0 <= phi <= 90.0:
        raise BetaError(f"SVO angle must be in [0, 90] degrees for beta in [0, 1], got {phi_degrees!r}")
    r = math.radians(phi)
    c, s = math.cos(r), math.sin(r)
    if phi == 90.0:
        c = 0.0
    return check_beta(c / (c + s))


@dataclass
class BetaRow:
    """beta of one group of games (None with a reason when it cannot be computed)."""

    group: str
    games: int
    correlation: float | None
    beta: float | None
    note: str = ""


@dataclass
class BetaReport:
    all: BetaRow
    no_collisions: BetaRow
    by_behavior: list[BetaRow] = field(default_factory=list)

    def rows(self) -> list[BetaRow]:
        return [self.all, self.no_collisions, *self.by_behavior]


def _is_collision(g) -> bool:
    if g.outcome is not None:
        return g.outcome == "collision"
    win = g.extra.get("win") if isinstance(g.extra, dict) else None
    return win is False


def _row(group, games) -> BetaRow:
    x = [g.agent_score for g in games]
    y = [g.human_score for g in games]
    try:
        c = score_correlation(x, y)
        return BetaRow(group, len(games), c, (1.0 - c) / 2.0)
    except BetaError as e:
        return BetaRow(group, len(games), None, None, str(e))


def beta_report(dataset: Dataset) -> BetaReport:
    """beta from the scored games of ``dataset``: all, collisions excluded, per behavior.  Raises
    BetaError only when beta over all games cannot be computed."""
    games = [g for g in dataset.games if g.scored]
    allrow = _row("all", games)
    if allrow.beta is None:
        raise BetaError(allrow.note)
    rep = BetaReport(allrow, _row("no collisions", [g for g in games if not _is_collision(g)]))
    for b in sorted({g.behavior for g in games if g.behavior is not None}):
        rep.by_behavior.append(_row(b, [g for g in games if g.behavior == b]))
    return rep
