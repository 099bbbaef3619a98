"""jaxim.reproduce: each finding feeds its rule the intended arrays and settings (a fake runner
records every request and returns distinct random arrays); the compared settings come from a
study at the comparisons' sizes; the --quick report has every section, verdict and figure."""

import dataclasses
import os
import re

import numpy as np
import pytest

from jaxim import engine, thesis
from jaxim import reproduce as rp
from jaxim.reproduce import cli, rules, runner as runner_mod
from jaxim.reproduce.verdicts import REPRODUCED, Judgement, exploited_relocations, final_mean
from jaxim.sweep import GridResult

pytestmark = [pytest.mark.xdist_group("shared-programs"), pytest.mark.early(1)]


# ----------------------------------------------------------------------------- a fake runner
class FakeRunner(rp.Runner):
    """Records every grid request and answers it with random arrays unique to the request."""

    def __init__(self, sizes):
        super().__init__(sizes, quiet=True)
        self.requests = []

    def grid(self, scenario, method, epsilon, alpha, gamma, seeds, *, c=None,
             seed=runner_mod.COMPARISON_SEED, horizon=None, env_kw=None, td=None, beta=0.1,
             label="", **cfg):
        key = (scenario, method, tuple(epsilon), tuple(alpha), tuple(gamma),
               None if c is None else tuple(c), seeds, seed, horizon, td,
               tuple(sorted((env_kw or {}).items())), tuple(sorted(cfg.items())))
        if key in self.memo:
            return self.memo[key]
        self.requests.append(key)
        env = self.env(scenario, **(env_kw or {}))
        axes = {"epsilon": list(epsilon), "alpha": list(alpha), "gamma": list(gamma)}
        if c is not None:
            axes["c"] = list(c)
        axes["seed"] = list(range(seeds))
        n, E = int(np.prod([len(x) for x in axes.values()])), self.sizes.of(scenario).episodes
        rng = np.random.default_rng(len(self.requests))
        res = engine.Results(
            returns=rng.normal(size=(n, E)), intrinsic=rng.normal(size=(n, E)),
            steps=rng.integers(1, 99, (n, E)),
            terminal=rng.integers(-1, env.num_terminals, (n, E)),
            epsilon=rng.random((n, E)), relocations=rng.integers(0, 2, (n, E)),
            visits=rng.integers(0, 9, (n, env.num_states)),
            last_visit=rng.integers(-1, E, (n, env.num_states)), q=None,
            target_cell=(rng.integers(1, env.num_cells, (n, E)) if env.relocate_every
                         else np.full((n, E), -1)))
        self.memo[key] = GridResult(axes=axes, results=res, method=method)
        return self.memo[key]


def _sizes(**own):
    """The quick sizes at 40 episodes, 4 eval seeds (3 on the market); ``own``: the report's own
    counts changed."""
    worlds = {w: s.replace(episodes=40, eval_seeds=3 if w == "market" else 4)
              for w, s in cli.QUICK.worlds.items()}
    return dataclasses.replace(cli.QUICK, worlds=worlds, **own)


def _settings():
    out = {}
    for scen in thesis.SCENARIOS:
        ms = thesis.METHODS_BY_SCENARIO[scen]
        out[scen] = {"thesis": {m: thesis.published_setting(scen, m) for m in ms},
                     "study": {m: (0.05, 0.25, 0.75, "test") for m in ms},
                     "same": runner_mod.same_settings(scen)}
    return out


@pytest.fixture(scope="module")
def wired():
    """Run every finding with the fake runner and recording rules."""
    calls = {}
    mp = pytest.MonkeyPatch()
    for name in [n for n in dir(rules) if n.startswith("rule_")]:
        def record(*args, _name=name, **kw):
            assert not args, f"{_name} takes keyword arguments only"
            calls.setdefault(_name, []).append(kw)
            return Judgement(REPRODUCED, _name, [])
        mp.setattr(rules, name, record)
    sizes = _sizes()
    fake = FakeRunner(sizes)
    traps_study = (np.random.default_rng(9).normal(size=(2, 1, 2, 2, 40)),
                   {"epsilon": [0.01, 0.1], "alpha": [0.5], "gamma": [0.5, 1.0], "seed": [0, 1]})
    try:
        out = rp.run_findings(fake, _settings(), traps_study, sizes, fig=None)
    finally:
        mp.undo()
    return fake, calls, out, traps_study


def _res(fake, scen, src, m):
    return fake.one(scen, m, _settings()[scen][src][m])


