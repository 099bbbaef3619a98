"""jaxim.stats' intervals cover the true value at about their level on simulated data (slow:
a few hundred simulated studies each)."""

import math

import numpy as np
import pytest

from jaxim import stats

pytestmark = pytest.mark.slow

SIMS = 400


def _coverage(draw, interval, truth, seed=0):
    rng = np.random.default_rng(seed)
    hits = 0
    for i in range(SIMS):
        iv = interval(draw(rng), i)
        hits += iv.low <= truth <= iv.high
    return hits / SIMS


def test_wilson_covers_at_its_level_exactly_computed():
    """Exact binomial coverage (no simulation): Wilson's interval averages about 95% over p,
    and never falls far below."""
    from scipy import stats as sp

    n = 20
    ivs = [stats.wilson(k, n) for k in range(n + 1)]
    cover = []
    for p in np.linspace(0.02, 0.98, 97):
        pmf = sp.binom.pmf(np.arange(n + 1), n, p)
        cover.append(sum(q for q, iv in zip(pmf, ivs) if iv.low <= p <= iv.high))
    assert 0.93 < np.mean(cover) < 0.97 and min(cover) > 0.83


def test_bca_bootstrap_of_a_skewed_mean_covers():
    cover = _coverage(lambda rng: rng.exponential(2.0, 30),
                      lambda x, i: stats.bootstrap_interval(x, reps=1000, seed=i), 2.0)
    assert 0.89 < cover < 0.98, cover


def test_a_bounded_mean_interval_covers_and_stays_inside():
    """Returns capped at 10 (the world's largest): clipping at the cap keeps the coverage of
    the Student-t interval and removes the impossible part above 10."""
    from scipy import stats as sp

    mu, sd = 10.0, 1.0  # E[min(X, 10)] = mu - E[(X - 10)+] for X ~ N(mu, sd), a = (10 - mu) / sd
    a = (10 - mu) / sd
    truth = mu - sd * (sp.norm.pdf(a) - a * (1 - sp.norm.cdf(a)))
    over = []

    def interval(x, i):
        iv, free = stats.mean_interval(x, bounds=(0.0, 10.0)), stats.mean_interval(x)
        assert (iv.low, iv.high) == (free.low, min(free.high, 10.0))
        over.append(free.high > 10.0)
        return iv

    cover = _coverage(lambda rng: np.minimum(rng.normal(mu, sd, 10), 10.0), interval, truth)
    assert 0.89 < cover < 0.98, cover
    assert sum(over) > SIMS // 10  # the unclipped bound often claims an impossible return


@pytest.mark.parametrize("sizes", [(10, 10, 10, 10), (10, 10, 10, 4)])
def test_the_aggregate_iqm_covers_the_equal_weight_iqm(sizes):
    """Four worlds of different score distributions; the truth is the IQM of their equal-weight
    mixture (from 400 000 scores per world), with equal and with unequal runs per world."""
    def draw(rng, n=sizes):
        return {w: rng.beta(2 + w, 3, k) for w, k in enumerate(n)}

    big = draw(np.random.default_rng(99), (400_000,) * 4)
    truth = float(stats.weighted_iqm(np.concatenate(list(big.values())),
                                     np.full(1_600_000, 1 / 1_600_000)))
    cover = _coverage(draw, lambda s, i: stats.aggregate_iqm(s, reps=1000, seed=i), truth)
    assert 0.88 < cover < 0.99, cover


def test_the_probability_of_improvement_interval_covers():
    """Three worlds, X shifted by 0, 0.3 and 0.6 standard deviations: the true P(X > Y) is the
    mean over worlds of Phi(shift / sqrt(2))."""
    shifts = (0.0, 0.3, 0.6)
    truth = float(np.mean([0.5 * (1 + math.erf(s / 2.0)) for s in shifts]))

    def draw(rng):
        return ({w: rng.normal(s, 1, 10) for w, s in enumerate(shifts)},
                {w: rng.normal(0, 1, 10) for w in range(3)})

    cover = _coverage(draw, lambda xy, i: stats.improvement_table(
        {"x": xy[0], "y": xy[1]}, reps=1000, seed=i)[0]["poi"], truth)
    assert 0.9 < cover < 0.99, cover
