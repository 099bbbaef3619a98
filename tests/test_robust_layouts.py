"""The robust column on layouts sampled from the thesis's text (jaxim.reproduce.robustness,
jaxim.study.layouts): a sampled-layout check that CAN change a verdict (a runner whose runs
contradict the claim on some layouts), the share's Wilson interval with its n against the
formula, the failing kind named, the figure, and the study's --layouts flag."""

import copy
import dataclasses
import math

import numpy as np
import pytest

from jaxim import thesis
from jaxim.reproduce import findings as F
from jaxim.reproduce import robustness
from jaxim.reproduce.findings import short_label
from jaxim.reproduce.verdicts import CONTRADICTED, REPRODUCED
from jaxim.study import layouts as sampled
from test_reproduce import FakeRunner, _settings, _sizes

F2A = next(f for f in F.FINDINGS if f.key == "F2a")  # SARSA, TDE and CM converge to T1


def _wilson(k, n, z=1.959963984540054):
    """Wilson's score interval, from its formula (independent of jaxim.stats)."""
    p = k / n
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / (1 + z * z / n)
    return centre - half, centre + half


class RiggedRunner(FakeRunner):
    """The fake runner of test_reproduce, but on scenario 1 every episode but the last ends at
    T1 (the claim of F2a holds: 0.875 of the final 8 episodes in every run), except on the
    layouts in ``failing``, where every episode ends at T0."""

    def __init__(self, sizes, failing=()):
        super().__init__(sizes)
        self.failing = set(failing)

    def grid(self, scenario, method, *args, env_kw=None, **kw):
        g = super().grid(scenario, method, *args, env_kw=env_kw, **kw)
        if scenario != "two-goals":
            return g
        env = self.env(scenario, **(env_kw or {}))
        target = "T0" if dict(env_kw or {}).get("layout") in self.failing else "T1"
        res = copy.copy(g.results)
        res.terminal = np.full_like(g.results.terminal, env.terminal_names.index(target))
        if target == "T1":  # 7 of the final 8 episodes in every run: no variation, 0.875
            res.terminal[:, -1] = -1
        return dataclasses.replace(g, results=res)


@pytest.fixture
def labelled(monkeypatch):
    """Six sampled layouts per world whose features are replaced by a known ``kind`` (a on
    four, b on the two failing ones) and a ``noise`` feature unique to each layout; only F2a
    is judged. Returns ``(sizes, layouts of two-goals, the texts of the b layouts)``."""
    real = sampled.sample
    kinds = ["a", "b", "a", "a", "b", "a"]

    def sample(world, n, seed=sampled.LAYOUT_SEED):
        out = real(world, n, seed)
        return [dataclasses.replace(x, features={"kind": kinds[i], "noise": i})
                for i, x in enumerate(out)]

    monkeypatch.setattr(sampled, "sample", sample)
    monkeypatch.setattr(robustness, "FINDINGS", (F2A,))
    sizes = _sizes(trim=False, layouts=6)
    lays = sample("two-goals", 6)
    return sizes, lays, {x.text for x, k in zip(lays, kinds) if k == "b"}


def _shares(runner, sizes):
    ev = F.Evidence(runner, _settings(), None, sizes)
    results = [F.judge(F2A, ev)]
    return results, robustness.run_layouts(runner, _settings(), None, sizes, results)


def test_the_sampled_layouts_can_flip_a_verdict_and_name_where(labelled):
    sizes, lays, failing = labelled
    results, (shares, drawn) = _shares(RiggedRunner(sizes, failing), sizes)
    assert [x.text for x in drawn["two-goals"]] == [x.text for x in lays]
    for label, j in results[0].judgements.items():
        assert j.verdict == REPRODUCED  # on the thesis's layout, every run ends at T1
        share = shares["F2a"][label]
        assert share.verdicts == (REPRODUCED, CONTRADICTED, REPRODUCED, REPRODUCED,
                                  CONTRADICTED, REPRODUCED)
        assert share.n == 6 and sum(share.holds) == 4
        iv = share.interval
        assert iv.n == 6 and iv.value == pytest.approx(4 / 6)
        assert (iv.low, iv.high) == pytest.approx(_wilson(4, 6))
        assert share.kind == "two-goals: kind = b (2 of 2 failing, 0 of 4 holding)"
        text = share.text()
        assert text.startswith("layouts: holds on 4 of 6, 0.67 [") and "(Wilson, n = 6)" in text
        assert "else 2 contradicted, most where two-goals: kind = b" in text
        # the measure: the first condition's value, 7/8 on the thesis layout and holding ones
        assert share.thesis_value == pytest.approx(0.875)
        assert [v for v, h in zip(share.values, share.holds) if h] == pytest.approx([0.875] * 4)
        assert [v for v, h in zip(share.values, share.holds) if not h] == pytest.approx([0.0] * 2)


