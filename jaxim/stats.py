"""Intervals and aggregates for the study, the figures and the report: one home for the statistics.

Means over runs get Student-t intervals (``scipy.stats.t``), proportions Wilson score intervals
(never outside [0, 1]), skewed or bounded quantities such as steps bootstrap intervals (BCa, from
``scipy.stats.bootstrap``: inside the range of the data, so never a negative step count), and a
claim that one method beats another rests on the paired difference over common seeds (the sweep
gives seed index i the same random stream in every cell, so pairing removes the seed's share of
the variance). An interval never has zero width by accident: runs that are all equal say so
(:attr:`Interval.constant`), and all-0 or all-1 fractions get the Wilson interval of their count.
Every interval carries its ``n``.

Across worlds (Agarwal et al. 2021, "Deep RL at the edge of the statistical precipice"): the
interquartile mean (IQM) of normalised scores with stratified bootstrap intervals
(:func:`aggregate_iqm`), the probability of improvement of every pair of methods with
Holm-corrected decisions (:func:`improvement_table`) and performance profiles
(:func:`performance_profile`). :func:`final_scores` turns any ``GridResult`` (or engine
``Results``) into the per-run normalised final returns they take; for example, with
``runs[method][world]`` one setting's ``GridResult`` per method and world::

    scores = {m: {w: final_scores(g, top=100.0, window=40) for w, g in per.items()}
              for m, per in runs.items()}
    aggregate_iqm(scores["im"])      # Interval: IQM [stratified bootstrap 95%] (n runs)
    improvement_table(scores)        # every pair: P(X > Y), p, Holm decision
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from scipy import special as _special


class _ScipyStats:
    """``scipy.stats``, imported at its first use: its import takes about 1.5 s, which every
    study and every figure worker would pay for the Student-t quantile alone (that one comes
    from ``scipy.special``, the function ``scipy.stats.t`` calls, so the numbers are the
    same)."""

    def __getattr__(self, name):
        from scipy import stats

        return getattr(stats, name)


_sp = _ScipyStats()

#: Two-sided confidence level of every interval jaxim reports.
LEVEL = 0.95
#: Bootstrap resamples of every bootstrap interval (fixed seed: same data, same interval).
BOOTSTRAP_REPS = 2000
BOOTSTRAP_SEED = 0


def t_cdf(t: float, df: float) -> float:
    """P(T <= t) for Student's t with ``df`` degrees of freedom (``scipy.stats.t``)."""
    return float(_special.stdtr(df, t))


def t_quantile(p: float, df: float) -> float:
    """The ``p`` quantile of Student's t (``scipy.stats.t.ppf``)."""
    if not 0.0 < p < 1.0:
        raise ValueError(f"p must be in (0, 1), got {p!r}")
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
        variation in n runs is no evidence of a difference from ``x`` beyond the n runs)."""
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


def _constant(x: np.ndarray, unit: bool):
    """The Interval of an all-equal sample: with ``unit`` (values in [0, 1]) all-0 or all-1 gets
    the Wilson interval of the share of runs at that bound, which bounds the mean too; else zero
    width (``Interval.constant``)."""
    v = float(x[0])
    if unit and v in (0.0, 1.0) and x.size > 1:
        w = wilson(int(v) * x.size, x.size)
        return Interval(v, w.low, w.high, int(x.size))
    return Interval(v, v, v, int(x.size))


def mean_interval(x, level: float = LEVEL, unit: bool = False) -> Interval:
    """:func:`mean_ci` of a 1-D sample as an :class:`Interval`. An all-equal sample is
    :attr:`Interval.constant`; with ``unit`` (per-run fractions, in [0, 1]) all-0 or all-1 gets
    Wilson's interval instead, and the t interval is clipped to [0, 1]."""
    x = np.asarray(x, np.float64).ravel()
    if x.size == 0:
        raise ValueError("mean_interval needs at least one value")
    if x.size > 1 and np.all(x == x[0]):
        return _constant(x, unit)
    m, half = mean_ci(x, level=level)
    lo, hi = float(m - half), float(m + half)
    if unit:
        lo, hi = max(0.0, lo), min(1.0, hi)
    return Interval(float(m), lo, hi, int(x.size))


