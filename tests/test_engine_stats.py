"""Statistics: interval coverage on constructed data, tests against known answers, Holm by hand."""
from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import stats as st

from narrow_road.experiments.stats import (bootstrap_diff_ci, compare, holm, holm_family, mann_whitney, mean_ci,
                                           welch, wilson_ci)


def test_mean_ci_covers_about_95_percent_of_skewed_draws():
    rng = np.random.default_rng(0)
    true = 2.0  # exponential with scale 2
    hits = 0
    R = 2000
    for _ in range(R):
        c = mean_ci(rng.exponential(true, size=60))
        hits += c.low <= true <= c.high
    cov = hits / R
    assert 0.92 <= cov <= 0.97, cov


def test_wilson_covers_about_95_percent_including_small_rates():
    rng = np.random.default_rng(1)
    for p, n in ((0.5, 40), (0.05, 100), (0.01, 400)):
        ks = rng.binomial(n, p, size=3000)
        cov = np.mean([(lambda c: c.low <= p <= c.high)(wilson_ci(k, n)) for k in ks])
        assert 0.92 <= cov <= 0.99, (p, n, cov)


def test_bootstrap_diff_ci_covers_true_difference():
    rng = np.random.default_rng(2)
    hits = 0
    R = 300
    for _ in range(R):
        x = rng.normal(1.0, 2.0, size=50)
        y = rng.normal(0.0, 1.0, size=80)
        c = bootstrap_diff_ci(x, y, rng, n_boot=400)
        hits += c.low <= 1.0 <= c.high
    assert 0.90 <= hits / R <= 0.98


def test_wilson_edges_and_errors():
    c = wilson_ci(0, 20)
    assert c.rate == 0 and c.low == 0 and 0 < c.high < 0.2
    c = wilson_ci(20, 20)
    assert c.high == 1 and c.low > 0.8
    assert math.isnan(wilson_ci(0, 0).rate)
    for n in (1, 3, 7, 10, 100, 1000, 12345):        # the bounds hold the rate exactly, also at 0 and 1
        assert wilson_ci(0, n).low == 0.0 and wilson_ci(n, n).high == 1.0
        for k in (0, 1, n // 3, n - 1, n):
            c = wilson_ci(k, n)
            assert c.low <= c.rate <= c.high
    with pytest.raises(ValueError, match="k <= n"):
        wilson_ci(3, 2)
    with pytest.raises(ValueError, match="level"):
        mean_ci([1, 2], level=1.5)


def test_mean_ci_small_samples():
    c = mean_ci([1.0, 3.0])
    assert c.mean == 2 and c.high - 2 == pytest.approx(st.t.ppf(0.975, 1) * math.sqrt(2) / math.sqrt(2))
    assert math.isnan(mean_ci([5.0]).low) and mean_ci([5.0]).mean == 5
    assert math.isnan(mean_ci([]).mean)
    c = mean_ci([4.0, 4.0, 4.0])
    assert c.low == c.high == 4


def test_welch_matches_the_formula():
    x = np.array([1.0, 2.0, 3.0, 4.0, 10.0])
    y = np.array([2.0, 2.5, 3.0])
    vx, vy = x.var(ddof=1) / len(x), y.var(ddof=1) / len(y)
    t = (x.mean() - y.mean()) / math.sqrt(vx + vy)
    df = (vx + vy) ** 2 / (vx ** 2 / (len(x) - 1) + vy ** 2 / (len(y) - 1))
    r = welch(x, y)
    assert r.statistic == pytest.approx(t)
    assert r.p == pytest.approx(2 * st.t.sf(abs(t), df))
    assert welch([1, 1, 1], [1, 1]).p == 1.0
    assert welch([1, 1, 1], [2, 2]).p == 0.0


def test_tests_reject_at_about_alpha_under_the_null():
    rng = np.random.default_rng(3)
    pw, pu = [], []
    for _ in range(600):
        x, y = rng.normal(size=30), rng.normal(size=40)
        pw.append(welch(x, y).p)
        pu.append(mann_whitney(x, y).p)
    assert 0.02 <= np.mean(np.array(pw) < 0.05) <= 0.09
    assert 0.02 <= np.mean(np.array(pu) < 0.05) <= 0.09


def test_mann_whitney_detects_a_shift_and_handles_ties():
    rng = np.random.default_rng(4)
    assert mann_whitney(rng.normal(1, 1, 100), rng.normal(0, 1, 100)).p < 1e-4
    assert mann_whitney([3, 3, 3], [3, 3]).p == 1.0


def test_holm_by_hand():
    p = [0.01, 0.04, 0.03, 0.005]
    # sorted 0.005, 0.01, 0.03, 0.04 times 4, 3, 2, 1 -> 0.02, 0.03, 0.06, 0.04 -> monotone 0.02 .03 .06 .06
    assert holm(p).tolist() == pytest.approx([0.03, 0.06, 0.06, 0.02])
    assert holm([0.5, 0.9]).tolist() == [1.0, 1.0]  # 0.5*2 caps at 1, monotone
    out = holm([np.nan, 0.01, 0.02])
    assert math.isnan(out[0]) and out[1:].tolist() == pytest.approx([0.02, 0.02])


def test_compare_and_holm_family():
    rng = np.random.default_rng(5)
    x, y, z = rng.normal(1, 1, 200), rng.normal(0, 1, 200), rng.normal(0, 1, 200)
    c1 = compare(x, y, np.random.default_rng(0), x_name="x", y_name="y")
    c2 = compare(z, y, np.random.default_rng(0), x_name="z", y_name="y")
    fam = holm_family([c1, c2])
    assert fam[0].p_holm <= 2 * c1.welch_p + 1e-15 and fam[0].p_holm < 1e-6
    assert fam[1].p_holm >= c2.welch_p
    assert c1.diff_low < c1.diff < c1.diff_high
    # seeded: same generator seed, same interval
    assert compare(x, y, np.random.default_rng(0)).diff_low == c1.diff_low
