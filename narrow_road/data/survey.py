"""The study's post-game survey: mean of each 1-7 answer per agent played against.

Participants rated the agent on a 1-7 scale (``aggressively_value``, ``generously_value``,
``wisely_value``, ``predictable_value``, ``computer_value``).  :func:`survey_means` gives, per behavior,
each question's mean, standard deviation and number of answers (not every participant answered every
question), for the report's survey table.  Answers outside 1-7 are not counted and are reported.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from narrow_road.data.records import Dataset

QUESTIONS = ("aggressively_value", "generously_value", "wisely_value", "predictable_value", "computer_value")
SCALE = (1.0, 7.0)


@dataclass
class SurveyRow:
    behavior: str
    games: int                      # games of this behavior with at least one answer
    mean: dict[str, float]          # question -> mean (nan when nobody answered)
    std: dict[str, float]
    n: dict[str, int]               # question -> answers counted


@dataclass
class SurveyTable:
    questions: tuple[str, ...]
    rows: list[SurveyRow]
    out_of_scale: list[tuple[str, str, float]] = field(default_factory=list)  # (game, question, value)


def survey_means(ds: Dataset, questions=None) -> SurveyTable:
    """Per behavior, mean/std/n of each survey question over the records of ``ds``."""
    questions = tuple(questions) if questions else tuple(
        q for q in QUESTIONS if any(q in g.survey for g in ds.games)) or QUESTIONS
    lo, hi = SCALE
    bad = []
    rows = []
    for b in sorted({g.behavior or "" for g in ds.games}):
        gs = [g for g in ds.games if (g.behavior or "") == b]
        mean, std, n = {}, {}, {}
        answered = 0
        for g in gs:
            answered += any(q in g.survey for q in questions)
        for q in questions:
            vals = []
            for g in gs:
                if q in g.survey:
                    v = float(g.survey[q])
                    (vals.append(v) if lo <= v <= hi else bad.append((g.game_id, q, v)))
            a = np.array(vals)
            n[q] = len(a)
            mean[q] = float(a.mean()) if len(a) else float("nan")
            std[q] = float(a.std(ddof=1)) if len(a) > 1 else float("nan")
        if answered:
            rows.append(SurveyRow(b or "(none)", answered, mean, std, n))
    return SurveyTable(questions, rows, bad)
