"""jaxim.stats refuses bad input in one line naming the value, and accepts it up to each edge."""

import warnings

import numpy as np
import pytest

from jaxim import stats


@pytest.fixture(autouse=True)
def _no_numpy_warnings():
    """A refused input raises its own error: no RuntimeWarning (mean of empty slice, ...) on
    the way."""
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        yield


LEVEL_CALLS = {
    "t_quantile": lambda lv: stats.t_quantile(lv, 5),
    "mean_ci": lambda lv: stats.mean_ci([1.0, 2.0, 4.0], level=lv),
    "mean_interval": lambda lv: stats.mean_interval([1.0, 2.0, 4.0], lv),
    "bootstrap_interval": lambda lv: stats.bootstrap_interval([1.0, 2.0, 4.0], level=lv,
                                                              reps=50),
    "wilson": lambda lv: stats.wilson(5, 10, level=lv),
    "fraction_interval": lambda lv: stats.fraction_interval([True, False], level=lv),
    "paired_difference": lambda lv: stats.paired_difference([1.0, 3.0], [0.0, 0.5], lv),
    "detectable_difference": lambda lv: stats.detectable_difference(1.0, 10, level=lv),
    "aggregate_iqm": lambda lv: stats.aggregate_iqm({"a": [0.1, 0.5, 0.7]}, level=lv, reps=50),
    "improvement_table": lambda lv: stats.improvement_table(
        {"x": {"a": [0.1, 0.5]}, "y": {"a": [0.2, 0.3]}}, level=lv, reps=50),
    "performance_profile": lambda lv: stats.performance_profile({"a": [0.1, 0.5]}, [0.3],
                                                                level=lv, reps=50),
    "holm": lambda lv: stats.holm([0.01, 0.2], alpha=lv),
}


@pytest.mark.parametrize("name", sorted(LEVEL_CALLS))
def test_levels_inside_zero_one_only(name):
    call = LEVEL_CALLS[name]
    for ok in (1e-9, 0.5, 1 - 1e-9):
        call(ok)
    for bad in (0.0, 1.0, 1.5, -0.1, float("nan"), "0.95", True):
        with pytest.raises(ValueError, match=r"\(0, 1\), got"):
            call(bad)


def test_wilson_takes_integer_counts_with_k_at_most_n():
    assert stats.wilson(0, 1).value == 0.0 and stats.wilson(1, 1).value == 1.0
    assert stats.wilson(np.int64(3), np.int32(4)).n == 4
    for k, n in ((0.5, 1), (1.0, 1), (1, 1.0), (True, 1), ("1", 2)):
        with pytest.raises(ValueError, match="integer count"):
            stats.wilson(k, n)
    with pytest.raises(ValueError, match="k <= n"):
        stats.wilson(2, 1)
    with pytest.raises(ValueError, match=r"k must be >= 0, got -1"):
        stats.wilson(-1, 1)
    with pytest.raises(ValueError, match=r"n must be >= 1, got 0"):
        stats.wilson(0, 0)


def test_holm_refuses_nan_and_p_values_outside_zero_one():
    assert stats.holm([0.0, 1.0]).tolist() == [True, False]
    assert stats.holm([]).tolist() == []
    for bad in ([float("nan"), 0.01], [0.01, 1.0 + 1e-12], [-1e-12]):
        with pytest.raises(ValueError, match=r"p-values in \[0, 1\]"):
            stats.holm(bad)


def test_fraction_interval_takes_booleans_or_zero_one_only():
    w = stats.wilson(2, 3)
    for ok in ([True, True, False], [1, 1, 0], [1.0, 1.0, 0.0], np.array([[1], [1], [0]])):
        assert stats.fraction_interval(ok) == w
    with pytest.raises(ValueError, match="finite values, got nan"):
        stats.fraction_interval([float("nan"), 0, 0])
    with pytest.raises(ValueError, match="0 or 1 .*got 0.3"):
        stats.fraction_interval([0.3, 0.7])
    with pytest.raises(ValueError, match="got 2"):
        stats.fraction_interval([1, 2])
    with pytest.raises(ValueError, match="empty"):
        stats.fraction_interval(np.zeros(0, bool))


class _Returns:
    def __init__(self, r):
        self.returns = np.asarray(r, float)


def test_final_scores_window_from_one_to_every_episode():
    res = _Returns([[0.0, 2.0, 4.0, 6.0], [1.0, 1.0, 1.0, 1.0]])
    np.testing.assert_allclose(stats.final_scores(res, 10.0, window=1), [0.6, 0.1])
    np.testing.assert_allclose(stats.final_scores(res, 10.0, window=4), [0.3, 0.1])
    for bad, msg in ((0, ">= 1, got 0"), (-3, ">= 1, got -3"), (5, "at most the 4 episodes"),
                     (2.0, "integer count")):
        with pytest.raises(ValueError, match=msg):
            stats.final_scores(res, 10.0, window=bad)


