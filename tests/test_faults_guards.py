"""Guards at every entry: a value that would overflow or flush to zero in float32 is refused
where it enters (the command line, a layout's header, the API, ``rewards.init``), an index out
of range is an error, not a clamp; the comparison's bootstrap is counted before any agent runs;
and the smaller cases (a bad ``JAXIM_CPU_DEVICES``, a ``--config`` recording ``--version``, a
stray ``JAXIM_STUDY_CHILD``, a full stdout, a control character in a layout's name, ``--grid``
with ``--params thesis``, ``--tau`` beyond float32) end in one line."""

import json
import os
import subprocess
import sys
import warnings

import pytest

import jaxim
from jaxim import budget, rewards, study
from cli_run import run_main
from test_faults import QUICK
from test_faults_links import repo_unchanged  # noqa: F401  (a fixture)

pytestmark = pytest.mark.usefixtures("repo_unchanged")
ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
LAYOUT = "name: tiny\n#####\n#S.T#\n#####\n"


def _main(argv, capsys):
    return run_main(study.main, argv, capsys)


@pytest.fixture
def layout(tmp_path):
    def write(text=LAYOUT):
        path = tmp_path / "world.txt"
        path.write_text(text)
        return str(path)
    return write


@pytest.mark.parametrize("rewards_arg, header, needle", [
    ("T=3e38", "", "could sum past float32"),
    ("T=1e-50", "", "would flush to zero"),
    (None, "rewards: T=1e-45\n", "would flush to zero"),
    (None, "rewards: T=1e38\n", "could sum past float32"),
])
def test_a_reward_beyond_float32_is_refused_before_the_run(layout, tmp_path, capsys,
                                                           rewards_arg, header, needle):
    path = layout(header + LAYOUT)
    argv = ["--layout", path, "--quick", "--methods", "sarsa", "--no-figures",
            "--out", str(tmp_path / "o")] + (["--rewards", rewards_arg] if rewards_arg else [])
    code, err = _main(argv, capsys)
    assert code == 2 and needle in err, err
    assert not (tmp_path / "o").exists()


@pytest.mark.parametrize("kw, needle", [
    (dict(c=1e39), "c must be within"), (dict(beta=1e39), "beta must be within"),
    (dict(band=3e39), "band must be within"), (dict(beta=1e-50), "flush to zero"),
    (dict(c=-1e-45), "flush to zero"),
])
def test_rewards_init_refuses_values_beyond_float32(kw, needle):
    with pytest.raises(ValueError, match=needle):
        rewards.init([19.0, 4.0], **kw)
    with pytest.raises(ValueError, match="optimal_steps must be within"):
        rewards.init([1e39, 4.0])


def test_a_goal_or_state_out_of_range_is_an_error_not_a_clamp():
    rs = rewards.init([19.0, 4.0], num_states=5)
    for bad in (5, 2, -2):
        with pytest.raises(ValueError, match=r"goal must be in \[-1, 2\)"):
            rewards.im(rs, rewards.Transition(bad, 10, 0))
    with pytest.raises(ValueError, match=r"state must be in \[-1, 5\)"):
        rewards.count(rs, rewards.Transition(-1, 3, 7))
    import jax

    traced = jax.jit(lambda g: rewards.im(rs, rewards.Transition(g, 4, 0))[1])
    assert float(traced(1)) == -100.0  # in range: the thesis's c / l_g with l_g = 0 -> c
    assert str(float(traced(5))) == "nan"  # out of range under jit: NaN, never goal 1's reward


def test_the_engine_refuses_c_that_flushes_to_zero():
    from jaxim.engine import make_params

    with pytest.raises(ValueError, match="flush to zero"):
        make_params(epsilon=0.1, alpha=0.5, gamma=0.9, c=1e-50, beta=0.1, seed=0)


def test_the_bootstrap_is_counted_before_any_agent_runs(tmp_path, capsys, monkeypatch):
    need = budget.bootstrap_bytes(50_000)
    assert need < 1 << 30  # linear in n: the batched bootstrap, not the n^2 jackknife
    with pytest.raises(MemoryError, match="bootstrap interval over 50,000 runs"):
        budget.check_evaluation(50_000, available=need - 1)
    budget.check_evaluation(50_000, available=need + 1)
    monkeypatch.setattr(budget, "available_memory", lambda: 16 << 30)
    monkeypatch.setattr(budget, "bootstrap_bytes", lambda n: 17 << 30 if n == 50_000 else 0)
    code, err = _main(QUICK + ["--eval-seeds", "50000", "--out", str(tmp_path / "o")], capsys)
    assert code == 2 and "run fewer --eval-seeds" in err, err
    assert not (tmp_path / "o").exists()


