"""A multi-process study runs its work in a child process (docs/design.md section 4.9): a
process whose coordinator is gone, or that cannot join in time, ends in one line naming it and
the fix (exit 1), never a C++ abort (exit 134) and its screen of log lines."""

import argparse
import os
import signal
import socket
import subprocess
import sys
import threading
import time

import pytest

from test_distributed import ROOT, _env, _free_port
from test_distributed_peer import kill_in_stage_a

pytestmark = pytest.mark.early(10)

PROG = "python -m jaxim.study"
#: Lines as the runtime writes them when process 0 is killed mid-run (shortened).
ABORT_LOG = [
    "E1223 22:19:07.467422   24478 coordination_service_agent.cc:289] Polled an error from "
    "coordination service (this can be an error from this or another task).\n",
    "F1223 22:19:07.467487   24478 client.h:80] Terminating process because the JAX distributed "
    "service detected fatal errors. This most likely indicates that another task died. "
    "absl::Status: UNAVAILABLE: Failed to send RPC to coordination service. Either the leader "
    "task was preempted/died/restarted unexpectedly\n",
    "Additional GRPC error information from remote target coordination_service while calling "
    "/xla.coordination.CoordinationService/PollForError:\n",
    ':UNKNOWN:Error received from peer  {grpc_message:"Socket closed", grpc_status:14}\n',
    "*** Check failure stack trace: ***\n",
    "    @     0x7f2d99b10634  absl::lts_20260107::log_internal::LogMessage::SendToLog()\n",
    "    @     0x7f2db30a71f5  (unknown)\n",
    "Fatal Python error: Aborted\n",
    "\n",
    'Current thread 0x00007f (most recent call first):\n',
    '  File "/x/jaxim/engine/loop.py", line 10 in run\n',
]


def _args(pid=1, n=2, coordinator="127.0.0.1:5000"):
    return argparse.Namespace(process_id=pid, num_processes=n, coordinator=coordinator)


def _relay(lines, show_all=False):
    from jaxim.study import child

    r, w = os.pipe()
    err_r, err_w = os.pipe()
    saved = sys.stderr
    sys.stderr = os.fdopen(err_w, "w")
    try:
        relay = child._Relay(os.fdopen(r, "rb"), show_all, PROG)
        with os.fdopen(w, "wb") as f:
            f.write("".join(lines).encode())
        relay.thread.join(10)
    finally:
        sys.stderr.close()
        sys.stderr = saved
    with os.fdopen(err_r, newline="") as f:
        return relay, f.read()


def test_the_relay_passes_the_studys_lines_and_keeps_the_runtimes():
    from jaxim.study import child

    study = ["== (a) parameter study sarsa\n", "   [####    ] 4/8 agents\r",
             "   [########] 8/8 agents\n"]
    relay, shown = _relay([study[0], child.JOINED + "\n", *study[1:], *ABORT_LOG])
    assert shown == "".join(study)
    assert relay.joined.is_set() and not relay.said
    assert relay.log == [ln.rstrip("\n") for ln in ABORT_LOG]
    relay, shown = _relay([*study, *ABORT_LOG], show_all=True)  # JAXIM_TRACEBACK: everything
    assert shown == "".join(study + ABORT_LOG) and not relay.joined.is_set()
    relay, shown = _relay([f"{PROG}: error: process 1 of 2: ...\n"])
    assert relay.said


def test_an_abort_after_joining_is_the_lost_coordinator():
    from jaxim.study import child

    log = [ln.rstrip("\n") for ln in ABORT_LOG]
    assert child.runtime_reason(log) == "UNAVAILABLE: Failed to send RPC to coordination service"
    line = child.explain(_args(), -int(signal.SIGABRT), True, log, 60)
    assert line.startswith("process 1 of 2: lost the coordinator at 127.0.0.1:5000 (process 0) "
                           "in the middle of the run (the runtime said: UNAVAILABLE: Failed")
    assert "start every process again with --resume" in line
    assert child.explain(_args(), 134, True, log, 60) == line
    line0 = child.explain(_args(pid=0), -int(signal.SIGABRT), True, log, 60)
    assert line0.startswith("process 0 of 2: the runtime ended this process in the middle")


