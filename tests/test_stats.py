"""jaxim.stats against tabulated values and hand-computed intervals."""

import math

import numpy as np
import pytest

from jaxim import stats


@pytest.mark.parametrize("df, q", [(1, 12.7062), (2, 4.3027), (3, 3.1824), (4, 2.7764),
                                   (9, 2.2622), (19, 2.0930), (49, 2.0096), (1e9, 1.9600)])
def test_t_quantile_matches_the_table(df, q):
    assert stats.t_quantile(0.975, df) == pytest.approx(q, abs=1e-4)
    assert stats.t_quantile(0.025, df) == pytest.approx(-q, abs=1e-4)


def test_t_cdf_is_a_cdf():
    assert stats.t_cdf(0.0, 5) == pytest.approx(0.5)
    # df = 1 is the Cauchy distribution: F(t) = 1/2 + atan(t)/pi
    for t in (-3.0, -0.5, 0.7, 4.0):
        assert stats.t_cdf(t, 1) == pytest.approx(0.5 + math.atan(t) / math.pi, abs=1e-10)


def test_mean_ci_is_student_t():
    x = np.array([1.0, 2.0, 3.0, 4.0])
    m, half = stats.mean_ci(x)
    assert m == 2.5
    assert half == pytest.approx(3.1824 * x.std(ddof=1) / 2, abs=1e-3)
    m1, h1 = stats.mean_ci(np.array([[5.0, 6.0]]))  # one run: no interval
    assert np.isnan(h1).all() and (m1 == [5.0, 6.0]).all()


def test_mean_ci_covers_at_its_level():
    rng = np.random.default_rng(0)
    x = rng.normal(3.0, 2.0, size=(4, 20000))  # 20000 samples of n = 4
    m, half = stats.mean_ci(x, axis=0)
    cover = np.mean(np.abs(m - 3.0) <= half)
    assert 0.94 < cover < 0.96  # a normal-approximation interval would cover ~0.86 at n = 4


def test_wilson_by_hand_and_inside_unit_interval():
    iv = stats.wilson(3, 10)
    z = 1.959964
    p, n = 0.3, 10
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / (1 + z * z / n)
    assert iv.low == pytest.approx(centre - half, abs=1e-6)
    assert iv.high == pytest.approx(centre + half, abs=1e-6)
    assert iv.n == 10
    for k in range(0, 6):
        w = stats.wilson(k, 5)
        assert 0.0 <= w.low <= w.value <= w.high <= 1.0
    assert stats.wilson(0, 10).low == 0.0 and stats.wilson(10, 10).high == 1.0
    with pytest.raises(ValueError, match="k <= n"):
        stats.wilson(11, 10)


def test_paired_difference_uses_the_pairs():
    rng = np.random.default_rng(1)
    seed_effect = rng.normal(0, 10, 20)
    a = seed_effect + 1.0 + rng.normal(0, 0.1, 20)
    b = seed_effect
    iv = stats.paired_difference(a, b)
    assert iv.excludes(0.0) and iv.low > 0 and iv.n == 20
    # unpaired, the seed effect would swamp the difference
    ua, uh = stats.mean_ci(a)
    ub, _ = stats.mean_ci(b)
    assert abs(ua - ub) < uh
    noise = rng.normal(0, 1, 20)
    assert not stats.paired_difference(b + noise - noise.mean(), b).excludes(0.0)
    with pytest.raises(ValueError, match="equal lengths"):
        stats.paired_difference([1, 2], [1, 2, 3])


def test_interval_text_says_its_n():
    assert stats.mean_interval([1.0, 2.0, 3.0]).text().endswith("(n = 3)")


def test_a_narrow_interval_never_prints_as_zero_width():
    # 49 runs at 1 and one at 0.975: a real interval that two digits would print "1.00 [1.00, 1.00]"
    iv = stats.mean_interval([1.0] * 49 + [0.975], unit=True)
    lo, hi = iv.text().split("[")[1].split("]")[0].split(", ")
    assert lo != hi and float(lo) < iv.value
    assert stats.Interval(0.5, 0.4, 0.6, 9).text() == "0.50 [0.40, 0.60] (n = 9)"
    assert stats.Interval(1.0, 0.93, 1.0, 50).text() == "1.00 [0.93, 1.00] (n = 50)"


