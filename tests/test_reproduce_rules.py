"""jaxim.reproduce.rules on synthetic arrays: each rule at the edges of its three outcomes
(reproduced: every interval inside its claim's region; contradicted: one outside; inconclusive:
one straddling an edge), and the comparison rules pair runs by seed (shuffling one method's runs
changes the verdict)."""

import math

import numpy as np
import pytest

from jaxim.reproduce import rules as r
from jaxim.reproduce import verdicts as v
from jaxim.reproduce.verdicts import CONTRADICTED, INCONCLUSIVE, REPRODUCED
from jaxim.stats import Interval

RNG = np.random.default_rng(0)
N = 20
#: A fixed zero-mean spread: per-run noise whose Student-t 95% half-width at n = 20 is
#: t(0.975, 19) * sd / sqrt(20) = 0.286 (sd 0.611).
SPREAD = np.linspace(-1.0, 1.0, N)
HALF = 2.093024 * float(np.std(SPREAD, ddof=1)) / math.sqrt(N)


def _shuffled(x):
    return np.asarray(x)[np.random.default_rng(1).permutation(len(x))]


# ----------------------------------------------------------------------------- the core
def test_decide_at_the_edges_of_its_region():
    iv = Interval
    assert v.decide(iv(1.0, 0.01, 2.0, 20), 0.0) == REPRODUCED
    assert v.decide(iv(1.0, 0.0, 2.0, 20), 0.0) == INCONCLUSIVE  # touches the edge
    assert v.decide(iv(-1.0, -2.0, 0.0, 20), 0.0) == CONTRADICTED  # no point inside (0, inf)
    assert v.decide(iv(-1.0, -2.0, 0.01, 20), 0.0) == INCONCLUSIVE
    assert v.decide(iv(0.5, 0.2, 0.8, 20), 0.0, 1.0) == REPRODUCED
    assert v.decide(iv(0.9, 0.8, 1.1, 20), 0.0, 1.0) == INCONCLUSIVE
    assert v.decide(iv(1.5, 1.0, 2.0, 20), 0.0, 1.0) == CONTRADICTED
    assert v.decide(iv(0.0, 0.0, 0.0, 20), 0.0) == CONTRADICTED  # constant: by its value
    assert v.decide(iv(3.0, 3.0, 3.0, 20), 0.0) == REPRODUCED
    assert v.decide(iv(3.0, math.nan, math.nan, 1), 0.0) == INCONCLUSIVE  # one run
    assert v.decide(iv(math.inf, 80.0, math.inf, 20), -math.inf, 60.0) == CONTRADICTED
    with pytest.raises(ValueError, match="low < high"):
        v.decide(iv(0, 0, 1, 2), 1.0, 1.0)


def test_conjoin_and_judged():
    assert v.conjoin([REPRODUCED, REPRODUCED]) == REPRODUCED
    assert v.conjoin([REPRODUCED, INCONCLUSIVE]) == INCONCLUSIVE
    assert v.conjoin([INCONCLUSIVE, CONTRADICTED, REPRODUCED]) == CONTRADICTED
    assert v.conjoin([]) == INCONCLUSIVE
    a = v.mean_condition("a", 1 + SPREAD, 0.0, words="w", tolerance="t")
    b = v.mean_condition("b", 0.1 + SPREAD, 0.0)
    j = v.judged([a, b])
    assert j.verdict == INCONCLUSIVE and j.primary.startswith("b 0.10 [")
    assert "a 1.00 [" in j.reason and "inconclusive" in j.reason
    assert 'thesis: "w"' in j.lines[0] and "tolerance: t" in j.lines[0]
    # the smallest detectable difference: (t(0.975, 19) + z(0.8)) sd / sqrt(n)
    sd = float(np.std(SPREAD, ddof=1))
    assert a.detects == pytest.approx((2.093024 + 0.841621) * sd / math.sqrt(N), rel=1e-5)
    assert f"detects differences of {a.detects:.2f} at n = 20" in a.text()


