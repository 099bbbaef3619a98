"""Running one study as N cooperating processes, through JAX's multi-controller runtime.

After :func:`initialize`, ``jax.devices()`` lists the devices of every process; the engine lays its
agents over all of them (one global mesh over the agents axis), each process runs the agents on its
own devices, and the results are gathered back to every process. On CPUs the collectives go
through gloo. Nothing else in jaxim changes: the same ``run_grid`` call gives bit-identical
results with 1 or N processes, because an agent's numbers depend only on its own seed.

Two processes on one machine::

    python -m jaxim.study --scenario market --coordinator 127.0.0.1:12345 --num-processes 2 --process-id 0 &
    python -m jaxim.study --scenario market --coordinator 127.0.0.1:12345 --num-processes 2 --process-id 1

On a cluster whose scheduler JAX recognises (SLURM, Open MPI, ...) ``--num-processes`` alone (or
``JAXIM_DISTRIBUTED=1``) lets JAX read the rest from the environment.
"""

from __future__ import annotations

import hashlib
import json
import os
import re
import socket
import sys
import time

import jax
import numpy as np
from jax.experimental import multihost_utils

DEFAULT_TIMEOUT_S = 60


def startup_timeout() -> float:
    """The start-up timeout in seconds: ``JAXIM_DISTRIBUTED_TIMEOUT`` (default 60);
    ValueError naming the value when it is not a positive number."""
    text = os.environ.get("JAXIM_DISTRIBUTED_TIMEOUT", "")
    if not text.strip():
        return float(DEFAULT_TIMEOUT_S)
    try:
        value = float(text)
    except ValueError:
        value = float("nan")
    if not 0 < value < 1e6:
        raise ValueError(f"JAXIM_DISTRIBUTED_TIMEOUT must be a number of seconds in (0, 1e6), "
                         f"got {text!r}")
    return value


def parse_address(address: str) -> tuple[str, int]:
    """``(host, port)`` of ``HOST:PORT``; ValueError naming the address otherwise."""
    host, _, port = str(address).rpartition(":")
    if not host or not port.isdigit() or not 1 <= int(port) <= 65535:
        raise ValueError(f"--coordinator must be HOST:PORT with a port in 1..65535, got "
                         f"{address!r}")
    return host.strip("[]"), int(port)


def wait_for_coordinator(address: str, timeout_s: float) -> None:
    """Return once ``HOST:PORT`` accepts TCP connections; raise ``RuntimeError`` after
    ``timeout_s`` seconds otherwise (JAX itself would abort the process with a stack trace)."""
    host, port = parse_address(address)
    deadline = time.monotonic() + timeout_s
    last = None
    while time.monotonic() < deadline:
        try:
            with socket.create_connection((host, port), timeout=1.0):
                return
        except OSError as e:  # not up yet, or unreachable
            last = e
            time.sleep(0.2)
    raise RuntimeError(f"cannot reach the coordinator at {address} within {timeout_s:g} s "
                       f"({last}); start process 0 first, or check the address and firewall")


def _send(conn, record: dict) -> None:
    conn.sendall((json.dumps(record) + "\n").encode())


def _receive(conn, timeout: float) -> dict:
    conn.settimeout(max(timeout, 0.1))
    data = b""
    while not data.endswith(b"\n") and len(data) < 4096:
        block = conn.recv(4096)
        if not block:
            break
        data += block
    record = json.loads(data.decode() or "{}")
    return record if isinstance(record, dict) else {}


def _host_roll_call(address: str, num_processes: int, deadline: float) -> None:
    """Process 0's side of :func:`roll_call`."""
    _, port = parse_address(address)
    listener = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
    listener.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
    try:
        listener.bind(("", port))
    except OSError as e:
        listener.close()
        raise RuntimeError(f"process 0 cannot listen on port {port} of --coordinator {address} "
                           f"({e.strerror}): another study's process 0 may hold it; choose "
                           "another port") from None
    listener.listen(num_processes)
    peers: dict = {}
    try:
        while len(peers) < num_processes - 1:
            listener.settimeout(max(deadline - time.monotonic(), 0.01))
            try:
                conn, _ = listener.accept()
            except socket.timeout:
                missing = sorted(set(range(1, num_processes)) - set(peers))
                raise RuntimeError(
                    f"process 0 waited in vain for processes {missing} of {num_processes}: start each with "
                    f"--coordinator {address} --num-processes {num_processes} and its own "
                    "--process-id (JAXIM_DISTRIBUTED_TIMEOUT sets the wait)") from None
            try:
                hello = _receive(conn, deadline - time.monotonic())
            except (OSError, ValueError):
                conn.close()
                continue
            pid, n = hello.get("id"), hello.get("n")
            if not isinstance(n, int) or isinstance(n, bool):  # not a jaxim process (a port
                conn.close()  # probe, a health check): ignore it, keep waiting
                continue
            why = None
            if n != num_processes:
                why = (f"it was given --num-processes {n}, process 0 {num_processes}: give every "
                       "process the same --num-processes")
            elif not isinstance(pid, int) or not 0 < pid < num_processes:
                why = f"--process-id {pid!r} is not in [1, {num_processes})"
            elif pid in peers:
                why = (f"two processes were given --process-id {pid}: give each process its "
                       f"own --process-id in [0, {num_processes})")
            if why is not None:
                for c in [conn, *peers.values()]:
                    _send(c, {"error": why})
                raise RuntimeError(f"process 0: {why}")
            peers[pid] = conn
        for c in peers.values():
            _send(c, {"ok": True})
        for c in peers.values():  # the peers close first, so the port is free for JAX at once
            try:
                _receive(c, 5.0)
            except (OSError, ValueError):
                pass
    finally:
        for c in peers.values():
            c.close()
        listener.close()