def test_final_scores_needs_top_above_bottom():
    res = _Returns([[0.0, 2.0]])
    assert stats.final_scores(res, 2.0 + 1e-9, 2.0, window=1)[0] == pytest.approx(0.0)
    for top, bottom in ((2.0, 2.0), (1.0, 2.0), (float("nan"), 0.0), (float("inf"), 0.0)):
        with pytest.raises(ValueError, match="finite top > bottom"):
            stats.final_scores(res, top, bottom, window=1)
    with pytest.raises(ValueError, match="finite values, got nan"):
        stats.final_scores(_Returns([[0.0, np.nan]]), 1.0, window=1)


EMPTY = {
    "mean_interval": lambda: stats.mean_interval([]),
    "bootstrap_interval": lambda: stats.bootstrap_interval([]),
    "bootstrap_interval rows": lambda: stats.bootstrap_interval(np.zeros((0, 3)), len,
                                                                vectorized=False),
    "iqm": lambda: stats.iqm([]),
    "paired_difference": lambda: stats.paired_difference([], []),
    "mean_ci": lambda: stats.mean_ci(np.zeros((0, 3))),
    "aggregate_iqm {}": lambda: stats.aggregate_iqm({}),
    "aggregate_iqm world": lambda: stats.aggregate_iqm({"a": [0.5], "b": []}),
    "aggregate_iqm array": lambda: stats.aggregate_iqm(np.zeros((0, 3))),
    "probability_of_improvement": lambda: stats.probability_of_improvement({"a": []},
                                                                          {"a": [1.0]}),
    "performance_profile": lambda: stats.performance_profile({"a": []}, [0.5]),
    "performance_profile taus": lambda: stats.performance_profile({"a": [0.5]}, []),
    "final_scores": lambda: stats.final_scores(_Returns(np.zeros((3, 0))), 1.0, window=1),
}


@pytest.mark.parametrize("name", sorted(EMPTY))
def test_empty_input_is_a_clear_error(name):
    with pytest.raises(ValueError, match="at least one|empty|>= 1"):
        EMPTY[name]()


NAN = {
    "mean_interval": lambda v: stats.mean_interval([1.0, v]),
    "bootstrap_interval": lambda v: stats.bootstrap_interval([1.0, 2.0, v]),
    "iqm": lambda v: stats.iqm([1.0, v]),
    "paired_difference": lambda v: stats.paired_difference([1.0, v], [0.0, 0.0]),
    "aggregate_iqm": lambda v: stats.aggregate_iqm({"a": [0.5, v]}),
    "probability_of_improvement": lambda v: stats.probability_of_improvement({"a": [v]},
                                                                            {"a": [1.0]}),
    "improvement_table": lambda v: stats.improvement_table({"x": {"a": [v, 1.0]},
                                                            "y": {"a": [0.0, 1.0]}}),
    "performance_profile": lambda v: stats.performance_profile({"a": [0.5, v]}, [0.5]),
}


@pytest.mark.parametrize("name", sorted(NAN))
def test_no_decision_rests_on_nan_or_inf(name):
    for bad in (float("nan"), float("inf"), -float("inf")):
        with pytest.raises(ValueError, match="finite values, got"):
            NAN[name](bad)
    NAN[name](0.75)  # the same call with a number goes through


def test_excludes_refuses_nan():
    iv = stats.Interval(0.5, 0.4, 0.6, 10)
    assert iv.excludes(0.61) and not iv.excludes(0.6)
    with pytest.raises(ValueError, match="excludes needs a number, got nan"):
        iv.excludes(float("nan"))


def test_bootstrap_and_detectable_difference_arguments():
    with pytest.raises(ValueError, match="reps must be >= 1, got 0"):
        stats.bootstrap_interval([1.0, 2.0], reps=0)
    assert stats.bootstrap_interval([1.0, 2.0, 5.0], reps=1).n == 3
    with pytest.raises(ValueError, match="'BCa' or 'percentile', got 'bca'"):
        stats.bootstrap_interval([1.0, 2.0], method="bca")
    assert stats.detectable_difference(0.0, 10) == 0.0
    for sd in (-1e-9, float("nan"), float("inf")):
        with pytest.raises(ValueError, match="sd must be a finite number >= 0"):
            stats.detectable_difference(sd, 10)
    with pytest.raises(ValueError, match="integer count"):
        stats.detectable_difference(1.0, 10.5)
    with pytest.raises(ValueError, match=r"power must be a number in \(0, 1\)"):
        stats.detectable_difference(1.0, 10, power=1.0)


def test_improvement_table_arguments():
    two = {"x": {"a": [0.1, 0.5]}, "y": {"a": [0.2, 0.3]}}
    for eff in (0.0, 0.5 - 1e-9):
        stats.improvement_table(two, reps=20, min_effect=eff)
    for eff in (-1e-9, 0.5):
        with pytest.raises(ValueError, match=r"min_effect must be in \[0, 0.5\)"):
            stats.improvement_table(two, reps=20, min_effect=eff)
    with pytest.raises(ValueError, match="at least two methods"):
        stats.improvement_table({"x": {"a": [0.1]}})
    with pytest.raises(ValueError, match="same worlds"):
        stats.improvement_table({"x": {"a": [0.1]}, "y": {"b": [0.2]}}, reps=20)