def test_with_larger_n_keeps_the_verdict_and_adds_the_larger_ns():
    small = v.judged([v.mean_condition("x", 0.1 + SPREAD, 0.0)])
    big = v.judged([v.mean_condition("x", 0.5 + np.tile(SPREAD, 4), 0.0)])
    j = v.with_larger_n(small, big, "n = 80")
    assert j.verdict == INCONCLUSIVE and j.larger is big and big.verdict == REPRODUCED
    assert j.reason.endswith("; at n = 80: reproduced")
    assert any(line.startswith("at n = 80: x: 0.50 [") for line in j.lines)


def test_settle_trailing_mean_and_exploited_relocations():
    assert v.settle_episode([False, True, False, True, True]) == 3
    assert v.settle_episode([True, True]) == 0
    assert v.settle_episode([True, False]) is None
    np.testing.assert_allclose(v.trailing_mean([1, 2, 3, 4], 2), [1, 1.5, 2.5, 3.5])
    rel = np.array([[0, 1, 0, 1], [1, 1, 1, 1]])
    np.testing.assert_array_equal(v.exploited_relocations(rel), [1, 3])  # last episode dropped
    np.testing.assert_allclose(v.final_mean(np.arange(10.0)[None]), [(8 + 9) / 2])


def test_run_settle_per_run():
    E = 60
    ep = np.arange(E)
    rows = np.stack([np.where(ep < c, -100.0, 10.0) for c in (10, 30)])
    settled = v.run_settle(rows)
    assert settled[0] < settled[1] and settled[1] - settled[0] == 20
    never = np.where(ep < E - 1, 10.0, -1000.0)[None]  # the last episode drags the average down
    assert v.run_settle(never)[0] == E


# ----------------------------------------------------------------------------- F1
def _steps(conv_at, final, runs=30, E=100, start=2000.0, jitter=2):
    ep = np.arange(E)
    curve = np.where(ep < conv_at, start * np.exp(-ep / max(conv_at / 4, 1)) + final, final)
    return np.maximum(curve[None] + RNG.integers(0, jitter, (runs, E)), 1)


def test_rule_gridworld_three_outcomes():
    assert r.rule_gridworld(_steps(25, 22), 19).verdict == REPRODUCED
    assert r.rule_gridworld(_steps(90, 22, E=200), 19).verdict == CONTRADICTED  # too late
    assert r.rule_gridworld(np.full((30, 100), 19.0), 19).verdict == CONTRADICTED  # optimal
    assert r.rule_gridworld(_steps(25, 30), 19).verdict == CONTRADICTED  # 11 above
    # a final path whose interval straddles the edge optimum + 6.5: half the runs 25, half 26
    edge = _steps(25, 22)
    edge[:, -20:] = np.where(np.arange(30) % 2 == 0, 25, 26)[:, None]
    j = r.rule_gridworld(edge, 19)
    assert j.verdict == INCONCLUSIVE, j.reason
    assert j.conditions[1].outcome == INCONCLUSIVE


# ----------------------------------------------------------------------------- F2a, F3a, F5a
def test_rule_converges_to_three_outcomes():
    hi, lo = np.full(20, 0.95), np.full(20, 0.1)
    edge = 0.8 + SPREAD * 0.1  # mean 0.8: straddles the threshold
    assert r.rule_converges_to({"sarsa": hi, "cm": hi}, "T1").verdict == REPRODUCED
    assert r.rule_converges_to({"sarsa": hi, "cm": edge}, "T1").verdict == INCONCLUSIVE
    assert r.rule_converges_to({"sarsa": hi, "cm": lo}, "T1").verdict == CONTRADICTED
    just = 0.8 + HALF * 0.1 + 0.01 + SPREAD * 0.1  # its interval just above 0.8
    assert r.rule_converges_to({"sarsa": just}, "T1").verdict == REPRODUCED
    below = 0.8 - HALF * 0.1 - 0.01 + SPREAD * 0.1
    assert r.rule_converges_to({"sarsa": below}, "T1").verdict == CONTRADICTED
    j = r.rule_converges_to({"sarsa": np.linspace(0.7, 0.9, 5)}, "T1")
    assert "(n = 5)" in j.lines[0] and "0.80 [" in j.lines[0]