def test_a_verdict_that_holds_on_every_layout_says_so(labelled):
    sizes, _, _ = labelled
    _, (shares, _) = _shares(RiggedRunner(sizes), sizes)
    for share in shares["F2a"].values():
        assert share.holds == (True,) * 6 and share.kind == ""
        assert (share.interval.low, share.interval.high) == pytest.approx(_wilson(6, 6))
        assert share.text() == (f"layouts: holds on 6 of 6, 1.00 [{_wilson(6, 6)[0]:.2f}, 1.00] "
                                "(Wilson, n = 6)")


def test_the_robust_cell_and_the_figure(labelled, tmp_path):
    sizes, _, failing = labelled
    runner = RiggedRunner(sizes, failing)
    results, _ = _shares(runner, sizes)
    rob = robustness.run_robustness(runner, _settings(), None, sizes, results,
                                    fig=lambda name: str(tmp_path / name))
    label, j = next(iter(results[0].judgements.items()))
    cell = rob.cell("F2a", label, j.verdict)
    assert cell.startswith("checks: ") and "; layouts: holds on 4 of 6" in cell
    assert (tmp_path / robustness.LAYOUTS_FIGURE).stat().st_size > 1000
    panels = robustness.layout_panels(results, rob)
    assert [p[0] for p in panels] == [f"F2a ({short_label(label)})"]
    assert panels[0][3] == (True, False, True, True, False, True)
    lines = robustness.layouts_section(rob)
    assert any(line.startswith("- two-goals: kind, noise") for line in lines)


def test_failing_kind_prefers_the_feature_that_separates():
    feats = [{"walls": 2, "S row": r, "gap": g} for r, g in
             ((0, "4"), (0, "3-4"), (1, "4"), (2, "4"), (0, "0"))]
    holds = [False, False, True, True, True]
    # S row 0: 2 of 2 failing, 1 of 3 holding (2/2 - 1/3); gap 4: 1 of 2, 2 of 3; walls: all
    assert robustness.failing_kind(feats, holds) == "S row = 0 (2 of 2 failing, 1 of 3 holding)"
    assert robustness.failing_kind(feats, [True] * 5) == ""
    # failing everywhere: no holding layout to tell a kind apart from (a constant feature
    # would read as "the kind")
    assert robustness.failing_kind(feats, [False] * 5) == ""
    share = robustness.LayoutShare("reproduced", ("contradicted",) * 5, tuple(feats))
    assert share.text().endswith("; else 5 contradicted, on every layout")
    mixed = robustness.LayoutShare("reproduced", ("inconclusive", "reproduced", "contradicted",
                                                  "inconclusive"), tuple(feats[:4]))
    assert mixed.others() == "2 inconclusive, 1 contradicted"


def test_the_quick_and_the_thesis_sizes_sample_layouts():
    from jaxim.reproduce.sizes import ReportSizes

    assert ReportSizes.thesis().layouts >= 20 and ReportSizes.quick().layouts == 2
    assert "20 sampled layouts per world" in ReportSizes.thesis().text()
    with pytest.raises(ValueError, match="layouts must be a positive integer, got 0"):
        dataclasses.replace(ReportSizes.quick(), layouts=0)


# ------------------------------------------------------------------------- the study's flag
@pytest.mark.parametrize("bad", ["sampled:0", "sampled:-2", "sampled:x", "sampled", "grid:3",
                                 "sampled:2.5"])
def test_the_layouts_flag_refuses_what_is_not_a_positive_count(bad):
    from jaxim.study import build_parser

    with pytest.raises(SystemExit) as e:
        build_parser().parse_args(["--scenario", "gridworld", "--layouts", bad])
    assert e.value.code == 2
    with pytest.raises(ValueError, match=f"--layouts expects sampled:N with N a positive "
                                         f"integer, got '{bad}'"):
        sampled.parse(bad)


