"""The throughput benchmark (issue 5): its baselines do the engine's work, its --quick run
writes a sane report.

* The NumPy and numba loops use other random generators than the engine, so they cannot agree
  bit for bit; they must agree in distribution. Over a few hundred seeds the mean episode length
  and return per block of episodes must lie within 4 standard errors (of the difference) of the
  engine's: a rule difference (e.g. first-index instead of random tie-breaking) is many tens of
  standard errors off, so the benchmark compares equal work.
* ``python -m benchmarks.throughput --quick`` runs in a subprocess (started first, so it overlaps
  the statistical tests) and its JSON must have every field, with positive rates and a useful
  fraction in (0, 1].
"""

from __future__ import annotations

import json
import os
import subprocess
import sys

import numpy as np
import pytest

import jaxim
from jaxim import engine
from benchmarks import throughput
from benchmarks.baselines import numba_loop, numpy_loop

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))

# A small world where SARSA visibly learns within 20 episodes and early episodes often time out
# (so the truncation rule matters): 4 x 8, a wall between S and T.
SMALL = """
S..#....
...#....
...#..T.
........
"""


def _env():
    e = dict(os.environ)
    e["PYTHONPATH"] = os.pathsep.join([ROOT] + [p for p in e.get("PYTHONPATH", "").split(
        os.pathsep) if p])
    e.pop("XLA_FLAGS", None)
    return e


@pytest.fixture(scope="module", autouse=True)
def quick_run(tmp_path_factory):
    """Start the --quick benchmark at once; the JSON test collects it at the end."""
    out = tmp_path_factory.mktemp("bench") / "quick.json"
    proc = subprocess.Popen([sys.executable, "-m", "benchmarks.throughput", "--quick", "--quiet",
                             "--out", str(out)], cwd=ROOT, env=_env(), stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True)
    yield proc, out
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
    # world, epsilon, alpha, gamma, episodes, horizon: learning with some time-outs
    "small-learning": (lambda: jaxim.make_from_layout(SMALL, target_rewards={"T": 10.0}),
                       0.1, 0.5, 0.9, 20, 100),
    # the benchmark's world itself, horizon short enough that most episodes time out: the
    # returns count wall bumps, which learning reduces
    "gridworld-timeouts": (lambda: jaxim.make("gridworld"), 0.05, 1.0, 0.5, 10, 60),
}


@pytest.fixture(scope="module")
def jaxim_runs():
    out = {}
    for name, (make, eps, alpha, gamma, episodes, horizon) in CASES.items():
        env = make()
        p = engine.make_params(400, epsilon=eps, alpha=alpha, gamma=gamma,
                               seed=np.arange(400) + 10_000)
        res = engine.learn(env, engine.Config(episodes=episodes, horizon=horizon), p)
        out[name] = (env, res)
    return out


def _baseline(fn, env, case, seeds, **kw):
    _, eps, alpha, gamma, episodes, horizon = CASES[case]
    return fn(env.tables(), env.start_index, np.full(seeds, eps), np.full(seeds, alpha),
              np.full(seeds, gamma), np.arange(seeds), episodes, horizon, **kw)


def _check_equal(jres, steps, returns):
    assert steps.shape == returns.shape == (steps.shape[0], jres.steps.shape[1])
    zs, zr = _z(steps, jres.steps), _z(returns, jres.returns)
    assert np.all(np.abs(zs) < 4), f"steps per block differ: z = {zs.round(2)}"
    assert np.all(np.abs(zr) < 4), f"returns per block differ: z = {zr.round(2)}"


@pytest.mark.parametrize("case", list(CASES))
def test_numpy_loop_learns_like_jaxim(jaxim_runs, case):
    env, jres = jaxim_runs[case]
    steps, returns = _baseline(numpy_loop.run_agents, env, case, 120)
    _check_equal(jres, steps, returns)


@pytest.mark.parametrize("case", list(CASES))
def test_numba_loop_learns_like_jaxim(jaxim_runs, case):
    pytest.importorskip("numba")
    env, jres = jaxim_runs[case]
    steps, returns = _baseline(numba_loop.run_agents, env, case, 400)
    _check_equal(jres, steps, returns)


def test_the_check_detects_a_rule_difference(jaxim_runs):
    """Power: first-index tie-breaking (a different rule) is far outside 4 standard errors."""
    env, jres = jaxim_runs["small-learning"]
    fn = numba_loop.run_agents if numba_loop.available() else numpy_loop.run_agents
    steps, _ = _baseline(fn, env, "small-learning", 400 if numba_loop.available() else 60,
                         random_ties=False)
    assert np.max(np.abs(_z(steps, jres.steps))) > 10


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