# ----------------------------------------------------------------------------- F2b
def _hits(on_at, E=200, runs=40, p_on=0.95, off_at=None, p_off=0.05):
    ep = np.arange(E)
    p = np.where(ep >= on_at, p_on, 0.02)
    if off_at is not None:
        p = np.where(ep >= off_at, p_off, p)
    return RNG.random((runs, E)) < p[None]


def test_rule_converges_by_three_outcomes():
    assert r.rule_converges_by(_hits(100), by=120).verdict == REPRODUCED
    late = r.rule_converges_by(_hits(200, E=320), by=120)
    assert late.verdict == CONTRADICTED and late.conditions[1].outcome == CONTRADICTED
    assert r.rule_converges_by(_hits(60, p_on=0.65), by=120).verdict == CONTRADICTED
    edge = r.rule_converges_by(_hits(100, p_on=0.8), by=120)  # final fraction about 0.8
    assert edge.conditions[0].outcome == INCONCLUSIVE and edge.verdict == INCONCLUSIVE


# ----------------------------------------------------------------------------- F2c
def _phase(on, off, E=200, runs=40, on_runs=None, keep_runs=0):
    """Deterministic hits: ``on_runs`` runs hit in [on, off); ``keep_runs`` of them go on."""
    h = np.zeros((runs, E), bool)
    h[:on_runs or runs, on:off] = True
    h[:keep_runs, off:] = True
    return h


def test_rule_rise_and_fall_three_outcomes():
    assert r.rule_rise_and_fall(_phase(60, 130)).verdict == REPRODUCED  # peak at 69
    j = r.rule_rise_and_fall(_phase(165, 190))  # peak at 174: outside 60-170
    assert j.verdict == CONTRADICTED and j.conditions[1].outcome == CONTRADICTED
    assert r.rule_rise_and_fall(np.zeros((40, 200), bool)).verdict == CONTRADICTED
    # half the runs have the phase: the peak's interval straddles 0.5
    j = r.rule_rise_and_fall(_phase(60, 130, on_runs=20))
    assert j.conditions[0].outcome == INCONCLUSIVE and j.verdict == INCONCLUSIVE


# ----------------------------------------------------------------------------- F3b
def _per_run(means, E=5, noise=1.0):
    return np.asarray(means, float)[:, None] + noise * RNG.random((len(means), E))


def test_rule_fewer_steps_three_outcomes():
    base = {"sarsa": _per_run(100 + 10 * SPREAD), "cm": _per_run(120 + 10 * SPREAD)}
    assert r.rule_fewer_steps({**base, "tde": _per_run(40 + 10 * SPREAD)}).verdict == REPRODUCED
    assert r.rule_fewer_steps({**base, "tde": _per_run(70 + 10 * SPREAD)}).verdict == CONTRADICTED
    # TDE at half of SARSA's steps exactly, give or take its noise: straddles
    edge = {"sarsa": _per_run(np.full(N, 100.0), noise=0),
            "tde": _per_run(50 + 10 * _shuffled(SPREAD), noise=0)}
    assert r.rule_fewer_steps(edge).verdict == INCONCLUSIVE


def test_rule_fewer_steps_pairs_by_seed():
    seed_effect = np.linspace(50, 3000, 20)
    sarsa = _per_run(seed_effect, noise=0)
    tde = _per_run(0.45 * seed_effect, noise=0) + RNG.random((20, 5))
    assert r.rule_fewer_steps({"sarsa": sarsa, "tde": tde}).verdict == REPRODUCED
    assert r.rule_fewer_steps({"sarsa": sarsa, "tde": _shuffled(tde)}).verdict == INCONCLUSIVE


# ----------------------------------------------------------------------------- F3c
AXES = {"epsilon": [0.001, 0.01, 0.1, 0.5], "alpha": [0.0, 0.5], "gamma": [0.0, 0.5, 1.0],
        "seed": [0, 1, 2, 3, 4]}
