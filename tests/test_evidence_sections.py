"""jaxim.reproduce.picks and .robustness: the chosen-vs-thesis table, the aggregate across worlds
and the robustness checks, on the recording fake runner of test_reproduce."""

import numpy as np
import pytest

from jaxim import stats, thesis
from jaxim.reproduce import picks, robustness
from jaxim.reproduce import runner as runner_mod
from jaxim.reproduce.verdicts import CONTRADICTED as NOT
from jaxim.reproduce.verdicts import INCONCLUSIVE as PARTLY
from jaxim.reproduce.verdicts import REPRODUCED
from jaxim.reproduce.findings import FINDINGS
from jaxim.study import layouts as sampled
from test_reproduce import FakeRunner, _settings, _sizes

WORLDS_OF = {f.key: f.worlds for f in FINDINGS}


def test_is_worse_at_its_edges():
    iv = stats.Interval
    assert picks.is_worse(iv(-2.0, -3.0, -0.1, 20), +1)  # less of a good thing
    assert not picks.is_worse(iv(-2.0, -3.0, 0.0, 20), +1)  # touches 0: no evidence
    assert picks.is_worse(iv(5.0, 0.1, 9.0, 20), -1)  # more steps
    assert not picks.is_worse(iv(5.0, -0.1, 9.0, 20), -1)
    assert picks.is_worse(iv(-1.0, -1.0, -1.0, 20), +1)  # constant: by its sign
    assert not picks.is_worse(iv(0.0, 0.0, 0.0, 20), +1)


def test_verdict_names_the_worse_measures_and_the_trade():
    iv = stats.Interval
    worse_steps, better_return = iv(50.0, 10.0, 90.0, 20), iv(2.0, 0.5, 3.5, 20)
    inside = iv(0.1, -0.2, 0.4, 20)
    assert picks.is_better(better_return, +1) and not picks.is_better(inside, +1)
    assert picks.is_better(iv(-5.0, -9.0, -1.0, 20), -1)  # fewer steps
    # an interval that allows a worse value is "at least as good" only within a margin
    assert (picks._verdict({"final return": (inside, +1), "final steps": (inside, -1)},
                           margins={"final return": 0.3, "final steps": 0.5})
            == "at least as good on every measure (within its non-inferiority margin)")
    v = picks._verdict({"final return": (inside, +1)}, margins={"final return": 0.2})
    assert v.startswith("**undecided**: final return 0.1 [-0.2, 0.4] (n = 20) allows up to "
                        "0.20 worse (margin 0.20)")  # at the margin's edge: undecided
    v = picks._verdict({"final steps": (inside, -1)}, margins={"final steps": 0.3})
    assert "allows up to 0.40 worse" in v  # more steps is worse: the upper bound
    assert picks._verdict({"final return": (better_return, +1)}) == \
        "at least as good on every measure"  # the whole interval better: no margin needed
    v = picks._verdict({"final return": (better_return, +1), "final steps": (worse_steps, -1),
                        "final time-outs": (inside, -1)}, margins={"final time-outs": 0.5})
    assert v.startswith("**worse**: final steps 50")
    assert "traded for: final return 2.0" in v and "time-outs" not in v
    v = picks._verdict({"final steps": (worse_steps, -1), "final return": (inside, +1)})
    assert "traded for: no measure better" in v
    crit_better, crit_inside = iv(0.05, 0.01, 0.09, 20), iv(0.02, -0.01, 0.05, 20)
    v = picks._verdict({"final steps": (worse_steps, -1)}, ("efficient-rate", crit_better))
    assert v.endswith("only the criterion's score, efficient-rate 0.05 [0.01, 0.09] (n = 20)")
    v = picks._verdict({"final steps": (worse_steps, -1)}, ("efficient-rate", crit_inside))
    assert "nothing:" in v and "winner's curse" in v
    v = picks._verdict({"final steps": (worse_steps, -1), "final return": (better_return, +1)},
                       ("efficient-rate", crit_inside))
    assert "traded for: final return 2.0" in v and "criterion" not in v


def test_robust_text():
    assert robustness.robust_text(REPRODUCED, {"a": REPRODUCED, "b": REPRODUCED}) == "yes"
    t = robustness.robust_text(REPRODUCED, {"a": REPRODUCED, "b": PARTLY, "c": None})
    assert t == "no — b: inconclusive"
    assert robustness.robust_text(NOT, {"a": None}) == "not re-run (study arrays)"


