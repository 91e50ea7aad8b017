"""Honest statistics for comparing agents: confidence intervals, tests and multiple-comparison control.

Pure functions over 1-d samples (per-episode scores) and counts:

* :func:`mean_ci` - mean with a Student-t confidence interval;
* :func:`wilson_ci` - Wilson score interval of a rate (collision / timeout rates);
* :func:`welch` - Welch's unequal-variance t-test;
* :func:`mann_whitney` - Mann-Whitney U test (scipy), two-sided;
* :func:`holm` - Holm-Bonferroni step-down adjustment of a family of p-values;
* :func:`bootstrap_diff_ci` - percentile bootstrap CI of a difference of means (seeded generator),
  resampling every observation (the reference; O(n_boot x n));
* :class:`ValueCounts` - a sample as its distinct values and their counts: exact, mergeable (a streaming
  engine adds chunk after chunk), and all that the tests below need.  Scores take few distinct values
  (a grid game's score is an integer between -150 and 30), so a million episodes are a few hundred counts;
* :func:`bootstrap_counts_ci` - the same percentile bootstrap drawn on the distinct values: a resample of
  n observations from a sample with counts c is a multinomial draw of n over the values with probabilities
  c / n, so each resample costs O(distinct values) instead of O(n) - the same distribution of resampled
  means (``tests/test_engine_stats.py`` checks it against :func:`bootstrap_diff_ci` and its coverage);
* :func:`exact_bootstrap_diff_ci` - that percentile bootstrap with infinitely many resamples, computed
  exactly (characteristic functions and one FFT) for two samples of the same size with integer values;
  the comparisons use it where it is cheaper than the 2,000 multinomial resamples (1,000 games: ~5 ms
  against ~20 ms a comparison) and the resamples elsewhere, so their interval is the same bootstrap's,
  without its Monte Carlo error where exact (enumerated by brute force in ``tests/test_engine_stats.py``);
* :func:`mean_ci_counts`, :func:`welch_counts`, :func:`mann_whitney_counts` - the interval and the tests
  from counts (Mann-Whitney's asymptotic normal form with tie and continuity correction, as scipy's);
* :func:`compare` / :func:`compare_counts` - all of the above for one pair of samples, as a :class:`Comparison`.

Degenerate input (too few values, zero variance) gives NaN or an exact answer, never an exception,
except for genuinely bad arguments (a confidence level outside (0, 1), a negative count), which raise
ValueError naming the argument.

The one statistics module of the toolkit: the engine and the report (:mod:`narrow_road.experiments`), the
continuous scenario's evaluation, the validation of the human models (:mod:`narrow_road.humans.validation`)
all take their intervals and tests from here.  It needs only numpy (scipy inside the functions that use it),
so it sits on the lowest floor, beside :mod:`narrow_road.files`: every layer may use it.
"""
from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from functools import lru_cache

import numpy as np


# ---- the distributions' functions, in plain Python -----------------------------------------------
# scipy.special costs 0.3-1 s of start-up (its array-API layer), more than a short ``evaluate`` may take;
# these four are all the statistics need.  Accuracy (tests/test_engine_stats.py, against scipy): the
# normal functions to a few ulps, the Student-t quantile to ~1e-13 relative, its tail to ~1e-10 relative
# at df up to 1e7 (the incomplete beta's continued fraction), far below any interval's printed digits.

_SQRT2 = math.sqrt(2.0)
_FPMIN = 1e-300


def _normal_sf(z: float) -> float:
    """Standard normal survival function P(Z > z)."""
    return 0.5 * math.erfc(z / _SQRT2)


# Acklam's rational approximation of the normal quantile (relative error < 1.2e-9), then Halley steps
_A = (-3.969683028665376e+01, 2.209460984245205e+02, -2.759285104469687e+02, 1.383577518672690e+02,
      -3.066479806614716e+01, 2.506628277459239e+00)
_B = (-5.447609879822406e+01, 1.615858368580409e+02, -1.556989798598866e+02, 6.680131188771972e+01,
      -1.328068155288572e+01)
_C = (-7.784894002430293e-03, -3.223964580411365e-01, -2.400758277161838e+00, -2.549732539343734e+00,
      4.374664141464968e+00, 2.938163982698783e+00)
_D = (7.784695709041462e-03, 3.224671290700398e-01, 2.445134137142996e+00, 3.754408661907416e+00)