SHAPE = (4, 2, 3, 5, 6)
E_, A_, G_ = (np.asarray(AXES[n])[tuple(slice(None) if i == k else None for i in range(5))]
              for k, n in enumerate(("epsilon", "alpha", "gamma")))


def _study(values):
    return np.broadcast_to(values, SHAPE) + RNG.random(SHAPE)


def test_rule_study_preference_three_outcomes():
    assert r.rule_study_preference(_study(-100 + 50 * (E_ > 0.05) + 40 * G_), AXES).verdict \
        == REPRODUCED
    assert r.rule_study_preference(_study(-100 - 50 * E_ + 40 * G_), AXES).verdict \
        == CONTRADICTED
    tiny = -100 + 0.01 * (E_ > 0.05) + 40 * G_  # epsilon's advantage far below the noise
    noisy = np.broadcast_to(tiny, SHAPE) + 5 * RNG.standard_normal(SHAPE)
    assert r.rule_study_preference(noisy, AXES).verdict == INCONCLUSIVE


def test_rule_study_preference_judges_a_value_by_its_best_cell_not_an_average_with_alpha_0():
    learning = -100 + 50 * (E_ > 0.05) + 40 * G_
    frozen = np.where(E_ > 0.05, -1000.0, -100.0) + 0 * G_
    values = np.where(A_ == 0, frozen, learning)
    assert np.argmax(values.mean(axis=(1, 2)).squeeze()) < 2  # an average names a low epsilon
    j = r.rule_study_preference(_study(values), AXES)
    assert j.verdict == REPRODUCED and "alpha=0.5" in j.lines[-2]


# ----------------------------------------------------------------------------- F4
def _reloc_case(runs=20, others=19, tde=3, steps=600.0, low=None, tde_ret=-15.0,
                other_ret=8.0, early_tde=None):
    methods = ("sarsa", "tde", "im", "cm", "cpm")
    rel = {m: np.full(runs, float(tde if m == "tde" else others)) + RNG.integers(0, 2, runs)
           for m in methods}
    if low:
        rel[low] = np.full(runs, 10.0) + RNG.integers(0, 2, runs)
    allm = {m: rel[m] + 1 for m in methods}
    st = {m: np.full((runs, 200), steps) + RNG.integers(0, 5, (runs, 200)) for m in methods}
    ret = {m: np.full((runs, 200), tde_ret if m == "tde" else other_ret)
           + RNG.normal(0, 1, (runs, 200)) for m in methods}
    if early_tde is not None:  # TDE's return low early, as high as the others at the end
        ret["tde"][:, :160] = early_tde
    return rel, allm, st, ret


def test_rule_relocations_three_outcomes():
    assert r.rule_relocations(*_reloc_case(), optimum=19).verdict == REPRODUCED
    assert r.rule_relocations(*_reloc_case(steps=60.0), optimum=19).verdict == CONTRADICTED
    assert r.rule_relocations(*_reloc_case(tde=21), optimum=19).verdict == CONTRADICTED
    # TDE as good as the others: a difference straddling 0 is no evidence either way
    assert r.rule_relocations(*_reloc_case(tde=19), optimum=19).verdict == INCONCLUSIVE
    # relocations about optimum - 1 = 18: 18 or 19, mean 18.5, interval straddles 18
    j = r.rule_relocations(*_reloc_case(others=17.5), optimum=19)
    assert j.verdict == INCONCLUSIVE and INCONCLUSIVE in j.reason


def test_rule_relocations_judges_tdes_return_at_the_end_of_the_run():
    # TDE far worse early, as good at the end: over all episodes it would look worse
    j = r.rule_relocations(*_reloc_case(tde_ret=8.0, early_tde=-200.0), optimum=19)
    ret = [c for c in j.conditions if c.name == "TDE - SARSA final return"][0]
    assert ret.outcome == INCONCLUSIVE and j.verdict == INCONCLUSIVE
    # the others learn late (far below TDE over all episodes), but end above it
    rel, allm, st, ret_ = _reloc_case(tde_ret=0.0)
    for m in ("sarsa", "im", "cm", "cpm"):
        ret_[m][:, :160] = -200.0
    j = r.rule_relocations(rel, allm, st, ret_, optimum=19)
    assert j.verdict == REPRODUCED


