"""Every value checked where it becomes a float32 or an int32, every file jaxim writes strict
JSON, guards before allocation, and inputs that are no text file refused up front: each case
ends in one line (exit 2 before any work), never a traceback, a hang or an inf in a result."""

import json
import os
import time

import numpy as np
import pytest

import jaxim
from jaxim import budget, engine, io, study, sweep
from jaxim.study import world
from test_faults import QUICK
from test_faults_links import repo_unchanged, snapshot, victim  # noqa: F401  (fixtures)

pytestmark = pytest.mark.usefixtures("repo_unchanged")

FAST = QUICK + ["--max-batch", "3"]
LAYOUT = "S.....T\n.......\n"


def _layout(tmp_path, header="", grid=LAYOUT, name="w.txt"):
    path = tmp_path / name
    path.write_text(header + ("\n" if header else "") + grid)
    return str(path)


def _exit(argv, capsys, out):
    t0 = time.monotonic()
    with pytest.raises(SystemExit) as e:
        study.main(argv + ["--out", str(out)])
    err = capsys.readouterr().err
    assert "Traceback" not in err and len(err.strip().splitlines()) <= 2 + err.count("== "), err
    return e.value.code, err, time.monotonic() - t0


@pytest.mark.parametrize("extra, needle", [
    (["--methods", "count", "--beta", "1e39"], "--beta: expected a number within +-3.4e38"),
    (["--c=-1e39"], "--c: expected a number within +-3.4e38"),
    (["--methods", "tde", "--tau", "1e-50"], "--tau 1e-50 would flush to zero in float32"),
    (["--horizon", "2147483648"], "--horizon: expected a positive integer up to 2**31 - 1"),
    (["--episodes", "100000", "--horizon", "100000"], "could pass the int32 counters"),
    (["--seed", "4294967295"], "--seed: expected an integer in [0, 2**32 - 2]"),
    (["--theta", "99999999999"], "--theta: expected a positive integer up to 2**31 - 1"),
    (["--coordinator", "localhost:99999", "--num-processes", "2", "--process-id", "0"],
     "port in 1..65535"),
])
def test_values_beyond_float32_or_int32_exit_2_before_any_work(extra, needle, tmp_path, capsys,
                                                               victim):  # noqa: F811
    out = tmp_path / "o"
    code, err, _ = _exit(FAST + extra, capsys, out)
    assert code == 2 and needle in err, err
    assert not out.exists()


@pytest.mark.parametrize("header, rewards, needle", [
    ("wall-reward: 1e39", None, "wall-reward '1e39' is out of range"),
    ("trap-reward: -1e39", None, "trap-reward '-1e39' is out of range"),
    ("rewards: T=1e39", None, "reward T=1e39 must be within +-3.4e38"),
    ("", "T=1e39", "--rewards: reward T=1e39 must be within +-3.4e38"),
    ("episodes: 2147483648", None, "episodes '2147483648' is out of range"),
])
def test_layout_values_beyond_float32_are_named(header, rewards, needle, tmp_path, capsys):
    argv = ["--layout", _layout(tmp_path, header), "--quick", "--methods", "sarsa",
            "--no-figures"] + (["--rewards", rewards] if rewards else [])
    code, err, _ = _exit(argv, capsys, tmp_path / "o")
    assert code == 2 and needle in err, err


def test_api_values_are_checked_where_they_become_float32():
    with pytest.raises(ValueError, match=r"c must be within \+-3.4e38 .*got -1e\+39"):
        engine.make_params(4, c=-1e39)
    with pytest.raises(ValueError, match=r"beta must be within \+-3.4e38"):
        engine.make_params(2, beta=np.array([0.1, 1e39]))
    with pytest.raises(ValueError, match="tau x episodes"):
        engine.validate_config(engine.Config(tau=1e-50))
    with pytest.raises(ValueError, match="horizon must be at most 2,147,483,647"):
        engine.validate_config(engine.Config(horizon=2**31))
    with pytest.raises(ValueError, match="at most 3.4e38"):
        jaxim.make("traps", wall_reward=1e39)
    assert np.isfinite(engine.make_params(2, c=-3.4e38).c).all()  # the edge itself is fine


def test_run_grid_refuses_a_huge_grid_before_building_it(monkeypatch):
    def built(*a, **k):
        raise AssertionError("grid_params ran before the memory check")

    monkeypatch.setattr(sweep, "grid_params", built)
    t0 = time.monotonic()
    with pytest.raises(MemoryError, match="this run: 200,000,000 agents"):
        sweep.run_grid(jaxim.make("gridworld"), "sarsa", seeds=2 * 10**8, episodes=100)
    assert time.monotonic() - t0 < 5


def test_run_grid_names_a_world_given_as_a_string():
    with pytest.raises(TypeError, match=r"run_grid needs a world \(jaxim.make"):
        sweep.run_grid("gridworld", "sarsa")


