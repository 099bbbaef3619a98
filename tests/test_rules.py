"""jaxim.reproduce.rules on synthetic arrays: every condition of every rule has a case where it
alone flips the verdict, and the comparison rules pair runs by seed (shuffling one method's runs
changes the verdict)."""

import math

import numpy as np

from jaxim.reproduce import rules as r
from jaxim.reproduce import verdicts as v
from jaxim.reproduce.verdicts import NOT, PARTLY, REPRODUCED

RNG = np.random.default_rng(0)
Z975 = 1.959963984540054  # the standard normal's 97.5% quantile


def _shuffled(x):
    return np.asarray(x)[np.random.default_rng(1).permutation(len(x))]


# ----------------------------------------------------------------------------- helpers
def test_settle_trailing_mean_and_exploited_relocations():
    assert v.settle_episode([False, True, False, True, True]) == 3
    assert v.settle_episode([True, True]) == 0
    assert v.settle_episode([True, False]) is None
    np.testing.assert_allclose(v.trailing_mean([1, 2, 3, 4], 2), [1, 1.5, 2.5, 3.5])
    rel = np.array([[0, 1, 0, 1], [1, 1, 1, 1]])
    np.testing.assert_array_equal(v.exploited_relocations(rel), [1, 3])  # last episode dropped
    np.testing.assert_allclose(v.final_mean(np.arange(10.0)[None]), [(8 + 9) / 2])


def test_combine_and_grade():
    assert v.combine([REPRODUCED, REPRODUCED]) == REPRODUCED
    assert v.combine([NOT, NOT]) == NOT
    assert v.combine([REPRODUCED, NOT]) == PARTLY
    assert (v.grade(True, False), v.grade(False, True), v.grade(False, False)) == (
        REPRODUCED, PARTLY, NOT)


def test_run_settle_per_run():
    E = 60
    ep = np.arange(E)
    rows = np.stack([np.where(ep < c, -100.0, 10.0) for c in (10, 30)])
    settled = v.run_settle(rows)
    assert settled[0] < settled[1] and settled[1] - settled[0] == 20
    never = np.where(ep < E - 1, 10.0, -1000.0)[None]  # the last episode drags the average down
    assert v.run_settle(never)[0] == E


# ----------------------------------------------------------------------------- F1
def _steps(conv_at, final, runs=30, E=100, start=2000.0):
    ep = np.arange(E)
    curve = np.where(ep < conv_at, start * np.exp(-ep / max(conv_at / 4, 1)) + final, final)
    return np.maximum(curve[None] + RNG.integers(0, 2, (runs, E)), 1)


def test_rule_gridworld_each_condition():
    assert r.rule_gridworld(_steps(25, 22), 19).verdict == REPRODUCED
    late = r.rule_gridworld(_steps(90, 22, E=200), 19)
    assert late.verdict == PARTLY and "not <=" in late.reason
    assert r.rule_gridworld(np.full((30, 100), 19.0), 19).verdict == PARTLY  # optimal: too short
    assert r.rule_gridworld(_steps(25, 30), 19).verdict == PARTLY  # 11 above the optimum
    assert r.rule_gridworld(_steps(95, 40, E=200), 19).verdict == NOT


# ----------------------------------------------------------------------------- F2a, F3a, F5a
def test_rule_converges_to_thresholds_and_combination():
    hi, mid, lo = np.full(20, 0.95), np.full(20, 0.6), np.full(20, 0.1)
    assert r.rule_converges_to({"sarsa": hi, "cm": hi}, "T1").verdict == REPRODUCED
    assert r.rule_converges_to({"sarsa": hi, "cm": mid}, "T1").verdict == PARTLY
    assert r.rule_converges_to({"sarsa": hi, "cm": lo}, "T1").verdict == PARTLY
    assert r.rule_converges_to({"sarsa": mid, "cm": mid}, "T1").verdict == PARTLY
    assert r.rule_converges_to({"sarsa": lo, "cm": lo}, "T1").verdict == NOT
    j = r.rule_converges_to({"sarsa": np.linspace(0.7, 0.9, 5)}, "T1")
    assert "(n = 5)" in j.lines[0] and "0.80 [" in j.lines[0]


# ----------------------------------------------------------------------------- F2b
def _hits(on_at, E=200, runs=40, p_on=0.95, off_at=None, p_off=0.05):
    ep = np.arange(E)
    p = np.where(ep >= on_at, p_on, 0.02)
    if off_at is not None:
        p = np.where(ep >= off_at, p_off, p)
    return RNG.random((runs, E)) < p[None]


def test_rule_converges_by_each_condition():
    assert r.rule_converges_by(_hits(100), by=120).verdict == REPRODUCED
    assert r.rule_converges_by(_hits(200, E=320), by=120).verdict == PARTLY  # too late only
    assert r.rule_converges_by(_hits(60, p_on=0.65), by=120).verdict == PARTLY  # final low only
    assert r.rule_converges_by(_hits(100, p_on=0.3), by=120).verdict == NOT