# ----------------------------------------------------------------------------- F5b
LOW = ("sarsa", "tde", "cm")


def _returns(means, seed_effect=None):
    out = {m: mu + _shuffled(SPREAD) if m == "im" else mu + SPREAD for m, mu in means.items()}
    if seed_effect is not None:
        out = {m: x + seed_effect for m, x in out.items()}
    return out


def test_rule_higher_around_three_outcomes():
    low = {m: 10.0 for m in LOW}
    assert r.rule_higher_around(_returns({**low, "im": 50, "cpm": 45}), ("im", "cpm"),
                                LOW).verdict == REPRODUCED
    assert r.rule_higher_around(_returns({**low, "im": 95, "cpm": 90}), ("im", "cpm"),
                                LOW).verdict == CONTRADICTED  # higher, but not around 50
    j = r.rule_higher_around(_returns({**low, "im": 65, "cpm": 50}), ("im", "cpm"), LOW)
    assert j.verdict == INCONCLUSIVE  # IM's interval straddles 50 + 15
    assert r.rule_higher_around(_returns({**low, "im": 10, "cpm": 50}), ("im", "cpm"),
                                LOW).verdict == CONTRADICTED


def test_rule_higher_around_pairs_by_seed():
    seed = np.linspace(-30, 30, N)
    x = _returns({"sarsa": 40, "tde": 40, "cm": 40, "im": 45, "cpm": 45}, seed_effect=seed)
    x["im"] = 45 + seed + SPREAD
    assert r.rule_higher_around(x, ("im", "cpm"), LOW).verdict == REPRODUCED
    x["im"] = _shuffled(x["im"])
    assert r.rule_higher_around(x, ("im", "cpm"), LOW).verdict == INCONCLUSIVE


# ----------------------------------------------------------------------------- F5c
def _banana(E=300, runs=20, mid=(100, 250), mid_runs=20, end_runs=0, sarsa_mid=0):
    cpm, sarsa = np.zeros((runs, E), bool), np.zeros((runs, E), bool)
    cpm[:mid_runs, mid[0]:mid[1]:2] = True  # every other episode in the phase
    cpm[:end_runs, -60::2] = True
    sarsa[:sarsa_mid, mid[0]:mid[1]:2] = True
    return cpm, sarsa


def test_rule_banana_phase_three_outcomes():
    cpm, sarsa = _banana()
    assert r.rule_banana_phase(cpm, sarsa).verdict == REPRODUCED
    cpm, sarsa = _banana(end_runs=20)  # still delivering at the end: not dismissed
    j = r.rule_banana_phase(cpm, sarsa)
    assert j.verdict == CONTRADICTED and j.conditions[1].outcome == CONTRADICTED
    cpm, sarsa = _banana(sarsa_mid=20)  # SARSA has the same phase
    assert r.rule_banana_phase(cpm, sarsa).verdict == CONTRADICTED
    cpm, sarsa = _banana(mid_runs=1)  # one run of 20: the interval straddles 0
    j = r.rule_banana_phase(cpm, sarsa)
    assert j.verdict == INCONCLUSIVE and j.conditions[0].outcome == INCONCLUSIVE
    cpm, sarsa = _banana(mid=(10, 90))  # a phase, but early, outside the thesis's 100-250
    assert r.rule_banana_phase(cpm, sarsa).verdict == CONTRADICTED


def test_rule_banana_phase_scales_the_phase_to_the_episodes():
    cpm, sarsa = _banana(E=150, mid=(50, 125))  # half the episodes: the phase at 50-125
    j = r.rule_banana_phase(cpm, sarsa)
    assert j.verdict == REPRODUCED and "episodes 50-124" in j.conditions[0].name