def _join_roll_call(address: str, num_processes: int, process_id: int,
                    timeout_s: float) -> None:
    """A process's side of :func:`roll_call`."""
    deadline = time.monotonic() + timeout_s
    host, port = parse_address(address)
    last = None
    while True:
        try:
            conn = socket.create_connection((host, port), timeout=1.0)
            break
        except OSError as e:
            last = e
            if time.monotonic() > deadline:
                raise RuntimeError(f"process {process_id}: cannot reach the coordinator at "
                                   f"{address} within {timeout_s:g} s ({last}); start process "
                                   "0 first, or check the address and firewall") from None
            time.sleep(0.2)
    with conn:
        try:
            _send(conn, {"id": process_id, "n": num_processes})
            reply = _receive(conn, deadline - time.monotonic())
        except (OSError, ValueError) as e:
            raise RuntimeError(f"process {process_id}: no answer from process 0 at {address} "
                               f"({e}); is it a jaxim study of the same version?") from None
    if not reply.get("ok"):
        raise RuntimeError(f"process {process_id}: {reply.get('error') or 'refused by process 0'}")


def roll_call(address: str, num_processes: int, process_id: int, timeout_s: float) -> None:
    """Before JAX's runtime starts (which aborts the process on a missing or doubled peer):
    process 0 listens on the coordinator's port until every other process has called in with
    its id, refusing a doubled id or another process count; each raises ``RuntimeError`` naming
    the process and the fix within ``timeout_s`` seconds. Then the port is left to JAX."""
    deadline = time.monotonic() + timeout_s
    if process_id == 0:
        if num_processes > 1:
            _host_roll_call(address, num_processes, deadline)
    else:
        _join_roll_call(address, num_processes, process_id, timeout_s)


#: Environment variables by which JAX's cluster detection recognises a scheduler that supplies
#: the coordinator and process ids itself (jax._src.clusters: SLURM, Open MPI).
CLUSTER_VARIABLES = {"SLURM": ("SLURM_JOB_ID", "SLURM_STEP_NODELIST", "SLURM_NTASKS",
                               "SLURM_PROCID", "SLURM_LOCALID"),
                     "Open MPI": ("OMPI_MCA_orte_hnp_uri",)}


#: Seconds without a heartbeat after which the runtime declares a process of the study gone
#: (JAX's default, 100 s, left the others waiting that long before saying anything).
HEARTBEAT_TIMEOUT_S = 10


def initialize(coordinator: str | None = None, num_processes: int | None = None,
               process_id: int | None = None, timeout_s: float | None = None) -> None:
    """Join (or, as process 0, start) a multi-process JAX runtime with gloo CPU collectives.

    With no coordinator, JAX's cluster auto-detection fills in the arguments (SLURM etc.).
    Must run before anything touches ``jax.devices()``.
    """
    timeout_s = float(timeout_s or startup_timeout())
    if coordinator is not None:
        if num_processes is None or process_id is None:
            raise ValueError("--coordinator needs --num-processes and --process-id")
        if not 0 <= process_id < num_processes:
            raise ValueError(f"--process-id must be in [0, {num_processes}), got {process_id}")
        roll_call(coordinator, num_processes, process_id, timeout_s)
        if process_id != 0:
            wait_for_coordinator(coordinator, timeout_s)
    jax.config.update("jax_cpu_collectives_implementation", "gloo")
    jax.distributed.initialize(coordinator_address=coordinator, num_processes=num_processes,
                               process_id=process_id, initialization_timeout=int(timeout_s),
                               heartbeat_timeout_seconds=HEARTBEAT_TIMEOUT_S)


def detected_cluster(environ=None) -> str | None:
    """The scheduler JAX would read the process layout from, or None."""
    environ = os.environ if environ is None else environ
    for name, variables in CLUSTER_VARIABLES.items():
        if all(v in environ for v in variables):
            return name
    return None


