"""Children die with the study: a figure worker whose parent is killed stops at once, writes
nothing more into the study's folder and removes the jobs folder its parent left."""

import os
import signal
import subprocess
import sys
import time

import pytest

from test_faults_cli import _env, _wait_for

JOB = '''
import os, time

def job(out, i):
    open(os.path.join(out, f"pid-{i}-{os.getpid()}"), "w").close()
    time.sleep(4)
    open(os.path.join(out, f"done-{i}"), "w").close()
'''

PARENT = '''
import sys
sys.path.insert(0, sys.argv[1])
from jaxim.plots.parallel import draw_all
draw_all([("slowjob", "job", (sys.argv[2], i), {}) for i in range(6)], 3)
'''


def _gone(pid):
    try:
        with open(f"/proc/{pid}/status") as f:
            return any(line.split()[1] in ("Z", "X") for line in f if line.startswith("State:"))
    except FileNotFoundError:
        return True


@pytest.mark.skipif(not os.path.isdir("/proc"), reason="reads /proc")
def test_figure_workers_die_with_a_killed_parent(tmp_path):
    (tmp_path / "slowjob.py").write_text(JOB)
    out = tmp_path / "out"
    out.mkdir()
    parent = subprocess.Popen([sys.executable, "-c", PARENT, str(tmp_path), str(out)],
                              env=_env(), stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        def workers():
            return {int(n.split("-")[2]) for n in os.listdir(out) if n.startswith("pid-")} \
                - {parent.pid}
        assert _wait_for(lambda: len(workers()) == 2, timeout=120), os.listdir(out)
        pids = workers()
        jobs_dirs = [n for n in os.listdir("/tmp") if n.startswith("jaxim-figures-")]
        parent.send_signal(signal.SIGKILL)
        parent.wait(timeout=30)
    finally:
        if parent.poll() is None:
            parent.kill()
    assert _wait_for(lambda: all(_gone(p) for p in pids), timeout=5), pids
    time.sleep(4.5)  # a job left running would have finished by now
    assert not [n for n in os.listdir(out) if n.startswith("done-")]
    left = [n for n in os.listdir("/tmp") if n.startswith("jaxim-figures-")]
    assert len(left) < len(jobs_dirs) or not jobs_dirs
