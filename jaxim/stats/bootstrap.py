"""Bootstrap intervals of one sample (BCa or percentile), with memory that does not grow with
n^2: the numbers of ``scipy.stats.bootstrap``, computed in batches."""

from __future__ import annotations

import numpy as np
from scipy import special as _special

from .intervals import LEVEL, Interval, _constant, _count, _finite, _level, _sample, _sp

#: Bootstrap resamples of every bootstrap interval (fixed seed: same data, same interval).
BOOTSTRAP_REPS = 2000
BOOTSTRAP_SEED = 0
#: Bytes of resampled values a bootstrap holds at once: its memory is about this much plus
#: ``reps`` statistics, whatever the sample's size (never n^2).
BOOTSTRAP_BATCH_BYTES = 1 << 26
#: Up to this many values the BCa jackknife leaves out each value in turn (n^2 work, the exact
#: numbers of ``scipy.stats.bootstrap``); above it the mean's jackknife uses its closed form
#: (the influence of value i is ``x_i - mean``), O(n). Other statistics leave each value out at
#: any n: n^2 time, but memory still within BOOTSTRAP_BATCH_BYTES.
EXACT_JACKKNIFE = 4096


def _batches(total: int, row_values: int):
    """``(start, stop)`` batches of ``total`` rows of ``row_values`` values each, every batch
    within :data:`BOOTSTRAP_BATCH_BYTES` (values and their int64 indices: 16 bytes each)."""
    step = max(1, BOOTSTRAP_BATCH_BYTES // (16 * max(1, row_values)))
    return [(k, min(total, k + step)) for k in range(0, total, step)]


def bootstrap_bytes(n: int, reps: int = BOOTSTRAP_REPS, row_values: int = 1) -> int:
    """The most bytes :func:`bootstrap_interval` holds at once for ``n`` runs of ``row_values``
    values each: the sample as float64, one batch of resamples or of leave-one-out rows (with
    their int64 indices: :func:`_batches`, at least one row) and the ``reps`` resampled
    statistics with their sort; twice the batch, for a statistic that copies its input
    (``np.median`` partitions a copy: 1.43 batches measured under tracemalloc). Linear in n:
    what a run's budget counts before it starts."""
    n, per_row = int(n), int(n) * max(1, int(row_values))
    batch = max(BOOTSTRAP_BATCH_BYTES, 16 * per_row)
    return 8 * per_row + 2 * batch + 16 * int(reps)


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