def bootstrap_interval(x, statistic=np.mean, level: float = LEVEL, method: str = "BCa",
                       reps: int = BOOTSTRAP_REPS, seed: int = BOOTSTRAP_SEED) -> Interval:
    """``statistic`` (a NumPy reduction taking ``axis``, e.g. ``np.mean``) of a 1-D sample with
    its bootstrap interval (``scipy.stats.bootstrap``; BCa, or ``"percentile"``): for skewed or bounded quantities (steps, episodes), whose
    intervals then stay inside the data's range. An all-equal sample is
    :attr:`Interval.constant`."""
    x = np.asarray(x, np.float64).ravel()
    if x.size == 0:
        raise ValueError("bootstrap_interval needs at least one value")
    v = float(statistic(x))
    if x.size == 1:
        return Interval(v, float("nan"), float("nan"), 1)
    if np.all(x == x[0]):
        return _constant(x, False)
    res = _sp.bootstrap((x,), lambda v, axis=-1: statistic(v, axis=axis),
                        confidence_level=level, n_resamples=reps, method=method,
                        random_state=np.random.default_rng(seed), vectorized=True)
    lo, hi = float(res.confidence_interval.low), float(res.confidence_interval.high)
    if not (np.isfinite(lo) and np.isfinite(hi)):  # BCa undefined (e.g. one odd value)
        lo, hi = np.percentile(res.bootstrap_distribution, [50 * (1 - level),
                                                            50 * (1 + level)])
    return Interval(v, float(lo), float(hi), int(x.size))


def wilson(k: int, n: int, level: float = LEVEL) -> Interval:
    """A proportion ``k / n`` with its Wilson score interval (inside [0, 1] by construction)."""
    if n < 0 or not 0 <= k <= n:
        raise ValueError(f"wilson needs 0 <= k <= n, got k={k!r}, n={n!r}")
    if n == 0:
        return Interval(float("nan"), 0.0, 1.0, 0)
    z = float(_sp.norm.ppf(0.5 + level / 2.0))
    p = k / n
    d = 1.0 + z * z / n
    centre = (p + z * z / (2.0 * n)) / d
    half = z * math.sqrt(p * (1.0 - p) / n + z * z / (4.0 * n * n)) / d
    low = 0.0 if k == 0 else max(0.0, centre - half)
    high = 1.0 if k == n else min(1.0, centre + half)
    return Interval(p, low, high, int(n))


def fraction_interval(ok, level: float = LEVEL) -> Interval:
    """:func:`wilson` of a boolean sample."""
    ok = np.asarray(ok, bool).ravel()
    return wilson(int(ok.sum()), int(ok.size), level)


def paired_difference(a, b, level: float = LEVEL) -> Interval:
    """Mean of ``a - b`` over paired runs (same seeds) with its Student-t interval.

    ``a`` and ``b`` are per-run values ``[runs]`` of two methods (or settings) on the same seeds;
    the claim "a > b" holds at this level when the interval lies above 0 (identical runs give a
    constant difference, which excludes nothing)."""
    a = np.asarray(a, np.float64).ravel()
    b = np.asarray(b, np.float64).ravel()
    if a.shape != b.shape:
        raise ValueError(f"paired samples need equal lengths, got {a.size} and {b.size}")
    return mean_interval(a - b, level)


def detectable_difference(sd: float, n: int, level: float = LEVEL, power: float = 0.8) -> float:
    """The smallest mean difference a paired comparison of ``n`` runs with per-pair standard
    deviation ``sd`` detects with probability ``power`` at ``level`` (two-sided t, normal
    approximation of the power: ``(t_{1-a/2, n-1} + z_power) sd / sqrt(n)``)."""
    if n < 2:
        return float("inf")
    return float((t_quantile(0.5 + level / 2.0, n - 1) + _sp.norm.ppf(power))
                 * sd / math.sqrt(n))


# ----------------------------------------------------------------------------- across worlds
def iqm(x) -> float:
    """Interquartile mean: the mean of the middle 50% (``scipy.stats.trim_mean(x, 0.25)``)."""
    return float(_sp.trim_mean(np.asarray(x, np.float64).ravel(), 0.25))


def final_scores(result, top: float, bottom: float = 0.0, *, window: int) -> np.ndarray:
    """Per run, the mean external return of the last ``window`` episodes normalised so that
    ``bottom`` is 0 and ``top`` 1 (the report: 0 and the world's largest terminal reward).
    ``result``: a ``GridResult`` or engine ``Results`` (anything with ``.returns [..., E]``);
    runs are flattened over every axis but the episodes."""
    r = np.asarray(result.returns, np.float64)
    r = r.reshape(-1, r.shape[-1])[:, -window:].mean(axis=1)
    return (r - bottom) / (top - bottom)


def _resample(scores: dict, reps: int, rng) -> dict:
    """Stratified bootstrap resamples: for each world, ``[reps, n_world]`` runs drawn with
    replacement from that world's runs (never across worlds)."""
    return {w: x[rng.integers(0, x.size, (reps, x.size))] for w, x in scores.items()}


