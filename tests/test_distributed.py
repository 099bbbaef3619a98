"""Several processes through jax.distributed (gloo on CPU) give the same numbers as one."""

import os
import socket
import subprocess
import sys
import textwrap
import time

import numpy as np
import pytest

pytestmark = pytest.mark.early(10)

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
GRID = dict(epsilon=[0.01, 0.1], alpha=[0.0, 0.5, 1.0], gamma=[0.5, 1.0], seeds=3, episodes=6,
            horizon=300)


def _free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _env():
    env = {k: v for k, v in os.environ.items() if k not in ("XLA_FLAGS", "JAX_NUM_CPU_DEVICES")}
    env["JAX_PLATFORMS"] = "cpu"
    # one device per process: two processes share this 2-core machine (without it each would
    # take one device per usable core, jaxim's default)
    env["JAX_NUM_CPU_DEVICES"] = "1"
    env["PYTHONPATH"] = ROOT + os.pathsep + env.get("PYTHONPATH", "")
    return env


def _run_all(cmds, timeout=240):
    procs = [subprocess.Popen(c, env=_env(), cwd=ROOT, stdout=subprocess.PIPE,
                              stderr=subprocess.STDOUT, text=True) for c in cmds]
    outs = []
    try:
        for p in procs:
            out, _ = p.communicate(timeout=timeout)
            outs.append((p.returncode, out))
    finally:
        for p in procs:
            if p.poll() is None:
                p.kill()
    return outs


WORKER = textwrap.dedent("""
    import sys, numpy as np
    from jaxim import distributed
    distributed.initialize(sys.argv[1], 2, int(sys.argv[2]), timeout_s=60)
    import jax, jaxim
    from jaxim.sweep import run_grid
    print(distributed.describe(), flush=True)
    grid = {grid!r}
    r = run_grid(jaxim.make("relocating"), "cpm", **grid)
    np.savez(sys.argv[3], returns=r.returns, steps=r.steps, q=r.q, visits=r.visits,
             intrinsic=r.intrinsic, relocations=r.relocations)
""")


@pytest.mark.slow
def test_two_processes_equal_one(tmp_path):
    import jaxim
    from jaxim.sweep import run_grid

    script = tmp_path / "worker.py"
    script.write_text(WORKER.format(grid=GRID))
    addr = f"127.0.0.1:{_free_port()}"
    outs = _run_all([[sys.executable, str(script), addr, str(i), str(tmp_path / f"p{i}.npz")]
                     for i in range(2)])
    for rc, out in outs:
        assert rc == 0, out[-3000:]
    assert "process 0 of 2: 1 of 2 devices" in outs[0][1]
    assert "process 1 of 2: 1 of 2 devices" in outs[1][1]
    ref = run_grid(jaxim.make("relocating"), "cpm", **GRID)
    for i in range(2):  # every process gets the whole arrays
        with np.load(tmp_path / f"p{i}.npz") as z:
            for k in z.files:
                np.testing.assert_array_equal(z[k], getattr(ref, k), err_msg=f"process {i} {k}")


@pytest.mark.slow
def test_two_process_quick_study_equals_one(tmp_path):
    from jaxim import study

    args = ["--scenario", "two-goals", "--quick", "--methods", "sarsa,im", "--no-figures"]
    one = str(tmp_path / "one")
    assert study.main(args + ["--out", one]) == 0
    two = str(tmp_path / "two")
    addr = f"127.0.0.1:{_free_port()}"
    outs = _run_all([[sys.executable, "-m", "jaxim.study", *args, "--out", two, "--coordinator",
                      addr, "--num-processes", "2", "--process-id", str(i)] for i in range(2)])
    for rc, out in outs:
        assert rc == 0, out[-3000:]
    assert "process 1 of 2" in outs[1][1]
    with np.load(os.path.join(one, "arrays.npz")) as a, \
            np.load(os.path.join(two, "arrays.npz")) as b:
        assert set(a.files) == set(b.files)
        for k in a.files:
            np.testing.assert_array_equal(a[k], b[k], err_msg=k)


@pytest.mark.slow
def test_unreachable_coordinator_fails_fast_and_clearly():
    addr = f"127.0.0.1:{_free_port()}"  # nobody listens there
    code = ("from jaxim import distributed; "
            f"distributed.initialize({addr!r}, 2, 1, timeout_s=3)")
    t0 = time.monotonic()
    p = subprocess.run([sys.executable, "-c", code], env=_env(), cwd=ROOT, capture_output=True,
                       text=True, timeout=60)
    elapsed = time.monotonic() - t0
    assert p.returncode != 0
    assert f"cannot reach the coordinator at {addr} within 3 s" in p.stderr
    assert elapsed < 30


def test_bad_process_arguments():
    from jaxim import distributed

    with pytest.raises(ValueError, match="process-id must be in"):
        distributed.initialize("127.0.0.1:1", 2, 5)
    with pytest.raises(ValueError, match="HOST:PORT"):
        distributed.wait_for_coordinator("nonsense", 1)


@pytest.mark.slow
def test_processes_given_different_arguments_stop_naming_them(tmp_path):
    addr = f"127.0.0.1:{_free_port()}"
    common = ["--quick", "--methods", "sarsa", "--no-figures", "--out", str(tmp_path / "o"),
              "--coordinator", addr, "--num-processes", "2"]
    outs = _run_all([[sys.executable, "-m", "jaxim.study", "--scenario", sc, *common,
                      "--process-id", str(i)] for i, sc in enumerate(("market", "gridworld"))],
                    timeout=120)
    for (rc, out), mine in zip(outs, ("market", "gridworld")):
        assert rc == 2, out[-3000:]
        assert "were given different arguments: --scenario (processes [1]" in out, out[-3000:]
        assert f"this one has --scenario {mine!r}" in out
    assert not os.path.exists(tmp_path / "o")  # stopped before any work
