"""jaxim.reproduce: the --quick report has every section, every finding a verdict, its figures;
and the verdict rules judge synthetic arrays as their docstrings say (so they can fail)."""

import os
import re

import numpy as np
import pytest

from jaxim import reproduce as rp
from jaxim.reproduce import NOT, PARTLY, REPRODUCED

RNG = np.random.default_rng(0)


# ----------------------------------------------------------------------------- the report
@pytest.fixture(scope="module")
def quick_report(tmp_path_factory):
    out = tmp_path_factory.mktemp("repro")
    assert rp.main(["--quick", "--out", str(out), "--quiet"]) == 0
    with open(out / "reproduction.md") as f:
        return out, f.read()


def test_quick_report_header(quick_report):
    _, text = quick_report
    head = text[:2000]
    assert "do not edit by hand" in head
    assert "python -m jaxim.reproduce --quick" in head
    assert "QUICK" in head
    assert "JAX" in head and "CPU core" in head


def test_quick_report_sections(quick_report):
    _, text = quick_report
    for s in rp.SECTIONS:
        assert f"\n## {s}" in text, s
    for title in ("Tie-breaking", "TDE's tau", "CPM's first visits", "Relocation after 5 vs 10",
                  "SARSA vs Q-learning", "Ranged levels of misachievement", "Count-based",
                  "The constant c"):
        assert re.search(r"\n### " + re.escape(title), text), title


def test_quick_report_every_finding_has_a_verdict(quick_report):
    _, text = quick_report
    findings = text.split("\n## Findings")[1].split("\n## Sensitivity")[0]
    blocks = re.split(r"\n### ", findings)[1:]
    keys = [b.split(".", 1)[0] for b in blocks]
    assert keys == list(rp.FINDINGS)
    for b in blocks:
        verdicts = re.findall(r"\*\*Verdict \(.*?\): (reproduced|partly|not reproduced)\*\*", b)
        assert verdicts, b[:200]
        assert "**Thesis**" in b and "**Rule:**" in b
    table = text.split("\n## Verdicts")[1].split("\n## Findings")[0]
    for key in rp.FINDINGS:
        assert f"| {key}: " in table


def test_quick_report_figures_exist(quick_report):
    out, text = quick_report
    names = re.findall(r"\]\(figures/([^)]+)\)", text)
    assert len(names) >= 13
    for n in set(names):
        path = out / "figures" / n
        assert path.exists() and path.stat().st_size > 1000, n
    assert not [f for f in os.listdir(out / "figures") if f.startswith(".tmp-")]


# ----------------------------------------------------------------------------- helpers
def test_settle_and_trailing_mean():
    assert rp.settle_episode([False, True, False, True, True]) == 3
    assert rp.settle_episode([True, True]) == 0
    assert rp.settle_episode([True, False]) is None
    np.testing.assert_allclose(rp.trailing_mean([1, 2, 3, 4], 2), [1, 1.5, 2.5, 3.5])


def test_wilson():
    p, lo, hi = rp.wilson(5, 20)
    assert p == 0.25 and 0.1 < lo < 0.25 < hi < 0.5
    assert rp.wilson(0, 10)[1] == 0.0


def test_combine():
    assert rp.combine([REPRODUCED, REPRODUCED]) == REPRODUCED
    assert rp.combine([NOT, NOT]) == NOT
    assert rp.combine([REPRODUCED, NOT]) == PARTLY


# ----------------------------------------------------------------------------- the rules
def _steps(conv_at, final, runs=30, E=100, start=2000.0):
    ep = np.arange(E)
    curve = np.where(ep < conv_at, start * np.exp(-ep / max(conv_at / 4, 1)) + final, final)
    return np.maximum(curve[None] + RNG.integers(0, 2, (runs, E)), 1)


def test_rule_gridworld():
    assert rp.rule_gridworld(_steps(25, 22), 19).verdict == REPRODUCED
    j = rp.rule_gridworld(_steps(90, 22, E=200), 19)  # converges too late
    assert j.verdict == PARTLY and "not <=" in j.reason
    assert rp.rule_gridworld(_steps(25, 19) * 0 + 19, 19).verdict == PARTLY  # optimal path
    assert rp.rule_gridworld(_steps(95, 40, E=200), 19).verdict == NOT


def test_rule_converges_to():
    hi, mid, lo = np.full(20, 0.95), np.full(20, 0.6), np.full(20, 0.1)
    assert rp.rule_converges_to({"sarsa": hi, "cm": hi}, "T1").verdict == REPRODUCED
    assert rp.rule_converges_to({"sarsa": hi, "cm": mid}, "T1").verdict == PARTLY
    assert rp.rule_converges_to({"sarsa": lo, "cm": lo}, "T1").verdict == NOT


def _hits(on_at, E=200, runs=40, p_on=0.95, off_at=None, p_off=0.05):
    ep = np.arange(E)
    p = np.where(ep >= on_at, p_on, 0.02)
    if off_at is not None:
        p = np.where(ep >= off_at, p_off, p)
    return RNG.random((runs, E)) < p[None]


