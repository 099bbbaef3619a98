"""The tools' persistent compilation cache (jaxim.compile_cache): where it goes, that a second
process loads what the first compiled, and that 'off' writes nothing."""

import json
import os
import subprocess
import sys

import jax
import pytest

from jaxim import compile_cache as cc

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def test_default_folder_follows_xdg(tmp_path):
    assert cc.default_folder({"XDG_CACHE_HOME": str(tmp_path)}) == str(tmp_path / "jaxim" / "xla")
    assert cc.default_folder({}) == os.path.join(os.path.expanduser("~"), ".cache", "jaxim",
                                                 "xla")


@pytest.fixture
def jax_folder():
    """Sets JAX's own cache folder for the test (nothing compiles meanwhile), then restores it."""
    old = jax.config.jax_compilation_cache_dir
    yield lambda v: jax.config.update("jax_compilation_cache_dir", v)
    jax.config.update("jax_compilation_cache_dir", old)


def test_flag_beats_environment_beats_jax_beats_default(tmp_path, jax_folder):
    jax_folder(None)
    env = {"XDG_CACHE_HOME": str(tmp_path)}
    assert cc.resolve(None, env) == (cc.default_folder(env), "default")
    env[cc.ENV] = str(tmp_path / "e")
    assert cc.resolve(None, env) == (str(tmp_path / "e"), cc.ENV)
    assert cc.resolve(str(tmp_path / "f"), env) == (str(tmp_path / "f"), cc.FLAG)
    assert cc.resolve("OFF", env) == (None, cc.FLAG)
    assert cc.resolve(None, {cc.ENV: "off"}) == (None, cc.ENV)


def test_a_jax_setting_of_the_user_is_left_as_it_is(jax_folder):
    jax_folder("/somewhere/else")
    assert cc.resolve(None, {}) == ("/somewhere/else", "jax")
    assert cc.resolve("off", {}) == (None, cc.FLAG)  # unless the user says otherwise


@pytest.mark.parametrize("module", ["jaxim.study.cli", "jaxim.reproduce.cli"])
def test_both_tools_take_the_flag(module):
    import importlib

    parser = importlib.import_module(module).build_parser()
    argv = ["--compile-cache", "off"] + (["--scenario", "market"] if "study" in module else [])
    assert parser.parse_args(argv).compile_cache == "off"


_CHILD = """
import json, sys
import jax, jax.numpy as jnp
from jax._src import monitoring
from jaxim import compile_cache
hits = []
monitoring.register_event_listener(
    lambda name, **kw: hits.append(name) if name == "/jax/compilation_cache/cache_hits" else None)
folder = compile_cache.enable(None)
f = jax.jit(lambda x: (jnp.cumsum(jnp.sin(x) * 3.0, axis=1) @ jnp.cos(x)).sum())
for n in range(40, 48):  # programs that take some compiling (over the threshold or not)
    f(jnp.ones((n, n))).block_until_ready()
print(json.dumps(dict(folder=folder, hits=len(hits))))
"""


def _child(env):
    proc = subprocess.run([sys.executable, "-c", _CHILD], env=env, cwd=ROOT, text=True,
                          capture_output=True, timeout=120)
    assert proc.returncode == 0, proc.stderr[-2000:]
    return json.loads(proc.stdout.strip().splitlines()[-1])


@pytest.mark.slow
def test_a_second_process_loads_what_the_first_compiled(tmp_path):
    env = {k: v for k, v in os.environ.items() if not k.startswith("JAX_") and k != cc.ENV}
    env.update(XDG_CACHE_HOME=str(tmp_path), PYTHONPATH=ROOT,
               JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS="0")
    first = _child(env)
    folder = tmp_path / "jaxim" / "xla"
    assert first == dict(folder=str(folder), hits=0)
    assert oct(folder.stat().st_mode & 0o777) == oct(0o700)
    written = sorted(os.listdir(folder))
    assert written
    assert _child(env)["hits"] >= 8  # every program of the first run, loaded
    env[cc.ENV] = "off"
    assert _child(env) == dict(folder=None, hits=0)
    assert sorted(os.listdir(folder)) == written
