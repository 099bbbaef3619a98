"""jaxim.reproduce.claims on synthetic arrays: each rule of the thesis's further claims at the
edges of its three outcomes (reproduced, contradicted, inconclusive)."""

import math

import numpy as np

from jaxim.reproduce import claims as c
from jaxim.reproduce.verdicts import CONTRADICTED, INCONCLUSIVE, REPRODUCED

N = 20
SPREAD = np.linspace(-1.0, 1.0, N)  # zero-mean; Student-t 95% half-width 0.286 at n = 20


def _perm(x, seed=1):
    return np.asarray(x)[np.random.default_rng(seed).permutation(len(x))]


def _runs(per_run, E=50):
    """[runs, E] whose every episode is the run's value (so each per-run mean is it)."""
    return np.repeat(np.asarray(per_run, float)[:, None], E, axis=1)


def _hits(share_per_run, E=50):
    """[runs, E] bool: run i hits in its first round(share_i x E) of the last 20% and before."""
    out = np.zeros((len(share_per_run), E), bool)
    k = E // 5
    for i, s in enumerate(share_per_run):
        out[i, E - k:E - k + int(round(s * k))] = True
    return out


def test_reaches_with_exploration():
    base = _hits(np.zeros(N))
    assert c.rule_reaches_with_exploration(_hits(np.full(N, 0.5)), base).verdict == REPRODUCED
    assert c.rule_reaches_with_exploration(_hits(np.zeros(N)), base).verdict == CONTRADICTED
    edge = _hits(np.r_[np.full(4, 0.5), np.zeros(16)])  # mean 0.1: straddles 0.1
    j = c.rule_reaches_with_exploration(edge, base)
    assert j.verdict == INCONCLUSIVE and j.conditions[0].outcome == INCONCLUSIVE


def test_less_variance():
    rng = np.random.default_rng(0)
    noise = rng.standard_normal((N, 100))
    assert c.rule_less_variance(noise, 3 * noise).verdict == REPRODUCED
    assert c.rule_less_variance(3 * noise, noise).verdict == CONTRADICTED
    scale = 1 + 0.2 * SPREAD[:, None]
    assert c.rule_less_variance(noise * scale, noise * _perm(scale.ravel())[:, None]).verdict \
        == INCONCLUSIVE


def _conv(at, E=200):
    ep = np.arange(E)
    return np.where(ep[None] < np.asarray(at)[:, None], -100.0, 100.0)


def test_bit_later():
    sarsa = _conv(np.full(N, 60) + np.arange(N) % 3)
    later = {"sarsa": sarsa, "tde": _conv(np.full(N, 80) + np.arange(N) % 3)}
    assert c.rule_bit_later(later).verdict == REPRODUCED
    much = {"sarsa": sarsa, "tde": _conv(np.full(N, 150))}  # 90 later: more than a bit (50)
    assert c.rule_bit_later(much).verdict == CONTRADICTED
    earlier = {"sarsa": sarsa, "tde": _conv(np.full(N, 30))}
    assert c.rule_bit_later(earlier).verdict == CONTRADICTED
    same = {"sarsa": sarsa, "tde": _conv(_perm(np.full(N, 60) + np.arange(N) % 3))}
    assert c.rule_bit_later(same).verdict == INCONCLUSIVE


def test_no_better_then_worse():
    s = 10 + SPREAD
    assert c.rule_no_better_then_worse((s, s + 0.5 * _perm(SPREAD)), (s - 5, s), 5.0).verdict \
        == REPRODUCED
    assert c.rule_no_better_then_worse((s + 8, s), (s - 5, s), 5.0).verdict == CONTRADICTED
    assert c.rule_no_better_then_worse((s + 5 + 0.5 * _perm(SPREAD), s), (s - 5, s), 5.0).verdict \
        == INCONCLUSIVE
    # a constant difference of exactly the margin: decided by its value, not below it
    assert c.rule_no_better_then_worse((s + 5, s), (s - 5, s), 5.0).verdict == CONTRADICTED
    assert c.rule_no_better_then_worse((s, s), (s + 1, s), 5.0).verdict == CONTRADICTED


def test_as_bad_as():
    base = 100 + SPREAD
    ms = ("sarsa", "im", "cm", "cpm")
    steps = {m: _runs(400 + 10 * SPREAD) for m in ms}
    same = {m: base + 0.1 * _perm(SPREAD, i) for i, m in enumerate(ms)}
    assert c.rule_as_bad_as(same, steps).verdict == REPRODUCED
    assert c.rule_as_bad_as({**same, "cm": base + 20}, steps).verdict == CONTRADICTED
    assert c.rule_as_bad_as({**same, "cm": base + 5}, steps).verdict == INCONCLUSIVE
    fewer = {**steps, "im": _runs(200 + 10 * SPREAD)}  # half SARSA's steps: not as bad
    assert c.rule_as_bad_as(same, fewer).verdict == CONTRADICTED


