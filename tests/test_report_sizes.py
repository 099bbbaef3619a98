"""The report's sizes: one jaxim.study.Sizes per world, the same numbers as the thesis's and the
quick study's, set by the study's flags with the study's meanings, checked where parsed (parse
only, nothing runs)."""

import dataclasses
import os

import pytest

from jaxim import thesis
from jaxim.reproduce import cli, writer
from jaxim.reproduce.sizes import ReportSizes
from jaxim.study import args as study_args
from jaxim.study.spec import Sizes, sizes_from_args

#: The report's sizes written out as plain numbers, the reference the typed sizes must equal (the
#: full and the quick report run exactly these runs): the comparisons' eval seeds (the market's
#: apart), the parameter study's seeds and horizon, the horizon, episodes per world, the
#: sensitivity seeds, bands, trimming and grid (None: the thesis's appendix grid).
REF_FULL = dict(eval_seeds=50, market_eval_seeds=20, seeds=20, study_horizon=5000, horizon=5000,
                episodes={"gridworld": 100, "two-goals": 200, "traps": 200, "relocating": 200,
                          "market": 300},
                sens_seeds=20, bands=(0.0, 2.0, 5.0), trim=False, grid=None, more_seeds=4)
REF_QUICK = dict(eval_seeds=3, market_eval_seeds=3, seeds=2, study_horizon=150, horizon=150,
                 episodes={w: 8 for w in thesis.SCENARIOS}, sens_seeds=2, bands=(0.0, 5.0),
                 trim=True, grid=dict(epsilon=[0.01, 0.1], alpha=[0.5], gamma=[0.5, 1.0]),
                 more_seeds=1)


@pytest.mark.parametrize("sizes, ref", [(cli.FULL, REF_FULL), (cli.QUICK, REF_QUICK),
                                        (ReportSizes.thesis(), REF_FULL),
                                        (ReportSizes.quick(), REF_QUICK)])
def test_the_report_sizes_are_the_same_numbers_in_every_world(sizes, ref):
    grid = thesis.study_grid() if ref["grid"] is None else ref["grid"]
    assert list(sizes.worlds) == list(thesis.SCENARIOS)
    for w in thesis.SCENARIOS:
        s, study = sizes.of(w), sizes.study(w)
        assert s.eval_seeds == ref["market_eval_seeds" if w == "market" else "eval_seeds"], w
        assert (s.episodes, s.horizon, s.seeds) == (ref["episodes"][w], ref["horizon"],
                                                    ref["seeds"]), w
        assert (study.seeds, study.horizon, study.episodes, study.grid) == (
            ref["seeds"], ref["study_horizon"], ref["episodes"][w], grid), w
    assert (sizes.sens_seeds, sizes.bands, sizes.trim) == (ref["sens_seeds"], ref["bands"],
                                                           ref["trim"])
    # an inconclusive verdict is judged again on up to more_seeds x the eval seeds
    assert sizes.more_seeds == ref["more_seeds"]
    for w in thesis.SCENARIOS:
        assert sizes.seed_cap(w) == ref["more_seeds"] * sizes.of(w).eval_seeds
    assert sizes.replace(eval_seeds=10).seed_cap("traps") == 10 * ref["more_seeds"]


