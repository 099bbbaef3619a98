"""A counter-based random generator for the engine's hot loop.

Each agent's stream is a pure function of (its seed, its own iteration counter, a stream number),
so an agent draws the same numbers whatever batch, lane, chunk or device it runs in. The mixer
is Chris Wellons' ``lowbias32`` integer hash (public domain, bias ~0.17 of the ideal); it costs a
few integer operations, where splitting a threefry key each step was the loop's second-largest
cost (issue 3). It is not cryptographic, and needs not be.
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


def uniforms(key, counter, n: int):
    """``n`` independent uniforms in [0, 1) (float32, stacked on a new last axis) for this
    ``counter`` of the stream ``key``."""
    h = mix32(key ^ mix32(jnp.asarray(counter).astype(jnp.uint32) * jnp.uint32(_GOLDEN)
                          + jnp.uint32(0x27D4EB2F)))
    words = [mix32(h + jnp.uint32((j + 1) * 0x632BE5AB & 0xFFFFFFFF)) for j in range(n)]
    return jnp.stack([(w >> 8).astype(jnp.float32) * jnp.float32(2.0 ** -24) for w in words],
                     axis=-1)
