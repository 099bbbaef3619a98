"""examples/ppo_intrinsic.py: a tiny configuration runs end to end (one jit over methods x
seeds), its traced method index picks the same rule as jaxim.rewards, its episode counts and
returns are possible ones, and its table, figure and argument checks work."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

import numpy as np
import pytest

from jaxim import rewards  # before jax: jaxim gives JAX one device per core

import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402

pytest.importorskip("gymnax")
pytest.importorskip("flax")
pytest.importorskip("optax")


def load():
    path = Path(__file__).resolve().parent.parent / "examples" / "ppo_intrinsic.py"
    spec = importlib.util.spec_from_file_location("ppo_intrinsic", path)
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # flax's dataclasses look their module up there
    spec.loader.exec_module(module)
    return module


def test_the_traced_method_index_is_the_named_rule():
    ppo = load()
    rs0 = rewards.init([19.0, 4.0], theta=3, num_states=5)
    seq = [(1, 6, 2), (-1, 3, 1), (1, 4, 3), (0, 25, 4), (1, 9, 2), (1, 5, 0)]
    for i, name in enumerate(ppo.METHODS):
        rs_a, rs_b = rs0, rs0
        mixed = jax.jit(ppo.mixed_reward(jnp.asarray(i)))
        for g, p, s in seq:
            tr = rewards.Transition(g, p, s)
            rs_a, ra = mixed(rs_a, tr)
            rs_b, rb = rewards.get(name)(rs_b, tr)
            assert float(ra) == pytest.approx(float(rb)), name
        jax.tree.map(np.testing.assert_array_equal, rs_a, rs_b)


@pytest.mark.slow
def test_a_tiny_run_end_to_end(tmp_path):
    ppo = load()
    cfg = ppo.Config(total_steps=256, num_envs=4, num_steps=32, minibatches=2, horizon=20)
    metrics, reached = ppo.run(num_seeds=2, cfg=cfg)
    n_methods = len(ppo.METHODS)
    assert reached.shape == (n_methods, 2) and reached.dtype == bool
    for k in ("ret_sum", "episodes", "t0"):
        assert metrics[k].shape == (n_methods, 2, cfg.num_updates)
    # every episode lasts 1..horizon steps: per update between steps/horizon and steps episodes
    eps = metrics["episodes"]
    per_update = cfg.num_envs * cfg.num_steps
    assert (eps >= per_update // cfg.horizon - cfg.num_envs).all() and (eps <= per_update).all()
    assert (metrics["t0"] <= eps).all()
    # an episode's external return: at most T0's +100, at least -1 per step of the horizon
    per_episode = metrics["ret_sum"] / np.maximum(eps, 1)
    assert np.isfinite(per_episode).all()
    assert (per_episode <= 100).all() and (per_episode >= -cfg.horizon).all()
    rows = ppo.summarise(metrics, reached)
    assert [r[0] for r in rows] == list(ppo.METHODS)
    assert all(ret.n == 2 and t0.n == 2 for _, ret, t0 in rows)
    table = ppo.table(rows)
    assert table.count("\n") == 1 + n_methods and "| cpm |" in table
    path = tmp_path / "ppo.png"
    ppo.plot(metrics, rows, cfg, str(path))
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_bad_arguments_are_named():
    ppo = load()
    with pytest.raises(SystemExit):
        ppo.main(["--seeds", "1"])
    with pytest.raises(SystemExit):
        ppo.main(["--steps", "10"])
