"""Aggregates across worlds as rliable computes them: [runs, tasks] arrays or dicts, every world
weighing the same, rliable.metrics' point estimates, and a smallest effect for P."""

import numpy as np
import pytest

from jaxim import stats
from jaxim.stats import aggregate


def _matrix(seed=0, runs=10, tasks=4):
    rng = np.random.default_rng(seed)
    return rng.beta(2.0, 2.0 + np.arange(tasks), size=(runs, tasks))


def test_a_runs_by_tasks_array_is_the_dict_of_its_columns():
    m = _matrix()
    d = {t: m[:, t] for t in range(m.shape[1])}
    assert stats.aggregate_iqm(m) == stats.aggregate_iqm(d)
    assert stats.as_scores(m.tolist()).keys() == d.keys()  # nested lists are arrays too
    y = _matrix(1)
    assert stats.probability_of_improvement(m, y) == pytest.approx(
        stats.probability_of_improvement(d, {t: y[:, t] for t in range(4)}), abs=0)
    p, lo, hi = stats.performance_profile(m, [0.3, 0.6])
    np.testing.assert_array_equal(p, stats.performance_profile(d, [0.3, 0.6])[0])
    rows = stats.improvement_table({"x": m, "y": y}, reps=100)
    assert rows[0]["x"] == "x" and rows[0]["poi"].n == 10


@pytest.mark.parametrize("bad, what", [
    (np.ones(5), r"an array of shape \(5,\)"),
    (np.ones((2, 3, 4)), r"an array of shape \(2, 3, 4\)"),
    (np.float64(1.0), r"an array of shape \(\)"),
    ("scores", "a str"),
    (None, "a NoneType"),
    ([[1.0], [1.0, 2.0]], "a list"),
    ({"a": "x"}, "needs numbers, got str"),
])
def test_anything_else_is_a_clear_error(bad, what):
    with pytest.raises(ValueError, match=r"\{world: per-run scores\} dict or a \[runs, tasks\]"
                       if "got str" not in what else what) as e:
        stats.aggregate_iqm(bad)
    assert e.match(what)


def test_probability_of_improvement_needs_the_same_tasks():
    with pytest.raises(ValueError, match="same worlds"):
        stats.probability_of_improvement(np.ones((3, 2)), np.ones((3, 3)))
    # the same worlds in another order are the same worlds
    x, y = {"a": [1.0, 2.0], "b": [0.0]}, {"b": [1.0], "a": [0.0, 2.0]}
    assert stats.probability_of_improvement(x, y) == pytest.approx((0.625 + 0.0) / 2)


