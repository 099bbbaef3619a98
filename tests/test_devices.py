"""The CPU device layout (docs/design.md §4.9): ``import jaxim`` imports no JAX and changes
nothing; the engine's first request for devices gives XLA one CPU device per usable core and
says so in one line; ``JAXIM_CPU_DEVICES`` turns it off or sets the count; a user's own choice
and a running backend are kept, silently. Each case runs in a fresh subprocess (the device
count is fixed when JAX's backend starts)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from jaxim import devices

ROOT = str(Path(__file__).resolve().parent.parent)
DEVICE_VARS = ("XLA_FLAGS", "JAX_NUM_CPU_DEVICES", devices.SWITCH)

PROBE = """
import json, os, sys, warnings
warnings.simplefilter("always")
with warnings.catch_warnings(record=True) as caught:
    if "{before}" == "jax":
        import jax; jax.numpy.zeros(1)   # the backend starts before jaxim's first run
    if "{before}" == "config":
        import jax; jax.config.update("jax_num_cpu_devices", 3)
    cores = {cores}
    if cores is not None:
        os.sched_setaffinity(0, set(sorted(os.sched_getaffinity(0))[:cores]))
    import jaxim
    light = "jax" not in sys.modules
    from jaxim import devices, engine
    first = len(engine.default_devices())
    print("-- after the first call --", file=sys.stderr)
    engine.default_devices()              # a second call says nothing
    import jax
    print(json.dumps(dict(light=light, first=first, devices=len(jax.devices()),
                          cores=devices.usable_cores(),
                          warnings=[str(w.message) for w in caught])))
"""


def _env(**environ):
    env = {k: v for k, v in os.environ.items() if k not in DEVICE_VARS}
    env.update(PYTHONPATH=ROOT, JAX_PLATFORMS="cpu", **environ)
    return env


def probe(before="", cores=None, **environ):
    out = subprocess.run([sys.executable, "-c", PROBE.format(before=before, cores=cores)],
                         env=_env(**environ), capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    got = json.loads(out.stdout.strip().splitlines()[-1])
    said, _, later = out.stderr.partition("-- after the first call --\n")
    got.update(said=said.splitlines(), later=later)
    return got


def test_import_jaxim_imports_no_jax_and_leaves_its_devices_alone():
    code = ("import sys, jaxim; assert 'jax' not in sys.modules, 'import jaxim imported jax'; "
            "assert jaxim.__version__ and 'make' in dir(jaxim); "
            "import jax; print(len(jax.devices()))")
    out = subprocess.run([sys.executable, "-c", code], env=_env(), capture_output=True,
                         text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "1" and out.stderr == ""  # JAX's own default, untouched


def test_the_first_run_gives_one_device_per_usable_core_and_says_so_in_one_line():
    got = probe()
    assert got["light"] and got["warnings"] == [] and got["later"] == ""
    assert got["first"] == got["devices"] == got["cores"] == devices.usable_cores()
    if got["cores"] == 1:
        assert got["said"] == []  # JAX's default already: nothing to say
    else:
        assert got["said"] == [f"jaxim: {got['cores']} XLA CPU devices (one per usable core; "
                               f"{devices.SWITCH}=0 keeps JAX's default)"]


@pytest.mark.parametrize("value, want", [("0", None), ("off", None), ("OFF", None),
                                         ("auto", "cores"), ("", "cores"), ("3", 3)])
def test_the_switch_reads_off_auto_or_a_count(value, want):
    want = devices.usable_cores() if want == "cores" else want
    assert devices.requested({devices.SWITCH: value}) == want
    assert devices.requested({}) == devices.usable_cores()


@pytest.mark.parametrize("value", ["-1", "two", "2.5"])
def test_a_bad_switch_is_named_with_what_is_allowed(value):
    with pytest.raises(ValueError, match=rf"JAXIM_CPU_DEVICES='{value}': expected 'auto'.*'0' "
                                         r"or 'off'.*positive device count"):
        devices.configure_cpu_devices({devices.SWITCH: value})


@pytest.mark.slow
def test_the_switch_turns_the_layout_off_or_sets_the_count():
    off = probe(**{devices.SWITCH: "0"})
    assert off["devices"] == 1 and off["said"] == [] and off["warnings"] == []
    three = probe(**{devices.SWITCH: "3"})
    assert three["devices"] == 3 and three["warnings"] == []
    assert three["said"] == [f"jaxim: 3 XLA CPU devices ({devices.SWITCH}=3; "
                             f"{devices.SWITCH}=0 keeps JAX's default)"]


@pytest.mark.slow
@pytest.mark.skipif(devices.usable_cores() < 2, reason="needs 2 usable cores")
def test_the_affinity_mask_decides():
    got = probe(cores=1)
    assert got["devices"] == got["cores"] == 1 and got["said"] == [] and got["warnings"] == []


@pytest.mark.slow
def test_the_users_choice_wins_silently():
    n = devices.usable_cores()
    flag = probe(XLA_FLAGS=f"--xla_force_host_platform_device_count={n + 1}",
                 **{devices.SWITCH: "auto"})
    assert flag["devices"] == n + 1 and flag["said"] == [] and flag["warnings"] == []
    env = probe(JAX_NUM_CPU_DEVICES=str(n + 2))
    assert env["devices"] == n + 2 and env["said"] == [] and env["warnings"] == []
    config = probe(before="config")
    assert config["devices"] == 3 and config["said"] == [] and config["warnings"] == []


@pytest.mark.slow
def test_a_running_backend_is_kept_silently():
    got = probe(before="jax")
    assert got["devices"] == 1 and got["said"] == [] and got["warnings"] == []


@pytest.mark.slow
def test_importing_jaxim_gymnax_after_gymnax_prints_nothing():
    pytest.importorskip("gymnax")
    out = subprocess.run([sys.executable, "-W", "always", "-c",
                          "import gymnax; import jaxim.gymnax; import jaxim; jaxim.make('traps')"],
                         env=_env(), capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stderr == "" and out.stdout == ""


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
