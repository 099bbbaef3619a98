"""The lane pool's machinery: the per-lane fields and how they are carried, the agent table a
lane loads from, refilling from the queue, the shrinking phases, and the XLA:CPU workarounds
(each with the measurement that justified it). Nothing here knows a learning rule."""

from __future__ import annotations

import jax.numpy as jnp
from jax import lax

from .. import rng

# Loop-carried per-lane state. XLA:CPU gives every loop-carried array its own copy and update
# kernel each iteration (~1 ns a lane each); the fields are therefore packed, as int32 words, into
# [W, <= 8] arrays (XLA:CPU fuses a concatenate of at most 8 operands into one kernel, measured:
# 9 operands -> one kernel per operand plus the concatenate). Fields a configuration does not
# use (the intrinsic return without an intrinsic reward) are constants, not carried; a world's
# mechanic adds its own fields after these (mechanic_fields), a world without one adds none.
LANE_FIELDS = {
    "s": jnp.int32,        # current state
    "a": jnp.int32,        # action chosen at s
    "qsa": jnp.float32,    # Q(s, a) now (saves a gather from the Q tables)
    "e": jnp.int32,        # episode index
    "t": jnp.int32,        # steps taken this episode; -1: the next iteration only chooses the
                           # first action at S (after a time-out or a new agent)
    "ret": jnp.float32,    # external return so far
    "ctr": jnp.uint32,     # the agent's own iteration counter (its RNG position)
    "iret": jnp.float32,   # intrinsic return so far
}
# The lane's agent and its parameters: loaded with the agent (one gather per refill instead of
# a gather per parameter per iteration); row n of the table (idle lanes) is zeros, so alpha = 0.
AGENT_FIELDS = {"agent": jnp.int32, "key": jnp.uint32, "eps": jnp.float32,
                "alpha": jnp.float32, "gamma": jnp.float32, "c": jnp.float32,
                "beta": jnp.float32}
_MAX_CONCAT = 8


#: The fields that hold the learning arithmetic's floats (``spec.float_dtype``): float32 as
#: above, float64 in a float64 run.
FLOAT_LANE_FIELDS = ("qsa", "ret", "iret")
FLOAT_AGENT_FIELDS = ("eps", "alpha", "gamma", "c", "beta")


def _with_float(fields: dict, names: tuple, ft) -> dict:
    return {k: (ft if k in names else v) for k, v in fields.items()}


def lane_fields(ft=jnp.float32) -> dict:
    """:data:`LANE_FIELDS` with the learning floats as ``ft``."""
    return _with_float(LANE_FIELDS, FLOAT_LANE_FIELDS, ft)


def agent_fields(ft=jnp.float32) -> dict:
    """:data:`AGENT_FIELDS` with the per-agent parameters as ``ft``."""
    return _with_float(AGENT_FIELDS, FLOAT_AGENT_FIELDS, ft)


def mechanic_fields(mech) -> dict:
    """The lane fields of a world's mechanic (:mod:`jaxim.envs.mechanic`): one int32 per
    tally (its count this episode), then its state fields; none without a mechanic."""
    if mech is None:
        return {}
    fields = {k: jnp.int32 for k in mech.tallies}
    for k, (dtype, _) in mech.state.items():
        if k in fields or k in LANE_FIELDS or jnp.dtype(dtype) != jnp.int32:
            raise ValueError(f"mechanic state {k!r} must be an int32 whose name is not a lane "
                             f"field ({', '.join(list(LANE_FIELDS) + list(fields))})")
        fields[k] = jnp.int32
    return fields


def lane_types(intrinsic_return: bool, world_fields: dict, ft=jnp.float32) -> dict:
    """The lane fields a configuration carries (the others are constants): the engine's, then
    the world's mechanic's (``world_fields``, :func:`mechanic_fields`)."""
    return {**{k: v for k, v in lane_fields(ft).items() if k != "iret" or intrinsic_return},
            **world_fields}


def _to_words(x, dtype) -> list:
    """A ``[W]`` field as int32 words: one for a 32-bit type, two (low, high) for a 64-bit one
    (float64 runs), so the packed arrays stay int32 in both precisions."""
    x = jnp.asarray(x).astype(dtype)
    if dtype == jnp.int32:
        return [x]
    w = lax.bitcast_convert_type(x, jnp.int32)
    return [w] if w.ndim == x.ndim else [w[..., 0], w[..., 1]]


def _words(dtype) -> int:
    return 2 if jnp.dtype(dtype).itemsize == 8 else 1


def _from_words(cols: list, dtype):
    if dtype == jnp.int32:
        return cols[0]
    return lax.bitcast_convert_type(cols[0] if len(cols) == 1 else jnp.stack(cols, -1), dtype)


def pack(values: dict, types: dict) -> tuple:
    """Fields (``[W]`` arrays) as a tuple of int32 ``[W, <= 8]`` arrays, in ``types`` order (a
    64-bit field takes two columns)."""
    rows = [w for k in types for w in _to_words(values[k], types[k])]
    return tuple(jnp.stack(rows[i:i + _MAX_CONCAT], axis=-1)
                 for i in range(0, len(rows), _MAX_CONCAT))