# ----------------------------------------------------------------------------- F2c
def _phase(on, off, E=200, runs=40, on_runs=None, keep_runs=0):
    """Deterministic hits: ``on_runs`` runs hit in [on, off); ``keep_runs`` of them go on."""
    h = np.zeros((runs, E), bool)
    h[:on_runs or runs, on:off] = True
    h[:keep_runs, off:] = True
    return h


def test_rule_rise_and_fall_each_condition():
    assert r.rule_rise_and_fall(_phase(60, 130)).verdict == REPRODUCED  # peak at 69
    # the peak (episode 174) lies outside 60-170: the window condition alone flips it
    j = r.rule_rise_and_fall(_phase(165, 190))
    assert j.verdict == PARTLY and "outside" in j.reason
    assert r.rule_rise_and_fall(_phase(60, 130, keep_runs=34)).verdict == PARTLY  # drop 0.15
    assert r.rule_rise_and_fall(_phase(60, 130, on_runs=16)).verdict == PARTLY  # peak 0.4
    assert r.rule_rise_and_fall(np.zeros((40, 200), bool)).verdict == NOT


# ----------------------------------------------------------------------------- F3b
def _per_run(means, E=5, noise=1.0):
    return np.asarray(means, float)[:, None] + noise * RNG.random((len(means), E))


def test_rule_fewer_steps_each_condition():
    runs = 10
    base = {"sarsa": _per_run(np.full(runs, 100.0)), "cm": _per_run(np.full(runs, 120.0))}
    assert r.rule_fewer_steps({**base, "tde": _per_run(np.full(runs, 40.0))}).verdict == REPRODUCED
    assert r.rule_fewer_steps({**base, "tde": _per_run(np.full(runs, 70.0))}).verdict == PARTLY
    assert r.rule_fewer_steps({**base, "tde": _per_run(np.full(runs, 150.0))}).verdict == NOT
    # below half of SARSA's steps but not of CM's: the worst pair decides
    j = r.rule_fewer_steps({"sarsa": _per_run(np.full(runs, 200.0)), "cm": base["sarsa"],
                            "tde": _per_run(np.full(runs, 70.0))})
    assert j.verdict == PARTLY


def test_rule_fewer_steps_pairs_by_seed():
    seed_effect = np.linspace(50, 3000, 20)
    sarsa = _per_run(seed_effect, noise=0)
    tde = _per_run(0.45 * seed_effect, noise=0) + RNG.random((20, 5))
    assert r.rule_fewer_steps({"sarsa": sarsa, "tde": tde}).verdict == REPRODUCED
    assert r.rule_fewer_steps({"sarsa": sarsa, "tde": _shuffled(tde)}).verdict != REPRODUCED


# ----------------------------------------------------------------------------- F3c
AXES = {"epsilon": [0.001, 0.01, 0.1, 0.5], "alpha": [0.0, 0.5], "gamma": [0.0, 0.5, 1.0],
        "seed": [0, 1, 2, 3, 4]}
SHAPE = (4, 2, 3, 5, 6)
E_, A_, G_ = (np.asarray(AXES[n])[tuple(slice(None) if i == k else None for i in range(5))]
              for k, n in enumerate(("epsilon", "alpha", "gamma")))


def _study(values):
    return np.broadcast_to(values, SHAPE) + RNG.random(SHAPE)


def test_rule_study_preference_each_condition():
    assert r.rule_study_preference(_study(-100 + 50 * (E_ > 0.05) + 40 * G_), AXES).verdict \
        == REPRODUCED
    assert r.rule_study_preference(_study(-100 - 50 * E_ + 40 * G_), AXES).verdict == PARTLY
    assert r.rule_study_preference(_study(-100 + 50 * (E_ > 0.05) - 40 * G_), AXES).verdict \
        == PARTLY
    assert r.rule_study_preference(_study(-100 - 50 * E_ - 40 * G_), AXES).verdict == NOT


def test_rule_study_preference_judges_a_value_by_its_best_cell_not_an_average_with_alpha_0():
    learning = -100 + 50 * (E_ > 0.05) + 40 * G_
    # alpha = 0 never learns: at high epsilon its runs are far worse, which would drag an
    # average over alpha down below the low-epsilon values
    frozen = np.where(E_ > 0.05, -1000.0, -100.0) + 0 * G_
    values = np.where(A_ == 0, frozen, learning)
    by_average = values.mean(axis=(1, 2)).squeeze()
    assert np.argmax(by_average) < 2  # an average would name a low epsilon
    j = r.rule_study_preference(_study(values), AXES)
    assert j.verdict == REPRODUCED and "alpha=0.5" in j.lines[0]