@pytest.mark.slow  # a study in a subprocess
@pytest.mark.parametrize("value", ["abc", "-1"])
def test_a_bad_device_switch_is_one_line(tmp_path, value):
    env = {**os.environ, "JAXIM_CPU_DEVICES": value, "PYTHONPATH": ROOT}
    for module in ("jaxim.study", "jaxim.reproduce"):
        argv = (QUICK if module == "jaxim.study" else ["--quick"]) + ["--out", str(tmp_path / "o")]
        done = subprocess.run([sys.executable, "-m", module, *argv], env=env,
                              capture_output=True, text=True, timeout=120)
        assert done.returncode == 2 and "Traceback" not in done.stderr, done.stderr
        assert f"JAXIM_CPU_DEVICES={value!r}" in done.stderr


@pytest.mark.parametrize("name", ["version", "help"])
def test_a_config_recording_version_or_help_is_refused(tmp_path, capsys, name):
    cfg = tmp_path / "summary.json"
    cfg.write_text(json.dumps({"arguments": {"scenario": "gridworld", name: True}}))
    code, err = _main(["--config", str(cfg), "--out", str(tmp_path / "o")], capsys)
    assert code == 2 and f"unknown arguments ['{name}']" in err, err


def test_a_layout_studys_config_replays_with_a_scenario(layout, tmp_path, capsys):
    cfg = tmp_path / "summary.json"
    cfg.write_text(json.dumps({"arguments": {"layout": layout(), "rewards": "T=5",
                                             "methods": ["sarsa"], "quick": True,
                                             "no_figures": True}}))
    code, err = _main(["--config", str(cfg), "--scenario", "gridworld", "--quiet",
                       "--out", str(tmp_path / "o")], capsys)
    assert code == 0, err


def test_grid_with_params_thesis_is_refused(tmp_path, capsys):
    code, err = _main(["--scenario", "gridworld", "--params", "thesis", "--grid", "epsilon=0.1",
                       "--out", str(tmp_path / "o")], capsys)
    assert code == 2 and "--params thesis" in err and "--grid" in err


def test_tau_beyond_float32_is_one_line_without_a_warning(tmp_path, capsys):
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        code, err = _main(QUICK + ["--tau", "1e38", "--out", str(tmp_path / "o")], capsys)
    assert code == 2 and "tau" in err and "RuntimeWarning" not in err, err


def test_a_control_character_in_a_layout_name_is_refused(layout, tmp_path, capsys):
    code, err = _main(["--layout", layout("name: a\x1b[31mred\n" + LAYOUT.split("\n", 1)[1]),
                       "--quick", "--out", str(tmp_path / "o")], capsys)
    assert code == 2 and "\x1b" not in err and "printable" in err, err
    with pytest.raises(ValueError, match="printable"):
        jaxim.make_from_layout(LAYOUT.split("\n", 1)[1], name="a\x1bb")


@pytest.mark.slow  # a study in a subprocess
def test_a_stray_child_variable_runs_the_study(tmp_path):
    env = {**os.environ, "JAXIM_STUDY_CHILD": "1", "PYTHONPATH": ROOT}
    done = subprocess.run([sys.executable, "-m", "jaxim.study", *QUICK, "--quiet",
                           "--out", str(tmp_path / "o")], env=env, capture_output=True,
                          text=True, timeout=300)
    assert done.returncode == 0 and "names no parent" in done.stderr, done.stderr
    assert (tmp_path / "o" / "summary.json").exists()


@pytest.mark.slow  # a study in a subprocess
def test_a_full_stdout_is_not_a_failed_write_of_the_results(tmp_path):
    env = {**os.environ, "PYTHONPATH": ROOT}
    with open("/dev/full", "w") as full:
        done = subprocess.run([sys.executable, "-m", "jaxim.study", *QUICK,
                               "--out", str(tmp_path / "o")], env=env, stdout=full,
                              stderr=subprocess.PIPE, text=True, timeout=300)
    assert done.returncode == 1 and "results in" in done.stderr and "complete" in done.stderr
    assert "--resume" not in done.stderr.splitlines()[-1]
    assert (tmp_path / "o" / "summary.json").exists()


def test_an_action_out_of_range_is_an_error_and_relocate_every_an_int32():
    import jax

    world = jaxim.make("market")
    state = world.reset(jax.random.key(0))
    with pytest.raises(ValueError, match=r"action must be in \[0, 10\)"):
        world.step(state, 10, jax.random.key(1))
    world.step(state, 9, jax.random.key(1))  # the market's pick-up
    with pytest.raises(ValueError, match=r"action must be in \[0, 9\)"):
        jaxim.make("gridworld").step(jaxim.make("gridworld").reset(jax.random.key(0)), 9,
                                     jax.random.key(1))
    with pytest.raises(ValueError, match="up to 2\\*\\*31 - 1"):
        jaxim.make("relocating", relocate_every=2**40)


def test_the_api_refuses_a_world_reward_that_flushes_to_zero():
    with pytest.raises(ValueError, match="flush to zero"):
        jaxim.make_from_layout(LAYOUT.split("\n", 1)[1], target_rewards={"T": 1e-50})
    with pytest.raises(ValueError, match="flush to zero"):
        jaxim.make("gridworld", wall_reward=-1e-45)
