"""Intervals of one sample: Student-t means, Wilson proportions, paired differences, the input
checks every statistic of :mod:`jaxim.stats` uses, and :class:`Interval`."""

from __future__ import annotations

import math
import numbers
import operator
from typing import NamedTuple

import numpy as np
from scipy import special as _special


class _ScipyStats:
    """``scipy.stats``, imported at its first use: its import takes about 1.5 s, which every
    study and every figure worker would pay for the Student-t quantile alone (that one comes
    from ``scipy.special``, the function ``scipy.stats.t`` calls, so the numbers are the
    same)."""

    def __getattr__(self, name):
        # lazy: scipy.stats adds ~0.45 s to ``import jaxim.stats`` (contended machine; python -X
        # importtime -c "import jaxim.stats; import scipy.stats"); tests/test_stats.py checks
        from scipy import stats

        return getattr(stats, name)


_sp = _ScipyStats()

#: Two-sided confidence level of every interval jaxim reports.
LEVEL = 0.95


# ----------------------------------------------------------------------------- input checks
def _level(level, name: str = "level") -> float:
    """``level`` as a float strictly inside (0, 1), or a ValueError naming it."""
    real = isinstance(level, numbers.Real) and not isinstance(level, (bool, np.bool_))
    v = float(level) if real else float("nan")
    if not 0.0 < v < 1.0:
        raise ValueError(f"{name} must be a number in (0, 1), got {level!r}")
    return v


def _count(v, name: str, least: int = 0) -> int:
    """``v`` as an int >= ``least`` (a whole-number type: 3.0 is refused as well as 0.5)."""
    try:
        if isinstance(v, (bool, np.bool_)):
            raise TypeError
        c = operator.index(v)
    except TypeError:
        raise ValueError(f"{name} must be an integer count, got {v!r}") from None
    if c < least:
        raise ValueError(f"{name} must be >= {least}, got {c}")
    return c


def _finite(a: np.ndarray, name: str) -> np.ndarray:
    """``a`` itself, or a ValueError naming its first NaN or infinite value."""
    bad = ~np.isfinite(a)
    if bad.any():
        i = int(np.flatnonzero(bad.ravel())[0])
        raise ValueError(f"{name} needs finite values, got {float(a.ravel()[i])!r} at position {i}")
    return a


def _sample(x, name: str) -> np.ndarray:
    """``x`` as a 1-D float64 array of at least one finite value, or a ValueError naming it."""
    try:
        a = np.asarray(x, np.float64).ravel()
    except (TypeError, ValueError):
        raise ValueError(f"{name} needs numbers, got {type(x).__name__}") from None
    if a.size == 0:
        raise ValueError(f"{name} needs at least one value, got an empty sample")
    return _finite(a, name)


def _bounds(bounds, name: str) -> tuple:
    """``(low, high)`` with low < high (either may be infinite); None: no bounds."""
    if bounds is None:
        return -math.inf, math.inf
    try:
        lo, hi = (float(b) for b in bounds)
    except (TypeError, ValueError):
        raise ValueError(f"{name}: bounds must be (low, high), got {bounds!r}") from None
    if not lo < hi:
        raise ValueError(f"{name}: bounds need low < high, got {bounds!r}")
    return lo, hi


def _inside(x: np.ndarray, lo: float, hi: float, name: str) -> None:
    """A ValueError naming the first value of ``x`` outside [lo, hi]."""
    out = (x < lo) | (x > hi)
    if out.any():
        raise ValueError(f"{name}: value {float(x[out][0])!r} lies outside the bounds [{lo}, {hi}]")


def t_cdf(t: float, df: float) -> float:
    """P(T <= t) for Student's t with ``df`` degrees of freedom (``scipy.stats.t``)."""
    return float(_special.stdtr(df, t))


def t_quantile(p: float, df: float) -> float:
    """The ``p`` quantile of Student's t (``scipy.stats.t.ppf``)."""
    p = _level(p, "p")
    if not df > 0:
        raise ValueError(f"df must be positive, got {df!r}")
    return float(_special.stdtrit(df, p))