AX = {"epsilon": [0.001, 0.01, 0.1], "alpha": [0.5], "gamma": [0.5, 1.0]}
EPS = np.asarray(AX["epsilon"])[:, None, None] + np.zeros((3, 1, 2))


def _converged(share):
    """[3, 1, 2, N] bool: each cell's first round(share x N) seeds converged."""
    share = np.broadcast_to(share, (3, 1, 2))
    out = np.zeros((3, 1, 2, N), bool)
    for idx in np.ndindex(share.shape):
        out[idx][:int(round(share[idx] * N))] = True
    return out


def test_converges_only_in():
    inside = EPS <= 0.01
    kw = dict(axes=AX, inside=inside, words="w", region="ε <= 0.01")
    good = _converged(np.where(inside, 1.0, 0.0))
    assert c.rule_converges_only_in(good, **kw).verdict == REPRODUCED
    everywhere = _converged(np.ones((3, 1, 2)))
    j = c.rule_converges_only_in(everywhere, **kw)
    assert j.verdict == CONTRADICTED and "epsilon=0.1" in j.conditions[1].name
    edge = _converged(np.where(inside, 1.0, 0.0) + np.where(EPS == 0.1, 0.6, 0) * [[[1, 0]]])
    j = c.rule_converges_only_in(edge, **kw)  # 12 of 20 seeds: Wilson [0.39, 0.78]
    assert j.verdict == REPRODUCED
    edge = _converged(np.where(inside, 1.0, 0.0) + np.where(EPS == 0.1, 0.8, 0) * [[[1, 0]]])
    j = c.rule_converges_only_in(edge, **kw)  # 16 of 20: Wilson [0.58, 0.92] straddles 0.8
    assert j.verdict == INCONCLUSIVE
    # one outside cell converges (20 of 20), another is undecided (16 of 20): contradicted
    both = _converged(np.where(inside, 1.0, 0.0) + np.where(EPS == 0.1, 1.0, 0) * [[[1, 0]]]
                      + np.where(EPS == 0.1, 0.8, 0) * [[[0, 1]]])
    j = c.rule_converges_only_in(both, **kw)
    assert j.verdict == CONTRADICTED and "gamma=0.5" in j.conditions[1].name
    assert "of which 1 converge and 1 are undecided" in " ".join(j.lines)
    assert c.rule_converges_only_in(_converged(np.zeros((3, 1, 2))), **kw).verdict \
        == CONTRADICTED  # nothing converges, inside neither


def test_far_from_optimal():
    opt = {m: np.full((N, 50), 5.0) for m in ("im", "cpm")}
    far = {m: _runs(40 + SPREAD) for m in opt}
    assert c.rule_far_from_optimal(far, opt).verdict == REPRODUCED
    near = {**far, "cpm": _runs(6 + SPREAD)}
    assert c.rule_far_from_optimal(near, opt).verdict == CONTRADICTED
    edge = {**far, "cpm": _runs(15 + 2 * SPREAD)}  # ratio about 3: straddles
    assert c.rule_far_from_optimal(edge, opt).verdict == INCONCLUSIVE


def test_misachievement_range():
    E, N = 50, 50  # at n = 20 all-zero runs give Wilson [0, 0.16]: "seldom" (< 0.1) undecided
    opt = np.full((N, E), 19.0)
    term = np.zeros((N, E), int)
    three_away = np.full((N, E), 22.0)
    assert c.rule_misachievement_range(three_away, term, opt).verdict == REPRODUCED
    optimal = np.full((N, E), 19.0)
    assert c.rule_misachievement_range(optimal, term, opt).verdict == CONTRADICTED
    far = np.full((N, E), 40.0)
    assert c.rule_misachievement_range(far, term, opt).verdict == CONTRADICTED
    # half the runs at l_g = 3, half at 10: the share in [1, 5] is 0.5 on average
    half = np.where(np.arange(N)[:, None] % 2 == 0, 22.0, 29.0) + np.zeros((N, E))
    j = c.rule_misachievement_range(half, term, opt)
    assert j.conditions[0].outcome == INCONCLUSIVE and j.verdict == INCONCLUSIVE
    # time-outs are not misachievements: a run that times out in every final episode but one
    timeouts = term.copy()
    timeouts[:, -10:-1] = -1
    j = c.rule_misachievement_range(three_away, timeouts, opt)
    assert j.verdict == REPRODUCED and math.isclose(j.conditions[0].interval.value, 1.0)