def test_check_runner_runs_the_sampled_layouts_and_the_doubled_seeds():
    sizes = _sizes(trim=False)
    fake = FakeRunner(sizes)
    cks = robustness.checks(fake, sizes)
    assert [c[0] for c in cks] == ["8 fresh seeds", "float32"]  # twice 4
    texts = {w: sampled.sample(w, 1)[0].text for w in ("traps", "market")}
    lay = robustness.CheckRunner(fake, texts=texts, tag="sampled layout 1")
    s = thesis.published_setting("traps", "sarsa")
    lay.one("traps", "sarsa", s)
    assert fake.requests[-1][10] == (("layout", texts["traps"]),)
    assert lay.env("market").layout.text == sampled.make_layout("market",
                                                                texts["market"]).layout.text
    assert lay.env("gridworld").layout.text == fake.env("gridworld").layout.text  # not sampled
    cks = [None, None] + cks
    _, _, dbl = cks[2]
    dbl.one("traps", "sarsa", s)
    assert fake.requests[-1][6] == 2 * fake.seeds_for("traps") and fake.requests[-1][10] == ()
    assert ("precision", "float32") not in fake.requests[-1][11]
    # fresh seeds: a base seed that neither the comparisons nor the parameter study use
    assert fake.requests[-1][7] == robustness.FRESH_SEED
    assert robustness.FRESH_SEED not in (runner_mod.COMPARISON_SEED, runner_mod.STUDY_SEED)
    from jaxim.sweep import agent_seeds
    fresh = set(agent_seeds(robustness.FRESH_SEED, 200).tolist())
    assert not fresh & set(agent_seeds(runner_mod.COMPARISON_SEED, 200).tolist())
    assert not fresh & set(agent_seeds(runner_mod.STUDY_SEED, 200).tolist())
    _, _, f32 = cks[3]
    f32.one("traps", "sarsa", s)  # the report's own run, but in float32
    assert fake.requests[-1][6] == fake.seeds_for("traps") and fake.requests[-1][10] == ()
    assert fake.requests[-1][7] == runner_mod.COMPARISON_SEED
    assert ("precision", "float32") in fake.requests[-1][11]
    f32.grid("market", "sarsa", [0.1], [0.5], [0.5], 2)
    assert ("precision", "float32") in fake.requests[-1][11]


def test_robustness_judges_every_finding_under_every_check(tmp_path):
    sizes = _sizes()  # trim: the first grid world's first variant only
    fake = FakeRunner(sizes)
    traps_study = (np.random.default_rng(9).normal(size=(2, 1, 2, 2, 40)),
                   {"epsilon": [0.01, 0.1], "alpha": [0.5], "gamma": [0.5, 1.0], "seed": [0, 1]})
    from jaxim import reproduce as rp

    results = rp.run_findings(fake, _settings(), traps_study, sizes, fig=None)
    rob = robustness.run_robustness(fake, _settings(), traps_study, sizes, results)
    assert list(rob.described) == ["8 fresh seeds", "float32"]  # twice 4 seeds
    for f in results:
        for label in f.judgements:
            per = rob.verdicts[f.key][label]
            assert set(per) == set(rob.described)
            assert all((v is None) == (f.key in ("F3c", "F4b", "F5d")) for v in per.values())
    assert any("smallest detectable difference" in line for line in rob.seeds_note)
    # the layouts re-ran the first grid world on its sampled layouts (trim), nothing else
    varied = {k[0] for k in fake.requests if k[10]}
    assert varied == {"gridworld"}
    laid = {dict(k[10])["layout"] for k in fake.requests if k[10]}
    assert laid == {x.text for x in sampled.sample("gridworld", sizes.layouts)}
    for f in results:
        for label in f.judgements:
            share = rob.layouts[f.key][label]
            assert (share is None) == (f.key in ("F3c", "F4b", "F5d")
                                       or "gridworld" not in WORLDS_OF[f.key])
            if share is not None:
                assert share.n == sizes.layouts and share.main == f.judgements[label].verdict
    # and the float32 check the first grid world only (trim), every finding there again
    wide = {k[0] for k in fake.requests if ("precision", "float32") in k[11]}
    assert wide == {"gridworld"}


def test_picks_and_aggregate_sections_render(tmp_path):
    sizes = _sizes()
    fake = FakeRunner(sizes)
    lines = picks.picks_section(fake, _settings(), sizes)
    text = "\n".join(lines)
    for scen in thesis.SCENARIOS:
        for m in thesis.METHODS_BY_SCENARIO[scen]:
            assert f"| {m.upper()} chosen |" in text and f"| {m.upper()} thesis |" in text
    assert "relocations" in text
    assert text.count("at least as good on every") + text.count("| **worse**") + text.count(
        "| **undecided**") + text.count("same setting | same setting") == sum(len(thesis.METHODS_BY_SCENARIO[w])
                                              for w in thesis.SCENARIOS)
    agg = picks.aggregate_section(fake, _settings(), sizes, lambda n: str(tmp_path / n))
    agg_text = "\n".join(agg)
    iqm_rows = [ln for ln in agg if ln.startswith("| CPM |")]
    assert len(iqm_rows) == 2 and "(n = " in iqm_rows[0] and "Holm" in agg_text
    pairs = [ln for ln in agg if ln.startswith("| SARSA | ") and ln.count("|") == 6]
    assert len(pairs) == 8  # 4 pairs with SARSA per source
    assert all(ln.rstrip(" |").rsplit("| ", 1)[1] in
               ("X better", "Y better", "negligible", "inconclusive") for ln in pairs), pairs
    assert "each weighted equally" in agg_text and "pooled" not in agg_text.lower()
    assert (tmp_path / "aggregate_profiles.png").stat().st_size > 1000