# ----------------------------------------------------------------------------- F6
def test_rule_push_unstable_three_outcomes():
    base = np.zeros((20, 300), bool)
    phase = base.copy()
    phase[:10, 130:230] = True  # half the runs deliver bananas for a while, then stop
    assert r.rule_push_unstable(base, phase).verdict == REPRODUCED
    steady = base.copy()
    steady[:, 130:] = True  # pushed, but all 20 banana phases last: Wilson [0, 0.16]
    assert r.rule_push_unstable(base, steady).verdict == CONTRADICTED
    steady[10:] = False  # 0 of 10 lose it: Wilson [0, 0.28] straddles 0.25
    assert r.rule_push_unstable(base, steady).verdict == INCONCLUSIVE
    assert r.rule_push_unstable(phase, phase).verdict == CONTRADICTED  # no push
    some_lost = steady.copy()
    some_lost[:3, 230:] = False  # 3 of 10 lose it: Wilson [0.11, 0.60] straddles 0.25
    assert r.rule_push_unstable(base, some_lost).verdict == INCONCLUSIVE
    j = r.rule_push_unstable(base, base)  # no run has a banana phase: nothing to count
    assert j.conditions[1].outcome == INCONCLUSIVE and "of the 0 banana-phase" in j.lines[1]
    more = base.copy()
    more[0, :5] = True  # one run gains 5 banana episodes: the interval straddles 0
    j = r.rule_push_unstable(base, more)
    assert j.conditions[0].outcome == INCONCLUSIVE and "(n = 20)" in j.conditions[0].text()


def test_rule_push_unstable_pairs_by_seed():
    base = np.zeros((20, 300), bool)
    more = base.copy()
    for i in range(20):  # seeds differ widely; c = -200 adds 5 banana episodes to each
        base[i, :i * 10] = True
        more[i, :i * 10 + 5] = True
    assert r.rule_push_unstable(base, more).conditions[0].outcome == REPRODUCED
    assert r.rule_push_unstable(_shuffled(base), more).conditions[0].outcome == INCONCLUSIVE


# ----------------------------------------------------------------------------- F7
def _conv_returns(conv_at, E=200):
    ep = np.arange(E)
    conv_at = np.asarray(conv_at)[:, None]
    return np.where(ep[None] < conv_at, -200.0 + ep[None], 9.0) + RNG.random((len(conv_at), E))


def test_rule_faster_three_outcomes():
    fast, slow = _conv_returns(np.full(30, 20)), _conv_returns(np.full(30, 80))
    assert r.rule_faster({"a": (fast, slow), "b": (fast, slow)}).verdict == REPRODUCED
    assert r.rule_faster({"a": (fast, slow), "b": (slow, fast)}).verdict == CONTRADICTED
    assert r.rule_faster({"a": (fast, fast)}).verdict == CONTRADICTED  # equal is not faster
    conv = np.arange(30) + 40
    assert r.rule_faster({"a": (_conv_returns(conv), _conv_returns(_shuffled(conv)))}
                         ).verdict == INCONCLUSIVE


def test_rule_faster_pairs_by_seed():
    conv = np.linspace(20, 150, 30).astype(int)
    cm, sarsa = _conv_returns(conv - 6), _conv_returns(conv)
    assert r.rule_faster({"a": (cm, sarsa)}).verdict == REPRODUCED
    assert r.rule_faster({"a": (_shuffled(cm), sarsa)}).verdict == INCONCLUSIVE


def test_f5b_intervals_stay_under_the_largest_reward():
    # 19 runs at the largest return and one below: Student-t alone reaches past 100
    near_top = np.r_[np.full(19, 100.0), 95.0]
    fr = {"im": near_top, "cpm": near_top[::-1], "sarsa": np.linspace(5.0, 15.0, 20)}
    for top, inside in ((100.0, True), (math.inf, False)):
        j = r.rule_higher_around(fr, high=("im", "cpm"), low=("sarsa",), top=top)
        highs = [c.interval.high for c in j.conditions if c.name.endswith(" final return")
                 and " - " not in c.name]
        assert len(highs) == 2 and all(h <= 100.0 for h in highs) == inside