def _normal_quantile(q: float) -> float:
    """Standard normal quantile (inverse of P(Z <= z))."""
    if not 0.0 < q < 1.0:
        return -math.inf if q == 0.0 else (math.inf if q == 1.0 else math.nan)
    lo = 0.02425
    if q < lo or q > 1 - lo:
        r = math.sqrt(-2.0 * math.log(q if q < lo else 1.0 - q))
        z = ((((((_C[0] * r + _C[1]) * r + _C[2]) * r + _C[3]) * r + _C[4]) * r + _C[5])
             / ((((_D[0] * r + _D[1]) * r + _D[2]) * r + _D[3]) * r + 1.0))
        z = z if q < lo else -z
    else:
        r = q - 0.5
        r2 = r * r
        z = (((((_A[0] * r2 + _A[1]) * r2 + _A[2]) * r2 + _A[3]) * r2 + _A[4]) * r2 + _A[5]) * r / \
            (((((_B[0] * r2 + _B[1]) * r2 + _B[2]) * r2 + _B[3]) * r2 + _B[4]) * r2 + 1.0)
    for _ in range(2):      # Halley on P(Z <= z) - q, the cdf from erfc (no cancellation in either tail)
        e = (0.5 * math.erfc(-z / _SQRT2) - q) if z < 0 else (1.0 - q) - 0.5 * math.erfc(z / _SQRT2)
        u = e * math.sqrt(2 * math.pi) * math.exp(z * z / 2)
        z = z - u / (1 + z * u / 2)
    return z


def _betacf(a: float, b: float, x: float) -> float:
    """The continued fraction of the regularized incomplete beta function (modified Lentz)."""
    qab, qap, qam = a + b, a + 1.0, a - 1.0
    c, d = 1.0, 1.0 - qab * x / qap
    d = 1.0 / (d if abs(d) > _FPMIN else _FPMIN)
    h = d
    for m in range(1, 200 + int(20 * math.sqrt(max(a, b)))):
        m2 = 2 * m
        aa = m * (b - m) * x / ((qam + m2) * (a + m2))
        d = 1.0 + aa * d
        d = 1.0 / (d if abs(d) > _FPMIN else _FPMIN)
        c = 1.0 + aa / c
        c = c if abs(c) > _FPMIN else _FPMIN
        h *= d * c
        aa = -(a + m) * (qab + m) * x / ((a + m2) * (qap + m2))
        d = 1.0 + aa * d
        d = 1.0 / (d if abs(d) > _FPMIN else _FPMIN)
        c = 1.0 + aa / c
        c = c if abs(c) > _FPMIN else _FPMIN
        de = d * c
        h *= de
        if abs(de - 1.0) < 1e-16:
            break
    return h


def _stirling_tail(x: float) -> float:
    """lgamma(x) - ((x - 1/2) log x - x + log(2 pi) / 2): the Stirling series (x >= 50: to the last bit)."""
    r = 1.0 / (x * x)
    return (1 / 12 - r * (1 / 360 - r * (1 / 1260 - r / 1680))) / x


def _log_beta_half(a: float) -> float:
    """lgamma(a + 1/2) - lgamma(a) - lgamma(1/2), without math.lgamma's cancellation at large ``a``."""
    if a < 50:
        return math.lgamma(a + 0.5) - math.lgamma(a) - math.lgamma(0.5)
    return (a * math.log1p(0.5 / a) + 0.5 * math.log(a) - 0.5 + _stirling_tail(a + 0.5) - _stirling_tail(a)
            - 0.5 * math.log(math.pi))


def _betainc_half(a: float, x: float, y: float, log_x: float, log_y: float) -> float:
    """Regularized incomplete beta function I_x(a, 1/2), given ``x``, ``y = 1 - x`` and their logarithms
    (each computed without cancellation: ``a * log x`` is large when ``a`` is)."""
    if x <= 0.0:
        return 0.0
    if y <= 0.0:
        return 1.0
    b = 0.5
    lbt = _log_beta_half(a) + a * log_x + b * log_y
    if x < (a + 1.0) / (a + b + 2.0):
        direct = math.exp(lbt) * _betacf(a, b, x) / a
        # near x = 1 the fraction in x feels x's rounding (1 - x is small); its complement, a fraction in
        # y, does not, and loses under two digits while I_x > 0.01
        if direct < 0.01:
            return direct
    return 1.0 - math.exp(lbt) * _betacf(b, a, y) / b