def test_t_and_wilson_are_scipy_s():
    from scipy import stats as sp

    for df in (2, 7, 30):
        assert stats.t_quantile(0.9, df) == pytest.approx(sp.t.ppf(0.9, df), rel=1e-12)
    # the same numbers bit for bit, not only close: every interval jaxim printed before stays
    for df in (1, 2, 3, 4, 9, 19, 49, 199, 2.5):
        for p in (0.975, 0.025, 0.9, 0.5):
            assert stats.t_quantile(p, df) == float(sp.t.ppf(p, df))
        for t in (-2.0, 0.0, 1.3, 8.0):
            assert stats.t_cdf(t, df) == float(sp.t.cdf(t, df))
    # Wilson against its closed form through scipy's normal quantile
    w = stats.wilson(7, 20)
    z = sp.norm.ppf(0.975)
    lo = (0.35 + z * z / 40 - z * math.sqrt(0.35 * 0.65 / 20 + z * z / 1600)) / (1 + z * z / 20)
    assert w.low == pytest.approx(lo, rel=1e-12)


def test_all_equal_runs_have_no_zero_width_interval_by_accident():
    iv = stats.mean_interval([3.0] * 5)
    assert iv.constant and iv.text() == "3.00 (no variation in 5 runs)"
    assert not iv.excludes(3.0) and iv.excludes(2.0)
    # per-run fractions all at a bound: the Wilson interval of that count (it bounds the mean)
    ones = stats.mean_interval([1.0] * 50, unit=True)
    w = stats.wilson(50, 50)
    assert (ones.low, ones.high) == (w.low, w.high) and 0.9 < ones.low < 1.0
    zeros = stats.mean_interval([0.0] * 50, unit=True)
    assert zeros.low == 0.0 and zeros.high == pytest.approx(stats.wilson(0, 50).high)
    # a fraction's t interval stays inside [0, 1]
    f = stats.mean_interval([0.0] * 7 + [1.0], unit=True)
    assert f.low == 0.0 and 0.125 < f.high < 1.0
    # a paired difference of identical runs is constant zero and excludes nothing
    d = stats.paired_difference([2.0, 5.0, 7.0], [2.0, 5.0, 7.0])
    assert d.constant and d.value == 0.0 and not d.excludes(0.0)


def test_bootstrap_interval_is_scipy_s_and_never_negative_for_steps():
    from scipy import stats as sp

    rng = np.random.default_rng(3)
    steps = np.concatenate([np.full(45, 20.0), rng.integers(2000, 5000, 5).astype(float)])
    iv = stats.bootstrap_interval(steps)
    ref = sp.bootstrap((steps,), np.mean, n_resamples=stats.BOOTSTRAP_REPS, method="BCa",
                       random_state=np.random.default_rng(stats.BOOTSTRAP_SEED)
                       ).confidence_interval
    assert (iv.low, iv.high) == pytest.approx((ref.low, ref.high))
    assert iv.low > 0 and iv.low < steps.mean() < iv.high and iv.n == 50
    t = stats.mean_interval(steps)
    assert t.low < iv.low  # the t interval reaches further down on this skewed sample
    assert stats.bootstrap_interval([4.0, 4.0, 4.0]).constant


def test_detectable_difference_has_its_power():
    from scipy import stats as sp

    n, sd = 100, 2.0
    d = stats.detectable_difference(sd, n)
    crit = sp.t.ppf(0.975, n - 1)
    nc = d / (sd / math.sqrt(n))
    power = 1 - sp.nct.cdf(crit, n - 1, nc) + sp.nct.cdf(-crit, n - 1, nc)
    assert 0.78 < power < 0.82


def test_iqm_and_probability_of_improvement_by_hand():
    assert stats.iqm([1, 2, 3, 4, 5, 6, 7, 8]) == pytest.approx(4.5)  # mean of 3, 4, 5, 6
    assert stats.iqm([0, 0, 1, 1, 1, 1, 100, -100]) == pytest.approx(0.75)  # 0, 1, 1, 1
    # pairs: 1>0, 1<2, 2>0, 2=2 -> (1 + 0 + 1 + 0.5) / 4
    x, y = {"w": [1.0, 2.0]}, {"w": [0.0, 2.0]}
    assert stats.probability_of_improvement(x, y) == pytest.approx(0.625)
    # averaged over worlds, each world weighted equally
    x2, y2 = {"a": [1.0, 1.0], "b": [0.0]}, {"a": [0.0], "b": [5.0, 6.0, 7.0]}
    assert stats.probability_of_improvement(x2, y2) == pytest.approx(0.5)
    # the same as scipy's Mann-Whitney U / (n m)
    from scipy import stats as sp

    rng = np.random.default_rng(2)
    a, b = rng.integers(0, 5, 13).astype(float), rng.integers(0, 5, 9).astype(float)
    u = sp.mannwhitneyu(a, b).statistic
    assert stats.probability_of_improvement({"w": a}, {"w": b}) == pytest.approx(u / (13 * 9))