def test_results_that_overflow_float32_are_refused():
    env = jaxim.make("traps", trap_reward=-3e38, wall_reward=-3e38)
    with pytest.raises(FloatingPointError, match="returns are not finite: they overflowed"):
        sweep.run_grid(env, "sarsa", epsilon=[1.0], seeds=2, episodes=4, horizon=50,
                       return_q=False)


def test_a_cpm_window_counts_in_the_estimate_and_the_working_set():
    env = jaxim.make("two-goals")
    plain = engine.Config(method=engine.METHODS["cpm"], theta=10, episodes=10, horizon=10)
    wide = engine.Config(method=engine.METHODS["cpm"], theta=500_000, episodes=10, horizon=10)
    spec = engine.spec
    assert spec.state_bytes(env, wide) == env.num_goals * 500_000 * 4 + env.num_goals * 4
    assert spec.state_bytes(env, engine.Config()) == 0
    assert spec.step_cost(env, wide) > 1000 * spec.step_cost(env, plain) / 2
    assert budget.need(env, wide, 100, None, spec.state_bytes(env, wide))[1] > 1e8 + \
        budget.need(env, plain, 100, None, spec.state_bytes(env, plain))[1]
    assert "h on" in budget.describe_steps(10**9, spec.step_cost(env, wide))


def test_a_long_cpm_window_is_in_the_study_estimate(tmp_path, capsys, monkeypatch):
    from jaxim.study import pipeline

    class Estimated(Exception):
        pass

    def stop(*a, **k):  # the estimate, not the run
        raise Estimated

    monkeypatch.setattr(pipeline, "study_folder", stop)
    args = study.build_parser().parse_args(FAST + ["--methods", "cpm", "--theta", "500000",
                                                   "--episodes", "200", "--horizon", "5000",
                                                   "--out", str(tmp_path / "o")])
    with pytest.raises(Estimated):
        pipeline.run(args)
    line = next(x for x in capsys.readouterr().err.splitlines() if "estimate" in x)
    import re

    amount, unit = re.search(r"at most about ([0-9.]+) (min|h) on", line).groups()
    plain = 1.9e7 / (budget.STEPS_PER_CORE_S * jaxim.devices.usable_cores()) / 60
    assert float(amount) * (60 if unit == "h" else 1) > 100 * plain, line  # not "0.0 min"


def test_strict_json_writes_no_nan_and_refuses_inf():
    assert json.loads(io.strict_json({"ci": float("nan"), "x": [1.0, np.float32(2)]},
                                     default=float)) == {"ci": None, "x": [1.0, 2.0]}
    with pytest.raises(ValueError, match=r"final\.mean is inf"):
        io.strict_json({"final": {"mean": float("inf")}})


def _strict(path):
    def refuse(name):
        raise AssertionError(f"{path} holds {name}, which is not JSON")

    with open(path) as f:
        return json.load(f, parse_constant=refuse)


def test_a_one_seed_study_writes_strict_json(tmp_path):
    out = tmp_path / "o"
    assert study.main(FAST + ["--eval-seeds", "1", "--seeds", "1", "--out", str(out),
                              "--quiet"]) == 0
    summary = _strict(out / "summary.json")
    assert summary["final_performance"]["sarsa"]["final_return_ci95"] is None
    _strict(out / study.folder.MANIFEST)


def _put(path, data, size=None):
    path.write_bytes(data)
    if size is not None:
        os.truncate(path, size)  # sparse: no 2 MB written
    return str(path)


@pytest.mark.parametrize("make, needle", [
    (lambda p: "/dev/zero", "is not a regular file"),
    (lambda p: os.mkfifo(p) or str(p), "is not a regular file"),
    (lambda p: _put(p, b"S.T\n\x00\x01\x02"), "is a binary file"),
    (lambda p: _put(p, "S.T\n\xe9\n".encode("latin-1")), "is not UTF-8 text"),
    (lambda p: _put(p, b"", size=2 << 20), "bytes; at most 1,048,576"),
    (lambda p: _put(p, ("S" + "." * 299 + "\n" + ("." * 300 + "\n") * 298 + "." * 299
                        + "T").encode()), "300 x 300 = 90,000 cells"),
])
def test_a_layout_that_is_no_small_text_file_is_refused_up_front(make, needle, tmp_path,
                                                                  capsys):
    path = make(tmp_path / "world.txt")
    code, err, took = _exit(["--layout", path, "--quick", "--no-figures"], capsys, tmp_path / "o")
    assert code == 2 and needle in err and took < 10, err


def test_read_text_never_blocks_on_a_fifo(tmp_path):
    fifo = tmp_path / "f"
    os.mkfifo(fifo)
    with pytest.raises(io.FileCheckError, match="not a regular file"):
        io.read_text(str(fifo), 100, "--config")
    with pytest.raises(world.WorldFileError, match="not a regular file"):
        world.read_layout_file(str(fifo))
