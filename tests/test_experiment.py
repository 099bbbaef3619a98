"""The experiment layer: Setting and its one text form, Sizes, StudySpec, run_study (no files,
the same numbers as the sweep called by hand, every stage timed), the progress lines, the memory
model, and that the parameter study and TDE's epsilon rule exist once."""

import json
import os
import re
import time

import numpy as np
import pytest

import jaxim
from jaxim import budget, engine, sweep, thesis
from jaxim.setting import Setting, setting_text
from jaxim.study import Sizes, StudySpec, run_study, write_study
from jaxim.study import progress as progress_mod
from jaxim.study.select import rank_settings
from jaxim.study.spec import method_grid

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


# ----------------------------------------------------------------------------- Setting
def test_setting_reads_every_shape_and_prints_one_way():
    a = Setting.of({"epsilon": 0.01, "alpha": 0.5, "gamma": 1.0, "source": "parameter study"})
    b = Setting.of((0.01, 0.5, 1.0, "parameter study"))
    assert a == b == Setting.of(a) and a.source == "parameter study"
    assert a.text() == "ε=0.01, α=0.5, γ=1"
    assert a.text(names=True, sep=";") == "epsilon=0.01;alpha=0.5;gamma=1"
    assert a.as_dict() == {"epsilon": 0.01, "alpha": 0.5, "gamma": 1.0,
                           "source": "parameter study"}
    assert Setting.of((0.1, 0.25, 0.75), source="thesis").source == "thesis"
    # a subset, in the thesis's order whatever the mapping's, other axes by their names
    assert setting_text({"gamma": 0.5, "c": -100.0, "epsilon": 0.001}) == "ε=0.001, γ=0.5, c=-100"


@pytest.mark.parametrize("bad, needle", [
    ({"epsilon": 0.1, "alpha": 0.5}, "lacks gamma"),
    ((0.1, 0.5), "got (0.1, 0.5)"),
    ("0.1,0.5,1", "got '0.1,0.5,1'"),
])
def test_a_setting_of_the_wrong_shape_is_refused_naming_it(bad, needle):
    with pytest.raises((ValueError, TypeError), match=re.escape(needle)):
        Setting.of(bad)


# ----------------------------------------------------------------------------- Sizes
def test_sizes_have_the_thesis_and_the_quick_constructors_under_one_set_of_names():
    s = Sizes.thesis("market")
    assert (s.seeds, s.eval_seeds, s.episodes, s.horizon) == (20, 20, 300, 5000)
    assert s.grid == thesis.study_grid()
    assert Sizes.thesis("two-goals").eval_seeds == 50 and Sizes.thesis("gridworld").episodes == 100
    q = Sizes.quick()
    assert set(q.as_dict()) == set(s.as_dict()) == {"seeds", "eval_seeds", "episodes",
                                                   "horizon", "grid"}
    r = q.replace(horizon=7, grid={"alpha": [0.25]})
    assert r.horizon == 7 and r.grid["alpha"] == [0.25] and r.grid["gamma"] == q.grid["gamma"]
    assert q.horizon == 150  # replace copies
    with pytest.raises(ValueError, match="no episodes for world 'mine'"):
        Sizes.thesis("mine")
    assert Sizes.thesis("mine", episodes=40).eval_seeds == thesis.DEFAULT_EVAL_SEEDS


def test_the_report_and_the_study_share_the_sizes():
    from jaxim import study
    from jaxim.reproduce import cli

    assert study.QUICK == Sizes.quick().as_dict()
    for w in thesis.SCENARIOS:
        assert cli.FULL.study(w) == Sizes.thesis(w)
        assert cli.QUICK.study(w) == Sizes.quick().replace(grid={"alpha": [0.5]})


# ----------------------------------------------------------------------------- StudySpec
def _spec(**kw):
    args = dict(world=jaxim.make("gridworld"), name="gridworld", methods=("sarsa",),
                sizes=Sizes.quick().replace(episodes=4, horizon=60, seeds=2, eval_seeds=3,
                                            grid={"alpha": [0.5], "gamma": [0.5, 1.0]}))
    args.update(kw)
    return StudySpec(**args)