def test_picks_show_the_alternative_criterions_pick_where_the_study_ran_here():
    from jaxim.reproduce import runner as runner_mod
    from jaxim.study import best_setting

    sizes = _sizes()
    fake = FakeRunner(sizes)
    settings = _settings()
    for scen in thesis.SCENARIOS:  # the study's own picks, as choose_settings runs and keeps them
        methods = list(thesis.METHODS_BY_SCENARIO[scen])
        fake.studies[scen] = runner_mod._study_run(fake, sizes, scen, methods)
        for m in methods:
            g = picks._study(fake, sizes, settings, scen, m)
            b, _, _ = best_setting(g, fake.env(scen))
            settings[scen]["study"][m] = (b["epsilon"], b["alpha"], b["gamma"],
                                          "parameter study here (test)")
    text = "\n".join(picks.picks_section(fake, settings, sizes))
    n_methods = sum(len(thesis.METHODS_BY_SCENARIO[w]) for w in thesis.SCENARIOS)
    assert (text.count(f"({picks.ALTERNATIVE} picks the same)")
            + text.count(f"{picks.ALTERNATIVE}'s pick |")) == n_methods
    assert "from results/" not in text
    assert runner_mod.STUDY_SEED in {k[7] for k in fake.requests}


def test_differing_lists_the_verdicts_each_check_changes():
    from types import SimpleNamespace as NS
    fs = [NS(key="F1", judgements={"thesis": NS(verdict=REPRODUCED), "study": NS(verdict=NOT)}),
          NS(key="F3c", judgements={"arrays": NS(verdict=REPRODUCED)})]
    rob = robustness.Robustness(
        {"F1": {"thesis": {"a": REPRODUCED, "b": PARTLY}, "study": {"a": PARTLY, "b": NOT}},
         "F3c": {"arrays": {"a": None, "b": None}}},
        {"a": "layouts", "b": "float64"}, [])
    d = robustness.differing(fs, rob)
    assert d == {"a": [f"F1 (study): {NOT} → {PARTLY}"], "b": [f"F1 (thesis): {REPRODUCED} → {PARTLY}"]}
    rob.verdicts["F1"]["thesis"]["b"] = REPRODUCED
    assert robustness.differing(fs, rob)["b"] == []


def test_a_pick_is_scored_on_fresh_seeds_by_the_criterion_that_picked_it(monkeypatch):
    from jaxim.study import select
    seen = []

    def spy(res, env, name=None):
        seen.append(name)
        return select.run_scores(res, env, name)

    monkeypatch.setattr(picks, "run_scores", spy)
    fake = FakeRunner(_sizes())
    env = fake.env("two-goals")
    th, other = thesis.published_setting("two-goals", "sarsa"), (0.05, 0.25, 0.75, "test")
    r_th = fake.one("two-goals", "sarsa", th, label="thesis")
    names = picks._measures(env)
    for label, want in ((f"{picks.ALTERNATIVE}'s pick", picks.ALTERNATIVE),
                        ("chosen", select.DEFAULT_CRITERION)):
        seen.clear()
        row = picks._row(fake, env, "two-goals", "sarsa", names, label, other, "", th, r_th)
        assert seen == [want, want]  # the pick's runs and the thesis's, by one criterion
        assert (f"| {picks.ALTERNATIVE} " in row) == (want == picks.ALTERNATIVE)


def test_a_return_interval_never_reaches_beyond_the_worlds_largest_reward():
    import jaxim

    env = jaxim.make("gridworld")
    top = float(np.max(env.terminal_rewards))
    x = np.full(20, top)
    x[0] = top - 0.5  # a mean just under the largest return: Student-t alone would pass it
    iv = picks.MEASURES["final return"][1](x, env)
    assert iv.high == top and iv.low < iv.value < top


def test_an_interpolated_episode_bound_rounds_to_the_nearest_episode():
    from jaxim.reproduce.verdicts import fmt_ci_ep, fmt_ep

    assert fmt_ep(71.975) == "72" and fmt_ep(71.4) == "71" and fmt_ep(None) == "never"
    assert fmt_ci_ep((71.975, 80.2)) == "[72, 80]"
