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