class Interval(NamedTuple):
    """A mean (or proportion) with its two-sided interval and the number of runs behind it."""

    value: float
    low: float
    high: float
    n: int

    @property
    def half(self) -> float:
        """Half the interval's width (for ``value ± half``; Wilson and bootstrap intervals are
        asymmetric)."""
        return 0.5 * (self.high - self.low)

    @property
    def constant(self) -> bool:
        """Whether every run had the same value (an interval of zero width, which says no
        variation was seen, not that the value is known exactly)."""
        return bool(self.n > 1 and self.low == self.high)

    def excludes(self, x: float = 0.0) -> bool:
        """Whether ``x`` lies outside the interval (a constant sample excludes nothing: no
        variation in n runs is no evidence of a difference from ``x`` beyond the n runs). A NaN
        ``x`` is refused: no decision rests on NaN."""
        if not isinstance(x, numbers.Real) or math.isnan(x):
            raise ValueError(f"excludes needs a number, got {x!r}")
        if self.constant:
            return bool(self.value != x)
        return bool(x < self.low or x > self.high)

    def text(self, digits: int = 2) -> str:
        """``"m [lo, hi] (n = N)"``; ``"m (no variation in N runs)"`` for a constant sample. An
        interval narrower than ``digits`` show gets up to three more digits, so that a bound that
        is not the mean never prints as the mean ("1.00 [1.00, 1.00]")."""
        if np.isfinite(self.low) and not self.constant:
            def hidden(d):  # a bound other than the mean that prints as the mean
                return any(b != self.value and f"{b:.{d}f}" == f"{self.value:.{d}f}"
                           for b in (self.low, self.high))
            while digits < 5 and hidden(digits):
                digits += 1
        f = f"{{:.{digits}f}}"
        if self.constant:
            return f"{f.format(self.value)} (no variation in {self.n} runs)"
        if not np.isfinite(self.low):
            return f"{f.format(self.value)} (n = {self.n}, no interval)"
        return (f"{f.format(self.value)} [{f.format(self.low)}, {f.format(self.high)}] "
                f"(n = {self.n})")


def mean_ci(x, axis: int = 0, level: float = LEVEL):
    """Mean and Student-t half-width over ``axis`` (arrays, or floats for a 1-D input), for bands
    over many points at once (a NaN in the data gives a NaN there, visible in the band).

    With one run the half-width is NaN: one run gives no interval."""
    level = _level(level)
    x = np.asarray(x, np.float64)
    if x.ndim == 0 or x.shape[axis] == 0:
        raise ValueError(f"mean_ci needs at least one run along axis {axis}, got shape {x.shape}")
    n = x.shape[axis]
    m = x.mean(axis=axis)
    if n < 2:
        return m, np.full_like(m, np.nan)
    sd = x.std(axis=axis, ddof=1)
    half = t_quantile(0.5 + level / 2.0, n - 1) * sd / math.sqrt(n)
    return m, half


def _constant(x: np.ndarray, unit: bool):
    """The Interval of an all-equal sample: with ``unit`` (values in [0, 1]) all-0 or all-1 gets
    the Wilson interval of the share of runs at that bound, which bounds the mean too; else zero
    width (``Interval.constant``)."""
    v = float(x[0])
    if unit and v in (0.0, 1.0) and x.size > 1:
        w = wilson(int(v) * x.size, x.size)
        return Interval(v, w.low, w.high, int(x.size))
    return Interval(v, v, v, int(x.size))