def test_report_sizes_refuse_what_they_cannot_run():
    q = ReportSizes.quick()
    with pytest.raises(ValueError, match="worlds must name exactly gridworld"):
        ReportSizes(worlds={"gridworld": Sizes.quick()}, sens_seeds=2, bands=(0.0,))
    with pytest.raises(TypeError, match=r"worlds\['market'\] must be a jaxim.study.Sizes"):
        dataclasses.replace(q, worlds={**q.worlds, "market": {"seeds": 2}})
    with pytest.raises(ValueError, match=r"worlds\['traps'\].eval_seeds must be a positive "
                       "integer, got 0"):
        dataclasses.replace(q, worlds={**q.worlds, "traps": q.of("traps").replace(eval_seeds=0)})
    with pytest.raises(ValueError, match=r"worlds\['market'\].horizon must be a positive integer"):
        dataclasses.replace(q, worlds={**q.worlds, "market": q.of("market").replace(horizon=2.5)})
    with pytest.raises(TypeError):  # the worlds cannot change under the report
        q.worlds["market"] = Sizes.quick()
    with pytest.raises(ValueError, match="sens_seeds must be a positive integer, got 0"):
        dataclasses.replace(q, sens_seeds=0)
    with pytest.raises(ValueError, match="study_horizon must be a positive integer, got -3"):
        q.replace(study_horizon=-3)
    with pytest.raises(ValueError, match="no sizes for world 'mine'"):
        q.of("mine")
    with pytest.raises(ValueError, match="more_seeds must be a positive integer, got 0"):
        dataclasses.replace(q, more_seeds=0)


# ----------------------------------------------------------------------------- the flags
def _parsed(*argv):
    return cli.sizes_from_args(cli.build_parser().parse_args(list(argv)))


#: The report's flags and the study's that mean the same (``--study-seeds``: the study's
#: ``--seeds``, seeds per setting of the parameter study).
SAME = {"--study-seeds": "--seeds", "--eval-seeds": "--eval-seeds", "--horizon": "--horizon",
        "--quick": "--quick"}


@pytest.mark.parametrize("flags", [[], ["--study-seeds", "7"], ["--eval-seeds", "9"],
                                   ["--horizon", "300"], ["--study-seeds", "3", "--horizon", "40"],
                                   ["--quick"], ["--quick", "--study-seeds", "5", "--eval-seeds",
                                                 "6"]])
def test_each_world_gets_what_the_study_gets_from_the_same_flags(flags):
    sizes, _ = _parsed(*flags)
    for w in thesis.SCENARIOS:
        study_flags = [SAME.get(f, f) for f in flags]
        args = study_args.build_parser().parse_args(["--scenario", w, *study_flags])
        study, _ = sizes_from_args(args, episodes=thesis.EPISODES[w],
                                   eval_seeds=thesis.EVAL_SEEDS[w])
        got = sizes.of(w)
        assert (got.seeds, got.eval_seeds, got.episodes, got.horizon) == (
            study.seeds, study.eval_seeds, study.episodes, study.horizon), (w, flags)
        assert sizes.study(w) == got  # no --study-horizon: the study runs at the world's sizes
        if "--quick" not in flags:  # --quick's report grid has one alpha (fewer compiles)
            assert got.grid == study.grid


def test_study_seeds_is_the_parameter_study_and_eval_seeds_the_comparisons():
    sizes, notes = _parsed("--study-seeds", "7")
    assert [sizes.study(w).seeds for w in thesis.SCENARIOS] == [7] * 5
    assert [sizes.of(w).eval_seeds for w in thesis.SCENARIOS] == [50, 50, 50, 50, 20]
    assert notes == []
    sizes, notes = _parsed("--eval-seeds", "9")
    assert [sizes.of(w).eval_seeds for w in thesis.SCENARIOS] == [9] * 5
    assert [sizes.study(w).seeds for w in thesis.SCENARIOS] == [20] * 5 and notes == []
    sizes, _ = _parsed("--eval-seeds", "9", "--market-eval-seeds", "4")
    assert [sizes.of(w).eval_seeds for w in thesis.SCENARIOS] == [9, 9, 9, 9, 4]
    sizes, _ = _parsed("--market-eval-seeds", "4")
    assert [sizes.of(w).eval_seeds for w in thesis.SCENARIOS] == [50, 50, 50, 50, 4]


