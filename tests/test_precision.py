"""Float64 Q tables (``Config(precision="float64")``) against the independent NumPy learner of
tests/np_sarsa.py run in float64: the float64 engine agrees with it to float64 rounding, far
more tightly than the float32 engine does; the random stream is the precisions' common one (an
agent that only explores takes the same actions in both); float32 runs are unchanged and the
process's JAX mode is left as it was; the building blocks keep float64 under ``jit`` and
``vmap``; chunk names and compiled loops are the precision's own; a bad precision is refused,
naming it and the allowed ones, before anything compiles.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxim
from jaxim import engine, sweep
from jaxim.agents import exploration, intrinsic, td
from jaxim.engine import Config, learn, make_params, resolve_method

import np_sarsa

# Two goals (T1 = +1 near, T0 = +10 behind a wall), king moves on 3 x 4: p* = (3, 2).
TWO = jaxim.make_from_layout("S.t.\n.#..\n...T", target_rewards={"T": 10.0, "t": 1.0})
# A relocating target (every 2nd visit): CPM's goals are cells there.
RELOC = jaxim.make_from_layout("S...\n.#..\n...T", relocate_every=2)
# A tiny market: pick the apple (+10 at its merchant), with a trap on the way.
MARKET = jaxim.make_from_layout("S.A\n.^.\na..")
N = 12
PER_EPISODE = ("returns", "intrinsic", "steps", "terminal", "epsilon", "relocations",
               "target_cell")
PER_STATE = ("visits", "last_visit")


def _get(res, f):
    """A field of engine Results; a relocating extra that a world without the mechanic lacks
    reads as the reference's value for such a world (no move, no target)."""
    if f in ("relocations", "target_cell") and f not in res.extras:
        return np.full(res.steps.shape, 0 if f == "relocations" else -1, np.int32)
    return getattr(res, f)


def cfg_for(method, precision="float32", **kw):
    return Config(method=resolve_method(method), episodes=10, horizon=40, lanes=8,
                  precision=precision, **kw)


def params_for(precision, n=N):
    """Per-agent numbers with no exact float32 form (0.1, 0.3, 0.9 ...), so the precisions'
    arithmetic differs from the first update on."""
    i = np.arange(n)
    return make_params(n, epsilon=np.array([0.1, 0.3, 0.05])[i % 3],
                       alpha=np.array([0.3, 0.7, 0.1, 0.9])[i % 4],
                       gamma=np.array([0.9, 0.7, 0.99])[i % 3],
                       c=np.array([-100.0, -30.0, 70.0])[i % 3], seed=101 + 31 * i,
                       precision=precision)


def reference(env, cfg, params, float_type):
    m = cfg.method
    return np_sarsa.run_batch(
        np_sarsa.RefWorld(env), params.seed, epsilon=params.epsilon, alpha=params.alpha,
        gamma=params.gamma, c=params.c, beta=params.beta, float_type=float_type,
        episodes=cfg.episodes, horizon=cfg.horizon, td=m.td, schedule=m.schedule,
        intrinsic=m.intrinsic, theta=cfg.theta, tau=cfg.tau, epsilon0=cfg.epsilon0,
        band=cfg.band, random_ties=cfg.random_ties)


def assert_same_lives(res, ref, rtol):
    """The same actions, episodes and rewards: the counts exactly, the returns to ``rtol`` (the
    count bonus's log1p is XLA's, a last bit away from NumPy's)."""
    for f in PER_EPISODE + PER_STATE:
        if f in ("returns", "intrinsic", "epsilon"):
            np.testing.assert_allclose(_get(res, f), ref[f], rtol=rtol, atol=rtol, err_msg=f)
        else:
            np.testing.assert_array_equal(_get(res, f), ref[f], err_msg=f)


def q_error(res, ref):
    return float(np.max(np.abs(np.asarray(res.q, np.float64) - ref["q"])))


_RUNS: dict = {}


def run(env, cfg, params):
    key = (id(env), cfg, params.epsilon.dtype.name, len(params.seed))
    if key not in _RUNS:
        _RUNS[key] = learn(env, cfg, params)
    return _RUNS[key]


# ----------------------------------------------------------------------------- against NumPy
_SLOW = pytest.mark.slow  # the fast subset keeps SARSA; the others compile a loop each


@pytest.mark.parametrize("env,method", [
    pytest.param(TWO, "sarsa", id="sarsa"),
    pytest.param(TWO, "cpm", id="cpm", marks=_SLOW),
    pytest.param(RELOC, "cpm", id="cpm-relocating", marks=_SLOW),
    pytest.param(MARKET, "im", id="im-market", marks=_SLOW),
    pytest.param(TWO, "expected-sarsa", id="expected-sarsa", marks=_SLOW),
    pytest.param(TWO, "count", id="count", marks=_SLOW)])