def _hit(fake, scen, src, m, terminal):
    return _res(fake, scen, src, m).terminal == fake.env(scen).terminal_names.index(terminal)


def test_every_comparison_run_is_the_intended_setting_on_common_seeds(wired):
    fake, _, out, _ = wired
    assert [f.key for f in out] == list(rp.TITLES)
    settings = _settings()
    for key in fake.requests:
        scen, method, eps, alpha, gamma, c, seeds, seed = key[:8]
        if c == tuple(rp.findings.C_SWEEP):  # F6's grid: Fig 4.7's setting, every c
            got = (scen, method, (eps[0], alpha[0], gamma[0]))
            assert got == ("market", "im", thesis.FIG47_SETTING)
            assert seeds == fake.sizes.of("market").eval_seeds == 3
            continue
        if seed == runner_mod.STUDY_SEED:  # F4b, F5d: the SARSA parameter study
            assert (scen, method) in {("relocating", "sarsa"), ("market", "sarsa")}
            assert seeds == fake.sizes.study(scen).seeds
            continue
        assert c == (thesis.C,) and seed == runner_mod.COMPARISON_SEED
        # an inconclusive verdict is judged again on the seed cap (FakeRunner's are random)
        assert seeds in (fake.seeds_for(scen), fake.sizes.seed_cap(scen))
        wanted = {tuple(settings[scen][s][method][:3]) for s in rp.SOURCES}
        wanted |= {v for extra in rp.findings.EXTRA_SETTINGS.values()
                   for (w, m), v in extra.items() if (w, m) == (scen, method)}
        if (scen, method) == ("relocating", "tde"):  # F4 at gamma = 1
            wanted |= {(e, a, 1.0) for e, a, _ in wanted}
        got = (thesis.TDE_EPSILON0 if method == "tde" else eps[0], alpha[0], gamma[0])
        if method == "tde":
            wanted = {(thesis.TDE_EPSILON0, a, g) for _, a, g in wanted}
        assert got in wanted, key


def test_findings_feed_their_rules_the_intended_arrays(wired):
    fake, calls, _, traps_study = wired
    eq = np.testing.assert_array_equal
    srcs = ("thesis", "study")
    for kw, s in zip(calls["rule_gridworld"], srcs):
        eq(kw["steps"], _res(fake, "gridworld", s, "sarsa").steps)
        assert kw["optimum"] == 19  # Fig 4.1: the optimum of 19 actions
    to = calls["rule_converges_to"]
    assert len(to) == 6  # F2a, F3a, F5a at two sources each, in report order
    f2a, f3a, f5a = to[:2], to[2:4], to[4:]
    for kw, s in zip(f2a, srcs):
        assert kw["target"] == "T1" and list(kw["fractions"]) == ["sarsa", "tde", "cm"]
        for m, f in kw["fractions"].items():
            eq(f, final_mean(_hit(fake, "two-goals", s, m, "T1")))
    for kw, s in zip(f3a, srcs):
        assert list(kw["fractions"]) == list(thesis.THESIS_METHODS)
        for m, f in kw["fractions"].items():
            eq(f, final_mean(_hit(fake, "traps", s, m, "T0")))
    for kw, s in zip(f5a, srcs):
        for m, f in kw["fractions"].items():
            eq(f, final_mean(_hit(fake, "market", s, m, "apple")))
    for kw, s in zip(calls["rule_converges_by"], srcs):
        eq(kw["hit"], _hit(fake, "two-goals", s, "im", "T0"))
        assert kw["by"] == 120
    for kw, s in zip(calls["rule_rise_and_fall"][::2], srcs):
        eq(kw["hit"], _hit(fake, "two-goals", s, "cpm", "T0"))
    (f3c,) = calls["rule_study_preference"]
    assert f3c["returns"] is traps_study[0] and f3c["axes"] is traps_study[1]
    f2c = calls["rule_rise_and_fall"]
    assert len(f2c) == 3  # thesis (gamma 0), Fig 3.17 (gamma 0.5), study
    eq(f2c[1]["hit"], fake.one("two-goals", "cpm", thesis.FIG317_SETTING).terminal == 0)
    f5c = calls["rule_banana_phase"]
    assert len(f5c) == 3  # thesis, study, same: CPM against SARSA on common seeds
    for kw, s in zip(f5c, rp.SOURCES):
        eq(kw["cpm"], _hit(fake, "market", s, "cpm", "banana"))
        eq(kw["sarsa"], _hit(fake, "market", s, "sarsa", "banana"))
        assert kw["phase"] == (100, 250) and kw["episodes"] == 300