def mean_interval(x, level: float = LEVEL, unit: bool = False, bounds=None) -> Interval:
    """:func:`mean_ci` of a 1-D sample as an :class:`Interval`. An all-equal sample is
    :attr:`Interval.constant`. ``bounds=(low, high)``: the values cannot lie outside (a return's
    largest possible value, say), so neither does the interval; ``unit`` is ``bounds=(0, 1)``
    for per-run fractions, where all-0 or all-1 gets Wilson's interval instead."""
    x = _sample(x, "mean_interval")
    lo_b, hi_b = _bounds((0.0, 1.0) if unit else bounds, "mean_interval")
    _inside(x, lo_b, hi_b, "mean_interval")
    if x.size > 1 and np.all(x == x[0]):
        return _constant(x, unit)
    m, half = mean_ci(x, level=level)
    lo, hi = float(m - half), float(m + half)
    if x.size > 1:
        lo, hi = max(lo_b, lo), min(hi_b, hi)
    return Interval(float(m), lo, hi, int(x.size))


def wilson(k: int, n: int, level: float = LEVEL) -> Interval:
    """A proportion ``k / n`` with its Wilson score interval (inside [0, 1] by construction);
    ``k`` and ``n`` are whole-number counts, 0 <= k <= n and n >= 1."""
    k, n = _count(k, "wilson: k"), _count(n, "wilson: n", least=1)
    level = _level(level)
    if k > n:
        raise ValueError(f"wilson needs 0 <= k <= n, got k={k!r}, n={n!r}")
    z = float(_sp.norm.ppf(0.5 + level / 2.0))
    p = k / n
    d = 1.0 + z * z / n
    centre = (p + z * z / (2.0 * n)) / d
    half = z * math.sqrt(p * (1.0 - p) / n + z * z / (4.0 * n * n)) / d
    low = 0.0 if k == 0 else max(0.0, centre - half)
    high = 1.0 if k == n else min(1.0, centre + half)
    return Interval(p, low, high, int(n))


def fraction_interval(ok, level: float = LEVEL) -> Interval:
    """:func:`wilson` of a sample of outcomes: booleans, or numbers that are each 0 or 1."""
    a = np.asarray(ok)
    if a.dtype != bool:
        x = _sample(a, "fraction_interval")
        odd = (x != 0) & (x != 1)
        if odd.any():
            raise ValueError(f"fraction_interval needs outcomes 0 or 1 (or booleans), got "
                             f"{float(x[odd][0])!r}")
        a = x.astype(bool)
    a = a.ravel()
    if a.size == 0:
        raise ValueError("fraction_interval needs at least one outcome, got an empty sample")
    return wilson(int(a.sum()), int(a.size), level)


def paired_difference(a, b, level: float = LEVEL, bounds=None) -> Interval:
    """Mean of ``a - b`` over paired runs (same seeds) with its Student-t interval.

    ``a`` and ``b`` are per-run values ``[runs]`` of two methods (or settings) on the same seeds;
    the claim "a > b" holds at this level when the interval lies above 0 (identical runs give a
    constant difference, which excludes nothing). ``bounds``: those of each value, so the
    difference's interval stays inside ``[low - high, high - low]``."""
    a, b = _sample(a, "paired_difference: a"), _sample(b, "paired_difference: b")
    if a.shape != b.shape:
        raise ValueError(f"paired samples need equal lengths, got {a.size} and {b.size}")
    lo, hi = _bounds(bounds, "paired_difference")
    _inside(a, lo, hi, "paired_difference: a")
    _inside(b, lo, hi, "paired_difference: b")
    return mean_interval(a - b, level, bounds=None if bounds is None else (lo - hi, hi - lo))


def detectable_difference(sd: float, n: int, level: float = LEVEL, power: float = 0.8) -> float:
    """The smallest mean difference a paired comparison of ``n`` runs with per-pair standard
    deviation ``sd`` detects with probability ``power`` at ``level`` (two-sided t, normal
    approximation of the power: ``(t_{1-a/2, n-1} + z_power) sd / sqrt(n)``)."""
    n, level, power = _count(n, "n"), _level(level), _level(power, "power")
    if not (math.isfinite(sd) and sd >= 0):
        raise ValueError(f"sd must be a finite number >= 0, got {sd!r}")
    if n < 2:
        return float("inf")
    return float((t_quantile(0.5 + level / 2.0, n - 1) + _sp.norm.ppf(power))
                 * sd / math.sqrt(n))