def test_stratified_subset_is_balanced():
    idx = throughput.stratified_subset((6, 5, 5, 20), 20)
    assert len(set(idx)) == 20
    e, a, g, s = np.unravel_index(idx, (6, 5, 5, 20))
    assert np.bincount(a, minlength=5).tolist() == [4] * 5
    assert np.bincount(g, minlength=5).tolist() == [4] * 5
    assert set(e) == set(range(6))


def test_device_flag_only_when_user_has_none():
    env = {}
    assert throughput.set_device_count(2, env) and env["XLA_FLAGS"].endswith("=2")
    env = {"XLA_FLAGS": "--xla_cpu_something"}
    assert not throughput.set_device_count(2, env) and env["XLA_FLAGS"] == "--xla_cpu_something"
    assert not throughput.set_device_count(None, {})


def test_entry_points_do_not_import_jax_before_the_flags():
    code = ("import sys, benchmarks.throughput, benchmarks.baselines.numpy_loop, "
            "benchmarks.baselines.numba_loop; assert 'jax' not in sys.modules, 'jax imported'; "
            "assert 'numba' not in sys.modules, 'numba imported eagerly'")
    subprocess.run([sys.executable, "-c", code], cwd=ROOT, env=_env(), check=True)
    out = subprocess.run([sys.executable, os.path.join("benchmarks", "throughput.py"), "--help"],
                         cwd=ROOT, env=_env(), capture_output=True, text=True, check=True)
    assert "--quick" in out.stdout and "--devices" in out.stdout


def _positive(d, *keys):
    for k in keys:
        assert isinstance(d[k], (int, float)) and d[k] > 0, (k, d[k])


def test_quick_benchmark_writes_a_sane_report(quick_run):
    proc, path = quick_run
    try:
        log, _ = proc.communicate(timeout=180)
    except subprocess.TimeoutExpired:
        proc.kill()
        raise
    assert proc.returncode == 0, log[-3000:]
    assert "ratios" in log and "targets" in log  # the printed table
    r = json.loads(path.read_text())
    for k in ("date", "command", "machine", "versions", "git", "headline", "baselines",
              "scaling", "devices", "ratios", "targets"):
        assert k in r, k
    assert r["mode"] == "quick" and "benchmarks.throughput" in r["command"]
    assert r["machine"]["cpu_model"] and r["machine"]["cores"] >= 1
    for k in ("jax", "numpy", "python"):
        assert r["versions"][k]
    runs = [r["headline"]["gridworld_sarsa"], r["headline"]["gridworld_sarsa_1core"],
            r["headline"]["market_im"], *r["scaling"],
            r["devices"]["1"], r["devices"]["2"]]
    for d in runs:
        _positive(d, "agents", "episodes", "agent_steps", "wall_s", "steps_per_s", "ns_per_step",
                  "peak_rss_mb", "ru_maxrss_mb", "first_call_s")
        assert d["compile_s"] >= 0
        assert 0 < d["useful_fraction"] <= 1
        assert d["repeatable"]
    assert r["devices"]["1"]["devices"] == 1 and r["devices"]["2"]["devices"] == 2
    assert r["devices"]["1"]["agent_steps"] == r["devices"]["2"]["agent_steps"]  # same work
    assert [d["agents"] for d in r["scaling"]] == list(throughput.SIZES["quick"]["scaling"]["sizes"])
    _positive(r["baselines"]["numpy"], "agents", "agent_steps", "wall_s", "steps_per_s")
    if numba_loop.available():
        _positive(r["baselines"]["numba"], "agents", "agent_steps", "wall_s", "steps_per_s")
        _positive(r["ratios"], "jaxim_over_numba")
        _positive(r["ratios"], "jaxim_1core_over_numba")
    _positive(r["ratios"], "jaxim_over_numpy", "jaxim_1core_over_numpy", "dev2_over_dev1")
    assert r["headline"]["gridworld_sarsa_1core"]["agent_steps"] == \
        r["headline"]["gridworld_sarsa"]["agent_steps"]  # same work, bit-identical engine
    assert set(r["targets"]) == set(throughput.TARGETS)
    for t in r["targets"].values():
        assert t["met"] in (True, False, None) and "description" in t