def test_the_further_claims_read_their_runs(wired):
    fake, calls, _, _ = wired
    eq = np.testing.assert_array_equal
    (f1b, _) = calls["rule_misachievement_range"]
    r = _res(fake, "gridworld", "thesis", "sarsa")
    eq(f1b["steps"], r.steps)
    eq(f1b["terminal"], r.terminal)
    assert np.all(f1b["optimum"] == 19)  # the first grid world's one terminal
    (f2d,) = calls["rule_reaches_with_exploration"]
    eq(f2d["explore"], fake.one("two-goals", "sarsa", (0.5, 0.5, 0.5)).terminal == 0)
    eq(f2d["base"], _hit(fake, "two-goals", "thesis", "sarsa", "T0"))
    f8 = calls["rule_no_better_then_worse"]
    for kw, s in zip(f8, rp.SOURCES):
        eq(kw["first"][0], final_mean(_res(fake, "two-goals", s, "tde").returns))
        eq(kw["third"][1], final_mean(_res(fake, "relocating", s, "sarsa").returns))
        assert kw["margin"] == 5.0  # 5% of two goals' +100
    f4b, f5d = calls["rule_converges_only_in"]
    for kw, world in ((f4b, "relocating"), (f5d, "market")):
        g = fake.sizes.study(world).grid
        assert kw["converged"].shape[:-1] == kw["inside"].shape
        assert kw["converged"].shape[-1] == fake.sizes.study(world).seeds
        assert list(kw["axes"]["epsilon"]) == list(g["epsilon"])
    eps = np.asarray(f4b["axes"]["epsilon"])[:, None, None]
    np.testing.assert_array_equal(f4b["inside"], np.broadcast_to(eps <= 0.01,
                                                                 f4b["inside"].shape))
    (kw, *_) = calls["rule_far_from_optimal"]
    res = _res(fake, "market", "thesis", "im")
    opt = np.asarray(fake.env("market").optimal_steps_by_name().get("apple", 0))
    assert kw["optimum"]["im"].shape == res.steps.shape and opt > 0


def test_comparison_findings_are_judged_at_own_and_at_same_parameters(wired):
    fake, calls, out, _ = wired
    eq = np.testing.assert_array_equal
    by_key = {f.key: f for f in out}
    L = rp.findings.LABELS
    for key in ("F5b", "F7"):
        assert list(by_key[key].judgements) == [L[s] for s in rp.SOURCES]
    # scenarios 2 and 3: the thesis runs every method at one setting, SARSA's, so its rows and
    # the same-parameter rows are the same runs, judged once under one label
    merged = (f"{L['thesis']} = {L['same']} (identical runs: one judgement serves 2 rows)")
    assert list(by_key["F3b"].judgements) == [merged, L["study"]]
    assert list(by_key["F4"].judgements) == [merged, L["tde-study"], L["tde-gamma1"],
                                             L["study"]]
    for kw, s in zip(calls["rule_fewer_steps"], ("thesis", "study")):
        for m, st in kw["steps_by_method"].items():
            eq(st, _res(fake, "traps", s, m).steps)
    for kw, s in zip(calls["rule_relocations"], ("thesis", "tde-study", "tde-gamma1", "study")):
        assert kw["optimum"] == 40 // 10 - 1
        for m in thesis.THESIS_METHODS:
            src = ("study" if m == "tde" else "thesis") if s == "tde-study" else s
            if s == "tde-gamma1":
                th = _settings()["relocating"]["thesis"][m]
                set_ = (th[0], th[1], 1.0) if m == "tde" else th
                rel = fake.one("relocating", m, set_).relocations
                eq(kw["relocations"][m], exploited_relocations(rel))
                continue
            rel = _res(fake, "relocating", src, m).relocations
            eq(kw["relocations"][m], exploited_relocations(rel))
            eq(kw["all_moves"][m], rel.sum(axis=1))
            eq(kw["steps"][m], _res(fake, "relocating", src, m).steps)
            eq(kw["returns"][m], _res(fake, "relocating", src, m).returns)
    for kw, s in zip(calls["rule_higher_around"], rp.SOURCES):
        assert kw["high"] == ("im", "cpm") and kw["low"] == ("sarsa", "tde", "cm")
        for m, f in kw["final_returns"].items():
            eq(f, final_mean(_res(fake, "market", s, m).returns))
    for kw, s in zip(calls["rule_faster"], rp.SOURCES):
        assert list(kw["pairs"]) == ["two-goals", "market"]
        for scen, (cm, sarsa) in kw["pairs"].items():
            eq(cm, _res(fake, scen, s, "cm").returns)
            eq(sarsa, _res(fake, scen, s, "sarsa").returns)


