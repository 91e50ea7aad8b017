"""Honest statistics for comparing agents: confidence intervals, tests and multiple-comparison control.

Pure functions over 1-d samples (per-episode scores) and counts:

* :func:`mean_ci` - mean with a Student-t confidence interval;
* :func:`wilson_ci` - Wilson score interval of a rate (collision / timeout rates);
* :func:`welch` - Welch's unequal-variance t-test;
* :func:`mann_whitney` - Mann-Whitney U test (scipy), two-sided;
* :func:`holm` - Holm-Bonferroni step-down adjustment of a family of p-values;
* :func:`bootstrap_diff_ci` - percentile bootstrap CI of a difference of means (seeded generator);
* :func:`compare` - all of the above for one pair of samples, as a :class:`Comparison`.

Degenerate input (too few values, zero variance) gives NaN or an exact answer, never an exception,
except for genuinely bad arguments (a confidence level outside (0, 1), a negative count), which raise
ValueError naming the argument.
"""
from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np
from scipy import stats as _st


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
    h = float(_st.t.ppf(0.5 + level / 2, n - 1)) * sd / math.sqrt(n)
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
    z = float(_st.norm.ppf(0.5 + level / 2))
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
    r = _st.ttest_ind(a, b, equal_var=False)
    return TestResult(float(r.statistic), float(r.pvalue))


def mann_whitney(x, y) -> TestResult:
    """Two-sided Mann-Whitney U test (scipy; asymptotic with tie correction for large samples)."""
    a, b = _as_sample(x, "x"), _as_sample(y, "y")
    if len(a) == 0 or len(b) == 0:
        return TestResult(math.nan, math.nan)
    if np.all(a == a[0]) and np.all(b == a[0]):
        return TestResult(len(a) * len(b) / 2, 1.0)
    r = _st.mannwhitneyu(a, b, alternative="two-sided")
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
    """Welch, Mann-Whitney and a bootstrap CI of mean(x) - mean(y)."""
    w, u = welch(x, y), mann_whitney(x, y)
    ci = bootstrap_diff_ci(x, y, rng, level=level, n_boot=n_boot)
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
           "mann_whitney", "holm", "bootstrap_diff_ci", "compare", "holm_family"]


def compare_to_baseline(groups: dict[str, dict[str, np.ndarray]], baseline: str, rng: np.random.Generator, *,
                        measures: tuple[str, ...] = ("agent", "human", "welfare"), level: float = 0.95,
                        n_boot: int = 2000) -> list[Comparison]:
    """Every group against ``baseline`` on every measure (``groups[name][measure]`` = per-episode
    values), Holm-adjusted over the whole family (all groups x measures)."""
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
