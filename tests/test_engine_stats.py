"""Statistics: interval coverage on constructed data, tests against known answers, Holm by hand."""
from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import stats as st

from narrow_road.stats import (bootstrap_diff_ci, compare, holm, holm_family, mann_whitney, mean_ci,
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


# ---- statistics on distinct-value counts (what the streaming engine keeps)

from narrow_road.stats import (ValueCounts, bootstrap_counts_ci, compare_counts,  # noqa: E402
                                           mann_whitney_counts, mean_ci_counts, welch_counts)


def _scores(rng, n, p):
    """Game-like scores: a few distinct integers (arrival after 6..9 steps, a collision)."""
    return rng.choice(np.array([24.0, 23.0, 22.0, 21.0, -104.0]), size=n, p=p)


def test_value_counts_round_trip_merge_and_moments():
    rng = np.random.default_rng(5)
    x = _scores(rng, 1000, [0.4, 0.3, 0.15, 0.1, 0.05])
    c = ValueCounts.of(x)
    assert c.n == 1000 and len(c.values) == 5
    assert np.array_equal(c.sample(), np.sort(x))
    assert c.mean == pytest.approx(x.mean(), rel=1e-12) and c.var() == pytest.approx(x.var(ddof=1), rel=1e-12)
    # chunked: any split and merge order gives the same counts (and so the same statistics, exactly)
    parts = [ValueCounts.of(x[:137]), ValueCounts.of(x[137:600]), ValueCounts.of(x[600:])]
    m1 = parts[0].merge(parts[1]).merge(parts[2])
    m2 = parts[2].merge(parts[0].merge(parts[1]))
    assert m1 == c and m2 == c and m1.mean == c.mean and m1.var() == c.var()
    frac = rng.normal(size=50)              # non-integer values take the np.unique route
    assert np.array_equal(ValueCounts.of(frac).sample(), np.sort(frac))
    assert ValueCounts.from_dict(c.to_dict()) == c
    mc, ma = mean_ci_counts(c), mean_ci(x)
    assert (mc.mean, mc.low, mc.high, mc.n) == pytest.approx((ma.mean, ma.low, ma.high, ma.n), rel=1e-12)


def test_welch_and_mann_whitney_from_counts_match_scipy():
    rng = np.random.default_rng(6)
    x = _scores(rng, 700, [0.4, 0.3, 0.15, 0.1, 0.05])
    y = _scores(rng, 900, [0.3, 0.3, 0.2, 0.1, 0.1])
    w = welch_counts(ValueCounts.of(x), ValueCounts.of(y))
    ref = st.ttest_ind(x, y, equal_var=False)
    assert w.statistic == pytest.approx(ref.statistic, rel=1e-9) and w.p == pytest.approx(ref.pvalue, rel=1e-7)
    u = mann_whitney_counts(ValueCounts.of(x), ValueCounts.of(y))
    ref = st.mannwhitneyu(x, y, alternative="two-sided", method="asymptotic")
    assert u.statistic == pytest.approx(ref.statistic) and u.p == pytest.approx(ref.pvalue, rel=1e-9)
    same = ValueCounts.of(np.full(10, 3.0))
    assert mann_whitney_counts(same, same).p == 1.0 and welch_counts(same, same).p == 1.0


def test_counts_bootstrap_has_the_resampling_bootstraps_distribution():
    """Multinomial draws of the counts are the ordinary bootstrap in distribution: both CIs of one
    sample pair agree to within the bootstrap's own Monte Carlo error."""
    rng = np.random.default_rng(7)
    x = _scores(rng, 400, [0.4, 0.3, 0.15, 0.1, 0.05])
    y = _scores(rng, 300, [0.3, 0.3, 0.2, 0.1, 0.1])
    old = bootstrap_diff_ci(x, y, np.random.default_rng(1), n_boot=4000)
    new = bootstrap_counts_ci(ValueCounts.of(x), ValueCounts.of(y), np.random.default_rng(1), n_boot=4000)
    assert new.diff == pytest.approx(old.diff)
    width = old.high - old.low
    assert abs(new.low - old.low) < 0.08 * width and abs(new.high - old.high) < 0.08 * width


def test_counts_bootstrap_covers_the_true_difference():
    rng = np.random.default_rng(8)
    vals = np.array([24.0, 23.0, 22.0, 21.0, -104.0])
    px, py = np.array([0.4, 0.3, 0.15, 0.1, 0.05]), np.array([0.3, 0.3, 0.2, 0.1, 0.1])
    true = float(vals @ px - vals @ py)
    R, hits = 400, 0
    for _ in range(R):
        c = compare_counts(ValueCounts.of(_scores(rng, 300, px)), ValueCounts.of(_scores(rng, 300, py)), rng,
                           n_boot=500)
        hits += c.diff_low <= true <= c.diff_high
    assert 0.92 <= hits / R <= 0.98, hits / R


def _ideal_bootstrap_by_enumeration(x, y, level):
    """Every one of the n^n x n^n equally likely resample pairs (tiny n): the percentile interval's ends
    min{d : P(D <= d) >= q}, by brute force."""
    n = len(x)
    idx = np.array(np.meshgrid(*[np.arange(n)] * n, indexing="ij")).reshape(n, -1).T      # (n^n, n)
    ma, mb = x[idx].mean(axis=1), y[idx].mean(axis=1)
    d = np.sort((ma[:, None] - mb[None, :]).ravel())
    k = [int(math.ceil(q * len(d) - 1e-9)) - 1 for q in (0.5 - level / 2, 0.5 + level / 2)]
    return d[k[0]], d[k[1]]


@pytest.mark.parametrize("x, y", [([-150.0, 24, 24, 21], [-104.0, -104, 3, 30]),     # scores, collisions
                                  ([0.0, 2, 2, 6], [4.0, 4, 10, 10]),                 # a common step of 2
                                  ([7.0, 7, 7, 7], [1.0, 4, 4, 9]),                   # one constant side
                                  ([3.0, 1, 4, 1], [9.0, 2, 6, 5])])
def test_exact_bootstrap_is_the_enumerated_ideal_bootstrap(x, y):
    """The exact bootstrap (characteristic functions and an FFT) gives the interval of all n^n x n^n
    resample pairs, worked out by enumeration, at several levels."""
    from narrow_road.stats import exact_bootstrap_diff_ci
    x, y = np.array(x), np.array(y)
    for level in (0.95, 0.8, 0.5):
        e = exact_bootstrap_diff_ci(ValueCounts.of(x), ValueCounts.of(y), level)
        assert (e.low, e.high) == pytest.approx(_ideal_bootstrap_by_enumeration(x, y, level), abs=1e-9), level
        assert e.diff == pytest.approx(x.mean() - y.mean())


def test_exact_bootstrap_agrees_with_resampling_and_falls_back_where_it_does_not_apply():
    from narrow_road.stats import exact_bootstrap_diff_ci
    rng = np.random.default_rng(10)
    x = _scores(rng, 400, [0.4, 0.3, 0.15, 0.1, 0.05])
    y = _scores(rng, 400, [0.3, 0.3, 0.2, 0.1, 0.1])
    old = bootstrap_diff_ci(x, y, np.random.default_rng(1), n_boot=4000)
    e = exact_bootstrap_diff_ci(ValueCounts.of(x), ValueCounts.of(y))
    width = old.high - old.low
    assert abs(e.low - old.low) < 0.08 * width and abs(e.high - old.high) < 0.08 * width
    # identical samples: the ideal bootstrap of the difference is symmetric about 0
    s = exact_bootstrap_diff_ci(ValueCounts.of(x), ValueCounts.of(x))
    assert s.diff == 0 and s.low == pytest.approx(-s.high) and s.low < 0
    # compare() takes it, without drawing from the generator; unequal sizes, non-integer values and
    # windows longer than the Monte Carlo's cost fall back to the multinomial resamples
    g = np.random.default_rng(3)
    c = compare(x, y, g)
    assert (c.diff_low, c.diff_high) == (e.low, e.high) and g.bit_generator.state == \
        np.random.default_rng(3).bit_generator.state
    assert exact_bootstrap_diff_ci(ValueCounts.of(x), ValueCounts.of(y[:399])) is None
    assert exact_bootstrap_diff_ci(ValueCounts.of(x + 0.5), ValueCounts.of(y)) is None
    assert exact_bootstrap_diff_ci(ValueCounts.of(x), ValueCounts.of(y), max_len=1000) is None
    f = compare(x + 0.5, y, np.random.default_rng(3))
    assert f.diff_low != e.low + 0.5 and abs(f.diff_low - (e.low + 0.5)) < 0.08 * width


def test_exact_bootstrap_covers_the_true_difference():
    from narrow_road.stats import exact_bootstrap_diff_ci
    rng = np.random.default_rng(11)
    vals = np.array([24.0, 23.0, 22.0, 21.0, -104.0])
    px, py = np.array([0.4, 0.3, 0.15, 0.1, 0.05]), np.array([0.3, 0.3, 0.2, 0.1, 0.1])
    true = float(vals @ px - vals @ py)
    R, hits = 300, 0
    for _ in range(R):
        c = exact_bootstrap_diff_ci(ValueCounts.of(_scores(rng, 200, px)), ValueCounts.of(_scores(rng, 200, py)))
        hits += c.low <= true <= c.high
    assert 0.91 <= hits / R <= 0.98, hits / R


def test_compare_accepts_counts_and_arrays_alike():
    rng = np.random.default_rng(9)
    x, y = _scores(rng, 500, [0.4, 0.3, 0.15, 0.1, 0.05]), _scores(rng, 500, [0.3, 0.3, 0.2, 0.1, 0.1])
    a = compare(x, y, np.random.default_rng(3))
    b = compare(ValueCounts.of(x), ValueCounts.of(y), np.random.default_rng(3))
    assert (a.diff, a.diff_low, a.diff_high) == pytest.approx((b.diff, b.diff_low, b.diff_high))
    assert a.welch_p == pytest.approx(b.welch_p, rel=1e-7)
    with pytest.raises(ValueError, match="NaN"):
        ValueCounts.of([1.0, float("nan")])


def test_plain_python_distribution_functions_agree_with_scipy():
    """The statistics' own normal and Student-t functions (no scipy.special at start-up) against scipy's,
    over the levels and degrees of freedom evaluations meet (df up to 1e7, fractional Welch df)."""
    from scipy.special import ndtr, ndtri, stdtr, stdtrit
    from narrow_road.stats import _normal_quantile, _normal_sf, _t_quantile, _t_sf
    for q in (1e-12, 1e-6, 0.001, 0.025, 0.3, 0.5, 0.7, 0.95, 0.975, 0.995, 0.999999):
        assert _normal_quantile(q) == pytest.approx(float(ndtri(q)), rel=1e-14, abs=1e-15)
    for z in (-8, -3, -1, -0.1, 0, 0.5, 1.96, 5, 10, 30):
        assert _normal_sf(z) == pytest.approx(float(ndtr(-z)), rel=1e-12)
    for df in (1, 2, 3, 4, 7, 19, 49, 50, 51, 99, 999, 1000, 1001, 1e4, 1e5, 1e6, 1e7, 3.7, 1234.5, 1.5e6 + 0.3):
        for q in (0.025, 0.1, 0.5, 0.9, 0.975, 0.995, 0.9995):
            assert _t_quantile(q, df) == pytest.approx(float(stdtrit(df, q)), rel=1e-11, abs=1e-14), (df, q)
        for x in (0, 0.1, 1, 1.96, 4, 10, 30, -1, -3):
            assert _t_sf(x, df) == pytest.approx(float(stdtr(df, -x)), rel=1e-9), (df, x)
    assert _t_sf(math.inf, 5) == 0.0 and _t_quantile(1.0, 5) == math.inf and math.isnan(_t_sf(math.nan, 5))