@lru_cache(maxsize=64)
def _t_sf(x: float, df: float) -> float:
    """Student-t survival function P(T > x) with ``df`` degrees of freedom (any real df > 0)."""
    if math.isnan(x) or math.isnan(df):
        return math.nan
    if math.isinf(df):
        return _normal_sf(x)
    if not math.isfinite(x):
        tail = 0.0
    else:       # P(|T| > |x|) = I_{df / (df + x^2)}(df / 2, 1/2); both arguments from the sum, unrounded
        s, x2 = df + x * x, x * x
        tail = 0.5 * _betainc_half(df / 2.0, df / s, x2 / s, -math.log1p(x2 / df),
                                   (2 * math.log(abs(x)) - math.log(s)) if x else -math.inf)
    return tail if x >= 0 else 1.0 - tail


def _t_pdf(x: float, df: float) -> float:
    return math.exp(math.lgamma((df + 1) / 2) - math.lgamma(df / 2) - 0.5 * math.log(df * math.pi)
                    - (df + 1) / 2 * math.log1p(x * x / df))


@lru_cache(maxsize=256)
def _t_quantile(q: float, df: int) -> float:
    """Student-t quantile (inverse of P(T <= t)) with ``df`` degrees of freedom."""
    if not 0.0 < q < 1.0:
        return -math.inf if q == 0.0 else (math.inf if q == 1.0 else math.nan)
    if q == 0.5:
        return 0.0
    if q < 0.5:
        return -_t_quantile(1.0 - q, df)
    z = _normal_quantile(q)
    if df >= 1000:      # Cornish-Fisher in 1/df (Abramowitz & Stegun 26.7.5): the next term is O(df^-5)
        z2 = z * z
        g1 = (z2 + 1) * z / 4
        g2 = ((5 * z2 + 16) * z2 + 3) * z / 96
        g3 = (((3 * z2 + 19) * z2 + 17) * z2 - 15) * z / 384
        g4 = ((((79 * z2 + 776) * z2 + 1482) * z2 - 1920) * z2 - 945) * z / 92160
        v = float(df)
        return z + (g1 + (g2 + (g3 + g4 / v) / v) / v) / v
    if df == 1:
        return math.tan(math.pi * (q - 0.5))
    if df == 2:
        a = 4 * q * (1 - q)
        return 2 * (q - 0.5) * math.sqrt(2 / a)
    # Newton on the upper tail from the normal start (the quantile is larger than z for q > 0.5)
    t, p = max(z, 1e-3), 1.0 - q
    for _ in range(100):
        f = _t_sf(t, df) - p
        step = f / _t_pdf(t, df)
        t_new = t + step
        if t_new <= 0:
            t_new = t / 2
        if abs(t_new - t) <= 1e-15 * max(1.0, abs(t_new)):
            return t_new
        t = t_new
    return t


def _check_level(level: float) -> None:
    if not 0.0 < level < 1.0:
        raise ValueError(f"confidence level must be in (0, 1), got {level!r}")


def _as_sample(x, name: str = "sample") -> np.ndarray:
    a = np.asarray(x, dtype=float).ravel()
    if np.isnan(a).any():
        raise ValueError(f"{name} contains NaN")
    return a


@dataclass(frozen=True)
class MeanCI:
    """A mean with its interval (``low``, ``high``), the sample size and standard deviation."""

    mean: float
    low: float
    high: float
    n: int
    sd: float

    @property
    def half_width(self) -> float:
        return (self.high - self.low) / 2

    def to_dict(self) -> dict:
        return asdict(self)


def mean_ci(x, level: float = 0.95) -> MeanCI:
    """Mean of ``x`` with the Student-t interval ``mean +- t_{n-1} * sd / sqrt(n)``.

    n = 0 gives NaNs; n = 1 (or zero variance) gives an interval of width 0 around the mean when the
    variance is 0, and NaN bounds when n = 1 (the spread is unknown)."""
    _check_level(level)
    a = _as_sample(x)
    n = len(a)
    if n == 0:
        return MeanCI(math.nan, math.nan, math.nan, 0, math.nan)
    m = float(a.mean())
    if n == 1:
        return MeanCI(m, math.nan, math.nan, 1, math.nan)
    sd = float(a.std(ddof=1))
    h = _t_quantile(0.5 + level / 2, n - 1) * sd / math.sqrt(n)
    return MeanCI(m, m - h, m + h, n, sd)


@dataclass(frozen=True)
class RateCI:
    """A rate ``k / n`` with its interval (``low``, ``high``)."""

    rate: float
    low: float
    high: float
    k: int
    n: int

    def to_dict(self) -> dict:
        return asdict(self)


