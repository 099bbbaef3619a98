"""Scheduling: the queue order, the split of a batch into compiled calls and over devices, and
one call's way from host arrays to :class:`Results` and back."""

from __future__ import annotations

import functools
import time

import jax
import numpy as np
from jax.experimental import multihost_utils
from jax.sharding import Mesh, NamedSharding, PartitionSpec as P

from .. import budget
from ..devices import configure_cpu_devices
from ..envs.grid import GridWorld
from ..envs.mechanic import statistics
from .loop import local_loop, run_values, world_values
from .results import Results, from_outputs, merge
from .rules import INTRINSIC_RULES, state_shapes
from .spec import Config, Params, compile_key, positive_int, precision_scope

_ENVS: dict = {}


#: Compiled loops kept per process: a small one holds about 8 MB (measured: 25 of them, every
#: world x method at quick sizes, raised the peak RSS by 205 MB), and the quick study and quick
#: report together use 31, which one process (the test suite, a notebook) should compile once.
@functools.lru_cache(maxsize=64)
def _compiled_for(env_key, static: Config, capacity: int, n: int, devices: tuple,
                  report_every: int = 0):
    env = _ENVS[env_key]
    mesh = Mesh(np.array(devices), ("agents",))
    cpu = devices[0].platform == "cpu"
    run = jax.shard_map(local_loop(env, static, n, capacity, cpu=cpu, report_every=report_every),
                        mesh=mesh,
                        in_specs=(P("agents"), P("agents"), P(), P()), out_specs=P("agents"),
                        check_vma=False)
    return _scoped(jax.jit(run), static), mesh


def _scoped(fn, cfg: Config):
    """``fn`` traced and run in ``cfg``'s JAX mode (:func:`~jaxim.engine.spec.precision_scope`:
    a float64 loop under a scoped ``jax.enable_x64``); float32 loops are ``fn`` itself."""
    if cfg.precision == "float32":
        return fn

    @functools.wraps(fn)
    def call(*args):
        with precision_scope(cfg):
            return fn(*args)

    return call


def loop_key(env: GridWorld, cfg: Config) -> tuple:
    """What a compiled loop of ``env`` depends on: :attr:`GridWorld.loop_key` (the world's
    shape, or its content where it has a mechanic) and the shapes of the intrinsic rule's
    per-agent state in it (a registered rule declares them from the world)."""
    shapes = state_shapes(INTRINSIC_RULES[cfg.method.intrinsic], env, cfg)
    return env.loop_key, tuple((k, s, str(d)) for k, (s, d) in sorted(shapes.items()))


def compiled(env: GridWorld, cfg: Config, n: int, devices: tuple, capacity: int = 0):
    """The jitted, sharded loop for ``n`` agent slots per device, called as ``fn(params, queue,
    values, world)``; cached by :func:`loop_key` (worlds of one shape share one compile, their
    numbers coming as :class:`~jaxim.engine.loop.WorldValues`) and by
    :func:`~jaxim.engine.spec.compile_key` (runs that differ only in the values of
    ``spec.RUN_VALUES`` or in ``return_q`` share one; the two precisions never do). A float64
    loop traces and runs under a scoped ``jax.enable_x64`` (its arguments should be made under
    it too, or float64 parameters arrive as float32). ``capacity``: hold at least this many
    episode columns (default: the config's own capacity)."""
    static, cap = compile_key(cfg)
    key = loop_key(env, static)
    _ENVS.setdefault(key, env)
    cap = max(cap, capacity)
    _SHAPES.setdefault((key, static, tuple(devices)), set()).add((n, cap))
    return _compiled_for(key, static, cap, n, tuple(devices), REPORT_EVERY[0])


#: Loop iterations between progress reports to ``loop.LISTENERS`` in the loops compiled from
#: now on (0: none, the default). A loop that reports is another compile, and one that JAX's
#: persistent cache does not keep (it holds a host callback); its numbers are the same.
REPORT_EVERY = [0]


#: The loop shapes ``(slots, capacity)`` compiled in this process, by world, static config and
#: devices (``compiled`` adds to it; the cache above holds more loops than a study uses).
_SHAPES: dict = {}

#: A call runs in a loop this process has already compiled for the same world, config and
#: devices, with more agent slots or episode columns than it needs, instead of compiling its
#: own, when the larger loop's extra arrays are at most this many bytes per device. Its empty
#: slots cost no loop work (they are never queued); what they cost is zeroing their arrays and
#: bringing them back, at memory speed (several GB/s): under 0.1 s for this bound, where the
#: smallest loop takes 0.3 s and more to compile (docs/design.md §4.8).
REUSE_BYTES = 256 * 2**20


def loop_shape(env: GridWorld, cfg: Config, n: int, devices: tuple) -> tuple[int, int]:
    """``(slots, capacity)`` per device of the loop a call of ``n`` slots of ``cfg`` runs in:
    the smallest already compiled that holds it within :data:`REUSE_BYTES`, else its own."""
    static, cap = compile_key(cfg)
    have = _SHAPES.get((loop_key(env, static), static, tuple(devices)), ())

    def size(slots, capacity):
        return slots * budget.per_agent_bytes(env, capacity, True)

    own = size(n, cap)
    fits = [(size(s, c), s, c) for s, c in have
            if s >= n and c >= cap and size(s, c) - own <= REUSE_BYTES]
    return min(fits)[1:] if fits else (n, cap)


