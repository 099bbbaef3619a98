"""The benchmark: its baselines do the engine's work, its one command prints
a table whose every row is there and whose ratios and verdicts follow from its own numbers.

* The NumPy and numba loops use other random generators than the engine, so they cannot agree
  bit for bit; they must agree in distribution. Over a few hundred seeds the mean episode length
  and return per block of episodes must lie within 4 standard errors (of the difference) of the
  engine's: a rule difference (e.g. first-index instead of random tie-breaking) is many tens of
  standard errors off, so the benchmark compares equal work (SARSA, and SARSA + IM).
* The all-core numba loops (``prange``, one process per core) give exactly the serial loop's
  numbers, random draws included; with no random number involved all loops equal the engine.
* ``python -m benchmarks.throughput --quick`` runs in a subprocess (started first, so it overlaps
  the other tests): its printed table has every comparison row, each printed ratio is the
  quotient of the printed rates, every verdict follows from its figure and bound.
"""

from __future__ import annotations

import json
import math
import os
import re
import subprocess
import sys

import numpy as np
import pytest

import jaxim
from jaxim import engine, thesis
from jaxim.sweep import grid_params
from benchmarks import harness, report, throughput, workloads
from benchmarks.baselines import numba_loop, numpy_loop

pytestmark = pytest.mark.early(9)

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))

# A small world where SARSA visibly learns within 20 episodes and early episodes often time out
# (so the truncation rule matters): 4 x 8, a wall between S and T.
SMALL = """
S..#....
...#....
...#..T.
........
"""
QUICK_ARGS = ["--quick", "--quiet", "--methods-rows", "--worlds", "gridworld,market",
              "--methods", "sarsa,im", "--numpy"]