@pytest.mark.parametrize("kw, needle", [
    (dict(methods=("sarsa", "bogus")), "'bogus'"),
    (dict(methods=()), "at least one"),
    (dict(settings="mine"), "settings must be one of study, thesis, got 'mine'"),
    (dict(ties="last"), "ties must be 'random' or 'first', got 'last'"),
    (dict(criterion="best"), "unknown selection criterion 'best'"),
    (dict(sizes={"seeds": 2}), "sizes must be a jaxim.study.Sizes"),
])
def test_a_bad_spec_is_refused_before_anything_runs(kw, needle):
    with pytest.raises((ValueError, TypeError), match=re.escape(needle)):
        _spec(**kw)


def test_the_tde_schedule_collapses_the_epsilon_axis_for_every_such_method():
    grid = {"epsilon": [0.01, 0.1], "alpha": [0.5], "gamma": [1.0]}
    for m, method in engine.METHODS.items():
        expect = [thesis.TDE_EPSILON0] if method.schedule == "tde" else [0.01, 0.1]
        assert method_grid(grid, m)["epsilon"] == expect, m
    assert grid["epsilon"] == [0.01, 0.1]  # not changed in place


def test_the_parameter_study_and_the_tde_rule_exist_once():
    """One loop over a study's methods calls the sweep, one place tests TDE's schedule, one
    function formats a setting (the grep of the design's rule)."""
    hits = {"schedule": [], "tde_name": [], "format": []}
    for folder, _, files in os.walk(os.path.join(ROOT, "jaxim")):
        for f in files:
            if not f.endswith(".py"):
                continue
            path = os.path.join(folder, f)
            rel = os.path.relpath(path, ROOT)
            text = open(path, encoding="utf-8").read()
            hits["schedule"] += [rel] * text.count('.schedule == "tde"')
            if rel != os.path.join("jaxim", "thesis.py"):  # its table of published settings
                hits["tde_name"] += [rel] * len(re.findall(r'(method|\bm) == "tde"', text))
            hits["format"] += [rel] * len(re.findall(r"ε=\{[^}]*\}, α=", text))
    assert hits["schedule"] == ["jaxim/study/spec.py"]
    assert hits["tde_name"] == []
    assert hits["format"] == []


# ----------------------------------------------------------------------------- run_study
@pytest.fixture(scope="module")
def studied(tmp_path_factory):
    cwd = os.getcwd()
    here = tmp_path_factory.mktemp("empty")
    os.chdir(here)
    try:
        res = run_study(_spec(), progress=jaxim.study.Progress(quiet=True))
    finally:
        os.chdir(cwd)
    return res, here


def test_run_study_writes_nothing_and_matches_the_sweep_called_by_hand(studied):
    res, here = studied
    assert os.listdir(here) == []
    spec = res.spec
    g = sweep.run_grid(spec.world, "sarsa", **spec.grid("sarsa"), seeds=2, episodes=4,
                       horizon=60, seed=0, c=None, return_q=False)
    for f in ("returns", "steps", "terminal"):
        np.testing.assert_array_equal(getattr(res.grids["sarsa"], f), getattr(g, f), err_msg=f)
    assert res.ranked["sarsa"] == rank_settings(g, spec.world, None, top=5)
    best = rank_settings(g, spec.world, None, top=1)[0]["setting"]
    assert res.chosen["sarsa"] == Setting.of(best, "parameter study")
    s = res.chosen["sarsa"]
    c = sweep.run_grid(spec.world, "sarsa", epsilon=[s.epsilon], alpha=[s.alpha],
                       gamma=[s.gamma], c=[thesis.C], seeds=3, episodes=4, horizon=60, seed=1,
                       return_q=True)
    for f in ("returns", "steps", "terminal", "visits", "q"):
        np.testing.assert_array_equal(getattr(res.compare["sarsa"], f), getattr(c.results, f),
                                      err_msg=f)


