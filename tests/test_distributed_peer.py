"""A process of a multi-process study killed in the middle of the run: the others stop within
seconds with one line naming themselves and the fix (exit 1), not a C++ abort (exit 134) a
heartbeat timeout later."""

import os
import subprocess
import sys
import time

import pytest

from test_distributed import ROOT, _env, _free_port

pytestmark = pytest.mark.early(10)


def kill_in_stage_a(procs, victim, lines, timeout):
    """Kill ``procs[victim]`` a second after ``lines`` (its output) shows stage (a) running;
    return the other process's ``(stdout, stderr)`` and the seconds it took to end after the
    kill. Every process is reaped whatever happens."""
    survivor = procs[1 - victim]
    try:
        for line in lines:
            if "(a) parameter study" in line:
                break
        time.sleep(1.0)
        procs[victim].kill()
        t0 = time.monotonic()
        return survivor.communicate(timeout=timeout), time.monotonic() - t0
    finally:
        for p in procs:
            if p.poll() is None:
                p.kill()
            p.wait()


def two_process_study(tmp_path) -> list:
    """Processes 0 and 1 of one two-process quick gridworld study (SARSA and IM, 300 episodes:
    long enough to act on mid-run), their output merged into stdout as text."""
    addr = f"127.0.0.1:{_free_port()}"
    args = ["--scenario", "gridworld", "--quick", "--methods", "sarsa,im", "--episodes", "300",
            "--no-figures", "--out", str(tmp_path / "o"), "--coordinator", addr,
            "--num-processes", "2"]
    return [subprocess.Popen([sys.executable, "-u", "-m", "jaxim.study", *args,
                              "--process-id", str(i)], env=_env(), cwd=ROOT,
                             stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
            for i in range(2)]


@pytest.mark.slow
def test_a_peer_killed_mid_run_ends_the_others_in_one_line(tmp_path):
    procs = two_process_study(tmp_path)
    (out, _), elapsed = kill_in_stage_a(procs, victim=1, lines=procs[1].stdout, timeout=60)
    assert procs[0].returncode == 1, out[-3000:]
    assert elapsed < 30, elapsed
    errors = [ln for ln in out.splitlines() if "error" in ln.lower()]
    assert len(errors) == 1, out[-3000:]
    assert errors[0].startswith("python -m jaxim.study: error: process 0 of 2: another process "
                                "of this study stopped in the middle of the run (")
    assert "start every process again with --resume" in errors[0]
    assert "Check failure stack trace" not in out and "Terminating process" not in out
    assert not os.path.exists(tmp_path / "o" / ".jaxim.lock")
