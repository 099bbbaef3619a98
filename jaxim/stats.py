"""Intervals for the study, the figures and the report: one home for the statistics.

Means over runs get Student-t intervals (runs are few: 3 to 50), proportions get Wilson score
intervals (never outside [0, 1]), and a claim that one method beats another rests on the paired
difference over common seeds (the sweep gives seed index i the same random stream in every cell,
so pairing removes the seed's share of the variance). Every interval carries its ``n``.
No SciPy: the t quantile comes from the regularised incomplete beta function below.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

#: Two-sided confidence level of every interval jaxim reports.
LEVEL = 0.95


def _betacf(a: float, b: float, x: float) -> float:
    """Continued fraction of the incomplete beta function (modified Lentz)."""
    tiny, eps = 1e-300, 3e-16
    qab, qap, qam = a + b, a + 1.0, a - 1.0
    c, d = 1.0, 1.0 - qab * x / qap
    d = 1.0 / (d if abs(d) > tiny else tiny)
    h = d
    for m in range(1, 400):
        m2 = 2 * m
        aa = m * (b - m) * x / ((qam + m2) * (a + m2))
        d = 1.0 + aa * d
        d = 1.0 / (d if abs(d) > tiny else tiny)
        c = 1.0 + aa / c if abs(1.0 + aa / c) > tiny else tiny
        h *= d * c
        aa = -(a + m) * (qab + m) * x / ((a + m2) * (qap + m2))
        d = 1.0 + aa * d
        d = 1.0 / (d if abs(d) > tiny else tiny)
        c = 1.0 + aa / c if abs(1.0 + aa / c) > tiny else tiny
        delta = d * c
        h *= delta
        if abs(delta - 1.0) < eps:
            break
    return h


def _betainc(a: float, b: float, x: float) -> float:
    """The regularised incomplete beta function I_x(a, b)."""
    if x <= 0.0:
        return 0.0
    if x >= 1.0:
        return 1.0
    ln = (math.lgamma(a + b) - math.lgamma(a) - math.lgamma(b)
          + a * math.log(x) + b * math.log1p(-x))
    if x < (a + 1.0) / (a + b + 2.0):
        return math.exp(ln) * _betacf(a, b, x) / a
    return 1.0 - math.exp(ln) * _betacf(b, a, 1.0 - x) / b


def t_cdf(t: float, df: float) -> float:
    """P(T <= t) for Student's t with ``df`` degrees of freedom."""
    x = df / (df + t * t)
    tail = 0.5 * _betainc(df / 2.0, 0.5, x)
    return 1.0 - tail if t >= 0 else tail


def t_quantile(p: float, df: float) -> float:
    """The ``p`` quantile of Student's t (bisection on :func:`t_cdf`, to 1e-12)."""
    if not 0.0 < p < 1.0:
        raise ValueError(f"p must be in (0, 1), got {p!r}")
    if not df > 0:
        raise ValueError(f"df must be positive, got {df!r}")
    if p < 0.5:
        return -t_quantile(1.0 - p, df)
    lo, hi = 0.0, 1.0
    while t_cdf(hi, df) < p:
        hi *= 2.0
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        if t_cdf(mid, df) < p:
            lo = mid
        else:
            hi = mid
        if hi - lo < 1e-12:
            break
    return 0.5 * (lo + hi)


class Interval(NamedTuple):
    """A mean (or proportion) with its two-sided interval and the number of runs behind it."""

    value: float
    low: float
    high: float
    n: int

    @property
    def half(self) -> float:
        """Half the interval's width (for ``value ± half``; Wilson intervals are asymmetric)."""
        return 0.5 * (self.high - self.low)

    def excludes(self, x: float = 0.0) -> bool:
        """Whether ``x`` lies outside the interval."""
        return bool(x < self.low or x > self.high)

    def text(self, digits: int = 2) -> str:
        """``"m [lo, hi] (n = N)"``."""
        f = f"{{:.{digits}f}}"
        return (f"{f.format(self.value)} [{f.format(self.low)}, {f.format(self.high)}] "
                f"(n = {self.n})")


def mean_ci(x, axis: int = 0, level: float = LEVEL):
    """Mean and Student-t half-width over ``axis`` (arrays, or floats for a 1-D input).

    With one run the half-width is NaN: one run gives no interval."""
    x = np.asarray(x, np.float64)
    n = x.shape[axis]
    m = x.mean(axis=axis)
    if n < 2:
        return m, np.full_like(m, np.nan)
    sd = x.std(axis=axis, ddof=1)
    half = t_quantile(0.5 + level / 2.0, n - 1) * sd / math.sqrt(n)
    return m, half


def mean_interval(x, level: float = LEVEL) -> Interval:
    """:func:`mean_ci` of a 1-D sample as an :class:`Interval`."""
    x = np.asarray(x, np.float64).ravel()
    if x.size == 0:
        raise ValueError("mean_interval needs at least one value")
    m, half = mean_ci(x, level=level)
    return Interval(float(m), float(m - half), float(m + half), int(x.size))


def wilson(k: int, n: int, level: float = LEVEL) -> Interval:
    """A proportion ``k / n`` with its Wilson score interval (inside [0, 1] by construction)."""
    if n < 0 or not 0 <= k <= n:
        raise ValueError(f"wilson needs 0 <= k <= n, got k={k!r}, n={n!r}")
    if n == 0:
        return Interval(float("nan"), 0.0, 1.0, 0)
    z = -t_quantile((1.0 - level) / 2.0, 1e9)  # the normal quantile (t with df -> inf)
    p = k / n
    d = 1.0 + z * z / n
    centre = (p + z * z / (2.0 * n)) / d
    half = z * math.sqrt(p * (1.0 - p) / n + z * z / (4.0 * n * n)) / d
    return Interval(p, max(0.0, centre - half), min(1.0, centre + half), int(n))


def fraction_interval(ok, level: float = LEVEL) -> Interval:
    """:func:`wilson` of a boolean sample."""
    ok = np.asarray(ok, bool).ravel()
    return wilson(int(ok.sum()), int(ok.size), level)


def paired_difference(a, b, level: float = LEVEL) -> Interval:
    """Mean of ``a - b`` over paired runs (same seeds) with its Student-t interval.

    ``a`` and ``b`` are per-run values ``[runs]`` of two methods (or settings) on the same seeds;
    the claim "a > b" holds at this level when the interval lies above 0."""
    a = np.asarray(a, np.float64).ravel()
    b = np.asarray(b, np.float64).ravel()
    if a.shape != b.shape:
        raise ValueError(f"paired samples need equal lengths, got {a.size} and {b.size}")
    return mean_interval(a - b, level)