def test_every_stage_accounts_for_its_time(studied):
    res, _ = studied
    assert [(t.stage, t.method) for t in res.timings] == [("study", "sarsa"),
                                                         ("compare", "sarsa")]
    study, compare = res.timings
    assert study.agents == 2 * 1 * 2 * 2 and compare.agents == 3
    assert study.agent_steps == res.grids["sarsa"].agent_steps
    assert compare.agent_steps == res.compare["sarsa"].agent_steps
    for t in res.timings:
        assert t.chunks >= 1 and t.reused == 0
        assert 0 <= t.compile_seconds <= t.seconds
        assert t.run_seconds == pytest.approx(t.seconds - t.compile_seconds)
        assert t.lane_steps >= t.agent_steps > 0
        assert t.useful_fraction == pytest.approx(t.agent_steps / t.lane_steps)
    assert res.seconds >= study.seconds + compare.seconds


def test_write_study_writes_the_summary_from_the_result(studied, tmp_path):
    res, _ = studied
    s = write_study(res, str(tmp_path / "o"), figures=False, arguments={"seeds": 2})
    with open(tmp_path / "o" / "summary.json") as f:
        on_disk = json.load(f)
    assert on_disk["arguments"] == {"seeds": 2} and on_disk["seconds"] == s["seconds"]
    assert on_disk["chosen_settings"]["sarsa"] == res.chosen["sarsa"].as_dict()
    assert on_disk["parameter_study"]["sarsa"]["top5"] == json.loads(json.dumps(
        res.ranked["sarsa"]))
    assert [d["stage"] for d in on_disk["stages"]] == ["study", "compare"]
    assert on_disk["stages"][0]["lane_steps"] == res.timings[0].lane_steps
    with np.load(tmp_path / "o" / "arrays.npz") as z:
        np.testing.assert_array_equal(z["compare_sarsa_q"], res.compare["sarsa"].q)


def _fake_grid(calls):
    def run_grid(env, method, *, epsilon, alpha, gamma, seeds, seed, c, episodes, **kw):
        calls.append(dict(method=method, epsilon=list(epsilon), seeds=seeds, seed=seed, c=c,
                          episodes=episodes, **kw))
        axes = {"epsilon": list(epsilon), "alpha": list(alpha), "gamma": list(gamma)}
        if c is not None:
            axes["c"] = list(c)
        axes["seed"] = list(range(seeds))
        n = int(np.prod([len(v) for v in axes.values()]))
        rng = np.random.default_rng(len(calls))
        res = engine.Results(
            returns=rng.normal(size=(n, episodes)), intrinsic=np.zeros((n, episodes)),
            steps=rng.integers(1, 50, (n, episodes)),
            terminal=rng.integers(-1, env.num_terminals, (n, episodes)),
            epsilon=np.zeros((n, episodes)), relocations=np.zeros((n, episodes), int),
            visits=np.zeros((n, env.num_states), int),
            last_visit=np.zeros((n, env.num_states), int), q=None,
            useful_steps=10 * n, lane_steps=20 * n)
        return sweep.GridResult(axes=axes, results=res, method=method)
    return run_grid


def test_run_study_passes_the_spec_to_every_grid_and_tde_studies_one_epsilon():
    calls = []
    spec = _spec(methods=("sarsa", "tde"), seed=7, theta=4, tau=0.3, band=1.0, beta=0.2,
                 ties="first", c=-50.0)
    res = run_study(spec, progress=jaxim.study.Progress(quiet=True), run_grid=_fake_grid(calls))
    assert [(k["method"], k["seed"], k["c"]) for k in calls] == [
        ("sarsa", 7, None), ("tde", 7, None), ("sarsa", 8, [-50.0]), ("tde", 8, [-50.0])]
    assert calls[1]["epsilon"] == [thesis.TDE_EPSILON0]
    assert calls[0]["epsilon"] == spec.sizes.grid["epsilon"]
    for k in calls:
        assert (k["theta"], k["tau"], k["band"], k["beta"], k["random_ties"]) == (
            4, 0.3, 1.0, 0.2, False)
        assert k["max_batch"] == budget.default_max_batch(spec.world, 4)
    assert [k["seeds"] for k in calls] == [2, 2, 3, 3]
    assert res.timings[0].useful_fraction == 0.5
    # the steps run (the grid's useful steps), not the steps of its rows, which hold copies of
    # the alpha = 0 agents: the stage's rate and useful fraction are of the work done
    first = res.timings[0]
    assert first.agent_steps == 10 * first.agents != int(res.grids["sarsa"].results.agent_steps)
    assert first.agent_steps / first.lane_steps == first.useful_fraction
    only = run_study(spec, progress=jaxim.study.Progress(quiet=True), compare=False,
                     run_grid=_fake_grid([]))
    assert only.compare == {} and set(only.chosen) == {"sarsa", "tde"}