def test_rule_study_preference_needs_the_advantage_beyond_seed_noise():
    tiny = -100 + 0.01 * (E_ > 0.05) + 40 * G_  # epsilon's advantage far below the noise
    noisy = np.broadcast_to(tiny, SHAPE) + 5 * RNG.standard_normal(SHAPE)
    assert r.rule_study_preference(noisy, AXES).verdict != REPRODUCED


# ----------------------------------------------------------------------------- F4
def _reloc_case(runs=20, others=19, tde=3, steps=600.0, all_extra=1, low=None, tde_ret=-15.0,
                other_ret=8.0):
    methods = ("sarsa", "tde", "im", "cm", "cpm")
    rel = {m: np.full(runs, float(tde if m == "tde" else others)) + RNG.integers(0, 2, runs) * (
        m == "tde") for m in methods}
    if low:
        rel[low] = np.full(runs, 10.0)
    allm = {m: rel[m] + all_extra for m in methods}
    st = {m: np.full((runs, 200), steps) + RNG.integers(0, 5, (runs, 200)) for m in methods}
    ret = {m: np.full((runs, 200), tde_ret if m == "tde" else other_ret)
           + RNG.normal(0, 1, (runs, 200)) for m in methods}
    return rel, allm, st, ret


def test_rule_relocations_each_condition():
    assert r.rule_relocations(*_reloc_case(), optimum=19).verdict == REPRODUCED
    assert r.rule_relocations(*_reloc_case(steps=60.0), optimum=19).verdict == PARTLY
    assert r.rule_relocations(*_reloc_case(tde=19), optimum=19).verdict == PARTLY  # TDE as good
    # TDE relocates less but earns as much: not "surprisingly bad" on the whole sentence
    j = r.rule_relocations(*_reloc_case(tde_ret=8.0), optimum=19)
    assert j.verdict == PARTLY and "lower return than each (paired): no" in j.reason
    # only TDE's badness holds (others short of the optimum, few steps): partly, from intervals
    assert r.rule_relocations(*_reloc_case(others=10, steps=60.0, tde=3),
                              optimum=19).verdict == PARTLY
    # nothing holds
    assert r.rule_relocations(*_reloc_case(others=10, tde=19, tde_ret=8.0),
                              optimum=19).verdict == NOT
    j = r.rule_relocations(*_reloc_case(low="cpm", tde=12), optimum=19)  # one falls below TDE
    assert "fewer relocations than each other (paired): no" in j.reason
    assert j.verdict == NOT and "(n = 20)" in j.primary


def test_rule_relocations_counts_as_the_thesis():
    # 17 exploited moves (18 with the final episode's): short of 19 - 1 by the thesis's count
    rel, allm, st, ret = _reloc_case(others=17, tde=17, tde_ret=8.0)
    j = r.rule_relocations(rel, allm, st, ret, optimum=19)
    assert j.verdict == NOT and "all moves 18.00" in j.lines[0]


# ----------------------------------------------------------------------------- F5b
LOW = ("sarsa", "tde", "cm")


def _returns(means, runs=20, seed_effect=None):
    out = {m: mu + RNG.random(runs) for m, mu in means.items()}
    if seed_effect is not None:
        out = {m: x + seed_effect for m, x in out.items()}
    return out


def test_rule_higher_around_each_condition():
    low = {m: 10.0 for m in LOW}
    assert r.rule_higher_around(_returns({**low, "im": 50, "cpm": 45}), ("im", "cpm"),
                                LOW).verdict == REPRODUCED
    assert r.rule_higher_around(_returns({**low, "im": 95, "cpm": 90}), ("im", "cpm"),
                                LOW).verdict == PARTLY
    assert r.rule_higher_around(_returns({**low, "im": 50, "cpm": 90}), ("im", "cpm"),
                                LOW).verdict == PARTLY  # one of the two not near 50
    assert r.rule_higher_around(_returns({**low, "im": 10, "cpm": 50}), ("im", "cpm"),
                                LOW).verdict == NOT


def test_rule_higher_around_needs_every_pair():
    # CM as high as IM and CPM: higher than SARSA and TDE is not enough
    j = r.rule_higher_around(_returns({"sarsa": 10, "tde": 10, "cm": 50, "im": 50, "cpm": 50}),
                             ("im", "cpm"), LOW)
    assert j.verdict == NOT


def test_rule_higher_around_pairs_by_seed():
    seed = np.linspace(-30, 30, 20)
    x = _returns({"sarsa": 40, "tde": 40, "cm": 40, "im": 45, "cpm": 45}, seed_effect=seed)
    assert r.rule_higher_around(x, ("im", "cpm"), LOW).verdict == REPRODUCED
    x["im"] = _shuffled(x["im"])
    assert r.rule_higher_around(x, ("im", "cpm"), LOW).verdict == NOT


