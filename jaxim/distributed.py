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

import os
import socket
import time

DEFAULT_TIMEOUT_S = 60


def wait_for_coordinator(address: str, timeout_s: float) -> None:
    """Return once ``HOST:PORT`` accepts TCP connections; raise ``RuntimeError`` after
    ``timeout_s`` seconds otherwise (JAX itself would abort the process with a stack trace)."""
    host, _, port = address.rpartition(":")
    if not host or not port.isdigit():
        raise ValueError(f"coordinator address must be HOST:PORT, got {address!r}")
    deadline = time.monotonic() + timeout_s
    last = None
    while time.monotonic() < deadline:
        try:
            with socket.create_connection((host, int(port)), timeout=1.0):
                return
        except OSError as e:  # not up yet, or unreachable
            last = e
            time.sleep(0.2)
    raise RuntimeError(f"cannot reach the coordinator at {address} within {timeout_s:g} s "
                       f"({last}); start process 0 first, or check the address and firewall")


def initialize(coordinator: str | None = None, num_processes: int | None = None,
               process_id: int | None = None, timeout_s: float | None = None) -> None:
    """Join (or, as process 0, start) a multi-process JAX runtime with gloo CPU collectives.

    With no coordinator, JAX's cluster auto-detection fills in the arguments (SLURM etc.).
    Must run before anything touches ``jax.devices()``.
    """
    import jax

    timeout_s = float(timeout_s or os.environ.get("JAXIM_DISTRIBUTED_TIMEOUT", DEFAULT_TIMEOUT_S))
    if coordinator is not None:
        if num_processes is None or process_id is None:
            raise ValueError("--coordinator needs --num-processes and --process-id")
        if not 0 <= process_id < num_processes:
            raise ValueError(f"--process-id must be in [0, {num_processes}), got {process_id}")
        if process_id != 0:
            wait_for_coordinator(coordinator, timeout_s)
    jax.config.update("jax_cpu_collectives_implementation", "gloo")
    jax.distributed.initialize(coordinator_address=coordinator, num_processes=num_processes,
                               process_id=process_id, initialization_timeout=int(timeout_s))




def process_count() -> int:
    import jax

    return jax.process_count()


def describe() -> str:
    """Which share of the devices this process runs."""
    import jax

    return (f"process {jax.process_index()} of {jax.process_count()}: "
            f"{len(jax.local_devices())} of {len(jax.devices())} devices")
