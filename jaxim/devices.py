"""How many XLA host devices a process uses (docs/design.md §4.9).

On a CPU one XLA device runs the engine's loop on one thread; splitting the agents over one
device per usable core is what makes several cores pay (``python -m benchmarks.throughput``,
``benchmarks/RESULTS.md``). The count must be chosen before JAX's backend starts. Importing
jaxim changes nothing; jaxim chooses in one function, :func:`configure_cpu_devices`, which the
engine calls when a run first asks for its devices (:func:`jaxim.engine.default_devices`) and
the command-line entry points call first thing. It gives XLA one CPU device per usable core and
says so in one line on stderr, unless

- the switch says otherwise: ``JAXIM_CPU_DEVICES=0`` (or ``off``) keeps JAX's default,
  ``JAXIM_CPU_DEVICES=N`` asks for N devices, ``auto`` (or unset) for one per usable core;
- the user chose a count (``XLA_FLAGS`` with ``--xla_force_host_platform_device_count``,
  ``JAX_NUM_CPU_DEVICES``, or ``jax.config.update("jax_num_cpu_devices", ...)``);
- or JAX's backend already runs.

In those cases it changes nothing and says nothing. Results never depend on the count.
"""

from __future__ import annotations

import os
import re
import sys

DEVICE_FLAG = "--xla_force_host_platform_device_count"
#: The switch: ``auto`` (the default), ``0``/``off``, or a count.
SWITCH = "JAXIM_CPU_DEVICES"
_decided = False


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


def requested(environ=None) -> int | None:
    """The device count :data:`SWITCH` asks jaxim to set: the usable cores for ``auto`` or
    unset, None for ``0`` or ``off`` (jaxim leaves JAX's default), N for a positive N."""
    environ = os.environ if environ is None else environ
    value = environ.get(SWITCH, "").strip().lower()
    if value in ("", "auto"):
        return usable_cores()
    if value in ("0", "off"):
        return None
    if value.isdigit():
        return int(value)
    raise ValueError(f"{SWITCH}={environ[SWITCH]!r}: expected 'auto' (one XLA CPU device per "
                     f"usable core), '0' or 'off' (JAX's default), or a positive device count")


def configure_cpu_devices(environ=None, announce: bool = True) -> int | None:
    """Give XLA's CPU backend the count :func:`requested` asks for, unless the user chose one
    or JAX's backend already runs; the first call decides and later calls do nothing. Says so
    in one line on stderr (with ``announce``, and where the count is not JAX's default of 1).
    Returns the count set, or None where nothing changed.

    Only the CPU backend's device count is touched: on a GPU machine the setting is inert."""
    global _decided
    n = requested(environ)  # a bad switch is an error at every call, not only the first
    if _decided:
        return None
    _decided = True
    if n is None or user_choice(environ) is not None:
        return None
    # lazy: the report's start and the figure workers read requested() and usable_cores()
    # without JAX (importing jax costs ~0.8 s, -X importtime); importing it starts no backend
    import jax

    if jax.config.jax_num_cpu_devices != -1:  # the user's own jax.config.update
        return None
    try:
        jax.config.update("jax_num_cpu_devices", n)
    except RuntimeError:  # the backend already runs: its devices stay as they are
        return None
    if announce and n != 1:
        how = "one per usable core" if n == usable_cores() else f"{SWITCH}={n}"
        print(f"jaxim: {n} XLA CPU devices ({how}; {SWITCH}=0 keeps JAX's default)",
              file=sys.stderr)
    return n
