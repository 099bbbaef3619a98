"""Reductions over the small action axis, written as unrolled column operations.

On XLA:CPU a reduction along the last axis of a ``[lanes, A]`` array (``max``, ``argmax``,
``cumsum``, ``take_along_axis``) costs several times more than the same work as ``A`` element-wise
operations over ``[lanes]`` vectors (measured: epsilon-greedy 50 ns -> 10 ns a lane). The action
axis is tiny and static (9 or 10), so these helpers unroll it. They work for any leading shape,
and under ``vmap``.
"""

import functools

import jax.numpy as jnp


def columns(x):
    """The last axis as a list of arrays."""
    return [x[..., j] for j in range(x.shape[-1])]


def col_max(x):
    return functools.reduce(jnp.maximum, columns(x))


def col_sum(x):
    return functools.reduce(jnp.add, columns(x))


def col_select(x, index):
    """``x[..., index]`` for an integer array ``index`` (a gather, unrolled)."""
    out = jnp.zeros(x.shape[:-1], x.dtype)
    for j, col in enumerate(columns(x)):
        out = jnp.where(index == j, col, out)
    return out