def test_an_abort_before_joining_names_the_start_up_timeout():
    from jaxim.study import child

    log = ["F1223 22:21:01.829980   25463 client.h:80] Terminating process because the JAX "
           "distributed service detected fatal errors. absl::Status: DEADLINE_EXCEEDED: "
           "Deadline Exceeded"]
    line = child.explain(_args(), -int(signal.SIGABRT), False, log, 7)
    assert line.startswith("process 1 of 2: could not join the other processes through the "
                           "coordinator at 127.0.0.1:5000 within the start-up timeout of 7 s "
                           "(the runtime said: DEADLINE_EXCEEDED: Deadline Exceeded)")
    assert "JAXIM_DISTRIBUTED_TIMEOUT" in line
    killed = child.explain(_args(), -int(signal.SIGKILL), True, [], 7)
    assert killed.startswith("process 1 of 2: was ended by SIGKILL from outside this study")


def test_only_a_multi_process_study_runs_in_a_child(monkeypatch):
    from jaxim.study import child
    from jaxim.study.args import build_parser

    monkeypatch.delenv(child.CHILD_ENV, raising=False)
    monkeypatch.delenv("JAXIM_DISTRIBUTED", raising=False)
    one = build_parser().parse_args(["--scenario", "market"])
    two = build_parser().parse_args(["--scenario", "market", "--coordinator", "h:1",
                                     "--num-processes", "2", "--process-id", "0"])
    assert not child.wanted(one) and child.wanted(two)
    monkeypatch.setenv(child.CHILD_ENV, "1")
    assert not child.wanted(two)