def test_unequal_runs_weigh_every_world_the_same():
    """50, 50, 50 runs near 1 and 20 near 0: pooling counts the last world 20/170 of the IQM's
    data; with equal weights it is a quarter, as in an equal-runs matrix."""
    rng = np.random.default_rng(2)
    s = {"a": rng.uniform(0.8, 1.0, 50), "b": rng.uniform(0.8, 1.0, 50),
         "c": rng.uniform(0.8, 1.0, 50), "d": rng.uniform(0.0, 0.2, 20)}
    pooled = stats.iqm(np.concatenate(list(s.values())))
    # the same data, each world repeated to 100 runs: an equal-runs matrix, rliable's shape
    equal = np.stack([np.repeat(x, 100 // x.size) for x in s.values()], axis=1)
    iv = stats.aggregate_iqm(s)
    assert iv.value == pytest.approx(stats.iqm(equal), abs=1e-12)
    assert abs(iv.value - pooled) > 0.01 and iv.n == 170
    assert iv.low <= iv.value <= iv.high


def test_weighted_iqm_by_hand():
    # weights 1/4 each: the middle half is the 2nd and 3rd values
    assert stats.weighted_iqm(np.array([4.0, 1.0, 3.0, 2.0]), np.full(4, 0.25)) == 2.5
    # weights .5, .25, .25 on 0, 1, 2: mass [.25, .75] is .25 of 0 and .25 of 1 -> 0.5
    assert stats.weighted_iqm(np.array([0.0, 1.0, 2.0]), [0.5, 0.25, 0.25]) == 0.5
    # a value straddling both quartiles is the IQM
    assert stats.weighted_iqm(np.array([0.0, 7.0, 9.0]), [0.2, 0.7, 0.1]) == 7.0
    with pytest.raises(ValueError, match="one weight per value"):
        stats.weighted_iqm(np.array([1.0, 2.0]), [1.0])
    with pytest.raises(ValueError, match="sum to 1, got sum 0.9"):
        stats.weighted_iqm(np.array([1.0, 2.0]), [0.5, 0.4])
    with pytest.raises(ValueError, match=">= 0"):
        stats.weighted_iqm(np.array([1.0, 2.0]), [1.5, -0.5])


def test_probability_of_improvement_memory_is_linear():
    """From mid-ranks: 20 000 runs against 20 000 would be a 3.2 GB difference matrix."""
    rng = np.random.default_rng(3)
    x, y = rng.normal(0.1, 1, 20000), rng.normal(0, 1, 20000)
    from scipy import stats as sp

    u = sp.mannwhitneyu(x, y).statistic
    assert stats.probability_of_improvement({"w": x}, {"w": y}) == pytest.approx(u / 4e8)


def test_against_rliable_metrics():
    """rliable.metrics (no arch needed for it) on the same score matrices."""
    metrics = pytest.importorskip("rliable.metrics")
    for seed in range(5):
        for runs, tasks in ((10, 4), (7, 3), (5, 1), (13, 5)):
            x, y = _matrix(seed, runs, tasks), _matrix(seed + 100, runs, tasks)
            y[0] = x[0]  # ties
            assert stats.aggregate_iqm(x, reps=10).value == pytest.approx(
                metrics.aggregate_iqm(x), rel=1e-12)
            assert stats.probability_of_improvement(x, y) == pytest.approx(
                metrics.probability_of_improvement(x, y), rel=1e-12)
            # rliable's score distribution (rliable.library, which needs arch): the share of
            # the matrix above tau
            taus = np.linspace(0, 1, 11)
            np.testing.assert_allclose(stats.performance_profile(x, taus, reps=10)[0],
                                       [np.mean(x > t) for t in taus], rtol=1e-12)
            # unequal runs: the weighted IQM is rliable's on the matrix that repeats each run
            # to a common count (4 and 2 runs -> 4 each, 8 values: whole quartiles)
    a, b = np.array([0.1, 0.4, 0.9, 0.3]), np.array([0.2, 0.8])
    rep = np.stack([a, np.repeat(b, 2)], axis=1)
    assert stats.aggregate_iqm({"a": a, "b": b}, reps=10).value == pytest.approx(
        metrics.aggregate_iqm(rep), rel=1e-12)


def test_a_decision_on_p_needs_the_smallest_effect():
    iv = stats.Interval
    e = stats.MIN_EFFECT
    assert e == 0.06
    # decided (Holm rejects P = 0.5): better / worse from the edge on, negligible just inside
    assert aggregate._effect(True, iv(0.5 + e, 0.52, 0.6, 10), e) == "better"
    assert aggregate._effect(True, iv(0.5 + e - 1e-9, 0.52, 0.6, 10), e) == "negligible"
    assert aggregate._effect(True, iv(0.5 - e, 0.4, 0.48, 10), e) == "worse"
    assert aggregate._effect(True, iv(0.5 - e + 1e-9, 0.4, 0.48, 10), e) == "negligible"
    # undecided: negligible only when the whole interval lies within the effect of 0.5
    assert aggregate._effect(False, iv(0.5, 0.44 + 1e-9, 0.56 - 1e-9, 10), e) == "negligible"
    assert aggregate._effect(False, iv(0.5, 0.44, 0.55, 10), e) == "inconclusive"
    assert aggregate._effect(False, iv(0.6, 0.45, 0.7, 10), e) == "inconclusive"
    # min_effect 0: every Holm decision counts
    assert aggregate._effect(True, iv(0.5001, 0.5, 0.6, 10), 0.0) == "better"


def test_a_significant_but_tiny_improvement_is_negligible():
    """P = 0.496 [0.491, 0.499] was a Holm "Y better": now negligible."""
    rng = np.random.default_rng(4)
    base = {w: rng.normal(0, 1, 1500) for w in "ab"}
    tiny = {w: x + 0.15 for w, x in base.items()}  # P about 0.54
    big = {w: x + 1.0 for w, x in base.items()}    # P about 0.76
    rows = {(r["x"], r["y"]): r for r in stats.improvement_table(
        {"tiny": tiny, "base": base, "big": big}, reps=200)}
    r = rows[("tiny", "base")]
    assert 0.5 < r["poi"].value < 0.5 + stats.MIN_EFFECT and r["p"] < 0.05
    assert r["effect"] == "negligible" and not r["better"] and not r["worse"]
    assert rows[("base", "big")]["effect"] == "worse" and rows[("base", "big")]["worse"]
    assert rows[("tiny", "base")]["min_effect"] == stats.MIN_EFFECT
    zero = {(r["x"], r["y"]): r for r in stats.improvement_table(
        {"tiny": tiny, "base": base}, reps=200, min_effect=0.0)}
    assert zero[("tiny", "base")]["better"]


def test_stratified_bootstraps_hold_a_block_of_resamples_at_a_time():
    """2 worlds x 5000 runs, 1000 resamples: about 30 MiB a block of 100 at a time, where all
    1000 at once would hold about 300 MiB (and the report's --eval-seeds can be far larger)."""
    import tracemalloc

    rng = np.random.default_rng(9)
    s = {w: rng.uniform(size=5000) for w in "ab"}
    tracemalloc.start()
    try:
        stats.aggregate_iqm(s, reps=1000)
        stats.performance_profile(s, np.linspace(0, 1, 21), reps=1000)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert peak < 80 * 2 ** 20, f"peak {peak / 2 ** 20:.0f} MiB"

