"""examples/ppo_intrinsic.py cannot hang: the networks are initialised one agent after another
(a batched QR inside the jitted program deadlocked XLA's CPU thread pool on 2 cores), with the
same numbers as the batched initialisation, and the documented command finishes at its
documented sizes within a timeout."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

pytest.importorskip("gymnax")
pytest.importorskip("flax")
pytest.importorskip("optax")

ROOT = Path(__file__).resolve().parent.parent
EXAMPLE = ROOT / "examples" / "ppo_intrinsic.py"

INIT = f"""
import importlib.util, sys
import jax, jax.numpy as jnp, numpy as np
spec = importlib.util.spec_from_file_location("ppo_intrinsic", {str(EXAMPLE)!r})
m = importlib.util.module_from_spec(spec); sys.modules[spec.name] = m; spec.loader.exec_module(m)
init, _ = m.make_train(m.Config())
keys = jax.random.split(jax.random.key(0), 40)
got = init(keys)
net = m.ActorCritic(len(got["params"]["Dense_2"]["bias"][0]))
n = got["params"]["Dense_0"]["kernel"].shape[1]
ref = jax.vmap(lambda k: net.init(jax.random.split(k, 3)[0], jnp.zeros(n)))(keys)  # op by op
jax.tree.map(lambda a, b: np.testing.assert_array_equal(np.asarray(a), np.asarray(b)), got, ref)
print("same")
"""


def _env():
    return {**os.environ, "PYTHONPATH": str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", "")}


@pytest.mark.slow  # 40 networks' initialisation in a subprocess
def test_the_networks_are_initialised_without_a_batched_qr_and_the_same_numbers(tmp_path):
    """Five agents x eight seeds, as the documented run: a hang is a timeout, not a stuck
    suite."""
    done = subprocess.run([sys.executable, "-c", INIT], cwd=tmp_path, env=_env(),
                          capture_output=True, text=True, timeout=300)
    assert done.returncode == 0 and "same" in done.stdout, done.stderr[-2000:]


@pytest.mark.slow
def test_the_documented_command_finishes(tmp_path):
    """``python examples/ppo_intrinsic.py --out x.png`` at its documented sizes (8 seeds, 2^17
    steps; docs/ppo.md: 5 to 7 min wall on the shared 2-core machine), within 30 minutes."""
    out = tmp_path / "x.png"
    done = subprocess.run([sys.executable, str(EXAMPLE), "--out", str(out)], cwd=tmp_path,
                          env=_env(), capture_output=True, text=True, timeout=1800)
    assert done.returncode == 0, done.stderr[-2000:]
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert "| cpm |" in done.stdout and "figure:" in done.stdout
