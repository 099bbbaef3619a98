"""How many XLA host devices a process uses (docs/design.md §4).

On a CPU, one XLA device runs the engine's loop on one thread; splitting the agents over one
device per usable core is what makes several cores pay (measured in ``benchmarks/RESULTS.md``).
The number of devices must be chosen before JAX's backend starts, so ``import jaxim`` calls
:func:`configure_cpu_devices`. Results never depend on it.
"""

from __future__ import annotations

import os
import re
import warnings

DEVICE_FLAG = "--xla_force_host_platform_device_count"
_warned = False


def usable_cores() -> int:
    """Cores this process may run on (its affinity mask where the OS has one)."""
    try:
        return len(os.sched_getaffinity(0)) or 1
    except AttributeError:  # not Linux
        return os.cpu_count() or 1


def user_choice(environ=None) -> tuple[str, int | None] | None:
    """The host-device count the user chose through the environment, as ``(how, count)``
    (count None where it cannot be read), or None where they chose nothing."""
    environ = os.environ if environ is None else environ
    m = re.search(DEVICE_FLAG.lstrip("-") + r"=(\d+)", environ.get("XLA_FLAGS", ""))
    if m or DEVICE_FLAG.lstrip("-") in environ.get("XLA_FLAGS", ""):
        return "XLA_FLAGS", int(m.group(1)) if m else None
    if environ.get("JAX_NUM_CPU_DEVICES"):
        v = environ["JAX_NUM_CPU_DEVICES"]
        return "JAX_NUM_CPU_DEVICES", int(v) if v.isdigit() else None
    return None


def _warn_once(message: str) -> None:
    global _warned
    if not _warned:
        _warned = True
        warnings.warn(message, stacklevel=3)


def _how_to(n: int) -> str:
    return (f"set XLA_FLAGS={DEVICE_FLAG}={n} (or JAX_NUM_CPU_DEVICES={n}) before Python "
            f"starts, or import jaxim before any JAX operation runs")


def configure_cpu_devices(environ=None) -> int | None:
    """Give XLA one host device per usable core, unless the user chose a count
    (``XLA_FLAGS`` with ``--xla_force_host_platform_device_count``, ``JAX_NUM_CPU_DEVICES``,
    or ``jax.config.update("jax_num_cpu_devices", ...)``) or JAX's backend is already running.
    Then nothing changes, and where the CPU devices differ from the usable cores a warning
    (once) says what jaxim would have set and how. Returns the count set, or None.

    Only the CPU backend's device count is touched: on a GPU machine the setting is inert and
    no warning is given."""
    import jax

    n = usable_cores()
    chosen = user_choice(environ)
    if chosen is not None:
        how, count = chosen
        if count is not None and count != n:
            _warn_once(f"jaxim: {how} gives XLA {count} CPU device(s) but this process may use "
                       f"{n} cores; jaxim runs fastest with one device per core: "
                       f"{_how_to(n)}")
        return None
    if jax.config.jax_num_cpu_devices != -1:  # the user's own jax.config.update
        return None
    try:
        jax.config.update("jax_num_cpu_devices", n)
    except RuntimeError:  # the backend already runs (e.g. JAX was used before import jaxim)
        if jax.default_backend() == "cpu" and len(jax.devices()) != n:
            _warn_once(f"jaxim: JAX started with {len(jax.devices())} CPU device(s) before "
                       f"jaxim could give it one per usable core ({n}); jaxim runs fastest "
                       f"with {n}: {_how_to(n)}")
        return None
    return n
