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


@lru_cache(maxsize=256)
def _t_quantile(q: float, df: int) -> float:
    """Student-t quantile: scipy.special's stdtrit, the function scipy.stats.t.ppf calls (same floats)."""
    from scipy.special import stdtrit  # scipy.special only: scipy.stats costs ~0.6 s more to import
    return float(stdtrit(df, q))


@lru_cache(maxsize=64)
def _t_sf(x: float, df: float) -> float:
    """Student-t survival function: scipy.special's stdtr(df, -x), what scipy.stats.t.sf calls (same floats)."""
    from scipy.special import stdtr  # scipy.special only: scipy.stats costs ~0.6 s more to import
    return float(stdtr(df, -x))


def _normal_sf(z: float) -> float:
    """Standard normal survival function: scipy.special's ndtr(-z), what scipy.stats.norm.sf calls."""
    from scipy.special import ndtr  # scipy.special only: scipy.stats costs ~0.6 s more to import
    return float(ndtr(-z))


def _normal_quantile(q: float) -> float:
    """Standard normal quantile: scipy.special's ndtri, what scipy.stats.norm.ppf calls (same floats)."""
    from scipy.special import ndtri  # scipy.special only: scipy.stats costs ~0.6 s more to import
    return float(ndtri(q))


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
    v = np.union1d(x.values, y.values)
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


def bootstrap_counts_ci(x, y, rng: np.random.Generator, *, level: float = 0.95, n_boot: int = 2000) -> DiffCI:
    """Percentile bootstrap CI of mean(x) - mean(y) drawn on the distinct values (module doc); ``x`` and
    ``y`` are samples or :class:`ValueCounts`.  The same distribution of resampled differences as
    :func:`bootstrap_diff_ci`, at O(n_boot x distinct values)."""
    _check_level(level)
    if n_boot < 1:
        raise ValueError(f"n_boot must be >= 1, got {n_boot}")
    a, b = _counts(x), _counts(y)
    if a.n == 0 or b.n == 0:
        return DiffCI(math.nan, math.nan, math.nan)
    d = a.mean - b.mean
    diffs = _boot_means(a, n_boot, rng) - _boot_means(b, n_boot, rng)
    lo, hi = np.quantile(diffs, [0.5 - level / 2, 0.5 + level / 2])
    return DiffCI(float(d), float(lo), float(hi))


@dataclass(frozen=True)
class Comparison:
    """x versus y on one measure: the difference of means with a bootstrap CI and both tests.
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
    ci = bootstrap_counts_ci(x, y, rng, level=level, n_boot=n_boot)
    return Comparison(measure, x_name, y_name, ci.diff, ci.low, ci.high, w.statistic, w.p, u.statistic, u.p)


def compare_counts(x: ValueCounts, y: ValueCounts, rng: np.random.Generator, *, measure: str = "score",
                   x_name: str = "x", y_name: str = "y", level: float = 0.95, n_boot: int = 2000) -> Comparison:
    """:func:`compare` from counts: what a streaming evaluation keeps (constant memory in the episodes)."""
    w, u = welch_counts(x, y), mann_whitney_counts(x, y)
    ci = bootstrap_counts_ci(x, y, rng, level=level, n_boot=n_boot)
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
           "mean_ci_counts", "welch_counts", "mann_whitney_counts", "bootstrap_counts_ci", "compare_counts"]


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