@pytest.fixture(scope="module", autouse=True)
def quick_run(request, tmp_path_factory):
    """Start the --quick benchmark at once (when a selected test uses it), so that it overlaps
    the other tests; the report tests collect it."""
    if not any("quick_run" in getattr(item, "fixturenames", ()) for item in
               request.session.items if item.module is request.module):
        yield None
        return
    out = tmp_path_factory.mktemp("bench") / "quick.json"
    proc = subprocess.Popen([sys.executable, "-m", "benchmarks.throughput", *QUICK_ARGS,
                             "--out", str(out)], cwd=ROOT, env=harness.worker_env(),
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    state = {}

    def collect():
        if not state:
            try:
                log, _ = proc.communicate(timeout=300)
            except subprocess.TimeoutExpired:
                proc.kill()
                raise
            assert proc.returncode == 0, log[-3000:]
            state.update(log=log, report=json.loads(out.read_text()), path=out)
        return state

    yield collect
    if proc.poll() is None:
        proc.kill()
        proc.wait()


def _blocks(x, b=5):
    n, e = x.shape
    return x[:, : e // b * b].reshape(n, e // b, b).astype(np.float64).mean(axis=2)


def _z(a, b):
    """Per-block z-scores of the difference of the seed means of ``a`` and ``b`` [seeds, E]."""
    A, B = _blocks(a), _blocks(b)
    se = np.sqrt(A.var(0, ddof=1) / len(A) + B.var(0, ddof=1) / len(B))
    return (A.mean(0) - B.mean(0)) / np.maximum(se, 1e-12)


CASES = {
    # world, epsilon, alpha, gamma, episodes, horizon, method: learning with some time-outs
    "small-learning": (lambda: jaxim.make_from_layout(SMALL, target_rewards={"T": 10.0}),
                       0.1, 0.5, 0.9, 20, 100, "sarsa"),
    # the benchmark's world itself, horizon short enough that most episodes time out: the
    # returns count wall bumps, which learning reduces
    "gridworld-timeouts": (lambda: jaxim.make("gridworld"), 0.05, 1.0, 0.5, 10, 60, "sarsa"),
    # incompetence motivation where it changes behaviour: two goals at different distances
    "two-goals-im": (lambda: jaxim.make("two-goals"), 0.1, 0.5, 0.5, 15, 300, "im"),
}


@pytest.fixture(scope="module")
def jaxim_runs():
    out = {}
    for name, (make, eps, alpha, gamma, episodes, horizon, method) in CASES.items():
        env = make()
        p = engine.make_params(400, epsilon=eps, alpha=alpha, gamma=gamma,
                               seed=np.arange(400) + 10_000)
        # 16 lanes: one compile of one phase, not five (the lane pool never changes an
        # agent's numbers; test_engine checks that on the default pool)
        res = engine.learn(env, engine.Config(method=engine.METHODS[method], episodes=episodes,
                                              horizon=horizon, lanes=16), p)
        out[name] = (env, res)
    return out


def _baseline(fn, env, case, seeds, **kw):
    _, eps, alpha, gamma, episodes, horizon, method = CASES[case]
    if method == "im":
        kw.update(intrinsic="im", optimal=env.optimal_steps, c=thesis.C)
    return fn(env.tables(), env.start_index, np.full(seeds, eps), np.full(seeds, alpha),
              np.full(seeds, gamma), np.arange(seeds), episodes, horizon, **kw)


def _check_equal(jres, steps, returns):
    assert steps.shape == returns.shape == (steps.shape[0], jres.steps.shape[1])
    zs, zr = _z(steps, jres.steps), _z(returns, jres.returns)
    assert np.all(np.abs(zs) < 4), f"steps per block differ: z = {zs.round(2)}"
    assert np.all(np.abs(zr) < 4), f"returns per block differ: z = {zr.round(2)}"


@pytest.mark.slow
@pytest.mark.parametrize("case", [c for c in CASES if CASES[c][-1] == "sarsa"])
def test_numpy_loop_learns_like_jaxim(jaxim_runs, case):
    env, jres = jaxim_runs[case]
    steps, returns = _baseline(numpy_loop.run_agents, env, case, 120)
    _check_equal(jres, steps, returns)


@pytest.mark.slow
@pytest.mark.parametrize("case", list(CASES))
def test_numba_loop_learns_like_jaxim(jaxim_runs, case):
    pytest.importorskip("numba")
    env, jres = jaxim_runs[case]
    steps, returns = _baseline(numba_loop.run_agents, env, case, 400)
    _check_equal(jres, steps, returns)


@pytest.mark.slow
def test_the_check_detects_a_rule_difference(jaxim_runs):
    """Power: first-index tie-breaking (a different rule) is far outside 4 standard errors."""
    env, jres = jaxim_runs["small-learning"]
    fn = numba_loop.run_agents if numba_loop.available() else numpy_loop.run_agents
    steps, _ = _baseline(fn, env, "small-learning", 400 if numba_loop.available() else 60,
                         random_ties=False)
    assert np.max(np.abs(_z(steps, jres.steps))) > 10


@pytest.mark.slow
def test_loops_agree_exactly_on_a_deterministic_agent():
    """With epsilon = 0 and first-index ties no random number matters: the engine and both loops
    must then give identical episodes (the rules, the truncation and the update order agree)."""
    env = jaxim.make_from_layout(SMALL, target_rewards={"T": 10.0})
    p = engine.make_params(3, epsilon=0.0, alpha=[0.5, 1.0, 0.25], gamma=0.9, seed=[1, 2, 3])
    jres = engine.learn(env, engine.Config(episodes=4, horizon=30, random_ties=False), p)
    for fn in (numpy_loop.run_agents,) + ((numba_loop.run_agents,) if numba_loop.available()
                                          else ()):
        steps, returns = fn(env.tables(), env.start_index, p.epsilon, p.alpha, p.gamma, p.seed,
                            4, 30, random_ties=False)
        np.testing.assert_array_equal(steps, jres.steps)
        np.testing.assert_allclose(returns, jres.returns, rtol=1e-6)


@pytest.mark.slow
def test_the_check_sees_the_intrinsic_reward(jaxim_runs):
    """Power for IM: the numba loop without the intrinsic reward is far from the engine's IM."""
    pytest.importorskip("numba")
    env, jres = jaxim_runs["two-goals-im"]
    _, eps, alpha, gamma, episodes, horizon, _ = CASES["two-goals-im"]
    steps, returns = numba_loop.run_agents(env.tables(), env.start_index, eps, alpha, gamma,
                                           np.arange(400), episodes, horizon)
    z = np.concatenate([_z(steps, jres.steps), _z(returns, jres.returns)])
    assert np.max(np.abs(z)) > 8


@pytest.mark.slow
@pytest.mark.parametrize("world,method", [("gridworld", "sarsa"), ("market", "im")])
def test_all_core_numba_loops_equal_the_serial_loop(world, method):
    """prange over agents and one process per core: the serial loop's numbers exactly, random
    draws included (each agent seeds its own generator and runs on one thread)."""
    pytest.importorskip("numba")
    from benchmarks.baselines import numba_procs

    env = jaxim.make(world)
    p, _ = grid_params([0.01, 0.5], [0.0, 0.5, 1.0], [0.5, 1.0], 2)
    kw = dict(intrinsic="none" if method == "sarsa" else "im")
    serial = numba_loop.learn(env, p, 4, 300, **kw)
    assert serial[0].std() > 0 and (serial[0] < 300).any()  # random, and some reach a goal
    for chunk in (0, 1):
        par = numba_loop.run_agents(env.tables(), env.start_index, p.epsilon, p.alpha,
                                    p.gamma, p.seed, 4, 300, optimal=env.optimal_steps,
                                    c=p.c, threads="all", chunksize=chunk, **kw)
        np.testing.assert_array_equal(par[0], serial[0])
        np.testing.assert_array_equal(par[1], serial[1])
    with numba_procs.Pool(env.tables(), env.start_index, env.optimal_steps,
                          processes=2) as pool:
        procs = pool.run_agents(p.epsilon, p.alpha, p.gamma, p.seed, 4, 300, c=p.c, **kw)
    np.testing.assert_array_equal(procs[0], serial[0])
    np.testing.assert_array_equal(procs[1], serial[1])


def test_numba_loop_rejects_bad_arguments():
    with pytest.raises(ValueError, match="intrinsic must be one of .*'cpm'"):
        numba_loop.run_agents(None, 0, 0.1, 0.5, 0.5, 0, 1, 1, intrinsic="cpm")
    with pytest.raises(ValueError, match="threads must be one of .*'many'"):
        numba_loop.run_agents(None, 0, 0.1, 0.5, 0.5, 0, 1, 1, threads="many")
    with pytest.raises(ValueError, match="needs optimal"):
        numba_loop.run_agents(None, 0, 0.1, 0.5, 0.5, 0, 1, 1, intrinsic="im")


def test_stratified_subset_is_balanced():
    idx = workloads.stratified_subset((6, 5, 5, 20), 20)
    assert len(set(idx)) == 20
    e, a, g, s = np.unravel_index(idx, (6, 5, 5, 20))
    assert np.bincount(a, minlength=5).tolist() == [4] * 5
    assert np.bincount(g, minlength=5).tolist() == [4] * 5
    assert set(e) == set(range(6))


def test_full_workloads_are_the_thesis_studies():
    head, market = (workloads.workload(n, "full") for n in ("headline", "market"))
    assert head["grid"] == thesis.study_grid() == market["grid"]
    assert (head["seeds"], head["episodes"], head["horizon"]) == \
        (thesis.STUDY_SEEDS, thesis.EPISODES["gridworld"], thesis.HORIZON)
    assert (market["method"], market["episodes"]) == ("im", thesis.EPISODES["market"])
    assert workloads.workload("market", "full", market_seeds=20)["seeds"] == 20


def test_worker_env_drops_device_flags(monkeypatch):
    monkeypatch.setenv("XLA_FLAGS", "--xla_force_host_platform_device_count=7")
    monkeypatch.setenv("JAX_NUM_CPU_DEVICES", "7")
    plain = harness.worker_env()
    assert "XLA_FLAGS" not in plain and "JAX_NUM_CPU_DEVICES" not in plain
    assert plain["PYTHONPATH"].split(os.pathsep)[0] == ROOT
    assert harness.worker_env(3)["XLA_FLAGS"] == f"{harness.DEVICE_FLAG}=3"


def _synthetic(rates: dict, useful=0.95, studies=None):
    runs = {}
    for key, per in rates.items():
        for wl, r in per.items():
            d = dict(steps_per_s=r * 1e6, digest="same", numba_threads=2, processes=2,
                     useful_fraction=useful)
            runs.setdefault(key, {})[wl] = d
    rep = dict(runs=runs, workloads=["headline", "market"], machine=dict(usable_cores=2),
               studies=studies or {}, scenarios=list(studies or ["market"]))
    report.finish(rep)
    return rep


def test_report_keeps_the_faster_numba_and_judges_each_target():
    """Hand-computed: numba all cores is the faster of prange (40) and processes (50); ratios
    are jaxim over it; each verdict flips exactly at its bound."""
    rep = _synthetic({"jaxim_default": {"headline": 60.0, "market": 9.0},
                      "jaxim_devices": {"headline": 70.0},
                      "jaxim_1core": {"headline": 30.0},
                      "numba_prange": {"headline": 40.0, "market": 10.0},
                      "numba_procs": {"headline": 50.0, "market": 8.0},
                      "numba_1core": {"headline": 25.0}},
                     studies={"market": dict(wall_s=90.0, command="x")})
    rows = {(r["workload"], r["jaxim"]): r for r in rep["comparisons"]}
    assert rows["headline", "jaxim_default"]["numba"] == "numba_procs"
    assert rows["market", "jaxim_default"]["numba"] == "numba_prange"
    assert rows["headline", "jaxim_default"]["ratio"] == pytest.approx(60 / 50)
    assert rows["headline", "jaxim_devices"]["ratio"] == pytest.approx(70 / 50)
    assert rows["headline", "jaxim_1core"]["ratio"] == pytest.approx(30 / 25)
    assert rows["market", "jaxim_default"]["ratio"] == pytest.approx(9 / 10)
    assert ("market", "jaxim_1core") not in rows  # not measured: no row
    t = rep["targets"]
    assert t["headline_all_cores"]["met"] is True        # 1.2 >= 1.2
    assert t["headline_1_core"]["met"] is True           # 1.2 >= 1.2
    assert t["market_all_cores"]["met"] is False         # 0.9 < 1.0
    assert t["useful_fraction"]["met"] is True and t["market_study_s"]["met"] is True
    assert t["five_studies_s"]["met"] is None            # only one study timed
    slower = _synthetic({"jaxim_default": {"headline": 59.0}, "numba_procs": {"headline": 50.0}},
                        useful=0.89, studies={"market": dict(wall_s=90.5, command="x")})
    t = slower["targets"]
    assert t["headline_all_cores"]["met"] is False and t["useful_fraction"]["met"] is False
    assert t["market_study_s"]["met"] is False and t["headline_1_core"]["met"] is None
    five = _synthetic({}, studies={s: dict(wall_s=70.0, command="x") for s in thesis.SCENARIOS})
    assert five["targets"]["five_studies_s"]["value"] == pytest.approx(350.0)
    assert five["targets"]["five_studies_s"]["met"] is True


def test_bad_arguments_are_named(capsys):
    for argv, text in ((["--worlds", "gridworld,moon"], "'moon'; allowed: gridworld"),
                       (["--methods", "sarsa,magic"], "'magic'; allowed: sarsa"),
                       (["--market-seeds", "0"], "--market-seeds must be a positive integer")):
        with pytest.raises(SystemExit) as exc:
            throughput.parse_args(argv)
        assert exc.value.code == 2
        assert text in capsys.readouterr().err


_NUM = r"([0-9.]+(?:e[+-]?\d+)?|n/a)"


def _printed_comparisons(log: str) -> dict:
    """``{(workload, jaxim label): (jaxim rate, numba rate, ratio, time ratio)}`` as printed."""
    rows = {}
    for label in (lab for _, lab in report.JAXIM_RUNS.values()):
        for m in re.finditer(rf"^(\w+)\s+\d+\s+{re.escape(label)}\s+{_NUM}\s+.+?\s+{_NUM}\s+"
                             rf"{_NUM}\s+{_NUM}$", log, re.M):
            rows[m.group(1), label] = tuple(float(x) for x in m.groups()[1:])
    return rows


@pytest.mark.slow
def test_quick_table_has_every_row_and_its_ratios_follow_from_its_numbers(quick_run):
    got = quick_run()
    log, r = got["log"], got["report"]
    rows = _printed_comparisons(log)
    want = {(wl, lab) for wl in workloads.WORKLOADS for _, lab in report.JAXIM_RUNS.values()}
    assert set(rows) == want, sorted(rows)
    for (wl, label), (jr, nr, ratio, time_ratio) in rows.items():
        assert jr > 0 and nr > 0 and math.isfinite(ratio) and ratio > 0 and time_ratio > 0
        # the printed ratio is the quotient of the printed rates (4 significant digits each)
        assert ratio == pytest.approx(jr / nr, rel=2e-3, abs=1.5e-3), (wl, label)
    for c in r["comparisons"]:
        assert c["ratio"] == pytest.approx(c["jaxim_rate"] / c["numba_rate"])
        j = r["runs"][c["jaxim"]][c["workload"]]
        assert c["time_ratio"] == pytest.approx(r["runs"][c["numba"]][c["workload"]]["wall_s"]
                                                / j["wall_s"])
        assert c["jaxim_rate"] == pytest.approx(j["simulated_steps"] / j["wall_s"])
    # the same table again from the saved JSON
    shown = subprocess.run([sys.executable, "-m", "benchmarks.throughput", "--show",
                            str(got["path"])], cwd=ROOT, env=harness.worker_env(),
                           capture_output=True, text=True, check=True).stdout
    assert _printed_comparisons(shown) == rows


@pytest.mark.slow
def test_quick_runs_are_the_configurations_they_claim(quick_run):
    r = quick_run()["report"]
    runs, cores = r["runs"], r["machine"]["usable_cores"]
    assert r["mode"] == "quick" and "benchmarks.throughput" in r["command"]
    for wl in workloads.WORKLOADS:
        j = {k: runs[k][wl] for k in report.JAXIM_RUNS}
        # no flags: the first run gives one XLA device per usable core (jaxim.devices)
        assert j["jaxim_default"]["devices"] == cores and j["jaxim_1core"]["devices"] == 1
        assert j["jaxim_devices"]["devices"] == cores
        assert len(j["jaxim_1core"]["cpus"]) == 1 and len(runs["numba_1core"][wl]["cpus"]) == 1
        assert len(j["jaxim_default"]["cpus"]) == cores
        # the engine's numbers do not depend on devices or cores: same simulated work
        assert len({d["simulated_steps"] for d in j.values()}) == 1
        for d in j.values():
            assert d["repeatable"] and 0 < d["useful_fraction"] <= 1 and d["compile_s"] > 0
            assert d["first_call_s"] > d["wall_s"]
        n = [runs[k][wl] for k in ("numba_1core",) + report.NUMBA_ALL]
        assert len({d["digest"] for d in n}) == 1 and r["numba_identical"][wl] is True
        assert runs["numba_prange"][wl]["numba_threads"] == cores
        assert runs["numba_procs"][wl]["processes"] == cores
    npl = runs["numpy"]["headline"]
    assert npl["agents"] == workloads.SIZES["quick"]["numpy_agents"] == len(set(npl["subset"]))
    assert len(npl["cpus"]) == 1 and npl["steps_per_s"] > 0 and "market" not in runs["numpy"]
    g = workloads.workload("headline", "quick")
    assert runs["jaxim_default"]["headline"]["agents"] == \
        len(g["grid"]["epsilon"]) * len(g["grid"]["alpha"]) * len(g["grid"]["gamma"]) * g["seeds"]


@pytest.mark.slow
def test_quick_targets_follow_from_their_figures(quick_run):
    r = quick_run()["report"]
    assert set(r["targets"]) == set(report.TARGETS)
    ratio = {(c["workload"], c["jaxim"]): c["ratio"] for c in r["comparisons"]}
    t = r["targets"]
    assert t["headline_all_cores"]["value"] == ratio["headline", "jaxim_default"]
    assert t["market_all_cores"]["value"] == ratio["market", "jaxim_default"]
    assert t["headline_1_core"]["value"] == ratio["headline", "jaxim_1core"]
    assert t["useful_fraction"]["value"] == r["runs"]["jaxim_default"]["headline"][
        "useful_fraction"]
    assert t["market_study_s"]["value"] == r["studies"]["market"]["wall_s"] > 0
    assert r["studies"]["market"]["warm_s"] > 0  # the second run, on the first one's cache
    # each run's stages, as its summary.json has them, and printed as the study prints them
    first, second = (r["studies"]["market"][k] for k in ("stages", "warm_stages"))
    assert [(t["stage"], t["method"]) for t in first] == [("study", "im"), ("compare", "im")]
    assert [t["agent_steps"] for t in second] == [t["agent_steps"] for t in first]
    assert sum(t["compile_seconds"] for t in second) < sum(t["compile_seconds"] for t in first)
    assert "market, second run:\ntime per stage" in quick_run()["log"]
    assert t["five_studies_s"]["value"] is None and t["five_studies_s"]["met"] is None
    for k, (op, bound, _) in report.TARGETS.items():
        v = t[k]["value"]
        if v is not None:
            assert t[k]["met"] is (v >= bound if op == ">=" else v <= bound), k
    log = quick_run()["log"]
    for d in t.values():
        state = {True: "met", False: "NOT met", None: "not measured"}[d["met"]]
        assert re.search(rf"{re.escape(d['description'])}.*\s{state}$", log, re.M), d


@pytest.mark.slow
def test_quick_method_rows(quick_run):
    got = quick_run()
    ms = got["report"]["methods"]
    assert {(d["world"], d["method"]) for d in ms} == {(w, m) for w in ("gridworld", "market")
                                                     for m in ("sarsa", "im")}
    for d in ms:
        assert d["ns_per_step"] == pytest.approx(d["wall_s"] / d["simulated_steps"] * 1e9)
        sarsa = next(e for e in ms if e["world"] == d["world"] and e["method"] == "sarsa")
        assert d["over_sarsa"] == pytest.approx(d["ns_per_step"] / sarsa["ns_per_step"])
    assert "Per agent-step cost by method x world" in got["log"]


def test_lane_width_worlds_and_caches():
    """The lane-width benchmark's open grid is the size asked for, with S and T in opposite
    corners, and the caches it reports are positive byte counts."""
    from benchmarks import lane_width

    env = lane_width.make_world("open:3x4")
    assert (env.num_states, env.num_actions) == (12, 9)
    assert env.start_index == 0 and env.optimal_steps.tolist() == [3]
    assert lane_width.make_world("market").num_states == 800
    assert all(isinstance(v, int) and v > 0 for v in lane_width.cache_sizes().values())