def _study(out, addr, pid, extra_env=None):
    env = {**_env(), **(extra_env or {})}
    return subprocess.Popen(
        [sys.executable, "-u", "-m", "jaxim.study", "--scenario", "gridworld", "--quick",
         "--methods", "sarsa,im", "--episodes", "300", "--no-figures", "--out", out,
         "--coordinator", addr, "--num-processes", "2", "--process-id", str(pid)],
        env=env, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def _no_runtime_lines(err):
    assert "Check fail" not in err and "Terminating process" not in err, err[-3000:]
    assert not any(ln.lstrip().startswith("@ 0x") for ln in err.splitlines()), err[-3000:]
    errors = [ln for ln in err.splitlines() if ln.startswith(PROG)]
    assert len(errors) == 1, err[-3000:]
    return errors[0]


@pytest.mark.slow
def test_the_coordinator_killed_mid_run_ends_process_1_in_one_line(tmp_path):
    from jaxim import io

    out, addr = str(tmp_path / "o"), f"127.0.0.1:{_free_port()}"
    procs = [_study(out, addr, i) for i in range(2)]
    # kill process 0's command in stage (a): the child running its work follows within a second
    (_, err), elapsed = kill_in_stage_a(procs, victim=0, lines=procs[0].stderr, timeout=120)
    assert procs[1].returncode == 1, err[-3000:]
    assert elapsed < 30, elapsed
    line = _no_runtime_lines(err)
    assert line.startswith(f"{PROG}: error: process 1 of 2: lost the coordinator at {addr} "
                           "(process 0) in the middle of the run"), line
    assert line.endswith("start every process again with --resume (the finished chunks are "
                         "kept)")
    assert io.lock_holder(out) is None  # the killed child's lock is free


def _fake_coordinator():
    """A process 0 that answers the roll call, then accepts connections and says nothing: the
    runtime's registration never completes."""
    port = _free_port()
    srv = socket.socket()
    srv.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
    srv.bind(("127.0.0.1", port))
    srv.listen(8)
    held = []

    def serve():
        while True:
            try:
                conn, _ = srv.accept()
            except OSError:
                return
            held.append(conn)
            if len(held) == 1:
                conn.recv(4096)
                conn.sendall(b'{"ok": true}\n')

    threading.Thread(target=serve, daemon=True).start()
    return srv, held, f"127.0.0.1:{port}"


@pytest.mark.slow
def test_a_process_whose_coordinator_never_starts_ends_in_one_line(tmp_path):
    srv, held, addr = _fake_coordinator()
    try:
        t0 = time.monotonic()
        p = _study(str(tmp_path / "o"), addr, 1, {"JAXIM_DISTRIBUTED_TIMEOUT": "3"})
        _, err = p.communicate(timeout=120)
        elapsed = time.monotonic() - t0
    finally:
        srv.close()
        for c in held:
            c.close()
    assert p.returncode == 1, err[-3000:]
    assert elapsed < 60, elapsed
    line = _no_runtime_lines(err)
    assert line.startswith(f"{PROG}: error: process 1 of 2: could not join the other processes "
                           f"through the coordinator at {addr} within the start-up timeout of "
                           "3 s"), line


def test_a_child_whose_parent_is_gone_ends_at_once():
    """Even when the parent died before the child started to watch it (a pid not its parent)."""
    code = ("import time; from jaxim.study import child; child.watch_parent(); time.sleep(30); "
            "print('ran on')")
    env = {**_env(), "JAXIM_STUDY_CHILD": str(2**22 + 12345)}  # not this child's parent
    t0 = time.monotonic()
    p = subprocess.run([sys.executable, "-c", code], env=env, cwd=ROOT, capture_output=True,
                       text=True, timeout=60)
    assert p.returncode == 1 and "ran on" not in p.stdout, p.stderr[-2000:]
    assert time.monotonic() - t0 < 20


def _listening(port):
    with open("/proc/net/tcp") as f:
        return any(row.split()[1].endswith(f":{port:04X}") and row.split()[3] == "0A"
                   for row in f.readlines()[1:])


@pytest.mark.slow
@pytest.mark.parametrize("sig, code", [(signal.SIGINT, 130), (signal.SIGTERM, 143)])
def test_a_signal_to_the_command_stops_its_child(tmp_path, sig, code):
    """Ctrl-C reaches the child through the parent (it has its own process group); SIGTERM,
    which JAX's runtime catches and ignores, ends it too."""
    port = _free_port()
    p = _study(str(tmp_path / "o"), f"127.0.0.1:{port}", 0)  # process 0 waits for process 1
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline and not _listening(port):  # the child's roll call
        time.sleep(0.2)
    kids = open(f"/proc/{p.pid}/task/{p.pid}/children").read().split()
    t0 = time.monotonic()
    p.send_signal(sig)
    _, err = p.communicate(timeout=60)
    assert p.returncode == code, err[-3000:]
    assert time.monotonic() - t0 < 15
    assert err.splitlines()[-1] == f"{PROG}: stopped; --resume continues", err[-3000:]
    assert len(kids) == 1 and not os.path.exists(f"/proc/{kids[0]}")


def test_a_stray_connection_does_not_end_the_roll_call():
    """A port probe or health check on process 0's port is not a process of the study."""
    from jaxim import distributed

    addr = f"127.0.0.1:{_free_port()}"
    host = threading.Thread(target=distributed.roll_call, args=(addr, 2, 0, 20))
    host.start()
    deadline = time.monotonic() + 10
    while not _listening(int(addr.rsplit(":", 1)[1])) and time.monotonic() < deadline:
        time.sleep(0.05)
    for junk in (b"{}\n", b"GET / HTTP/1.0\r\n\r\n", b""):
        with socket.create_connection(("127.0.0.1", int(addr.rsplit(":", 1)[1]))) as c:
            c.sendall(junk)
    distributed.roll_call(addr, 2, 1, 20)  # raises if process 0 gave up on the junk
    host.join(20)
    assert not host.is_alive()


@pytest.mark.parametrize("value", ["abc", "0", "-5", "nan", "inf"])
def test_a_bad_start_up_timeout_is_named_before_anything_starts(monkeypatch, capsys, value):
    from jaxim import study

    monkeypatch.setenv("JAXIM_DISTRIBUTED_TIMEOUT", value)
    with pytest.raises(SystemExit) as e:
        study.main(["--scenario", "market", "--coordinator", "127.0.0.1:1", "--num-processes",
                    "2", "--process-id", "1"])
    assert e.value.code == 2
    assert (f"JAXIM_DISTRIBUTED_TIMEOUT must be a number of seconds in (0, 1e6), got {value!r}"
            in capsys.readouterr().err)
