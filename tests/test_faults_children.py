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


@pytest.mark.slow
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


def _files(out):
    return sorted(os.listdir(out)) if os.path.isdir(out) else []


@pytest.mark.slow
def test_ctrl_c_stops_a_study_in_one_line_and_resume_finishes_it(tmp_path):
    from test_faults_cli import _study_proc
    from test_faults import QUICK

    out = str(tmp_path / "o")
    args = QUICK + ["--seeds", "20", "--max-batch", "2", "--out", out]
    p = _study_proc(args)
    try:
        assert _wait_for(lambda: len([f for f in _files(os.path.join(out, "chunks"))
                                      if f.startswith("chunk-")]) >= 2, timeout=180)
        p.send_signal(signal.SIGINT)
        text, _ = p.communicate(timeout=60)
    finally:
        if p.poll() is None:
            p.kill()
    assert p.returncode == 130, text[-2000:]
    assert "Traceback" not in text
    assert text.rstrip().splitlines()[-1] == "python -m jaxim.study: stopped; --resume continues"
    r = _study_proc(args + ["--resume", "--quiet"])
    text, _ = r.communicate(timeout=300)
    assert r.returncode == 0, text[-2000:]


@pytest.mark.slow
def test_sigterm_during_the_figures_leaves_no_writer_and_the_next_run_cleans_up(tmp_path):
    from test_faults_cli import _study_proc

    out = str(tmp_path / "o")
    args = ["--scenario", "two-goals", "--quick", "--methods", "sarsa,cm", "--out", out]
    p = _study_proc(args)
    try:
        assert _wait_for(lambda: any(f.endswith(".png") for f in _files(out)), timeout=300)
        p.send_signal(signal.SIGTERM)
        p.wait(timeout=60)
    finally:
        if p.poll() is None:
            p.kill()
    time.sleep(1.0)  # a worker's watch notices within 0.1 s
    after = {f: os.stat(os.path.join(out, f)).st_mtime_ns for f in _files(out)}
    time.sleep(3.0)
    assert {f: os.stat(os.path.join(out, f)).st_mtime_ns for f in _files(out)} == after
    assert not os.path.exists(os.path.join(out, "summary.json"))
    r = _study_proc(args + ["--resume", "--quiet"])
    text, _ = r.communicate(timeout=300)
    assert r.returncode == 0, text[-2000:]
    from jaxim import io

    assert not [f for f in _files(out) if f.startswith(io.TMP_PREFIX)]
    import json

    with open(os.path.join(out, "summary.json")) as f:
        figures = set(json.load(f)["figures"])
    assert {f for f in _files(out) if f.endswith(".png")} == figures


def test_a_ctrl_c_python_could_not_raise_reaches_the_main_thread(monkeypatch, capsys):
    """A KeyboardInterrupt inside a finaliser (as in JAX's garbage-collection callback) is
    'ignored' by Python, traceback printed and the run going on; the CLIs hand it back."""
    from jaxim.study.args import keep_ctrl_c

    monkeypatch.setattr(sys, "unraisablehook", sys.__unraisablehook__)
    keep_ctrl_c()
    keep_ctrl_c()  # once only: a second call does not wrap the hook again

    class Interrupted:
        def __del__(self):
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        Interrupted()  # garbage at once: its __del__ runs inside Python, not in this frame
        for _ in range(200):
            time.sleep(0.005)
    assert "Exception ignored" not in capsys.readouterr().err
    assert not getattr(sys.__unraisablehook__, "keeps_ctrl_c", False)