def test_float64_agrees_with_the_float64_reference_far_more_tightly_than_float32(env, method):
    if method not in engine.METHODS:
        pytest.skip(f"no method {method!r}")
    cfg64 = cfg_for(method, "float64")
    p64 = params_for("float64")
    res64 = run(env, cfg64, p64)
    ref64 = reference(env, cfg64, p64, np.float64)
    assert res64.q.dtype == np.float64 and res64.returns.dtype == np.float64
    assert_same_lives(res64, ref64, rtol=1e-13)
    err64 = q_error(res64, ref64)
    assert err64 <= 1e-12 * max(1.0, float(np.max(np.abs(ref64["q"])))), err64

    # float32: the numbers the float32 engine learns with, against the float64 learner given
    # the same (float32-rounded) numbers -- its Q tables are float32-accurate only
    cfg32 = cfg_for(method)
    p32 = params_for("float32")
    res32 = run(env, cfg32, p32)
    assert res32.q.dtype == np.float32
    err32 = q_error(res32, reference(env, cfg32, p32, np.float64))
    assert err32 > 1e4 * max(err64, 1e-16), (err32, err64)
    # and the float32 engine still equals the float32 learner (the float32 path is unchanged)
    ref32 = reference(env, cfg32, p32, np.float32)
    assert_same_lives(res32, ref32, rtol=1e-6)
    np.testing.assert_allclose(res32.q, ref32["q"], rtol=1e-6, atol=1e-6)


@pytest.mark.slow
def test_the_random_stream_is_the_same_in_both_precisions():
    """Agents that always explore (epsilon = 1) choose by the uniforms alone: both precisions
    take the same actions, so the same steps, terminals, visits; only Q's rounding differs."""
    cfg64, cfg32 = cfg_for("cpm", "float64"), cfg_for("cpm")
    kw = dict(epsilon=1.0, alpha=0.3, gamma=0.9, seed=np.arange(6) * 977 + 5)
    a = learn(RELOC, cfg64, make_params(6, precision="float64", **kw))
    b = learn(RELOC, cfg32, make_params(6, **kw))
    for f in ("steps", "terminal", "relocations", "target_cell") + PER_STATE:
        np.testing.assert_array_equal(_get(a, f), _get(b, f), err_msg=f)
    np.testing.assert_allclose(a.q, b.q, rtol=1e-5, atol=1e-4)
    assert np.any(a.q != b.q.astype(np.float64))  # the arithmetic is not the same


def test_float32_is_unchanged_and_the_mode_is_scoped():
    """A float32 run after a float64 one equals the same run before it, bit for bit, and the
    process's ``jax_enable_x64`` is as it was (off) afterwards."""
    cfg32 = cfg_for("sarsa")
    assert Config().precision == "float32"
    before = learn(TWO, cfg32, params_for("float32", 4))
    learn(TWO, cfg_for("sarsa", "float64"), params_for("float64", 4))
    assert not jax.config.jax_enable_x64
    assert jnp.zeros(1).dtype == jnp.float32
    after = learn(TWO, cfg32, params_for("float32", 4))
    for f in PER_EPISODE + PER_STATE + ("q",):
        np.testing.assert_array_equal(_get(before, f), _get(after, f), err_msg=f)
        assert _get(after, f).dtype == _get(before, f).dtype


def test_float32_parameters_in_a_float64_run_learn_with_their_float32_values():
    cfg64 = cfg_for("sarsa", "float64")
    p32 = params_for("float32", 4)
    res = learn(TWO, cfg64, p32)
    ref = reference(TWO, cfg64, p32, np.float64)  # the float64 learner on float32 values
    assert res.q.dtype == np.float64
    np.testing.assert_allclose(res.q, ref["q"], rtol=0, atol=1e-12)