def test_thesis_settings_skip_the_parameter_study():
    calls = []
    spec = _spec(world=jaxim.make("traps"), name="traps", methods=("sarsa", "im"),
                 settings="thesis")
    res = run_study(spec, progress=jaxim.study.Progress(quiet=True), run_grid=_fake_grid(calls))
    assert res.grids == {} and [k["seed"] for k in calls] == [1, 1]
    for m in ("sarsa", "im"):
        assert res.chosen[m] == Setting.of(thesis.published_setting("traps", m))
        assert calls[("sarsa", "im").index(m)]["epsilon"] == [res.chosen[m].epsilon]


# ----------------------------------------------------------------------------- progress
def test_compile_seconds_counts_only_compile_events_in_the_window():
    t = time.perf_counter()
    progress_mod._listen("/jax/core/compile/jaxpr_trace_duration", 0.25)
    progress_mod._listen("/jax/some/other/event", 9.0)
    assert progress_mod.compile_seconds(t) == pytest.approx(0.25)
    assert progress_mod.compile_seconds(time.perf_counter() + 1) == 0


# ----------------------------------------------------------------------------- memory model
def test_default_max_batch_is_the_budget_model_of_one_call():
    env = jaxim.make("market")
    per_agent = env.num_states * env.num_actions * 4 + 300 * 6 * 4 + env.num_states * 2 * 4
    assert budget.per_agent_bytes(env, 300, True) == per_agent
    assert budget.default_max_batch(env, 300) == 10**9 // (per_agent + 4096)
    assert budget.default_max_batch(env, 10**7) == 64  # never fewer than 64


def test_the_study_package_imports_in_one_direction():
    """No circle among the study's modules (imports inside functions included): the command
    line builds a spec and calls the pipeline; nothing below imports the command line."""
    import ast

    folder = os.path.join(ROOT, "jaxim", "study")
    graph = {}
    for f in os.listdir(folder):
        if f.endswith(".py"):
            tree = ast.parse(open(os.path.join(folder, f), encoding="utf-8").read())
            graph[f[:-3]] = {n.module.split(".")[0] for n in ast.walk(tree)
                             if isinstance(n, ast.ImportFrom) and n.level == 1 and n.module}
    del graph["__init__"], graph["__main__"]

    def reach(start):
        seen, todo = set(), [start]
        while todo:
            for nxt in graph.get(todo.pop(), ()):
                if nxt not in seen:
                    seen.add(nxt)
                    todo.append(nxt)
        return seen

    circles = sorted(m for m in graph if m in reach(m))
    assert circles == []
    assert "cli" not in set().union(*(reach(m) for m in graph if m != "cli"))


def test_the_stage_table_shows_compile_apart_and_sums_the_stages():
    from jaxim.study.summary import format_stages

    stages = [dict(stage="study", method="im", agents=40, chunks=2, reused=1,
                   compile_seconds=3.0, run_seconds=2.0, agent_steps=4_000_000,
                   lane_steps=5_000_000),
              dict(stage="compare", method="im", agents=20, chunks=1, reused=0,
                   compile_seconds=0.0, run_seconds=0.0, agent_steps=0, lane_steps=0)]
    lines = format_stages(stages).splitlines()
    study, compare, total = lines[2:]
    assert study.split() == ["study", "im", "40", "(0)", "2", "(1)", "3.0", "2.0", "4,000,000",
                             "2", "0.80"]
    assert compare.split()[-2:] == ["-", "-"]  # no run time, no lanes: no rate, no fraction
    assert total.split() == ["all", "60", "(0)", "3", "(1)", "3.0", "2.0", "4,000,000", "2",
                             "0.80"]