def _as_arrays(scores: dict) -> dict:
    return {w: np.asarray(x, np.float64).ravel() for w, x in scores.items()}


def aggregate_iqm(scores: dict, level: float = LEVEL, reps: int = BOOTSTRAP_REPS,
                  seed: int = BOOTSTRAP_SEED) -> Interval:
    """IQM of one method's runs pooled over worlds (``scores``: world -> per-run normalised
    scores) with its stratified bootstrap percentile interval (runs resampled within each
    world); ``n`` is the number of runs pooled."""
    scores = _as_arrays(scores)
    pooled = np.concatenate(list(scores.values()))
    boot = np.concatenate(list(_resample(scores, reps, np.random.default_rng(seed)).values()),
                          axis=1)
    lo, hi = np.percentile(_sp.trim_mean(boot, 0.25, axis=1), [50 * (1 - level),
                                                               50 * (1 + level)])
    return Interval(iqm(pooled), float(lo), float(hi), int(pooled.size))


def _poi(x: dict, y: dict):
    """P(X > Y) averaged over worlds; arrays ``[..., n]`` (leading axes: resamples)."""
    vals = []
    for w in x:
        d = x[w][..., :, None] - y[w][..., None, :]
        vals.append((d > 0).mean(axis=(-1, -2)) + 0.5 * (d == 0).mean(axis=(-1, -2)))
    return np.mean(vals, axis=0)


def probability_of_improvement(x: dict, y: dict) -> float:
    """P(X > Y): over worlds, the mean of the chance that a random run of X scores above a
    random run of Y in that world (ties count half; the Mann-Whitney U over n m)."""
    return float(_poi(_as_arrays(x), _as_arrays(y)))


def holm(pvalues, alpha: float = 1.0 - LEVEL) -> np.ndarray:
    """Holm's step-down decisions: which of the hypotheses with these p-values are rejected at
    family-wise level ``alpha`` (the i-th smallest against alpha / (m - i), stopping at the
    first that fails)."""
    p = np.asarray(pvalues, np.float64).ravel()
    order = np.argsort(p, kind="stable")
    reject = np.zeros(p.size, bool)
    for i, j in enumerate(order):
        if p[j] > alpha / (p.size - i):
            break
        reject[j] = True
    return reject


def improvement_table(scores: dict, level: float = LEVEL, reps: int = BOOTSTRAP_REPS,
                      seed: int = BOOTSTRAP_SEED) -> list:
    """Every pair of methods (``scores``: method -> world -> per-run scores): P(X > Y) with its
    stratified bootstrap interval and a bootstrap p-value for P = 0.5 (twice the smaller share
    of resamples on either side of 0.5), and the Holm-corrected decision over all pairs. Rows
    ``dict(x, y, poi: Interval, p, better, worse)``; ``better`` / ``worse``: X above / below Y
    after correction; the interval's ``n`` is the smallest number of runs per world."""
    methods = list(scores)
    rng = np.random.default_rng(seed)
    rows = []
    for i, mx in enumerate(methods):
        for my in methods[i + 1:]:
            sx, sy = _as_arrays(scores[mx]), _as_arrays(scores[my])
            boot = _poi(_resample(sx, reps, rng), _resample(sy, reps, rng))
            lo, hi = np.percentile(boot, [50 * (1 - level), 50 * (1 + level)])
            p = min(1.0, 2.0 * min((boot <= 0.5).mean(), (boot >= 0.5).mean()))
            n = min(v.size for v in list(sx.values()) + list(sy.values()))
            rows.append(dict(x=mx, y=my, poi=Interval(float(_poi(sx, sy)), float(lo), float(hi),
                                                      int(n)), p=float(p)))
    decisions = holm([r["p"] for r in rows], 1.0 - level)
    for r, d in zip(rows, decisions):
        r["better"] = bool(d and r["poi"].value > 0.5)
        r["worse"] = bool(d and r["poi"].value < 0.5)
    return rows


def performance_profile(scores: dict, taus) -> tuple:
    """The fraction of runs (pooled over worlds, each world weighted equally) with a normalised
    score above each ``tau``: ``(profile [taus], low, high)`` with the stratified bootstrap
    percentile band."""
    taus = np.asarray(taus, np.float64)
    scores = _as_arrays(scores)

    def prof(s):  # arrays [..., n] -> [..., taus]
        return np.mean([(x[..., :, None] > taus).mean(axis=-2) for x in s.values()], axis=0)

    boot = prof(_resample(scores, BOOTSTRAP_REPS, np.random.default_rng(BOOTSTRAP_SEED)))
    lo, hi = np.percentile(boot, [50 * (1 - LEVEL), 50 * (1 + LEVEL)], axis=0)
    return prof(scores), lo, hi
