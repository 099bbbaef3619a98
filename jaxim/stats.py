"""Intervals and aggregates for the study, the figures and the report: one home for the statistics.

Means over runs get Student-t intervals (``scipy.stats.t``), proportions Wilson score intervals
(never outside [0, 1]), skewed or bounded quantities such as steps bootstrap intervals (BCa, the
numbers of ``scipy.stats.bootstrap``, computed in batches so that memory stays bounded: inside
the range of the data, so never a negative step count), and a claim that one method beats another
rests on the paired difference over common seeds (the sweep gives seed index i the same random
stream in every cell, so pairing removes the seed's share of the variance). A quantity with known
bounds (a return with a largest possible value, a fraction) gets its interval clipped inside
them (``bounds``). An interval never has zero width by accident: runs that are all equal say so
(:attr:`Interval.constant`), and all-0 or all-1 fractions get the Wilson interval of their count.
Every interval carries its ``n``. Every function checks its input first and refuses, in one line
naming the value and what is allowed, an empty sample, a NaN or infinite value, a level outside
(0, 1) and a count that is not a whole number.

Across worlds (Agarwal et al. 2021, "Deep RL at the edge of the statistical precipice", whose
``rliable.metrics`` gives the same point estimates): the interquartile mean (IQM) of normalised
scores with stratified bootstrap intervals (:func:`aggregate_iqm`), the probability of
improvement of every pair of methods with Holm-corrected decisions and a smallest effect
(:func:`improvement_table`) and performance profiles (:func:`performance_profile`). Scores are
``{world: per-run scores}`` dicts or ``[runs, tasks]`` arrays (rliable's shape). Every world
weighs the same in all three, however many runs it has (:func:`weighted_iqm` says how).
:func:`final_scores` turns any ``GridResult`` (or engine ``Results``) into the per-run normalised
final returns they take; for example, with ``runs[method][world]`` one setting's ``GridResult``
per method and world::

    scores = {m: {w: final_scores(g, top=100.0, window=40) for w, g in per.items()}
              for m, per in runs.items()}
    aggregate_iqm(scores["im"])      # Interval: IQM [stratified bootstrap 95%] (n runs)
    improvement_table(scores)        # every pair: P(X > Y), p, Holm decision, effect
"""

from __future__ import annotations

import math
import numbers
import operator
from collections.abc import Mapping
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
#: Bytes of resampled values a bootstrap holds at once: its memory is about this much plus
#: ``reps`` statistics, whatever the sample's size (never n^2).
BOOTSTRAP_BATCH_BYTES = 1 << 26
#: Up to this many values the BCa jackknife leaves out each value in turn (n^2 work, the exact
#: numbers of ``scipy.stats.bootstrap``); above it the mean's jackknife uses its closed form
#: (the influence of value i is ``x_i - mean``), O(n).
EXACT_JACKKNIFE = 4096
#: The smallest effect a probability of improvement must show to be called better or worse:
#: ``|P - 0.5| >= 0.06``, the bound of a "small" effect for Vargha and Delaney's A (2000), which
#: is P(X > Y). A difference that is significant but smaller is "negligible".
MIN_EFFECT = 0.06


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
        if not isinstance(x, (int, float, np.integer, np.floating)) or math.isnan(x):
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