def test_holm_by_hand():
    assert stats.holm([0.01, 0.04, 0.03, 0.2]).tolist() == [True, False, False, False]
    assert stats.holm([0.001, 0.01, 0.02]).tolist() == [True, True, True]
    assert stats.holm([0.04, 0.04]).tolist() == [False, False]  # 0.04 > 0.05 / 2
    # Holm rejects more than Bonferroni: 0.024 > 0.05 / 2 fails Bonferroni, passes Holm's
    # second step (0.05 / 1) once 0.001 is rejected
    assert stats.holm([0.001, 0.024]).tolist() == [True, True]


def test_aggregates_across_worlds():
    rng = np.random.default_rng(0)
    good = {"a": rng.normal(0.9, 0.05, 30), "b": rng.normal(0.8, 0.05, 30)}
    bad = {"a": rng.normal(0.2, 0.05, 30), "b": rng.normal(0.1, 0.05, 30)}
    same = {"a": good["a"] + rng.normal(0, 0.001, 30), "b": good["b"] + rng.normal(0, 0.001, 30)}
    iv = stats.aggregate_iqm(good)
    assert iv.low < iv.value < iv.high and iv.n == 60
    assert iv.value == pytest.approx(stats.iqm(np.concatenate(list(good.values()))))
    # a world of constant scores: every stratified resample has the same IQM
    flat = stats.aggregate_iqm({"a": np.ones(10), "b": np.ones(10)})
    assert flat.low == flat.high == 1.0
    rows = {(r["x"], r["y"]): r for r in stats.improvement_table(
        {"good": good, "bad": bad, "same": same}, reps=400)}
    assert rows[("good", "bad")]["poi"].value == 1.0 and rows[("good", "bad")]["better"]
    assert rows[("bad", "same")]["worse"] and not rows[("bad", "same")]["better"]
    r = rows[("good", "same")]
    assert 0.3 < r["poi"].value < 0.7 and not r["better"] and not r["worse"]
    assert r["poi"].low < 0.5 < r["poi"].high


def test_performance_profile_by_hand():
    prof, lo, hi = stats.performance_profile({"a": [0.0, 1.0], "b": [0.5, 0.5, 0.5, 1.0]},
                                             [0.25, 0.75])
    # tau 0.25: a 1/2, b 4/4 -> 0.75; tau 0.75: a 1/2, b 1/4 -> 0.375
    np.testing.assert_allclose(prof, [0.75, 0.375])
    assert (lo <= prof).all() and (prof <= hi).all()


def test_final_scores_normalise_any_results():
    class R:
        returns = np.array([[[0.0, 0.0, 10.0, 30.0]], [[0.0, 0.0, 100.0, 100.0]]])

    np.testing.assert_allclose(stats.final_scores(R, 100.0, window=2), [0.2, 1.0])
    np.testing.assert_allclose(stats.final_scores(R, 100.0, -100.0, window=1), [0.65, 1.0])


def test_importing_the_study_and_the_figures_leaves_scipy_stats_unimported():
    """``scipy.stats`` takes about 1.5 s to import: a study's start and every figure worker
    (which needs only the t quantile of its bands) would pay it; it is imported at its first
    use (a bootstrap, a normal quantile)."""
    import subprocess
    import sys

    code = ("import sys, jaxim.study, jaxim.plots, jaxim.plots.report, jaxim.stats as s; "
            "assert 'scipy.stats' not in sys.modules, 'imported'; "
            "s.mean_ci([[1.0, 2.0], [3.0, 5.0]]); "
            "assert 'scipy.stats' not in sys.modules, 'mean_ci'; "
            "s.wilson(3, 10); assert 'scipy.stats' in sys.modules, 'wilson'")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         timeout=120)
    assert out.returncode == 0, out.stderr[-2000:]