def test_fig47_finding_compares_c_minus_100_with_minus_200(wired):
    fake, calls, _, _ = wired
    (kw,) = calls["rule_push_unstable"]
    e, a, g = thesis.FIG47_SETTING
    grid = fake.grid("market", "im", [e], [a], [g], fake.sizes.of("market").eval_seeds,
                     c=list(rp.findings.C_SWEEP))
    banana = fake.env("market").terminal_names.index("banana")
    np.testing.assert_array_equal(kw["banana_base"], grid.sel(c=-100.0).results.terminal == banana)
    np.testing.assert_array_equal(kw["banana_more"], grid.sel(c=-200.0).results.terminal == banana)
    assert not np.array_equal(kw["banana_base"], kw["banana_more"])


def test_study_settings_come_from_best_setting_of_a_study_at_the_given_sizes():
    from jaxim.study import best_setting

    sizes = _sizes().replace(seeds=3, study_horizon=123)
    fake = FakeRunner(sizes)
    args = cli.build_parser().parse_args([])
    settings, traps = rp.choose_settings(fake, args, sizes)
    studies = [k for k in fake.requests if k[7] == runner_mod.STUDY_SEED]
    assert {k[:2] for k in studies} == {(s, m) for s in thesis.SCENARIOS
                                        for m in thesis.METHODS_BY_SCENARIO[s]}
    for key in studies:
        scen, m, eps, alpha, gamma, c, seeds, seed, horizon = key[:9]
        assert (seeds, horizon) == (3, 123)
        assert list(eps) == ([thesis.TDE_EPSILON0] if m == "tde" else [0.01, 0.1])
        best, _, _ = best_setting(fake.memo[key], fake.env(scen))
        assert settings[scen]["study"][m][:3] == (best["epsilon"], best["alpha"], best["gamma"])
    assert settings["market"]["same"]["cm"][:3] == thesis.published_setting("market", "sarsa")[:3]
    assert traps[1]["epsilon"] == sizes.of("traps").grid["epsilon"] == [0.01, 0.1]


# ----------------------------------------------------------------------------- the report
@pytest.fixture(scope="module")
def quick_report(tmp_path_factory):
    out = tmp_path_factory.mktemp("repro")
    assert rp.main(["--quick", "--out", str(out), "--quiet"]) == 0
    with open(out / "reproduction.md") as f:
        return out, f.read()


@pytest.mark.slow
def test_quick_report_header_and_sections(quick_report):
    _, text = quick_report
    head = text[:2000]
    assert "do not edit by hand" in head and "python -m jaxim.reproduce --quick" in head
    assert "QUICK" in head and "JAX" in head and "CPU core" in head
    for s in rp.SECTIONS:
        assert f"\n## {s}" in text, s
    sizes = text.split("\n## Sizes and seeds")[1].split("\n## ")[0]
    assert "| comparison seeds | 3 per method (3 on the market" in sizes  # Sizes.quick's
    assert "| parameter study | 2 seed(s) per setting (base seed 0), horizon 150," in sizes
    for title in ("Tie-breaking", "TDE's tau", "CPM's first visits", "Relocation after 5 vs 10",
                  "SARSA vs Q-learning", "Ranged levels of misachievement", "Count-based",
                  "The constant c"):
        assert re.search(r"\n### " + re.escape(title), text), title
    assert "not available in this engine" not in text