# ----------------------------------------------------------------------------- jit and vmap
def test_building_blocks_keep_float64_under_jit_and_vmap():
    """The TD update, the guarded intrinsic rewards and epsilon-greedy, jitted and vmapped
    over agents in float64, against NumPy float64."""
    rng = np.random.default_rng(3)
    q = rng.normal(size=(5, 9)) * 10
    target, alpha = rng.normal(size=5), np.array([0.1, 0.3, 0.7, 0.9, 0.5])
    l = np.array([0.0, 1.0, 3.0, 7.0, 2.0])
    mean, c = np.array([0.0, 2.5, 1.0, 7.0, 1.0 / 3.0]), np.array([-100.0, -30.0, 70.0, 1.1, 3.3])
    n_prev = np.array([0, 2, 1, 4, 3])
    with jax.enable_x64(True):
        upd = jax.jit(jax.vmap(td.td_update))(q[:, 0], target, alpha)
        cpm = jax.jit(jax.vmap(lambda l_, m_, n_, c_: intrinsic.cpm_reward(l_, m_, n_, c_)))(
            l, mean, n_prev, c)
        im = jax.jit(jax.vmap(intrinsic.im_reward))(l, c)
        a = jax.jit(jax.vmap(exploration.epsilon_greedy))(
            q, alpha, np.float32(0.4) * np.ones(5, np.float32), np.full(5, 0.5, np.float32),
            np.full(5, 0.5, np.float32))
    assert upd.dtype == cpm.dtype == im.dtype == jnp.float64
    # float64 to its rounding (XLA may fuse the update into one multiply-add): float32 would be
    # a million times further off
    np.testing.assert_allclose(np.asarray(upd), q[:, 0] + alpha * (target - q[:, 0]),
                               rtol=1e-15, atol=0)
    d = mean - l
    want_cpm = np.where(n_prev == 0, 0.0, np.where(d == 0, c, c / np.where(d == 0, 1, d)))
    np.testing.assert_allclose(np.asarray(cpm), want_cpm, rtol=1e-15, atol=0)
    np.testing.assert_allclose(np.asarray(im), np.where(l == 0, c, c / np.where(l == 0, 1, l)),
                               rtol=1e-15, atol=0)
    explore = np.float32(0.4) < alpha
    np.testing.assert_array_equal(np.asarray(a)[~explore], np.argmax(q, axis=1)[~explore])
    np.testing.assert_array_equal(np.asarray(a)[explore], 4)
    assert not jax.config.jax_enable_x64


# ----------------------------------------------------------------------------- caches
def test_chunk_names_and_compiled_loops_are_the_precisions_own():
    cfg32, cfg64 = cfg_for("sarsa"), cfg_for("sarsa", "float64")
    p = params_for("float32", 4)
    idx = np.arange(4)
    name32 = sweep._fingerprint(TWO, cfg32, p, idx)
    assert name32 != sweep._fingerprint(TWO, cfg64, p, idx)
    # a float32 chunk keeps the name it had before the precision field existed
    import hashlib
    h = hashlib.sha256(sweep.CHUNK_FORMAT.encode())
    h.update(repr(TWO.content_key).encode())
    h.update(repr({k: v for k, v in dataclasses.asdict(cfg32).items()
                   if k != "precision"}).encode())
    for v in p:
        h.update(np.ascontiguousarray(np.asarray(v)[idx]).tobytes())
    assert name32 == h.hexdigest()[:20]
    assert engine.spec.compile_key(cfg32) != engine.spec.compile_key(cfg64)


@pytest.mark.slow
def test_run_grid_in_float64_resumes_from_its_own_chunks(tmp_path):
    kw = dict(epsilon=(0.1,), alpha=(0.3, 0.7), gamma=(0.9,), seeds=2, episodes=10, horizon=40,
              lanes=8, cache_dir=str(tmp_path))
    a = sweep.run_grid(TWO, "sarsa", precision="float64", **kw)
    b = sweep.run_grid(TWO, "sarsa", precision="float64", **kw)  # read back from the chunks
    c = sweep.run_grid(TWO, "sarsa", **kw)
    assert a.results.q.dtype == b.results.q.dtype == np.float64
    assert c.results.q.dtype == np.float32
    np.testing.assert_array_equal(a.results.q, b.results.q)
    assert not np.array_equal(a.results.q, c.results.q.astype(np.float64))


# ----------------------------------------------------------------------------- bad values
@pytest.mark.parametrize("bad", ["float16", "Float64", "double", 64, None, np.float64])
def test_a_bad_precision_is_refused_naming_it_and_the_allowed_ones(bad):
    cfg = dataclasses.replace(cfg_for("sarsa"), precision=bad)
    with pytest.raises(ValueError, match=r"precision must be one of float32, float64, got ") as e:
        engine.validate_config(cfg)
    assert repr(bad) in str(e.value)
    with pytest.raises(ValueError, match="precision must be one of float32, float64"):
        learn(TWO, cfg, params_for("float32", 2))
    with pytest.raises(ValueError, match="precision must be one of float32, float64"):
        make_params(2, precision=bad)
    with pytest.raises(ValueError, match="precision must be one of float32, float64"):
        sweep.run_grid(TWO, "sarsa", seeds=1, episodes=2, horizon=5, precision=bad)