def wilson_ci(k: int, n: int, level: float = 0.95) -> RateCI:
    """Wilson score interval for ``k`` successes in ``n`` trials (good also at k = 0 or k = n)."""
    _check_level(level)
    k, n = int(k), int(n)
    if n < 0 or k < 0 or k > n:
        raise ValueError(f"wilson_ci needs 0 <= k <= n, got k={k}, n={n}")
    if n == 0:
        return RateCI(math.nan, math.nan, math.nan, 0, 0)
    z = _normal_quantile(0.5 + level / 2)
    p = k / n
    denom = 1 + z * z / n
    centre = (p + z * z / (2 * n)) / denom
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / denom
    # the interval always holds p; exactly 0 / 1 at k = 0 / n (the formula leaves ~1e-17 of rounding)
    low = 0.0 if k == 0 else min(p, max(0.0, centre - half))
    high = 1.0 if k == n else max(p, min(1.0, centre + half))
    return RateCI(p, low, high, k, n)


@dataclass(frozen=True)
class TestResult:
    """A test's statistic and two-sided p-value."""

    statistic: float
    p: float


def welch(x, y) -> TestResult:
    """Welch's two-sided t-test of equal means (unequal variances).  Two constant samples with
    equal means give p = 1; with different means p = 0."""
    a, b = _as_sample(x, "x"), _as_sample(y, "y")
    if len(a) < 2 or len(b) < 2:
        return TestResult(math.nan, math.nan)
    va, vb = a.var(ddof=1), b.var(ddof=1)
    if va == 0 and vb == 0:
        same = a.mean() == b.mean()
        return TestResult(0.0 if same else math.copysign(math.inf, a.mean() - b.mean()), 1.0 if same else 0.0)
    from scipy import stats  # scipy.stats is heavy to import (~0.6 s): loaded for a test only
    r = stats.ttest_ind(a, b, equal_var=False)
    return TestResult(float(r.statistic), float(r.pvalue))


def mann_whitney(x, y) -> TestResult:
    """Two-sided Mann-Whitney U test (scipy; asymptotic with tie correction for large samples)."""
    a, b = _as_sample(x, "x"), _as_sample(y, "y")
    if len(a) == 0 or len(b) == 0:
        return TestResult(math.nan, math.nan)
    if np.all(a == a[0]) and np.all(b == a[0]):
        return TestResult(len(a) * len(b) / 2, 1.0)
    from scipy import stats  # scipy.stats is heavy to import (~0.6 s): loaded for a test only
    r = stats.mannwhitneyu(a, b, alternative="two-sided")
    return TestResult(float(r.statistic), float(r.pvalue))


def holm(pvalues) -> np.ndarray:
    """Holm-Bonferroni adjusted p-values (same order as given; NaNs stay NaN and do not count).

    Sorted ascending, p_(i) is multiplied by (m - i), made monotone and capped at 1; reject H_i at
    level alpha iff adjusted p_i <= alpha - controls the family-wise error rate."""
    p = np.asarray(pvalues, dtype=float).ravel()
    out = np.full_like(p, np.nan)
    ok = ~np.isnan(p)
    q = p[ok]
    m = len(q)
    if m == 0:
        return out
    order = np.argsort(q, kind="stable")
    adj = np.minimum(1.0, np.maximum.accumulate((m - np.arange(m)) * q[order]))
    res = np.empty(m)
    res[order] = adj
    out[ok] = res
    return out


@dataclass(frozen=True)
class DiffCI:
    """A difference of means with its interval (``low``, ``high``)."""

    diff: float
    low: float
    high: float