def unpack(packed: tuple, types: dict) -> dict:
    cols = [p[:, j] for p in packed for j in range(p.shape[1])]
    out, i = {}, 0
    for k, dtype in types.items():
        out[k] = _from_words(cols[i:i + _words(dtype)], dtype)
        i += _words(dtype)
    return out


def as_float32(bits):
    """An int32 word holding float32 bits (the world table's reward column) as float32."""
    return _from_words([bits], jnp.float32)


def agent_table(params, n: int, ft=jnp.float32) -> tuple:
    """The packed ``[n + 1, ...]`` agent table; row ``n`` (idle lanes) is zeros but agent id n.
    ``ft``: the parameters' float type (:func:`agent_fields`)."""
    ptab = pack(dict(agent=jnp.arange(n, dtype=jnp.int32), key=rng.seed_key(params.seed),
                     eps=params.epsilon, alpha=params.alpha, gamma=params.gamma,
                     c=params.c, beta=params.beta), agent_fields(ft))
    ptab = tuple(jnp.concatenate([p, jnp.zeros((1,) + p.shape[1:], p.dtype)]) for p in ptab)
    return (ptab[0].at[n, 0].set(n),) + ptab[1:]


def load(ptab: tuple, agent) -> tuple:
    """The packed agent rows of ``agent`` (``[W]`` ids)."""
    return tuple(p[agent] for p in ptab)


def refill(ptab, queue, ptr, agents, aid, finished, n: int):
    """Lanes whose agent ``finished`` load the next agents of the ``queue`` (or the idle row
    once it is empty). Agents finish rarely (once per E episodes), so the queue's cumsum (a slow
    reduce-window on XLA:CPU, ~8 ns a lane) and the parameter gather run only when one did."""

    def go(_):
        slot = ptr + jnp.cumsum(finished.astype(jnp.int32)) - 1
        new_agent = jnp.where(slot < n, queue[jnp.clip(slot, 0, n - 1)], n)
        loaded = load(ptab, jnp.where(finished, new_agent, aid).astype(jnp.int32))
        return loaded, ptr + jnp.sum(finished, dtype=jnp.int32)  # int32 under x64 too

    return lax.cond(jnp.any(finished), go, lambda _: (agents, ptr), None)


def runtime_one(queue, n: int):
    """1.0 computed at run time (XLA cannot fold it): the divisor of :func:`materialise`."""
    n_real = jnp.sum(queue < n, dtype=jnp.int32)
    return jnp.where(n_real >= 0, 1.0, 2.0).astype(jnp.float32)


def materialise(x, one):
    """``x`` unchanged (``x / 1.0`` is exact; small ints survive the float round trip), computed
    once. XLA:CPU fuses cheap element-wise producers into every consumer, so the
    epsilon-greedy choice (a ~60-op chain over the A columns) was recomputed in each of the
    three fusions that use it; a division is "expensive" to XLA's fusion pass, which then
    materialises it once instead. ``one`` must be a runtime 1.0 (see :func:`runtime_one`).
    Measured: 22 -> 10 ns a lane for the choice and its three consumers. Only XLA:CPU needs it:
    on other backends ``one`` is None and ``x`` is returned as is."""
    if one is None:
        return x
    if jnp.issubdtype(x.dtype, jnp.integer):
        return (x.astype(jnp.float32) / one).astype(x.dtype)
    return x / one


def phase_widths(w0: int, min_width: int = 16, phases: int = 5) -> tuple:
    """Lane-pool widths of the successive phases: halving from ``w0``, at most ``phases``, none
    below ``min_width`` (a narrower pool costs more per lane than its idle lanes save).

    The pool shrinks as the queue drains: a phase ends when its live agents fit the next width,
    and they are compacted into its first lanes. Measured on the headline study (3000 agents, 2
    devices): one 512-lane pool spends 39% of its lane-iterations idle while the last long
    agents finish; the per-lane cost stays that of a wide pool for the bulk of the work."""
    widths = [w0]
    while len(widths) < phases and widths[-1] // 2 >= min_width:
        widths.append(widths[-1] // 2)
    return tuple(widths)


def compact(lanes: tuple, agents: tuple, n: int, width: int):
    """The live lanes moved to the first ``width`` lanes (stable), for the next phase."""
    live = (agents[0][:, 0] < n).astype(jnp.int32)
    keep = jnp.argsort(1 - live, stable=True)[:width]
    return tuple(p[keep] for p in lanes), tuple(p[keep] for p in agents)


def phase_cond(ptr, n_real, w0: int, w_next):
    """Whether a phase goes on. Every agent finishes exactly once and takes one queue slot, so
    ``ptr - w0`` agents are done: scalar tests instead of a reduction over the lanes. A phase
    with a next width ends once the queue is empty and the live agents fit that width."""
    running = ptr - w0 < n_real
    if w_next is None:
        return running
    return running & ~((ptr >= n_real) & (n_real - (ptr - w0) <= w_next))