def test_horizons_and_the_reports_own_counts():
    sizes, _ = _parsed("--horizon", "300", "--study-horizon", "100", "--sens-seeds", "5")
    assert [sizes.of(w).horizon for w in thesis.SCENARIOS] == [300] * 5
    assert [sizes.study(w).horizon for w in thesis.SCENARIOS] == [100] * 5
    assert sizes.sens_seeds == 5 and sizes.of("market").eval_seeds == 20
    sizes, notes = _parsed("--quick", "--sens-seeds", "4", "--study-horizon", "60")
    assert (sizes.sens_seeds, sizes.study("traps").horizon, sizes.of("traps").horizon) == (4, 60,
                                                                                         150)
    assert sizes.trim and notes == ["--quick with explicit --study-horizon, --sens-seeds: the "
                                    "explicit values win"]


def test_the_help_names_the_studys_flag_for_each_count():
    helps = {a.dest: a.help for a in cli.build_parser()._actions}
    assert "parameter study" in helps["study_seeds"] and "jaxim.study --seeds" in helps[
        "study_seeds"]
    assert "comparisons" in helps["eval_seeds"] and "jaxim.study --eval-seeds" in helps[
        "eval_seeds"]
    assert "jaxim.study --horizon" in helps["horizon"]
    study = {a.dest: a.help for a in study_args.build_parser()._actions}
    assert "parameter study" in study["seeds"] and "comparison" in study["eval_seeds"]


@pytest.mark.parametrize("flag", ["--study-seeds", "--eval-seeds", "--market-eval-seeds",
                                  "--horizon", "--study-horizon", "--sens-seeds"])
@pytest.mark.parametrize("value, why", [("0", "got 0"), ("-2", "got -2"), ("x", "got 'x'"),
                                        (str(2**31), "up to 2**31 - 1")])
def test_a_bad_size_is_refused_naming_its_flag(flag, value, why, capsys):
    with pytest.raises(SystemExit) as e:
        cli.main([flag, value, "--out", "/nonexistent/never"])
    err = capsys.readouterr().err
    assert e.value.code == 2 and f"argument {flag}: expected a positive integer" in err, err
    assert why in err


@pytest.mark.parametrize("argv, now", [
    (["--seeds", "5"], "comparisons' seeds per method are --eval-seeds"),
    (["--seeds", "5"], "seeds per setting --study-seeds"),
    (["--quick", "--seeds=5"], "are --eval-seeds"),
    (["--seeds"], "are --eval-seeds"),
    (["--market-seeds", "5"], "are --market-eval-seeds")])
def test_a_flag_whose_meaning_differs_from_the_studys_is_refused_naming_the_new_ones(argv, now,
                                                                                     capsys):
    with pytest.raises(SystemExit) as e:
        cli.main([*argv, "--out", "/nonexistent/never"])
    err = capsys.readouterr().err
    flag = argv[-1].split("=")[0] if argv[-1].startswith("--") else argv[-2].split("=")[0]
    assert e.value.code == 2 and f"{flag} is not an option of the report" in err, err
    assert now in err, err
    assert not os.path.exists("/nonexistent/never")


# ----------------------------------------------------------------------------- the report text
#: The section *Sizes and seeds* at the thesis's sizes (as docs/reproduction.md has it) and at
#: --quick's, written out: a report of the same sizes reads the same.
FULL_SECTION = [
    "| comparison seeds | 50 per method (20 on the market, as Fig 4.5); base seed 1 for every "
    "method and setting, so seed i is the same random stream everywhere and comparisons pair "
    "runs by seed |",
    "| sensitivity / count / two-goals c-sweep seeds | 20 |",
    "| episodes | gridworld 100, two-goals 200, traps 200, relocating 200, market 300 |",
    "| horizon | 5000 steps (comparisons, sensitivity, future work) |",
    "| parameter study | 20 seed(s) per setting (base seed 0), horizon 5000, grid epsilon "
    "{0.0001, 0.001, 0.01, 0.05, 0.1, 0.5} × alpha {0, 0.25, 0.5, 0.75, 1} × gamma {0, 0.25, "
    "0.5, 0.75, 1} (TDE: α × γ) |"]
