"""The benchmark's harness: fresh worker processes on chosen cores, and what the report records.

Every measurement runs in a fresh subprocess (``python -m benchmarks.workloads SPEC``), so each
jaxim configuration starts the way a user's Python does: the environment is the parent's minus
every XLA/JAX device flag, plus what the configuration asks for, and the worker restricts itself
to its cores (``os.sched_setaffinity``, the same as ``taskset -c``) before it imports anything
that starts threads. Nothing here imports jax.
"""

from __future__ import annotations

import json
import os
import platform
import resource
import subprocess
import sys
from importlib import metadata

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
DEVICE_FLAG = "--xla_force_host_platform_device_count"
#: environment variables that choose JAX's CPU devices; removed for a "no flags" run
DEVICE_VARS = ("XLA_FLAGS", "JAX_NUM_CPU_DEVICES", "JAXIM_CPU_DEVICES")


def usable_cpus() -> list[int]:
    """The CPUs this process may run on (its affinity mask; all CPUs where there is none)."""
    try:
        return sorted(os.sched_getaffinity(0))
    except AttributeError:
        return list(range(os.cpu_count() or 1))


def pin(cpus) -> list[int] | None:
    """Restrict this process (and the threads it starts later) to ``cpus``; None where the OS
    cannot."""
    try:
        os.sched_setaffinity(0, set(cpus))
        return sorted(os.sched_getaffinity(0))
    except (AttributeError, OSError):
        return None


def worker_env(xla_devices: int | None = None) -> dict:
    """The parent's environment without JAX device flags; with ``xla_devices``, asking XLA for
    that many host devices. The checkout comes first on ``PYTHONPATH``."""
    env = {k: v for k, v in os.environ.items() if k not in DEVICE_VARS}
    if xla_devices:
        env["XLA_FLAGS"] = f"{DEVICE_FLAG}={int(xla_devices)}"
    path = [p for p in env.get("PYTHONPATH", "").split(os.pathsep) if p]
    env["PYTHONPATH"] = os.pathsep.join([ROOT] + [p for p in path if p != ROOT])
    return env


def run_worker(spec: dict, timeout: float | None = None) -> dict:
    """Run one measurement (``spec``, see :mod:`benchmarks.workloads`) in a fresh process and
    return its JSON result. ``spec["xla_devices"]`` sets the worker's environment."""
    cmd = [sys.executable, "-m", "benchmarks.workloads", json.dumps(spec)]
    proc = subprocess.run(cmd, cwd=ROOT, env=worker_env(spec.get("xla_devices")),
                          capture_output=True, text=True, timeout=timeout)
    if proc.returncode != 0:
        raise RuntimeError(f"worker {spec.get('what')} failed (exit {proc.returncode}):\n"
                           f"{proc.stderr[-3000:]}")
    return json.loads(proc.stdout.strip().splitlines()[-1])


def ru_maxrss_mb() -> float:
    """``ru_maxrss`` of this process in MB (kB on Linux, bytes on macOS)."""
    r = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    return r / (1024.0 * 1024.0) if sys.platform == "darwin" else r / 1024.0


def peak_rss_mb() -> float:
    """Peak resident memory of this process (``VmHWM``; ``ru_maxrss`` where there is none).
    Each worker is a fresh process, so this is its own peak."""
    try:
        with open("/proc/self/status") as f:
            for line in f:
                if line.startswith("VmHWM:"):
                    return int(line.split()[1]) / 1024.0
    except (OSError, ValueError, IndexError):
        pass
    return ru_maxrss_mb()


def machine_info() -> dict:
    model = platform.processor() or platform.machine()
    mem_gb = None
    try:
        with open("/proc/cpuinfo") as f:
            model = next((ln.split(":", 1)[1].strip() for ln in f
                          if ln.startswith("model name")), model)
        with open("/proc/meminfo") as f:
            mem_gb = next((round(int(ln.split()[1]) / 1024 ** 2, 1) for ln in f
                           if ln.startswith("MemTotal")), None)
    except OSError:
        pass
    return dict(cpu_model=model, cores=os.cpu_count(), usable_cores=len(usable_cpus()),
                memory_gb=mem_gb, platform=platform.platform(), hostname=platform.node(),
                loadavg_start=list(os.getloadavg()))


def versions() -> dict:
    """Installed versions, read from the package metadata (nothing is imported)."""
    def v(name):
        try:
            return metadata.version(name)
        except metadata.PackageNotFoundError:
            return None
    return dict(python=platform.python_version(),
                **{n: v(n) for n in ("jax", "jaxlib", "numpy", "numba")})


def git_info() -> dict:
    def git(*args):
        try:
            return subprocess.run(["git", *args], cwd=ROOT, capture_output=True, text=True,
                                  timeout=10).stdout.strip()
        except (OSError, subprocess.SubprocessError):
            return ""
    return dict(commit=git("rev-parse", "HEAD") or None,
                engine_last_commit=git("log", "-1", "--format=%h %s", "--", "jaxim/engine.py"),
                dirty=bool(git("status", "--porcelain", "--", "jaxim", "benchmarks")))
