"""A counter-based random generator for the engine's hot loop.

Each agent's stream is a pure function of (its seed, its own iteration counter, a stream number),
so an agent draws the same numbers whatever batch, lane, chunk or device it runs in. The mixer
is Chris Wellons' ``lowbias32`` integer hash (public domain, bias ~0.17 of the ideal); it costs a
few integer operations, where splitting a threefry key each step was the loop's second-largest
cost. It is not cryptographic, and needs not be.
"""

import jax.numpy as jnp

_GOLDEN = 0x9E3779B9


def mix32(x):
    """lowbias32: a bijective avalanche hash of uint32 words."""
    x = jnp.asarray(x, jnp.uint32)
    x = x ^ (x >> 16)
    x = x * jnp.uint32(0x7FEB352D)
    x = x ^ (x >> 15)
    x = x * jnp.uint32(0x846CA68B)
    return x ^ (x >> 16)


def seed_key(seed):
    """An agent's stream key from its integer seed."""
    s = jnp.asarray(seed).astype(jnp.uint32)
    return mix32(mix32(s ^ jnp.uint32(0x5BD1E995)) + jnp.uint32(_GOLDEN))


def _mixed(key, counter):
    """The counter's hash under ``key``: every uniform of this counter derives from it."""
    return mix32(key ^ mix32(jnp.asarray(counter).astype(jnp.uint32) * jnp.uint32(_GOLDEN)
                             + jnp.uint32(0x27D4EB2F)))


def _uniform(h, j: int):
    """Uniform number ``j`` in [0, 1) (float32) of the counter whose hash is ``h``."""
    w = mix32(h + jnp.uint32((j + 1) * 0x632BE5AB & 0xFFFFFFFF))
    return (w >> 8).astype(jnp.float32) * jnp.float32(2.0 ** -24)


def uniforms(key, counter, n: int):
    """``n`` independent uniforms in [0, 1) (float32, stacked on a new last axis) for this
    ``counter`` of the stream ``key``."""
    h = _mixed(key, counter)
    return jnp.stack([_uniform(h, j) for j in range(n)], axis=-1)


def uniform(key, counter, j: int):
    """``uniforms(key, counter, n)[..., j]`` for any ``n > j``, computing that one alone."""
    return _uniform(_mixed(key, counter), j)