#: The rows after *best setting*: the seed cap, the sampled layouts, the precision.
FULL_CHECKS = [
    "| inconclusive verdicts | judged again on up to 4x the comparison seeds (the same base "
    "seed: the first runs are the report's own), both n printed |",
    "| sampled layouts | 20 per world (gridworld, two-goals, traps, relocating, market), drawn "
    "from the thesis's sentences (seed 0), every finding but those read from the study's "
    "arrays judged on each at the compared settings and the comparison seeds |",
    "| precision | float64 for every run (the precision of record); float32 as a robustness "
    "check |"]
QUICK_CHECKS = ["| inconclusive verdicts | not judged again on more seeds |",
                "| sampled layouts | 2 of the gridworld alone, drawn from the thesis's sentences "
                "(seed 0), every finding but those read from the study's arrays judged on each "
                "at the compared settings and the comparison seeds |"]
QUICK_SECTION = [
    "| comparison seeds | 3 per method (3 on the market, as Fig 4.5); base seed 1 for every "
    "method and setting, so seed i is the same random stream everywhere and comparisons pair "
    "runs by seed |",
    "| sensitivity / count / two-goals c-sweep seeds | 2 |",
    "| episodes | gridworld 8, two-goals 8, traps 8, relocating 8, market 8 |",
    "| horizon | 150 steps (comparisons, sensitivity, future work) |",
    '| parameter study | 2 seed(s) per setting (base seed 0), horizon 150, grid {"epsilon": '
    '[0.01, 0.1], "alpha": [0.5], "gamma": [0.5, 1.0]} |',
    "The parameter study is smaller than the comparisons' sizes (the thesis: 20 seeds, horizon "
    "5000): 2 seed(s), horizon 150."]


def _section(sizes, *flags):
    return writer._sizes(sizes, cli.build_parser().parse_args(list(flags)))


def test_the_sizes_section_reads_as_the_committed_report():
    full = _section(cli.FULL)
    assert full[4:9] == FULL_SECTION and not any("smaller" in line for line in full)
    with open(os.path.join(os.path.dirname(__file__), "..", "docs", "reproduction.md")) as f:
        committed = f.read()
    assert full[10:13] == FULL_CHECKS
    for line in FULL_SECTION + FULL_CHECKS:  # the committed report ran at the thesis's sizes
        assert line in committed, line
    quick = _section(cli.QUICK, "--quick")
    assert quick[4:9] == QUICK_SECTION[:5] and QUICK_SECTION[5] in quick
    assert quick[10:12] == QUICK_CHECKS


def test_the_sizes_section_follows_the_flags():
    sizes, _ = _parsed("--study-seeds", "5", "--study-horizon", "100", "--eval-seeds", "7",
                       "--market-eval-seeds", "4", "--sens-seeds", "3")
    text = "\n".join(_section(sizes, "--use-study-results"))
    assert "| comparison seeds | 7 per method (4 on the market, as Fig 4.5);" in text
    assert "| sensitivity / count / two-goals c-sweep seeds | 3 |" in text
    assert "| parameter study | 5 seed(s) per setting (base seed 0), horizon 100, grid" in text
    assert "(--use-study-results) |" in text
    assert "(the thesis: 20 seeds, horizon 5000): 5 seed(s), horizon 100." in text
    market = dataclasses.replace(sizes, worlds={**sizes.worlds,
                                                "market": sizes.of("market").replace(horizon=900)})
    text = "\n".join(_section(market))
    assert "| horizon | 5000 (market 900) steps" in text
    assert "| comparison seeds | 7 per method (4 on the market" in text


def test_the_layouts_flag_sets_the_sampled_layouts_per_world():
    from jaxim.reproduce import cli

    p = cli.build_parser()
    assert cli.sizes_from_args(p.parse_args([]))[0].layouts == cli.FULL.layouts
    assert cli.sizes_from_args(p.parse_args(["--layouts", "5"]))[0].layouts == 5
    sizes, notes = cli.sizes_from_args(p.parse_args(["--quick", "--layouts", "3"]))
    assert sizes.layouts == 3 and any("--layouts" in n for n in notes)
    with pytest.raises(SystemExit):
        p.parse_args(["--layouts", "0"])