# ----------------------------------------------------------------------------- F5c
def test_rule_sometimes_and_its_wilson_interval():
    assert r.rule_sometimes([True, False, False]).verdict == REPRODUCED
    assert r.rule_sometimes([True] * 20).verdict == REPRODUCED  # every run: the strongest case
    assert r.rule_sometimes([True] + [False] * 19).verdict == REPRODUCED  # Wilson low > 0
    assert r.rule_sometimes([False] * 20, [True] + [False] * 19).verdict == PARTLY  # lost
    assert r.rule_sometimes([False, False]).verdict == NOT
    assert r.rule_sometimes([False, False], [False, False]).verdict == NOT
    k, n = 5, 20
    p, z2 = k / n, Z975 ** 2
    centre = (p + z2 / (2 * n)) / (1 + z2 / n)
    half = Z975 * math.sqrt(p * (1 - p) / n + z2 / (4 * n * n)) / (1 + z2 / n)
    line = r.rule_sometimes([True] * k + [False] * (n - k)).lines[0]
    assert f"[{centre - half:.2f}, {centre + half:.2f}] (n = {n})" in line  # [0.11, 0.47]


# ----------------------------------------------------------------------------- F6
def test_rule_push_unstable_each_condition():
    base = np.zeros((20, 300), bool)
    phase = base.copy()
    phase[:10, 130:230] = True  # half the runs deliver bananas for a while, then stop
    assert r.rule_push_unstable(base, phase).verdict == REPRODUCED
    steady = base.copy()
    steady[:10, 130:] = True  # pushed, but the banana phases last
    assert r.rule_push_unstable(base, steady).verdict == PARTLY
    assert r.rule_push_unstable(phase, phase).verdict == NOT  # unstable, but no push
    assert r.rule_push_unstable(base, base).verdict == NOT
    some_lost = steady.copy()
    some_lost[:3, 230:] = False  # 3 of 10 banana-phase runs lose it (>= 25%)
    assert r.rule_push_unstable(base, some_lost).verdict == REPRODUCED
    some_lost[2, 230:] = True  # 2 of 10 (< 25%)
    assert r.rule_push_unstable(base, some_lost).verdict == PARTLY


def test_rule_push_unstable_partly_needs_an_interval_that_excludes_0():
    """A positive mean difference whose interval includes 0 is no push: 'partly' needs the
    interval above 0, at its edge too."""
    E, runs = 300, 20
    base = np.zeros((runs, E), bool)
    more = base.copy()
    more[0, :5] = True  # one run gains 5 banana episodes: mean > 0, interval includes 0
    j = r.rule_push_unstable(base, more)
    assert j.verdict == NOT and "push (paired difference CI above 0): no" in j.reason
    assert "(n = 20)" in j.primary
    more[:, :5] = True  # every run gains exactly 5: constant, excludes 0
    more[0, :5] = True
    j = r.rule_push_unstable(base, more)
    assert j.verdict == PARTLY  # pushed; no banana phase, so not unstably


def test_rule_push_unstable_pairs_by_seed():
    E = 300
    base = np.zeros((20, E), bool)
    more = base.copy()
    for i in range(20):  # seeds differ widely; c = -200 adds 5 banana episodes to each
        base[i, :i * 10] = True
        more[i, :i * 10 + 5] = True
    j = r.rule_push_unstable(base, more)
    assert j.verdict == REPRODUCED and "push (paired difference CI above 0): yes" in j.reason
    j = r.rule_push_unstable(_shuffled(base), more)
    assert "push (paired difference CI above 0): no" in j.reason


# ----------------------------------------------------------------------------- F7
def _conv_returns(conv_at, E=200):
    ep = np.arange(E)
    conv_at = np.asarray(conv_at)[:, None]
    return np.where(ep[None] < conv_at, -200.0 + ep[None], 9.0) + RNG.random((len(conv_at), E))


def test_rule_faster_each_condition():
    fast, slow = _conv_returns(np.full(30, 20)), _conv_returns(np.full(30, 80))
    assert r.rule_faster({"a": (fast, slow), "b": (fast, slow)}).verdict == REPRODUCED
    assert r.rule_faster({"a": (fast, slow), "b": (slow, fast)}).verdict == PARTLY
    assert r.rule_faster({"a": (slow, fast)}).verdict == NOT
    assert r.rule_faster({"a": (fast, fast)}).verdict == NOT  # equal is not faster


def test_rule_faster_pairs_by_seed():
    conv = np.linspace(20, 150, 30).astype(int)
    cm, sarsa = _conv_returns(conv - 6), _conv_returns(conv)
    assert r.rule_faster({"a": (cm, sarsa)}).verdict == REPRODUCED
    assert r.rule_faster({"a": (_shuffled(cm), sarsa)}).verdict == NOT