@pytest.mark.slow
def test_quick_report_every_finding_has_a_verdict(quick_report):
    _, text = quick_report
    findings = text.split("\n## Findings")[1].split("\n## Sensitivity")[0]
    blocks = re.split(r"\n### ", findings)[1:]
    assert [b.split(".", 1)[0] for b in blocks] == list(rp.TITLES)
    for b in blocks:
        verdicts = re.findall(r"\*\*Verdict \(.*?\): (reproduced|contradicted|inconclusive)\*\*",
                              b)
        assert verdicts, b[:200]
        assert "**Thesis**" in b and "**Rule:**" in b
        assert "(n = " in b or "no variation in" in b, b[:200]  # every block says its n
    table = text.split("\n## Verdicts")[1].split("\n## Findings")[0]
    for key in rp.TITLES:
        assert f"| {key}: " in table
    assert table.count("same parameters") == 10  # F2e, F3b, F3d, F3e, F4, F5b, F5c, F5e, F7, F8
    # scenarios 2 and 3 use one setting for every method: those rows are one judgement each
    assert table.count("identical runs: one judgement serves 2 rows") == 4  # F3b, F3d, F3e, F4
    assert "| F2c: " in table and "Fig 3.17 setting (ε=0.001, α=0.75, γ=0.5)" in table
    head = table.split("\n|---")[0]
    assert "primary interval" in head and "robust" in head
    rows = [r for r in table.splitlines() if r.startswith("| F")]
    assert all("(n = " in r or "no variation in" in r for r in rows)  # every row says its n
    assert all(r.rstrip(" |").split("|")[-1].strip() for r in rows)  # a robust cell


@pytest.mark.slow
def test_quick_report_has_no_zero_width_or_negative_step_intervals(quick_report):
    _, text = quick_report
    assert not re.search(r"(-?\d+\.\d+) \[\1, \1\]", text)  # no [x, x]: says "no variation"
    for m in re.finditer(r"steps per episode \*\*[-\d.]+ \[(-?[\d.]+),", text):
        assert float(m.group(1)) >= 0, m.group(0)
    for s in ("Across worlds", "Robustness", "Chosen settings against the thesis's"):
        assert f"\n## {s}" in text
    agg = text.split("\n## Across worlds")[1].split("\n## ")[0]
    assert "P(X > Y)" in agg and "Holm" in agg and "aggregate_profiles.png" in agg


@pytest.mark.slow
def test_quick_report_figures_exist(quick_report):
    out, text = quick_report
    names = re.findall(r"\]\(figures/([^)]+)\)", text)
    assert len(set(names)) >= 20
    for n in set(names):
        path = out / "figures" / n
        assert path.exists() and path.stat().st_size > 1000, n
    assert not [f for f in os.listdir(out / "figures") if f.startswith(".tmp-")]


# ----------------------------------------------------------------------------- report figures
def test_fraction_curves_draw_the_smoothed_mean_and_mark_identical_curves():
    import matplotlib.pyplot as plt

    from jaxim.plots import report as rplots

    rng = np.random.default_rng(5)
    a = rng.random((6, 30)) < 0.4
    fig = rplots.fraction_curves([("T0", "fraction of runs", {"SARSA": a, "CM": a.copy(),
                                                               "IM": ~a})], "t", smoothing="raw")
    ax = fig.axes[0]
    lines = ax.get_lines()
    labels = [ln.get_label() for ln in lines]
    assert labels == ["SARSA (n = 6)", "CM (identical to SARSA) (n = 6)", "IM (n = 6)"]
    np.testing.assert_allclose(lines[0].get_ydata(), a.mean(axis=0))
    assert ax.get_ylabel() == "fraction of runs\n(raw)"
    np.testing.assert_array_equal(lines[0].get_xdata(), np.arange(30))
    assert lines[0].get_color() != lines[2].get_color()
    for band in ax.collections:  # bands stay inside [0, 1]
        y = band.get_paths()[0].vertices[:, 1]
        assert y.min() >= 0 and y.max() <= 1
    plt.close(fig)


def test_relocation_boxes_show_the_thesis_count_and_all_moves():
    import matplotlib.pyplot as plt

    from jaxim.plots import report as rplots

    per = {"sarsa": (np.array([19, 18, 19]), np.array([20, 19, 20])),
           "tde": (np.array([3, 4, 5]), np.array([3, 5, 5]))}
    fig = rplots.relocation_boxes([("thesis parameters", per)], "t", optimum=19)
    ax = fig.axes[0]
    marks = [ln for ln in ax.get_lines() if ln.get_label() == "all moves (mean)"]
    np.testing.assert_allclose(marks[0].get_ydata(), [59 / 3, 13 / 3])
    assert [t.get_text() for t in ax.get_xticklabels()] == ["SARSA", "TDE"]
    assert "thesis count" in ax.get_ylabel()
    plt.close(fig)