#: Most arguments compared by :func:`check_same_arguments` (a fixed size for the gather).
MAX_ARGUMENTS = 128


def argument_hashes(arguments: dict) -> np.ndarray:
    """One 64-bit hash per argument name (sorted), as ``uint32`` pairs, padded to
    ``MAX_ARGUMENTS`` rows; row ``MAX_ARGUMENTS`` hashes the list of names itself."""
    names = sorted(arguments)
    if len(names) > MAX_ARGUMENTS:
        raise ValueError(f"at most {MAX_ARGUMENTS} arguments can be compared, got {len(names)}")
    out = np.zeros((MAX_ARGUMENTS + 1, 2), np.uint32)

    def h(text):
        return np.frombuffer(hashlib.sha256(text.encode()).digest()[:8], np.uint32)

    for i, name in enumerate(names):
        out[i] = h(name + "=" + json.dumps(arguments[name], sort_keys=True, default=repr))
    out[MAX_ARGUMENTS] = h(json.dumps(names))
    return out


def check_same_arguments(arguments: dict, gathered=None) -> None:
    """Right after joining: every process must have been given the same ``arguments`` (a dict
    of name -> value; leave out what differs by design, such as the process id). The hashes of
    all processes are gathered (``gathered``: that ``[processes, ...]`` array, for a test);
    raises ``ValueError`` naming the arguments that differ, on every process."""
    mine = argument_hashes(arguments)
    if gathered is None:
        if jax.process_count() == 1:
            return
        gathered = np.asarray(multihost_utils.process_allgather(mine))
    if (gathered == mine).all():
        return
    names = sorted(arguments)
    if not (gathered[:, MAX_ARGUMENTS] == mine[MAX_ARGUMENTS]).all():
        raise ValueError("the processes of this study run different versions of jaxim (their "
                         "argument names differ); install the same version everywhere")
    differ = [n for i, n in enumerate(names) if not (gathered[:, i] == mine[i]).all()]
    procs = [p for p in range(gathered.shape[0]) if not (gathered[p] == gathered[0]).all()]
    mine_text = ", ".join(f"--{n.replace('_', '-')} {arguments[n]!r}" for n in differ)
    raise ValueError(f"the processes of one study were given different arguments: "
                     f"{', '.join('--' + n.replace('_', '-') for n in differ)} (processes "
                     f"{procs} differ from process 0; this one has {mine_text}); start every "
                     "process with the same arguments but --process-id")


def process_count() -> int:
    return jax.process_count()


def describe() -> str:
    """Which share of the devices this process runs."""
    return (f"process {jax.process_index()} of {jax.process_count()}: "
            f"{len(jax.local_devices())} of {len(jax.devices())} devices")


#: What the runtime's error says when a collective lost a peer process (gloo's TCP pairs).
_LOST_PEER = ("Connection closed by peer", "Connection reset by peer", "Broken pipe",
              "heartbeat", "unhealthy", "DEADLINE_EXCEEDED")


def peer_in(text: str) -> str | None:
    """``process N`` where the runtime's ``text`` names the task it lost (``/task:N``)."""
    m = re.search(r"task:(\d+)", text) or re.search(r"stopped sending heartbeats\):\s*(\d+)",
                                                    text)
    return f"process {m.group(1)}" if m else None


def lost_peer(error: BaseException) -> str | None:
    """The one line to show when ``error`` is the runtime's report that another process of
    the study is gone (killed, crashed, its machine lost) in the middle of a run; None for
    any other error."""
    text = str(error)
    if not isinstance(error, RuntimeError) or not any(m in text for m in _LOST_PEER):
        return None
    peer = peer_in(text)
    try:
        me = f"process {jax.process_index()} of {jax.process_count()}"
        if peer is None and jax.process_count() == 2:  # the one other process
            peer = f"process {1 - jax.process_index()}"
    except Exception:  # the runtime may be past answering
        me = "this process"
    first = next((ln.strip() for ln in text.splitlines() if ln.strip()), text)[:200]
    named = f"it was {peer}: " if peer else ""
    return (f"{me}: another process of this study stopped in the middle of the run ({first}); "
            f"{named}"
            "see that process's own output for why, then start every process again with "
            "--resume (the finished chunks are kept)")


def abandon(message: str, code: int = 1):
    """Print ``message`` and end this process at once, without JAX's shutdown: its barrier
    would wait for the processes that are gone, then abort this one with a C++ stack (exit
    134) a heartbeat timeout later. Files are written atomically and the output folder's
    lock is released before this is called, so nothing is lost by skipping it."""
    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except (OSError, ValueError):
            pass
    try:
        os.write(2, message.encode("utf-8", "replace"))
    except OSError:
        pass
    os._exit(code)
