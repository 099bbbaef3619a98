"""jaxim.stats.bootstrap_interval: the numbers it gave before its memory was bounded, memory that
does not grow with n^2, runs resampled whole, and bounded quantities kept inside their bounds."""

import tracemalloc

import numpy as np
import pytest

from jaxim import stats
from jaxim.stats import bootstrap

NORMAL7 = [3.305, 1.96, 3.75, 3.941, 1.049, 1.698, 3.128]
SKEW50 = [20.0] * 45 + [2000.0, 2600.0, 3200.0, 3800.0, 4400.0]
EXPO33 = [15.62, 0.4, 5.23, 0.35, 5.45, 8.66, 1.93, 6.16, 0.77, 0.46, 1.58, 4.51, 2.06, 6.24,
          1.12, 9.19, 6.14, 3.28, 2.09, 2.27, 0.39, 0.9, 3.43, 1.94, 6.32, 3.54, 1.19, 2.31,
          3.21, 1.72, 1.61, 4.39, 1.48]

# (sample, statistic, method) -> (low, high) as the implementation that called
# scipy.stats.bootstrap on the whole sample at once (2000 resamples, seed 0) printed them
BEFORE = [
    (NORMAL7, np.mean, "BCa", 1.824443362917708, 3.3589999999999995),
    (NORMAL7, np.mean, "percentile", 1.8805714285714288, 3.4099857142857153),
    (NORMAL7, np.median, "BCa", 1.698, 3.75),
    (SKEW50, np.mean, "BCa", 135.2, 764.0),
    (SKEW50, np.mean, "percentile", 95.6, 652.4900000000004),
    (SKEW50, np.median, "BCa", 20.0, 20.0),  # BCa undefined: the percentile fallback
    (EXPO33, np.mean, "BCa", 2.6891018498227184, 4.860014865240567),
    (EXPO33, np.mean, "percentile", 2.568469696969698, 4.649469696969697),
    (EXPO33, np.median, "BCa", 1.72, 3.54),
]


@pytest.mark.parametrize("x, stat, method, low, high", BEFORE)
def test_the_numbers_are_those_of_the_unbatched_bootstrap(x, stat, method, low, high):
    iv = stats.bootstrap_interval(x, stat, method=method)
    assert (iv.low, iv.high) == (low, high)  # bit for bit


def test_batches_change_no_number(monkeypatch):
    rng = np.random.default_rng(5)
    x = rng.exponential(size=300)
    whole = stats.bootstrap_interval(x)
    med = stats.bootstrap_interval(x, np.median)
    monkeypatch.setattr(bootstrap, "BOOTSTRAP_BATCH_BYTES", 16 * 300 * 7)  # 7 resamples a batch
    assert stats.bootstrap_interval(x) == whole
    assert stats.bootstrap_interval(x, np.median) == med


def test_the_mean_s_closed_form_jackknife_agrees_with_leaving_each_out(monkeypatch):
    x = np.random.default_rng(6).lognormal(size=bootstrap.EXACT_JACKKNIFE + 1)
    fast = stats.bootstrap_interval(x)
    monkeypatch.setattr(bootstrap, "EXACT_JACKKNIFE", x.size)
    exact = stats.bootstrap_interval(x)
    assert fast.low == pytest.approx(exact.low, rel=1e-12)
    assert fast.high == pytest.approx(exact.high, rel=1e-12)


def test_memory_does_not_grow_with_n_squared(monkeypatch):
    """200 000 values once took 6.4 GB: the resamples and the jackknife now come in batches of
    BOOTSTRAP_BATCH_BYTES (here 4 MiB, so that the unbatched 640 MB would show)."""
    monkeypatch.setattr(bootstrap, "BOOTSTRAP_BATCH_BYTES", 1 << 22)
    x = np.random.default_rng(7).exponential(size=20000)
    stats.bootstrap_interval(x[:50])  # what it imports on first use is not its memory
    tracemalloc.start()
    try:
        iv = stats.bootstrap_interval(x)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert iv.low < x.mean() < iv.high
    assert peak < 4 * (1 << 22), f"peak {peak / 2**20:.0f} MiB"


