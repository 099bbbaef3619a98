"""A lost peer in one line, naming it, within seconds: the runtime declares a process gone after
:data:`jaxim.distributed.HEARTBEAT_TIMEOUT_S` without a heartbeat (JAX's default waited 100 s),
and the survivor's one line names the process it lost, with none of the runtime's text."""

import os
import signal
import subprocess
import time

import pytest

from test_distributed_child import PROG, _args, _relay
from test_distributed_peer import two_process_study

pytestmark = pytest.mark.early(10)

#: The runtime's lines on process 0 when process 1 stops sending heartbeats (shortened).
HEARTBEAT_LOG = [
    "E1224 12:21:58.993290     389 coordination_service.cc:1549] [1048] Use error polling to "
    "propagate the following error to all tasks: UNAVAILABLE: The following tasks are unhealthy "
    "(stopped sending heartbeats):\n",
    "1\n",
    "The tasks have crashed. Check the task logs for an earlier error, or scheduler events (e.g. "
    "preemption, eviction) to debug further. [type.googleapis.com/tensorflow.Coordination"
    "ServiceError='']\n",
    "F1224 12:21:58.994328     406 client.h:80] Terminating process because the JAX distributed "
    "service detected fatal errors. absl::Status: UNAVAILABLE: The following tasks are unhealthy "
    "(stopped sending heartbeats):\n",
    "1\n",
    "\n",
    "RPC: /xla.coordination.CoordinationService/PollForError [type.googleapis.com/tensorflow."
    "CoordinationServiceError='']\n",
    "*** Check failure stack trace: ***\n",
]


def test_the_heartbeat_timeout_is_seconds_not_minutes():
    from jaxim import distributed

    assert distributed.HEARTBEAT_TIMEOUT_S <= 10


def test_the_runtimes_continued_lines_are_kept_and_the_peer_named():
    from jaxim.study import child

    study = ["== (a) parameter study sarsa\n"]
    relay, shown = _relay([*study, *HEARTBEAT_LOG[:3], "== the study again\n",
                           *HEARTBEAT_LOG[3:]])
    assert shown == "".join(study) + "== the study again\n", shown  # none of the runtime's
    line = child.explain(_args(pid=0), -int(signal.SIGABRT), True, relay.log, 60)
    assert line.startswith("process 0 of 2: another process of this study stopped in the "
                           "middle of the run (the runtime said: UNAVAILABLE: The following "
                           "tasks are unhealthy"), line
    assert "it was process 1: see that process's own output" in line
    assert "--resume" in line


def test_a_collective_that_lost_its_peer_names_it():
    from jaxim import distributed

    class JaxRuntimeError(RuntimeError):
        pass

    e = JaxRuntimeError("DEADLINE_EXCEEDED: Gloo barrier timed out waiting for "
                        "/job:jax_worker/replica:0/task:1")
    line = distributed.lost_peer(e)
    assert line is not None and "it was process 1: see that process's own output" in line
    assert distributed.lost_peer(ValueError("DEADLINE_EXCEEDED")) is None


@pytest.mark.slow
def test_a_peer_that_stops_answering_is_named_within_seconds(tmp_path):
    """Process 1 (its supervisor and the child doing the work) stopped with SIGSTOP in stage
    (a): no connection is reset, so only the heartbeat tells process 0; it ends in one line
    naming process 1 well before JAX's default of 100 s."""
    procs = two_process_study(tmp_path)
    stopped = []
    try:
        for line in procs[1].stdout:
            if "(a) parameter study" in line:
                break
        kids = subprocess.run(["pgrep", "-P", str(procs[1].pid)], capture_output=True,
                              text=True).stdout.split()
        stopped = [int(k) for k in kids] + [procs[1].pid]
        for pid in stopped:
            os.kill(pid, signal.SIGSTOP)
        t0 = time.monotonic()
        out, _ = procs[0].communicate(timeout=90)
        elapsed = time.monotonic() - t0
    finally:
        for pid in stopped:
            try:
                os.kill(pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
        for p in procs:
            if p.poll() is None:
                p.kill()
            p.wait()
    assert procs[0].returncode == 1, out[-3000:]
    assert elapsed < 40, elapsed
    errors = [ln for ln in out.splitlines() if ln.startswith(f"{PROG}: error")]
    assert len(errors) == 1 and "it was process 1" in errors[0], out[-3000:]
    assert errors[0].startswith(f"{PROG}: error: process 0 of 2: another process of this study "
                                "stopped in the middle of the run (")
    assert "Check failure stack trace" not in out and "The tasks have crashed" not in out