# ----------------------------------------------------------------------------- bootstrap
def _batches(total: int, row_values: int):
    """``(start, stop)`` batches of ``total`` rows of ``row_values`` values each, every batch
    within :data:`BOOTSTRAP_BATCH_BYTES` (values and their int64 indices: 16 bytes each)."""
    step = max(1, BOOTSTRAP_BATCH_BYTES // (16 * max(1, row_values)))
    return [(k, min(total, k + step)) for k in range(0, total, step)]


def _apply(x, idx, statistic, vectorized):
    """``statistic`` of each resample ``x[idx[i]]`` (rows of ``idx``) -> ``[len(idx)]``."""
    if vectorized:
        return np.asarray(statistic(x[idx], axis=-1), np.float64)
    return np.array([statistic(x[i]) for i in idx], np.float64)


def _resampled_statistics(x, statistic, vectorized, reps, rng) -> np.ndarray:
    """The bootstrap distribution, drawn in batches: ``rng.integers(0, n, (batch, n))`` per
    batch is the same stream as one ``(reps, n)`` draw, so the batch size changes no number."""
    n, per_row = x.shape[0], x[0].size * x.shape[0]
    return np.concatenate([_apply(x, rng.integers(0, n, (b - a, n)), statistic, vectorized)
                           for a, b in _batches(reps, per_row)])


def _jackknife_influence(x, statistic, vectorized) -> np.ndarray:
    """``U_i = (n - 1) (mean_j theta_(j) - theta_(i))`` of the leave-one-out statistics (Efron and
    Tibshirani 1993, eq. 14.15), in batches of rows; for the mean above
    :data:`EXACT_JACKKNIFE` values, its closed form ``x_i - mean``."""
    n = x.shape[0]
    if vectorized and statistic is np.mean and n > EXACT_JACKKNIFE:
        return x - x.mean()
    keep = np.arange(n - 1)
    theta = np.concatenate([
        _apply(x, keep + (keep >= np.arange(a, b)[:, None]), statistic, vectorized)
        for a, b in _batches(n, x[0].size * n)])
    return (n - 1.0) * (np.mean(theta, axis=-1, keepdims=True) - theta)


def _bca_levels(x, statistic, vectorized, theta_b, alpha) -> tuple:
    """The BCa interval's two percentile levels (Efron and Tibshirani 1993, eq. 14.9), the
    arithmetic of ``scipy.stats.bootstrap`` step by step, so that its numbers come out."""
    theta = float(statistic(x, axis=-1)) if vectorized else float(statistic(x))
    share = ((np.count_nonzero(theta_b < theta) + np.count_nonzero(theta_b <= theta))
             / (2 * theta_b.size))
    z0 = _special.ndtri(share)
    u = _jackknife_influence(x, statistic, vectorized)
    n = float(u.size)
    with np.errstate(divide="ignore", invalid="ignore"):
        a_hat = 1 / 6 * (np.sum(u ** 3) / n ** 3) / (np.sum(u ** 2) / n ** 2) ** (3 / 2)
        z = float(_special.ndtri(alpha))
        lo, hi = z0 + z, z0 + -z
        return (_special.ndtr(z0 + lo / (1 - a_hat * lo)),
                _special.ndtr(z0 + hi / (1 - a_hat * hi)))


def _quantiles(b: np.ndarray, q, numpy: bool = False) -> np.ndarray:
    """Linear-interpolation quantiles of ``b`` (``scipy.stats.quantile`` where scipy has it, as
    its bootstrap does; ``numpy``: ``np.percentile``). An infinite statistic (an episode never
    reached) stays a bound instead of turning the interpolation into NaN."""
    q = np.asarray(q, np.float64)
    if not np.isfinite(q).all():
        return np.full(q.shape, np.nan)
    with np.errstate(invalid="ignore"):
        if numpy or not hasattr(_sp, "quantile"):
            out = np.percentile(b, q * 100)
        else:
            out = np.asarray(_sp.quantile(b, q), np.float64)
    bad = np.isnan(out)
    if bad.any():
        s, h = np.sort(b), q * (b.size - 1)
        lo, hi = s[np.floor(h).astype(int)], s[np.ceil(h).astype(int)]
        out = np.where(bad, np.where((h == np.floor(h)) | (lo == -np.inf), lo, hi), out)
    return out


def bootstrap_interval(x, statistic=np.mean, level: float = LEVEL, method: str = "BCa",
                       reps: int = BOOTSTRAP_REPS, seed: int = BOOTSTRAP_SEED, *,
                       vectorized: bool = True) -> Interval:
    """``statistic`` of a sample of runs with its bootstrap interval (BCa, or ``"percentile"``;
    the numbers of ``scipy.stats.bootstrap``): for skewed or bounded quantities (steps,
    episodes), whose intervals then stay inside the data's range. ``x``: a 1-D sample and
    ``statistic`` a NumPy reduction taking ``axis`` (``np.mean``); or, with
    ``vectorized=False``, runs along the first axis (rows resampled whole, e.g. ``[runs, E]``
    curves) and ``statistic`` any function of one resample returning a number (+inf allowed:
    "never"). Memory stays within :data:`BOOTSTRAP_BATCH_BYTES` plus ``reps`` values, and the
    BCa jackknife of the mean is O(n). An all-equal sample is :attr:`Interval.constant`."""
    level = _level(level)
    reps = _count(reps, "reps", least=1)
    if method not in ("BCa", "percentile"):
        raise ValueError(f"method must be 'BCa' or 'percentile', got {method!r}")
    if vectorized:
        x = _sample(x, "bootstrap_interval")
    else:
        x = np.asarray(x)
        if x.ndim == 0 or x.shape[0] == 0:
            raise ValueError(f"bootstrap_interval needs at least one run, got shape {x.shape}")
        _finite(x.astype(np.float64), "bootstrap_interval")
    n = int(x.shape[0])
    v = float(statistic(x))
    if n == 1:
        return Interval(v, float("nan"), float("nan"), 1)
    if np.all(x == x[0]):
        return _constant(x, False) if vectorized else Interval(v, v, v, n)
    theta_b = _resampled_statistics(x, statistic, vectorized, reps,
                                    np.random.default_rng(seed))
    alpha = (1 - level) / 2
    levels = (_bca_levels(x, statistic, vectorized, theta_b, alpha) if method == "BCa"
              else (alpha, 1 - alpha))
    lo, hi = _quantiles(theta_b, levels)
    if np.isnan(lo) or np.isnan(hi):  # BCa undefined (e.g. one odd value): percentile
        lo, hi = _quantiles(theta_b, [(1 - level) / 2, (1 + level) / 2], numpy=True)
    return Interval(v, float(lo), float(hi), n)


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


# ----------------------------------------------------------------------------- across worlds
def iqm(x) -> float:
    """Interquartile mean: the mean of the middle 50% (``scipy.stats.trim_mean(x, 0.25)``)."""
    return float(_sp.trim_mean(_sample(x, "iqm"), 0.25))


def weighted_iqm(values, weights) -> np.ndarray:
    """The interquartile mean of values carrying ``weights`` (``[N]``, summing to 1): the mean
    of the middle half of the weighted distribution, a value straddling a quartile counting with
    the part of its weight inside. Over worlds with unequal runs, each run of world w weighs
    ``1 / (W n_w)``, so every world weighs ``1 / W``, as in rliable's ``[runs, tasks]`` matrix
    with equal runs. ``values``: ``[..., N]`` (leading axes: resamples) -> ``[...]``."""
    order = np.argsort(values, axis=-1, kind="stable")
    v = np.take_along_axis(values, order, axis=-1)
    w = np.asarray(weights, np.float64)[order]
    top = np.cumsum(w, axis=-1)
    inside = np.clip(np.minimum(top, 0.75) - np.maximum(top - w, 0.25), 0.0, None)
    return np.sum(v * inside, axis=-1) / 0.5


def final_scores(result, top: float, bottom: float = 0.0, *, window: int) -> np.ndarray:
    """Per run, the mean external return of the last ``window`` episodes normalised so that
    ``bottom`` is 0 and ``top`` 1 (the report: 0 and the world's largest terminal reward).
    ``result``: a ``GridResult`` or engine ``Results`` (anything with ``.returns [..., E]``);
    runs are flattened over every axis but the episodes. ``window``: 1 to E episodes."""
    r = np.asarray(result.returns, np.float64)
    if r.ndim == 0 or r.size == 0:
        raise ValueError(f"final_scores needs at least one run of at least one episode "
                         f"(returns [..., episodes]), got shape {r.shape}")
    window = _count(window, "final_scores: window", least=1)
    if window > r.shape[-1]:
        raise ValueError(f"final_scores: window must be at most the {r.shape[-1]} episodes, "
                         f"got {window}")
    if not (math.isfinite(top) and math.isfinite(bottom) and top > bottom):
        raise ValueError(f"final_scores needs finite top > bottom, got top={top!r}, "
                         f"bottom={bottom!r}")
    r = _finite(r.reshape(-1, r.shape[-1])[:, -window:], "final_scores").mean(axis=1)
    return (r - bottom) / (top - bottom)


def as_scores(scores, name: str = "scores") -> dict:
    """``{world: per-run scores}`` (a dict) or a ``[runs, tasks]`` array (rliable's shape; its
    worlds are the column numbers) -> ``{world: 1-D float64 array}``, every world with at least
    one finite score."""
    if isinstance(scores, Mapping):
        if not scores:
            raise ValueError(f"{name} needs at least one world, got an empty dict")
        return {w: _sample(x, f"{name}[{w!r}]") for w, x in scores.items()}
    try:
        a = np.asarray(scores, np.float64)
    except (TypeError, ValueError):
        a = None
    if a is None or a.ndim != 2:
        what = (f"an array of shape {a.shape}" if a is not None
                else f"a {type(scores).__name__}")
        raise ValueError(f"{name} must be a {{world: per-run scores}} dict or a [runs, tasks] "
                         f"array, got {what}")
    if a.size == 0:
        raise ValueError(f"{name} needs at least one run and one task, got shape {a.shape}")
    return {t: _sample(a[:, t], f"{name}[:, {t}]") for t in range(a.shape[1])}


def _resample(scores: dict, reps: int, rng) -> dict:
    """Stratified bootstrap resamples: for each world, ``[reps, n_world]`` runs drawn with
    replacement from that world's runs (never across worlds)."""
    return {w: x[rng.integers(0, x.size, (reps, x.size))] for w, x in scores.items()}


def _iqm_over_worlds(s: dict) -> np.ndarray:
    """IQM with every world weighing the same: with equal runs per world rliable's
    ``trim_mean`` of the pooled ``[runs, tasks]`` scores, else :func:`weighted_iqm`."""
    pooled = np.concatenate(list(s.values()), axis=-1)
    sizes = [x.shape[-1] for x in s.values()]
    if len(set(sizes)) == 1:
        return _sp.trim_mean(pooled, 0.25, axis=-1)
    w = np.concatenate([np.full(k, 1.0 / (len(sizes) * k)) for k in sizes])
    return weighted_iqm(pooled, w)


def aggregate_iqm(scores, level: float = LEVEL, reps: int = BOOTSTRAP_REPS,
                  seed: int = BOOTSTRAP_SEED) -> Interval:
    """IQM of one method's runs over worlds (``scores``: world -> per-run normalised scores, or
    ``[runs, tasks]``), every world weighing the same, with its stratified bootstrap percentile
    interval (runs resampled within each world); ``n`` is the number of runs pooled."""
    scores, level = as_scores(scores), _level(level)
    boot = _iqm_over_worlds(_resample(scores, _count(reps, "reps", 1),
                                      np.random.default_rng(seed)))
    lo, hi = np.percentile(boot, [50 * (1 - level), 50 * (1 + level)])
    return Interval(float(_iqm_over_worlds(scores)), float(lo), float(hi),
                    int(sum(x.size for x in scores.values())))


def _same_worlds(x: dict, y: dict) -> None:
    if list(x) != list(y):
        raise ValueError(f"both methods need the same worlds, got {list(x)} and {list(y)}")


def _poi(x: dict, y: dict):
    """P(X > Y) averaged over worlds, each weighing the same; arrays ``[..., n]`` (leading axes:
    resamples). Per world the Mann-Whitney U over n m, from mid-ranks (ties count half): memory
    O(n + m) per resample, not n m."""
    vals = []
    for w in x:
        n, m = x[w].shape[-1], y[w].shape[-1]
        ranks = _sp.rankdata(np.concatenate([x[w], y[w]], axis=-1), axis=-1)
        vals.append((ranks[..., :n].sum(axis=-1) - n * (n + 1) / 2.0) / (n * m))
    return np.mean(vals, axis=0)


def probability_of_improvement(x, y) -> float:
    """P(X > Y): over worlds, the mean of the chance that a random run of X scores above a
    random run of Y in that world (ties count half; the Mann-Whitney U over n m), as
    ``rliable.metrics.probability_of_improvement``. ``x``, ``y``: dicts or ``[runs, tasks]``."""
    x, y = as_scores(x, "x"), as_scores(y, "y")
    _same_worlds(x, y)
    return float(_poi(x, y))


def holm(pvalues, alpha: float = 1.0 - LEVEL) -> np.ndarray:
    """Holm's step-down decisions: which of the hypotheses with these p-values are rejected at
    family-wise level ``alpha`` (the i-th smallest against alpha / (m - i), stopping at the
    first that fails). Every p-value must be a number in [0, 1] (NaN is refused)."""
    alpha = _level(alpha, "alpha")
    p = np.asarray(pvalues, np.float64).ravel()
    bad = ~((p >= 0.0) & (p <= 1.0))
    if bad.any():
        raise ValueError(f"holm needs p-values in [0, 1], got {float(p[bad][0])!r}")
    order = np.argsort(p, kind="stable")
    reject = np.zeros(p.size, bool)
    for i, j in enumerate(order):
        if p[j] > alpha / (p.size - i):
            break
        reject[j] = True
    return reject


def _effect(decided: bool, poi: Interval, min_effect: float) -> str:
    """``better`` / ``worse``: Holm rejects P = 0.5 and P is at least ``min_effect`` from 0.5;
    ``negligible``: Holm rejects with a smaller P, or the whole interval lies within
    ``min_effect`` of 0.5; else ``inconclusive``."""
    d = poi.value - 0.5
    if decided and abs(d) >= min_effect - 1e-12:
        return "better" if d > 0 else "worse"
    if decided or (poi.low > 0.5 - min_effect and poi.high < 0.5 + min_effect):
        return "negligible"
    return "inconclusive"


def improvement_table(scores: dict, level: float = LEVEL, reps: int = BOOTSTRAP_REPS,
                      seed: int = BOOTSTRAP_SEED, min_effect: float = MIN_EFFECT) -> list:
    """Every pair of methods (``scores``: method -> world -> per-run scores, or method ->
    ``[runs, tasks]``): P(X > Y) with its stratified bootstrap interval and a bootstrap p-value
    for P = 0.5 (twice the smaller share of resamples on either side of 0.5), and the
    Holm-corrected decision over all pairs, which counts only with an effect of at least
    ``min_effect`` (:data:`MIN_EFFECT`). Rows ``dict(x, y, poi: Interval, p, effect, better,
    worse, min_effect)``; ``effect``: ``"better"`` / ``"worse"`` (X above / below Y),
    ``"negligible"`` or ``"inconclusive"`` (:func:`_effect`); ``better`` / ``worse`` say the
    same as booleans. The interval's ``n`` is the smallest number of runs per world."""
    if not isinstance(scores, Mapping) or len(scores) < 2:
        raise ValueError(f"improvement_table needs a dict of at least two methods, got "
                         f"{type(scores).__name__} of {len(scores) if hasattr(scores, '__len__') else 0}")
    level, reps = _level(level), _count(reps, "reps", 1)
    if not 0.0 <= min_effect < 0.5:
        raise ValueError(f"min_effect must be in [0, 0.5), got {min_effect!r}")
    arrays = {m: as_scores(s, f"scores[{m!r}]") for m, s in scores.items()}
    methods = list(arrays)
    rng = np.random.default_rng(seed)
    rows = []
    for i, mx in enumerate(methods):
        for my in methods[i + 1:]:
            sx, sy = arrays[mx], arrays[my]
            _same_worlds(sx, sy)
            boot = _poi(_resample(sx, reps, rng), _resample(sy, reps, rng))
            lo, hi = np.percentile(boot, [50 * (1 - level), 50 * (1 + level)])
            p = min(1.0, 2.0 * min((boot <= 0.5).mean(), (boot >= 0.5).mean()))
            n = min(v.size for v in list(sx.values()) + list(sy.values()))
            rows.append(dict(x=mx, y=my, poi=Interval(float(_poi(sx, sy)), float(lo), float(hi),
                                                      int(n)), p=float(p)))
    for r, d in zip(rows, holm([r["p"] for r in rows], 1.0 - level)):
        r.update(effect=_effect(bool(d), r["poi"], min_effect), min_effect=float(min_effect))
        r["better"], r["worse"] = r["effect"] == "better", r["effect"] == "worse"
    return rows


def performance_profile(scores, taus, level: float = LEVEL, reps: int = BOOTSTRAP_REPS,
                        seed: int = BOOTSTRAP_SEED) -> tuple:
    """The fraction of runs with a normalised score above each ``tau``, each world weighing the
    same (the mean over worlds of each world's fraction; rliable's score distribution of a
    ``[runs, tasks]`` matrix): ``(profile [taus], low, high)`` with the stratified bootstrap
    percentile band."""
    taus = _sample(taus, "performance_profile: taus")
    scores, level = as_scores(scores), _level(level)

    def prof(s):  # arrays [..., n] -> [..., taus]
        return np.mean([(x[..., :, None] > taus).mean(axis=-2) for x in s.values()], axis=0)

    boot = prof(_resample(scores, _count(reps, "reps", 1), np.random.default_rng(seed)))
    lo, hi = np.percentile(boot, [50 * (1 - level), 50 * (1 + level)], axis=0)
    return prof(scores), lo, hi