@pytest.mark.parametrize("n, statistic, rows", [(20000, np.mean, 1), (3000, np.mean, 1),
                                                (3000, np.median, 1), (400, None, 30)])
def test_the_budget_model_bounds_the_measured_peak(monkeypatch, n, statistic, rows):
    """bootstrap_bytes, which the study's budget counts before a run, is at least the peak
    tracemalloc sees, for the mean (closed-form and leave-one-out jackknife), a statistic that
    copies its input (the median) and whole rows; and it grows linearly in n."""
    monkeypatch.setattr(bootstrap, "BOOTSTRAP_BATCH_BYTES", 1 << 21)
    x = np.random.default_rng(9).exponential(size=(n, rows) if rows > 1 else n)
    kw = (dict(statistic=statistic) if statistic is not None else
          dict(statistic=lambda r: float(r.mean()), vectorized=False, reps=200))
    stats.bootstrap_interval(x[:50], **kw)  # what it imports on first use is not its memory
    tracemalloc.start()
    try:
        stats.bootstrap_interval(x, **kw)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    model = bootstrap.bootstrap_bytes(n, kw.get("reps", bootstrap.BOOTSTRAP_REPS), rows)
    assert peak <= model, f"peak {peak / 2**20:.1f} MiB above the model's {model / 2**20:.1f}"
    assert bootstrap.bootstrap_bytes(10 * n, row_values=rows) < 10 * model


def test_runs_are_resampled_whole():
    """vectorized=False: rows of [runs, E] resampled together, any statistic of a resample,
    +inf ("never") kept as a bound."""
    rng = np.random.default_rng(8)
    curves = rng.normal(size=(12, 5)) + np.arange(5)
    iv = stats.bootstrap_interval(curves, lambda r: float(r.mean(axis=0)[-1]),
                                  method="percentile", vectorized=False)
    same = stats.bootstrap_interval(curves[:, -1], method="percentile")
    assert (iv.low, iv.high) == pytest.approx((same.low, same.high), rel=1e-12)
    never = stats.bootstrap_interval(curves, lambda r: np.inf if r[0, 0] > 0 else 1.0,
                                     method="percentile", vectorized=False)
    assert never.low == 1.0 and never.high == np.inf
    flat = stats.bootstrap_interval(np.ones((4, 3)), lambda r: 7.0, vectorized=False)
    assert flat.constant and flat.value == 7.0


def test_bounded_returns_keep_their_interval_inside_the_bounds():
    """A gridworld's largest possible return is 10: 19 runs at 10 and one at 9.98 gave a
    Student-t bound of 10.001."""
    x = [10.0] * 19 + [9.98]
    assert stats.mean_interval(x).high > 10.0
    iv = stats.mean_interval(x, bounds=(0.0, 10.0))
    assert iv.high == 10.0 and iv.low < iv.value < 10.0
    assert stats.mean_interval([0.0, 10.0], bounds=(0.0, 10.0)).low == 0.0  # valid at the edge
    with pytest.raises(ValueError, match=r"value 10.001 lies outside the bounds \[0.0, 10.0\]"):
        stats.mean_interval([9.0, 10.001], bounds=(0.0, 10.0))
    with pytest.raises(ValueError, match="low < high"):
        stats.mean_interval([1.0, 2.0], bounds=(10.0, 10.0))
    # a difference of two values in [0, 10] lies in [-10, 10]
    d = stats.paired_difference([10.0] * 9 + [0.0], [0.0] * 10, bounds=(0, 10))
    assert d.high == 10.0 and stats.paired_difference([10.0] * 9 + [0.0], [0.0] * 10).high > 10
    # one run gives no interval, bounded or not
    assert np.isnan(stats.mean_interval([0.5], unit=True).low)
