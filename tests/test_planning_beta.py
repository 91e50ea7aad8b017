"""beta from scores (constructed data), from SVO angles, the per-group report, and bad inputs."""
from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import assume, given, strategies as st

from narrow_road.data.records import Dataset, GameRecord
from narrow_road.planning.beta import (BetaError, beta_from_scores, beta_from_svo, beta_report,
                                       check_beta, score_correlation)


def test_perfect_and_anti_correlation():
    x = np.array([1.0, 5.0, -3.0, 10.0])
    assert beta_from_scores(x, 2 * x + 7) == pytest.approx(0.0)
    assert beta_from_scores(x, -x) == pytest.approx(1.0)
    # uncorrelated by construction: beta 0.5
    assert beta_from_scores([1, -1, 1, -1], [1, 1, -1, -1]) == pytest.approx(0.5)


@given(st.lists(st.floats(-100, 100, allow_subnormal=False), min_size=3, max_size=30), st.floats(0.1, 10),
       st.floats(-50, 50))
def test_beta_is_invariant_to_affine_rescaling(xs, scale, shift):
    x = np.array(xs)
    y = np.cos(x)  # some other vector
    # well-conditioned data only: with a spread near rounding error the shifted copy is another dataset
    assume(np.std(x) > 1e-3 and np.std(y) > 1e-3)
    try:
        b = beta_from_scores(x, y)
    except BetaError:
        return
    assert 0.0 <= b <= 1.0
    assert beta_from_scores(scale * x + shift, y) == pytest.approx(b, abs=1e-6)


def test_correlation_errors():
    with pytest.raises(BetaError, match="at least 2"):
        beta_from_scores([1.0], [2.0])
    with pytest.raises(BetaError, match="zero variance"):
        beta_from_scores([1, 2, 3], [4, 4, 4])
    with pytest.raises(BetaError, match="length"):
        score_correlation([1, 2, 3], [1, 2])


def test_svo_angles():
    assert beta_from_svo(0) == 1.0
    assert beta_from_svo(45) == pytest.approx(0.5)
    assert beta_from_svo(90) == 0.0
    phi = 30.0
    c, s = math.cos(math.radians(phi)), math.sin(math.radians(phi))
    assert beta_from_svo(phi) == pytest.approx(c / (c + s))
    for bad in (-5, 91, float("nan"), "x"):
        with pytest.raises(BetaError):
            beta_from_svo(bad)


def test_check_beta():
    assert check_beta(0) == 0.0 and check_beta("0.25") == 0.25 and check_beta(1) == 1.0
    for bad in (1.5, -0.01, float("inf"), float("nan"), None, "high"):
        with pytest.raises(BetaError):
            check_beta(bad)


def g(i, beh, a, h, outcome="arrived"):
    z = np.zeros(1, int)
    return GameRecord(f"g{i}", beh, z, z, z, z, agent_score=a, human_score=h, outcome=outcome)


def test_report_groups():
    games = [g(0, "A", 10, 20), g(1, "A", 20, 10), g(2, "A", 30, 0),        # A: anti -> 1
             g(3, "B", 1, 1), g(4, "B", 2, 2), g(5, "B", -105, -105, "collision"),  # B: perfect -> 0
             g(6, "C", 5, 5)]                                                # C: one game
    rep = beta_report(Dataset(games + [GameRecord("u", "A", *[np.zeros(1, int)] * 4)]))
    assert rep.all.games == 7
    x = np.array([10, 20, 30, 1, 2, -105, 5.0])
    y = np.array([20, 10, 0, 1, 2, -105, 5.0])
    assert rep.all.beta == pytest.approx((1 - np.corrcoef(x, y)[0, 1]) / 2)
    assert rep.no_collisions.games == 6
    by = {r.group: r for r in rep.by_behavior}
    assert by["A"].beta == pytest.approx(1.0) and by["B"].beta == pytest.approx(0.0)
    assert by["C"].beta is None and "at least 2" in by["C"].note
    with pytest.raises(BetaError):
        beta_report(Dataset([g(0, "A", 1, 1)]))


def test_study_beta(study_export):
    from narrow_road.data.io import read_games
    rep = beta_report(read_games(study_export))
    assert rep.all.games == 328
    # what the data gives (scores are nearly collinear because collisions cost both 100)
    assert 0.0 <= rep.all.beta < 0.01 and rep.no_collisions.beta > rep.all.beta
    assert {r.group for r in rep.by_behavior} == {"aggressiveBehavior", "randomBehavior",
                                                 "semiAggressiveBehavior", "semiCarefulBehavior"}
