"""Fast by default (issue 12 item 1): ``import jaxim`` gives XLA one CPU device per usable core,
leaves a user's own choice alone, and says once, naming the flag, when it could not set it.
Each case runs in a fresh subprocess (the device count is fixed when JAX's backend starts)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from jaxim import devices

ROOT = str(Path(__file__).resolve().parent.parent)

PROBE = """
import json, os, sys, warnings
warnings.simplefilter("always")
with warnings.catch_warnings(record=True) as caught:
    if "{before}" == "jax":
        import jax; jax.numpy.zeros(1)   # the backend starts before jaxim is imported
    if {cores} is not None:
        os.sched_setaffinity(0, set(sorted(os.sched_getaffinity(0))[:{cores}]))
    import jaxim, jax
    from jaxim import devices
    devices.configure_cpu_devices()       # a second call: still one warning at most
    print(json.dumps(dict(devices=len(jax.devices()), cores=devices.usable_cores(),
                          warnings=[str(w.message) for w in caught])))
"""


def probe(before="", cores=None, **environ):
    env = {k: v for k, v in os.environ.items() if k not in ("XLA_FLAGS", "JAX_NUM_CPU_DEVICES")}
    env.update(PYTHONPATH=ROOT, JAX_PLATFORMS="cpu", **environ)
    out = subprocess.run([sys.executable, "-c", PROBE.format(before=before, cores=cores)],
                         env=env, capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    return json.loads(out.stdout.strip().splitlines()[-1])


def test_import_gives_one_device_per_usable_core():
    got = probe()
    assert got["devices"] == got["cores"] == devices.usable_cores()
    assert got["warnings"] == []


@pytest.mark.slow
@pytest.mark.skipif(devices.usable_cores() < 2, reason="needs 2 usable cores")
def test_the_affinity_mask_decides():
    got = probe(cores=1)
    assert got["devices"] == got["cores"] == 1 and got["warnings"] == []


@pytest.mark.slow
def test_the_users_flag_wins_and_a_different_count_is_named_once():
    n = devices.usable_cores()
    got = probe(XLA_FLAGS=f"--xla_force_host_platform_device_count={n + 1}")
    assert got["devices"] == n + 1
    assert len(got["warnings"]) == 1
    msg = got["warnings"][0]
    assert "XLA_FLAGS" in msg and f"--xla_force_host_platform_device_count={n}" in msg
    same = probe(JAX_NUM_CPU_DEVICES=str(n))
    assert same["devices"] == n and same["warnings"] == []


@pytest.mark.slow
def test_a_running_backend_is_kept_and_the_fix_is_named_once():
    got = probe(before="jax")
    assert got["devices"] == 1
    if got["cores"] == 1:
        assert got["warnings"] == []
    else:
        assert len(got["warnings"]) == 1
        msg = got["warnings"][0]
        assert "before" in msg and f"--xla_force_host_platform_device_count={got['cores']}" in msg


@pytest.mark.parametrize("environ, want", [
    ({}, None),
    ({"XLA_FLAGS": "--xla_cpu_something --xla_force_host_platform_device_count=4"},
     ("XLA_FLAGS", 4)),
    ({"XLA_FLAGS": "--xla_cpu_something"}, None),
    ({"JAX_NUM_CPU_DEVICES": "3"}, ("JAX_NUM_CPU_DEVICES", 3)),
    ({"JAX_NUM_CPU_DEVICES": "x"}, ("JAX_NUM_CPU_DEVICES", None)),
])
def test_user_choice_reads_the_environment(environ, want):
    assert devices.user_choice(environ) == want
