"""How many XLA host devices a process uses (docs/design.md §4).

On a CPU, one XLA device runs the engine's loop on one thread; splitting the agents over one
device per usable core is what makes several cores pay (measured in ``benchmarks/RESULTS.md``).
The number of devices must be chosen before JAX's backend starts. Results never depend on it.
"""

from __future__ import annotations

import os


def usable_cores() -> int:
    """Cores this process may run on (its affinity mask where the OS has one)."""
    try:
        return len(os.sched_getaffinity(0)) or 1
    except AttributeError:  # not Linux
        return os.cpu_count() or 1


def configure_cpu_devices() -> None:
    """Give XLA one host device per usable core unless the user chose (``XLA_FLAGS`` with
    ``--xla_force_host_platform_device_count`` or ``JAX_NUM_CPU_DEVICES``). A backend that is
    already running keeps its devices."""
    if "xla_force_host_platform_device_count" in os.environ.get("XLA_FLAGS", ""):
        return
    if os.environ.get("JAX_NUM_CPU_DEVICES"):
        return
    import jax

    try:
        jax.config.update("jax_num_cpu_devices", usable_cores())
    except Exception:  # backend already initialised (e.g. called from a notebook): keep it
        pass