def test_the_layouts_flag_parses_and_the_sampler_refuses_a_bad_count():
    from jaxim.study import build_parser

    args = build_parser().parse_args(["--scenario", "gridworld", "--layouts", "sampled:3"])
    assert args.layouts == "sampled:3" and sampled.parse(args.layouts) == 3
    assert build_parser().parse_args(["--scenario", "gridworld"]).layouts is None
    with pytest.raises(ValueError, match="positive integer, got 0"):
        sampled.sample("gridworld", 0)
    with pytest.raises(ValueError, match="no layout sampler for world 'custom'"):
        sampled.sample("custom", 2)


def test_a_sampled_world_keeps_the_thesis_world_but_its_layout():
    import jaxim

    for w in thesis.SCENARIOS:
        lay = sampled.sample(w, 1, seed=4)[0]
        env, ref = sampled.make_layout(w, lay.text, lay.index), jaxim.make(w)
        assert env.layout.text == lay.text.strip("\n") != ref.layout.text
        assert env.terminal_names == ref.terminal_names
        assert np.array_equal(env.terminal_rewards, ref.terminal_rewards)
        assert env.relocate_every == ref.relocate_every
        assert lay.features == sampled.features(w, lay.text)


@pytest.mark.slow
def test_run_layouts_runs_the_study_on_each_sampled_layout():
    """The API on the real engine: one method at the thesis's setting, two layouts."""
    from jaxim.study import Sizes, StudySpec
    import jaxim

    spec = StudySpec(world=jaxim.make("gridworld"), name="gridworld", methods=("sarsa",),
                     sizes=Sizes(seeds=1, eval_seeds=2, episodes=3, horizon=30,
                                 grid={"epsilon": [0.1], "alpha": [0.5], "gamma": [0.5]}),
                     settings="thesis")
    runs = sampled.run_layouts(spec, 2)
    assert [r.layout.text for r in runs] == [x.text for x in sampled.sample("gridworld", 2)]
    for r in runs:
        assert r.result.env.layout.text == r.layout.text.strip("\n")
        assert r.result.compare["sarsa"].returns.shape == (2, 3)


def test_the_layouts_flag_needs_a_thesis_world(tmp_path, capsys):
    from jaxim.study import main

    path = tmp_path / "mine.txt"
    path.write_text("S..T\n")
    with pytest.raises(SystemExit) as e:
        main(["--layout", str(path), "--rewards", "T=1", "--layouts", "sampled:2",
              "--out", str(tmp_path / "out")])
    assert e.value.code == 2
    assert "--layouts sampled:2 samples one of the thesis's worlds: give --scenario" in \
        capsys.readouterr().err


@pytest.mark.slow
def test_the_study_command_runs_on_sampled_layouts(tmp_path):
    import json

    from jaxim.study import main

    out = tmp_path / "lay"
    assert main(["--scenario", "traps", "--quick", "--layouts", "sampled:2", "--params",
                 "thesis", "--methods", "sarsa", "--out", str(out), "--no-figures",
                 "--quiet"]) == 0
    listed = json.loads((out / "layouts.json").read_text())
    want = sampled.sample("traps", 2)
    assert [x["text"] for x in listed["layouts"]] == [x.text for x in want]
    assert [x["features"] for x in listed["layouts"]] == [x.features for x in want]
    for i in range(2):
        assert (out / f"layout-{i}" / "summary.json").exists()


def test_the_figure_draws_the_measure_the_verdict_rests_on():
    from jaxim.reproduce.verdicts import Condition, judged
    from jaxim.stats import Interval

    ok = Condition("episode", Interval(10.0, 5.0, 15.0, 20), -math.inf, 60.0)
    bad = Condition("final steps", Interval(150.0, 140.0, 160.0, 20), 19.0, 25.5)
    j = judged([ok, bad])
    assert robustness.measure_of(j) == ("final steps", 150.0)  # the contradicted one
    assert robustness.measure_of(judged([ok])) == ("episode", 10.0)
    assert robustness.measure_of(j, "episode") == ("episode", 10.0)
    name, value = robustness.measure_of(judged([ok]), "final steps")
    assert name == "final steps" and math.isnan(value)