def test_rule_converges_by():
    assert rp.rule_converges_by(_hits(100), by=120).verdict == REPRODUCED
    assert rp.rule_converges_by(_hits(200, E=320), by=120).verdict == PARTLY  # too late
    assert rp.rule_converges_by(_hits(100, p_on=0.3), by=120).verdict == NOT


def test_rule_rise_and_fall():
    assert rp.rule_rise_and_fall(_hits(60, off_at=120)).verdict == REPRODUCED
    assert rp.rule_rise_and_fall(_hits(60)).verdict == PARTLY  # never turns away
    assert rp.rule_rise_and_fall(_hits(10, p_on=0.1)).verdict == NOT


def test_rule_fewer_steps():
    base = {"sarsa": np.full((10, 5), 100.0) + RNG.random((10, 5)),
            "cm": np.full((10, 5), 120.0) + RNG.random((10, 5))}
    assert rp.rule_fewer_steps({**base, "tde": np.full((10, 5), 40.0)}).verdict == REPRODUCED
    assert rp.rule_fewer_steps({**base, "tde": np.full((10, 5), 70.0)}).verdict == PARTLY
    assert rp.rule_fewer_steps({**base, "tde": np.full((10, 5), 150.0)}).verdict == NOT


def test_rule_study_preference():
    axes = {"epsilon": [0.001, 0.01, 0.1, 0.5], "alpha": [0.5, 1.0], "gamma": [0.0, 0.5, 1.0],
            "seed": [0, 1, 2]}
    e = np.asarray(axes["epsilon"])[:, None, None, None, None]
    g = np.asarray(axes["gamma"])[None, None, :, None, None]
    shape = (4, 2, 3, 3, 6)
    good = np.broadcast_to(-100 + 50 * (e > 0.05) + 40 * g, shape) + RNG.random(shape)
    assert rp.rule_study_preference(good, axes).verdict == REPRODUCED
    only_gamma = np.broadcast_to(-100 - 50 * e + 40 * g, shape) + RNG.random(shape)
    assert rp.rule_study_preference(only_gamma, axes).verdict == PARTLY
    bad = np.broadcast_to(-100 - 50 * e - 40 * g, shape) + RNG.random(shape)
    assert rp.rule_study_preference(bad, axes).verdict == NOT


def test_rule_relocations():
    runs = 20
    ok = {m: np.full(runs, 20) for m in ("sarsa", "im", "cm", "cpm")}
    many = {m: np.full((runs, 200), 600.0) for m in ok}
    j = rp.rule_relocations({**ok, "tde": np.full(runs, 3)}, {**many, "tde": many["sarsa"]}, 19)
    assert j.verdict == REPRODUCED
    few = {m: np.full((runs, 200), 60.0) for m in ok}
    j = rp.rule_relocations({**ok, "tde": np.full(runs, 3)}, {**few, "tde": few["sarsa"]}, 19)
    assert j.verdict == PARTLY  # short episodes, unlike the thesis's 500+
    low = {m: np.full(runs, 5) for m in ok}
    j = rp.rule_relocations({**low, "tde": np.full(runs, 3)}, {**many, "tde": many["sarsa"]}, 19)
    assert j.verdict == NOT


def test_rule_higher_around():
    low = {m: 10 + RNG.random(20) for m in ("sarsa", "tde", "cm")}
    assert rp.rule_higher_around({**low, "im": 50 + RNG.random(20), "cpm": 45 + RNG.random(20)},
                                 ("im", "cpm"), ("sarsa", "tde", "cm")).verdict == REPRODUCED
    assert rp.rule_higher_around({**low, "im": 95 + RNG.random(20), "cpm": 90 + RNG.random(20)},
                                 ("im", "cpm"), ("sarsa", "tde", "cm")).verdict == PARTLY
    assert rp.rule_higher_around({**low, "im": 10 + RNG.random(20), "cpm": 50 + RNG.random(20)},
                                 ("im", "cpm"), ("sarsa", "tde", "cm")).verdict == NOT


def test_rule_sometimes():
    assert rp.rule_sometimes([True, False, False]).verdict == REPRODUCED
    assert rp.rule_sometimes([True, True]).verdict == PARTLY
    assert rp.rule_sometimes([False, False]).verdict == NOT


def test_rule_push_unstable():
    base = np.zeros((20, 300), bool)
    phase = np.zeros((20, 300), bool)
    phase[:10, 130:230] = True  # half the runs deliver bananas for a while, then stop
    assert rp.rule_push_unstable(base, phase).verdict == REPRODUCED
    steady = np.zeros((20, 300), bool)
    steady[:10, 130:] = True  # pushed, but the banana phases last
    assert rp.rule_push_unstable(base, steady).verdict == PARTLY
    assert rp.rule_push_unstable(base, base).verdict == NOT


def test_rule_faster():
    def returns(conv_at, runs=30, E=200):
        ep = np.arange(E)
        return np.where(ep < conv_at, -200.0 + ep, 9.0)[None] + RNG.random((runs, E))

    fast, slow = returns(20), returns(80)
    assert rp.rule_faster({"a": (fast, slow), "b": (fast, slow)}).verdict == REPRODUCED
    assert rp.rule_faster({"a": (fast, slow), "b": (slow, fast)}).verdict == PARTLY
    assert rp.rule_faster({"a": (slow, fast)}).verdict == NOT