def default_devices() -> tuple:
    """Every device of ``jax.devices()``; the first call, before JAX's backend starts, is where
    jaxim chooses the CPU device layout (:func:`jaxim.devices.configure_cpu_devices`)."""
    configure_cpu_devices()
    return tuple(jax.devices())


def run_chunks(params: Params, n_devices: int, run_one, *, order=None,
               max_batch: int | None = None, slots=None, progress=None) -> Results:
    """The chunk loop shared by :func:`learn` and :func:`jaxim.sweep.run_agents`: take the
    agents in ``order`` (a permutation, e.g. from :mod:`jaxim.engine.order`; default the
    natural order), split them into calls of at
    most ``max_batch``, get each call's :class:`Results` from ``run_one(idx, slots_per_device)``
    (which may run it or load it from a file), and merge them back into the order of
    ``params``. ``slots(n)`` may round the slots per device up (so calls of nearby sizes share a
    compile). ``progress(done, total, seconds, agent_steps)`` is called after each call."""
    total = int(params.seed.shape[0])
    if total == 0:
        raise ValueError("no agents to run")
    order = np.arange(total) if order is None else np.asarray(order)
    if order.shape != (total,) or not np.array_equal(np.sort(order), np.arange(total)):
        raise ValueError(f"order must be a permutation of the {total} agents, got {order!r}")
    chunk = total if max_batch is None else min(positive_int("max_batch", max_batch), total)
    per_dev = -(-chunk // n_devices)
    if slots is not None:
        per_dev = slots(per_dev)
    outs = []
    for lo in range(0, total, chunk):
        idx = order[lo:lo + chunk]
        t0 = time.perf_counter()
        out = run_one(idx, per_dev)
        outs.append((idx, out))
        if progress is not None:
            progress(min(lo + chunk, total), total, time.perf_counter() - t0, out.agent_steps)
    return merge(outs, total)


def run_chunk(env: GridWorld, config: Config, params: Params, idx: np.ndarray, devices: tuple,
              per_dev: int, capacity: int = 0) -> Results:
    """One compiled call on the agents ``idx`` (already in queue order): agent ``idx[r]`` goes to
    device ``r % D`` at local slot ``r // D``; slots past the end stay empty. The loop has at
    least ``per_dev`` slots and ``capacity`` episode columns; where a larger one is already
    compiled, it may be that one (:func:`loop_shape`: the numbers are the same)."""
    n_dev = len(devices)
    per_dev, capacity = loop_shape(env, config, per_dev, devices) if not capacity \
        else (per_dev, capacity)
    slots = per_dev * n_dev
    m = len(idx)
    if m > slots:
        raise ValueError(f"{m} agents do not fit {n_dev} devices x {per_dev} slots")
    r = np.arange(m)
    flat_pos = (r % n_dev) * per_dev + r // n_dev  # position in the device-major global array
    gathered = np.zeros(slots, dtype=np.int64)
    gathered[flat_pos] = idx
    filled = np.zeros(slots, dtype=bool)
    filled[flat_pos] = True
    local_params = Params(*(np.where(filled, np.asarray(p)[gathered], 0).astype(np.asarray(p).dtype)
                            for p in params))
    local_slot = np.tile(np.arange(per_dev, dtype=np.int32), n_dev)
    queue = np.where(filled, local_slot, per_dev).astype(np.int32)
    # Filled slots come first on each device (r // D increases), so the queue keeps idx's order.
    fn, mesh = compiled(env, config, per_dev, devices, capacity)
    with precision_scope(config):  # float64 parameters reach the device as float64
        out = _call(fn, mesh, config, local_params, queue, world_values(env))
    return from_outputs(out, flat_pos, config.return_q, config.episodes,
                        statistics(env.mechanic))


def _call(fn, mesh, config: Config, local_params: Params, queue, world) -> dict:
    """One compiled call on the host arrays (``world``: the world's
    :class:`~jaxim.engine.loop.WorldValues`), its outputs brought back to the host."""
    sharding = NamedSharding(mesh, P("agents"))
    # make_array_from_callback builds the global arrays from each process's own shards, so the
    # same code serves one process and N cooperating ones (jax.distributed); every process
    # passes the same host arrays, and gets the whole result back.
    args = jax.tree.map(lambda x: jax.make_array_from_callback(x.shape, sharding,
                                                               lambda i, x=x: x[i]),
                        (local_params, queue))
    replicated = NamedSharding(mesh, P())
    values, world = jax.tree.map(
        lambda x: jax.make_array_from_callback(np.shape(x), replicated,
                                               lambda i, x=x: np.asarray(x)[i]),
        (run_values(config), world))
    out = fn(*args, values, world)
    if not config.return_q:  # computed (one compile serves both), not brought to the host
        out = {k: v for k, v in out.items() if k != "q"}
    if jax.process_count() > 1:
        out = multihost_utils.process_allgather(out, tiled=True)
    return jax.device_get(out)