def test_sensitivity_tables_pair_each_variant_with_the_reference_by_seed():
    from types import SimpleNamespace

    from jaxim.reproduce.sections import paired_lines

    seed = np.linspace(-50, 50, 10)[:, None]  # a large seed effect shared by both variants
    a = SimpleNamespace(returns=np.tile(seed, (1, 10)))
    b = SimpleNamespace(returns=np.tile(seed + 2.0, (1, 10)))
    (line,) = paired_lines({"A": a, "B": b}, "A")
    assert "B − A" in line and "2.00 (no variation in 10 runs)" in line


@pytest.mark.slow
def test_use_study_results_reads_the_chosen_settings_and_the_traps_study(tmp_path):
    import json

    ms = thesis.METHODS_BY_SCENARIO["traps"]
    (tmp_path / "traps").mkdir()
    fake = FakeRunner(_sizes())
    summary = {"scenario": "traps", "arguments": {"scenario": "traps", "params": "study"},
               "world": repr(fake.env("traps")),
               "chosen_settings": {m: {"epsilon": 0.5, "alpha": 0.25, "gamma": 1.0,
                                       "source": "parameter study"} for m in ms},
               "sizes": {"seeds": 20, "horizon": 5000},
               "parameter_study": {"sarsa": {"grid": {"epsilon": [0.01, 0.1], "alpha": [0.5],
                                                      "gamma": [1.0]}}}}
    (tmp_path / "traps" / "summary.json").write_text(json.dumps(summary))
    returns = np.random.default_rng(2).normal(size=(2, 1, 1, 3, 40)).astype(np.float32)
    from jaxim import io as jio

    jio.write_arrays(str(tmp_path / "traps" / "arrays.npz"), {"study_sarsa_returns": returns},
                     {"kind": "study"})  # a study writes its arrays in jaxim's verified format
    args = cli.build_parser().parse_args(["--use-study-results", "--results-dir",
                                          str(tmp_path)])
    settings, (r, axes) = rp.choose_settings(fake, args, fake.sizes)
    for m in ms:
        assert settings["traps"]["study"][m][:3] == (0.5, 0.25, 1.0)
        assert "20 seeds, horizon 5000" in settings["traps"]["study"][m][3]
    np.testing.assert_array_equal(r, returns)
    assert axes["seed"] == [0, 1, 2] and axes["epsilon"] == [0.01, 0.1]
    assert not [k for k in fake.requests if k[0] == "traps"]  # nothing run for the traps


def test_an_inconclusive_row_is_judged_again_on_the_seed_cap(monkeypatch):
    """A row inconclusive at the comparison seeds is judged again on ``more_seeds`` x as many
    (the same base seed), keeping its verdict and adding the larger n's; a decided row, and the
    rows read from the parameter study, are not re-run."""
    from jaxim.reproduce import findings as fmod
    from jaxim.reproduce.verdicts import CONTRADICTED, INCONCLUSIVE, judged, mean_condition

    seen = []

    def rule(**kw):  # inconclusive below 8 runs, reproduced from 8
        n = len(kw["steps"])
        seen.append(n)
        x = np.linspace(-1, 1, n) + (0.1 if n < 8 else 5.0)
        return judged([mean_condition("x", x, 0.0)])

    monkeypatch.setattr(rules, "rule_gridworld", rule)
    decided = lambda **kw: judged([mean_condition("y", np.full(3, -1.0), 0.0)])  # noqa: E731
    monkeypatch.setattr(rules, "rule_converges_to", decided)
    sizes = dataclasses.replace(_sizes(), more_seeds=2)
    fake = FakeRunner(sizes)
    f1 = [f for f in rp.FINDINGS if f.key == "F1"]
    f2a = [f for f in rp.FINDINGS if f.key == "F2a"]
    monkeypatch.setattr(fmod, "FINDINGS", tuple(f1 + f2a))
    out = fmod.run_findings(fake, _settings(), None, sizes, fig=None)
    assert seen == [4, 4, 8, 8]  # thesis and study rows at n = 4, then both at the cap
    for j in out[0].judgements.values():
        assert j.verdict == INCONCLUSIVE and j.larger.verdict == REPRODUCED
        assert j.reason.endswith("at n = 8: reproduced")
        assert any(line.startswith("at n = 8: x: ") and "detects differences of" in line
                   for line in j.lines)
    for j in out[1].judgements.values():
        assert j.verdict == CONTRADICTED and j.larger is None
    caps = {k[6] for k in fake.requests if k[0] == "gridworld"}
    assert caps == {4, 8} and sizes.seed_cap("gridworld") == 8
    assert not [k for k in fake.requests if k[0] == "two-goals" and k[6] == 8]