def bootstrap_diff_ci(x, y, rng: np.random.Generator, *, level: float = 0.95,
                      n_boot: int = 2000) -> DiffCI:
    """Percentile bootstrap CI of mean(x) - mean(y), resampling each sample independently.

    Vectorised in blocks so memory stays bounded; every draw comes from ``rng``."""
    _check_level(level)
    if n_boot < 1:
        raise ValueError(f"n_boot must be >= 1, got {n_boot}")
    a, b = _as_sample(x, "x"), _as_sample(y, "y")
    if len(a) == 0 or len(b) == 0:
        return DiffCI(math.nan, math.nan, math.nan)
    d = float(a.mean() - b.mean())
    diffs = np.empty(n_boot)
    block = max(1, int(4_000_000 // max(len(a), len(b))))
    for s in range(0, n_boot, block):
        k = min(block, n_boot - s)
        ia = rng.integers(0, len(a), size=(k, len(a)))
        ib = rng.integers(0, len(b), size=(k, len(b)))
        diffs[s:s + k] = a[ia].mean(axis=1) - b[ib].mean(axis=1)
    lo, hi = np.quantile(diffs, [0.5 - level / 2, 0.5 + level / 2])
    return DiffCI(d, float(lo), float(hi))


@dataclass(frozen=True, eq=False)
class ValueCounts:
    """A sample as sorted distinct ``values`` and their ``counts`` (see module doc).

    :meth:`of` builds one from a 1-d sample, :meth:`merge` adds two (the result does not depend on the
    order of merging: the same values and integer counts), :meth:`sample` gives the observations back
    (sorted).  Mean and variance are computed over the distinct values in sorted order, so they are the
    same however the sample was split into chunks."""

    values: np.ndarray     # (k,) float, strictly increasing
    counts: np.ndarray     # (k,) int64, > 0

    @classmethod
    def of(cls, x) -> "ValueCounts":
        a = _as_sample(x)
        if len(a) == 0:
            return cls(np.empty(0), np.empty(0, np.int64))
        lo, hi = a.min(), a.max()
        if np.isfinite(lo) and np.isfinite(hi) and hi - lo < 1_000_000:
            ai = a.astype(np.int64)
            if (ai == a).all():          # integer-valued (game scores): a bincount, ~10x np.unique
                base = int(lo)
                c = np.bincount(ai - base)
                nz = np.flatnonzero(c)
                return cls((nz + base).astype(float), c[nz].astype(np.int64))
        v, c = np.unique(a, return_counts=True)
        return cls(v.astype(float), c.astype(np.int64))

    @classmethod
    def empty(cls) -> "ValueCounts":
        return cls(np.empty(0), np.empty(0, np.int64))

    def merge(self, other: "ValueCounts") -> "ValueCounts":
        if len(self.values) == 0:
            return other
        if len(other.values) == 0:
            return self
        v, inv = np.unique(np.concatenate([self.values, other.values]), return_inverse=True)
        c = np.zeros(len(v), np.int64)
        np.add.at(c, inv, np.concatenate([self.counts, other.counts]))
        return ValueCounts(v, c)

    @property
    def n(self) -> int:
        return int(self.counts.sum())

    @property
    def mean(self) -> float:
        n = self.n
        return float(np.dot(self.counts, self.values) / n) if n else math.nan

    def var(self, ddof: int = 1) -> float:
        n = self.n
        if n - ddof <= 0:
            return math.nan
        d = self.values - self.mean
        return float(np.dot(self.counts, d * d) / (n - ddof))

    def sample(self) -> np.ndarray:
        return np.repeat(self.values, self.counts)

    def to_dict(self) -> dict:
        return {"values": self.values.tolist(), "counts": self.counts.tolist()}

    @classmethod
    def from_dict(cls, d: dict) -> "ValueCounts":
        return cls(np.asarray(d["values"], float), np.asarray(d["counts"], np.int64))

    def __eq__(self, other):
        return (isinstance(other, ValueCounts) and np.array_equal(self.values, other.values)
                and np.array_equal(self.counts, other.counts))

    def __repr__(self):
        return f"ValueCounts(n={self.n}, distinct={len(self.values)}, mean={self.mean:.4g})"


def _counts(x) -> ValueCounts:
    return x if isinstance(x, ValueCounts) else ValueCounts.of(x)


def mean_ci_counts(c: ValueCounts, level: float = 0.95) -> MeanCI:
    """:func:`mean_ci` of the sample ``c`` holds (same numbers up to float rounding)."""
    _check_level(level)
    n = c.n
    if n == 0:
        return MeanCI(math.nan, math.nan, math.nan, 0, math.nan)
    m = c.mean
    if n == 1:
        return MeanCI(m, math.nan, math.nan, 1, math.nan)
    sd = math.sqrt(c.var(1))
    h = _t_quantile(0.5 + level / 2, n - 1) * sd / math.sqrt(n)
    return MeanCI(m, m - h, m + h, n, sd)


def welch_counts(x: ValueCounts, y: ValueCounts) -> TestResult:
    """:func:`welch` from counts (Welch-Satterthwaite degrees of freedom)."""
    n1, n2 = x.n, y.n
    if n1 < 2 or n2 < 2:
        return TestResult(math.nan, math.nan)
    m1, m2, v1, v2 = x.mean, y.mean, x.var(1), y.var(1)
    if v1 == 0 and v2 == 0:
        same = m1 == m2
        return TestResult(0.0 if same else math.copysign(math.inf, m1 - m2), 1.0 if same else 0.0)
    a, b = v1 / n1, v2 / n2
    t = (m1 - m2) / math.sqrt(a + b)
    df = (a + b) ** 2 / (a * a / (n1 - 1) + b * b / (n2 - 1))
    return TestResult(float(t), 2 * _t_sf(abs(t), df))


def mann_whitney_counts(x: ValueCounts, y: ValueCounts) -> TestResult:
    """Two-sided Mann-Whitney U from counts: U of x, asymptotic normal p-value with tie and continuity
    correction (scipy's ``mannwhitneyu(method="asymptotic")``)."""
    n1, n2 = x.n, y.n
    if n1 == 0 or n2 == 0:
        return TestResult(math.nan, math.nan)
    # np.union1d(x, y) is np.unique of the two; with counts, numpy's unique does not import numpy.ma (~30 ms)
    v = np.unique(np.concatenate([x.values, y.values]), return_counts=True)[0]
    cx = np.zeros(len(v), np.int64)
    cy = np.zeros(len(v), np.int64)
    cx[np.searchsorted(v, x.values)] = x.counts
    cy[np.searchsorted(v, y.values)] = y.counts
    if len(v) == 1:
        return TestResult(n1 * n2 / 2, 1.0)
    tot = (cx + cy).astype(float)
    before = np.concatenate([[0.0], np.cumsum(tot)[:-1]])
    rank = before + (tot + 1) / 2                       # average rank of each distinct value
    u1 = float(np.dot(cx, rank)) - n1 * (n1 + 1) / 2
    n = n1 + n2
    tie = float(np.dot(tot, tot * tot) - tot.sum())
    s = math.sqrt(n1 * n2 / 12 * ((n + 1) - tie / (n * (n - 1))))
    if s == 0:
        return TestResult(u1, 1.0)
    u = max(u1, n1 * n2 - u1)
    z = (u - n1 * n2 / 2 - 0.5) / s
    return TestResult(u1, float(min(1.0, 2 * _normal_sf(z))))


def _boot_means(c: ValueCounts, k: int, rng: np.random.Generator) -> np.ndarray:
    n = c.n
    p = c.counts / n
    draws = rng.multinomial(n, p, size=k)                # (k, distinct): one resample per row
    return draws @ c.values / n


EXACT_MAX_LEN = 1 << 18     # the longest FFT of the exact bootstrap (~10 ms); beyond it, Monte Carlo
_TAIL_LOG = math.log(2e12)  # Bernstein's bound on the mass outside the exact bootstrap's window: <= 1e-12


def _fast_len(m: int) -> int:
    """The smallest 2^a 3^b 5^c >= m (numpy's FFT is fast at such lengths)."""
    best = 1 << max(0, (m - 1).bit_length())
    p5 = 1
    while p5 < best:
        p35 = p5
        while p35 < best:
            q = p35
            while q < m:
                q *= 2
            best = min(best, q)
            p35 *= 3
        p5 *= 5
    return best


def _lattice(a: ValueCounts, b: ValueCounts):
    """``(a0, b0, g, ka, kb)`` with a.values = a0 + g ka and b.values = b0 + g kb (ka, kb >= 0 integers,
    g > 0 the greatest common step of both), or None when the values are not integers of moderate size."""
    vals = np.concatenate([a.values, b.values])
    if not (np.abs(vals) < 2.0 ** 50).all() or (vals != np.round(vals)).any():
        return None
    ia, ib = a.values.astype(np.int64), b.values.astype(np.int64)
    da, db = ia - ia[0], ib - ib[0]          # values are sorted: offsets from the smallest
    g = int(np.gcd.reduce(np.concatenate([da, db]))) or 1
    return float(ia[0]), float(ib[0]), g, da // g, db // g


def exact_bootstrap_diff_ci(a: ValueCounts, b: ValueCounts, level: float = 0.95, *,
                            max_len: int = EXACT_MAX_LEN) -> DiffCI | None:
    """The percentile bootstrap CI of mean(a) - mean(b) with infinitely many resamples (the "ideal"
    bootstrap of Efron), computed exactly rather than drawn, when both samples have the same size n and
    integer values (game scores); None otherwise, or when its FFT would be longer than ``max_len``.

    A resample of a is n independent draws from a's values with probabilities counts / n, so n times
    its mean is a0 n + g K_a, with K_a a sum of n independent lattice variables (``_lattice``); the
    difference of the resampled means is (a0 - b0) + g (K_a - K_b) / n.  The distribution of
    J = K_a - K_b is the n-th power of one draw's characteristic function times the conjugate n-th power of
    the other's: one real FFT of each pmf and an inverse FFT of the product, on a window around E[J]
    wide enough that Bernstein's inequality puts at most 1e-12 of J's mass outside it (the circular FFT
    folds that mass back in).  The interval's ends are the quantiles min{d : P(D <= d) >= q} at
    q = (1 -+ level) / 2, which the Monte Carlo percentile bootstrap (:func:`bootstrap_counts_ci`, 2,000
    resamples) estimates with Monte Carlo error; so the coverage is the bootstrap's
    (``tests/test_engine_stats.py`` checks both, and this against brute-force enumeration)."""
    n = a.n
    if n == 0 or b.n != n:
        return None
    lat = _lattice(a, b)
    if lat is None:
        return None
    a0, b0, g, ka, kb = lat
    pa, pb = a.counts / n, b.counts / n
    ra, rb = int(ka[-1]), int(kb[-1])
    mu = n * (float(pa @ ka) - float(pb @ kb))
    var = n * (float(pa @ (ka - pa @ ka) ** 2) + float(pb @ (kb - pb @ kb) ** 2))
    full = n * (ra + rb) + 1                 # every value J can take
    # Bernstein: P(|J - E J| >= t) <= 2 exp(-t^2 / (2 (var + R t / 3))) for 2n independent centred terms,
    # each within R of its mean; t solves the bound = 1e-12
    R, L = max(ra, rb), _TAIL_LOG
    t = (2 * L * R / 3 + math.sqrt((2 * L * R / 3) ** 2 + 8 * L * var)) / 2
    if full <= 2 * t + 3:
        lo, M = -n * rb, full
    else:
        M = 2 * int(math.ceil(t)) + 3
        lo = int(round(mu)) - M // 2
    M = _fast_len(M)
    if M > max_len:
        return None
    fa = np.fft.rfft(np.bincount(ka, weights=pa, minlength=M))
    fb = np.fft.rfft(np.bincount(kb, weights=pb, minlength=M))
    z = fa * np.conj(fb)              # the characteristic function of one draw of a minus one of b
    mag = np.abs(z)
    big = np.flatnonzero(mag > math.exp(-45.0 / n))     # elsewhere |z|^n < 3e-20: zero
    psi = np.zeros_like(z)
    zb = z[big]    # the n-th power in polar form (no overflow, the angle wraps by n)
    psi[big] = np.exp(n * np.log(mag[big])) * np.exp(1j * (n * np.angle(zb)))
    pmf = np.fft.irfft(psi, M)                           # P(J = j) at residue j mod M
    pmf = np.maximum(np.roll(pmf, -lo), 0.0)             # the window lo .. lo + M - 1 in order
    cdf = np.cumsum(pmf)
    cdf /= cdf[-1]
    j = np.searchsorted(cdf, [0.5 - level / 2, 0.5 + level / 2]) + lo
    low, high = (a0 - b0) + g * j / n
    return DiffCI(float(a.mean - b.mean), float(low), float(high))


def bootstrap_counts_ci(x, y, rng: np.random.Generator, *, level: float = 0.95, n_boot: int = 2000) -> DiffCI:
    """Percentile bootstrap CI of mean(x) - mean(y) drawn on the distinct values (module doc); ``x`` and
    ``y`` are samples or :class:`ValueCounts`.  The same distribution of resampled differences as
    :func:`bootstrap_diff_ci`, at O(n_boot x distinct values)."""
    a, b = _counts(x), _counts(y)
    return _mc_bootstrap_counts_ci(a, b, rng, level, n_boot)


def _mc_bootstrap_counts_ci(a: ValueCounts, b: ValueCounts, rng, level: float, n_boot: int) -> DiffCI:
    _check_level(level)
    if n_boot < 1:
        raise ValueError(f"n_boot must be >= 1, got {n_boot}")
    if a.n == 0 or b.n == 0:
        return DiffCI(math.nan, math.nan, math.nan)
    d = a.mean - b.mean
    diffs = _boot_means(a, n_boot, rng) - _boot_means(b, n_boot, rng)
    lo, hi = np.quantile(diffs, [0.5 - level / 2, 0.5 + level / 2])
    return DiffCI(float(d), float(lo), float(hi))


def _bootstrap_ci(a: ValueCounts, b: ValueCounts, rng, level: float, n_boot: int) -> DiffCI:
    """The comparisons' bootstrap CI: exact where :func:`exact_bootstrap_diff_ci` applies (equal sizes,
    integer values) and is the cheaper (its FFT's length, at ~0.2 us a point, below the n_boot x distinct
    values binomial draws of the multinomial resamples, ~0.2 us each; up to EXACT_MAX_LEN), else ``n_boot``
    multinomial resamples from ``rng``.  At 1,000 games (windows of ~3e4) the exact one; at 1e5 and more
    (windows of 1e5-1e6, while the draws do not grow with the games) Monte Carlo."""
    _check_level(level)
    if n_boot < 1:
        raise ValueError(f"n_boot must be >= 1, got {n_boot}")
    cap = min(EXACT_MAX_LEN, n_boot * (len(a.values) + len(b.values)))
    return exact_bootstrap_diff_ci(a, b, level, max_len=cap) or _mc_bootstrap_counts_ci(a, b, rng, level, n_boot)


@dataclass(frozen=True)
class Comparison:
    """x versus y on one measure: the difference of means with a percentile bootstrap CI (exact or
    resampled, see :func:`_bootstrap_ci`) and both tests.
    ``p_holm`` is filled in by :func:`holm_family` when the comparison is one of a family."""

    measure: str
    x: str
    y: str
    diff: float
    diff_low: float
    diff_high: float
    welch_t: float
    welch_p: float
    mwu_u: float
    mwu_p: float
    p_holm: float = math.nan
    mwu_p_holm: float = math.nan

    def to_dict(self) -> dict:
        return asdict(self)


def compare(x, y, rng: np.random.Generator, *, measure: str = "score", x_name: str = "x",
            y_name: str = "y", level: float = 0.95, n_boot: int = 2000) -> Comparison:
    """Welch, Mann-Whitney and a bootstrap CI of mean(x) - mean(y) (:func:`bootstrap_counts_ci`).
    ``x`` and ``y`` may be :class:`ValueCounts` (then :func:`compare_counts`)."""
    if isinstance(x, ValueCounts) or isinstance(y, ValueCounts):
        return compare_counts(_counts(x), _counts(y), rng, measure=measure, x_name=x_name, y_name=y_name,
                              level=level, n_boot=n_boot)
    w, u = welch(x, y), mann_whitney(x, y)
    ci = _bootstrap_ci(_counts(x), _counts(y), rng, level, n_boot)
    return Comparison(measure, x_name, y_name, ci.diff, ci.low, ci.high, w.statistic, w.p, u.statistic, u.p)


def compare_counts(x: ValueCounts, y: ValueCounts, rng: np.random.Generator, *, measure: str = "score",
                   x_name: str = "x", y_name: str = "y", level: float = 0.95, n_boot: int = 2000) -> Comparison:
    """:func:`compare` from counts: what a streaming evaluation keeps (constant memory in the episodes)."""
    w, u = welch_counts(x, y), mann_whitney_counts(x, y)
    ci = _bootstrap_ci(x, y, rng, level, n_boot)
    return Comparison(measure, x_name, y_name, ci.diff, ci.low, ci.high, w.statistic, w.p, u.statistic, u.p)


def holm_family(comparisons: list[Comparison]) -> list[Comparison]:
    """Holm-adjust the Welch and the Mann-Whitney p-values of a family of comparisons."""
    from dataclasses import replace
    if not comparisons:
        return []
    pw = holm([c.welch_p for c in comparisons])
    pu = holm([c.mwu_p for c in comparisons])
    return [replace(c, p_holm=float(a), mwu_p_holm=float(b)) for c, a, b in zip(comparisons, pw, pu)]


__all__ = ["MeanCI", "RateCI", "TestResult", "DiffCI", "Comparison", "mean_ci", "wilson_ci", "welch",
           "mann_whitney", "holm", "bootstrap_diff_ci", "compare", "holm_family", "ValueCounts",
           "mean_ci_counts", "welch_counts", "mann_whitney_counts", "bootstrap_counts_ci", "compare_counts",
           "exact_bootstrap_diff_ci"]


def compare_to_baseline(groups: dict[str, dict[str, np.ndarray]], baseline: str, rng: np.random.Generator, *,
                        measures: tuple[str, ...] = ("agent", "human", "welfare"), level: float = 0.95,
                        n_boot: int = 2000) -> list[Comparison]:
    """Every group against ``baseline`` on every measure (``groups[name][measure]`` = per-episode
    values or their :class:`ValueCounts`), Holm-adjusted over the whole family (all groups x measures)."""
    if baseline not in groups:
        raise ValueError(f"baseline {baseline!r} is not one of {sorted(groups)}")
    comps = []
    for name, g in groups.items():
        if name == baseline:
            continue
        for m in measures:
            comps.append(compare(g[m], groups[baseline][m], rng, measure=m, x_name=name, y_name=baseline,
                                 level=level, n_boot=n_boot))
    return holm_family(comps)


__all__.append("compare_to_baseline")
