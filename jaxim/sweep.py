"""Parameter grids x seeds as one batch: ``run_grid`` (PureJaxRL's ``vmap(vmap(train))`` idea,
with the grid flattened into the engine's agent axis).

>>> import jaxim
>>> from jaxim.sweep import run_grid
>>> res = run_grid(jaxim.make("gridworld"), "sarsa", epsilon=[0.01, 0.1], alpha=[0.5],
...                gamma=[0.5, 1.0], seeds=3, episodes=5, horizon=200)
>>> res.returns.shape        # [epsilon, alpha, gamma, seed, episode]
(2, 1, 2, 3, 5)
>>> res.sel(epsilon=[0.1, 0.01]).isel(seed=0).returns.shape   # a list keeps the axis
(2, 1, 2, 5)
"""

from __future__ import annotations

import os
import warnings
from typing import Callable

import jax
import numpy as np
from jax.experimental import multihost_utils

from . import budget, engine, io
from .envs.grid import GridWorld
from .io import chunks
# the chunk store's names, importable from here too
from .io.chunks import (CHUNK_FORMAT, CHUNK_KEY_ENV, CHUNK_KEY_FILE_ENV,  # noqa: F401
                        ChunkRejected, check_chunk_mac, chunk_key)
# GridResult's home is jaxim.results; importable here too
from .results import GridResult, provenance  # noqa: F401


def agent_seeds(base_seed: int, n: int) -> np.ndarray:
    """RNG seeds of seed indices ``0..n-1`` under ``base_seed``. The same index gets the same
    stream in every grid cell (common random numbers across settings)."""
    if isinstance(base_seed, bool) or not isinstance(base_seed, (int, np.integer)) \
            or not 0 <= int(base_seed) < 2**32:
        raise ValueError(f"the base seed must be an integer in [0, 2**32 - 1], got {base_seed!r}")
    base = int(base_seed)
    return ((np.uint64(base) * np.uint64(1_000_003) + np.arange(n, dtype=np.uint64))
            % np.uint64(2**32)).astype(np.uint32)


def axis_values(name: str, values) -> list[float]:
    """A grid axis's values as a list of floats: a scalar is one value (``epsilon=0.01`` is
    ``epsilon=[0.01]``), any other iterable its values. Raises ``ValueError`` naming the axis
    for an empty axis or a value that is not a finite number."""
    if isinstance(values, (str, bytes)) or np.ndim(values) > 1:
        raise ValueError(f"{name} takes a number or a list of numbers, got {values!r}")
    vals = [values] if np.ndim(values) == 0 else list(values)
    if not vals:
        raise ValueError(f"{name} needs at least one value")
    out = []
    for v in vals:
        if isinstance(v, (bool, np.bool_)) or not isinstance(v, (int, float, np.number)) \
                or not np.isfinite(v):
            raise ValueError(f"{name} takes finite numbers, got {v!r} in {values!r}")
        out.append(float(v))
    return out


def grid_params(epsilon, alpha, gamma, seeds: int, base_seed: int = 0, c=None,
                beta: float = 0.1, precision: str = "float32"):
    """The Cartesian product ``epsilon x alpha x gamma (x c) x seeds`` as flat per-agent
    :class:`engine.Params` (``precision`` floats), and the axes dict. Each axis takes a number
    or a list of numbers."""
    seeds = engine.positive_int("seeds", seeds)
    axes = {"epsilon": axis_values("epsilon", epsilon), "alpha": axis_values("alpha", alpha),
            "gamma": axis_values("gamma", gamma)}
    if c is not None:
        axes["c"] = axis_values("c", c)
    axes["seed"] = list(range(seeds))
    mesh = np.meshgrid(*[np.asarray(v) for v in axes.values()], indexing="ij")
    flat = {k: m.ravel() for k, m in zip(axes, mesh)}
    params = engine.make_params(
        epsilon=flat["epsilon"], alpha=flat["alpha"], gamma=flat["gamma"],
        c=flat.get("c", -100.0), beta=beta,
        seed=agent_seeds(base_seed, seeds)[flat["seed"].astype(np.int64)], precision=precision)
    return params, axes


def run_grid(env: GridWorld, method: str = "sarsa", *, epsilon=(0.1,), alpha=(0.5,),
             gamma=(0.5,), c=None, seeds: int = 20, episodes: int = 100, horizon: int = 5000,
             seed: int = 0, beta: float = 0.1, max_batch: int | None = None, devices=None,
             cache_dir: str | None = None, progress: Callable | None = None, td: str | None = None,
             **config) -> GridResult:
    """Run the grid ``epsilon x alpha x gamma (x c) x seeds`` of ``method`` as one batch; each
    axis takes a number or a list of numbers.

    Every combination is an agent; the batch runs as one compiled call (split into calls of at
    most ``max_batch`` agents), sharded over ``devices`` (default: all of ``jax.devices()``).
    Extra keywords go to :class:`engine.Config` (``theta``, ``tau``, ``band``, ``random_ties``,
    ``lanes``, ``return_q``, ``precision``: "float64" learns with float64 Q tables, returns and
    per-agent numbers, and returns them as float64). With ``cache_dir`` each finished call is
    saved there and reused when the same call is asked for again (resume). Agents that cannot
    learn (``alpha = 0``) are identical for every gamma: they run once and are copied (exact).
    """
    if not isinstance(env, GridWorld):
        raise TypeError(f"run_grid needs a world (jaxim.make('gridworld'), say), got {env!r}")
    m = engine.resolve_method(method, td)
    cfg = engine.validate_config(engine.Config(method=m, episodes=episodes, horizon=horizon,
                                               **config))
    n = engine.positive_int("seeds", seeds) * int(np.prod(
        [len(axis_values(k, v)) for k, v in (("epsilon", epsilon), ("alpha", alpha),
                                              ("gamma", gamma), ("c", c)) if v is not None]))
    budget.check_fits(env, cfg, n, max_batch, what="this run",  # before any array is built
                      state=engine.spec.state_bytes(env, cfg))
    params, axes = grid_params(epsilon, alpha, gamma, seeds, seed, c, beta, cfg.precision)
    res = run_agents(env, cfg, params, max_batch=max_batch, devices=devices,
                     cache_dir=cache_dir, progress=progress)
    return GridResult(axes=axes, results=res, method=method if isinstance(method, str) else "",
                      terminal_names=tuple(env.terminal_names),
                      **provenance(env, cfg, seed=seed, beta=beta, c=None if c is not None
                                   else float(engine.make_params(1).c[0])))


def _dedupe(params: engine.Params):
    """Unique agents and the map back. With alpha = 0 the Q table never changes, so gamma has no
    effect on anything an agent does or reports: such agents share one run per other values.
    The numbers are compared bit for bit as float64 (exact for float32 parameters too)."""
    gamma = np.where(params.alpha == 0, 0.0, params.gamma)
    keys = np.stack([np.asarray(x, np.float64).view(np.uint64) for x in (
        params.epsilon, params.alpha, gamma, params.c, params.beta)]
        + [params.seed.astype(np.uint64)], axis=1)
    _, first, inverse = np.unique(keys, axis=0, return_index=True, return_inverse=True)
    order = np.argsort(first)  # unique rows by first appearance
    rank = np.empty_like(order)
    rank[order] = np.arange(len(order))
    unique = engine.Params(*(np.asarray(p)[first[order]] for p in params))
    back = rank[inverse.ravel()]
    return unique, back


def run_agents(env: GridWorld, cfg: engine.Config, params: engine.Params, *,
               max_batch: int | None = None, devices=None, cache_dir: str | None = None,
               progress: Callable | None = None, dedupe: bool = True) -> engine.Results:
    """:func:`engine.learn` with exact de-duplication and, with ``cache_dir``, chunk files that
    make an interrupted run resumable. ``progress(done, total, seconds, agent_steps)`` is
    called after every chunk.

    Before any work the results and the working set are checked against the available memory
    (:func:`jaxim.budget.check_fits`), and a large run says how many agent-steps it may take.
    A chunk file is used only if it verifies (:func:`load_chunk`); one that does not is reported
    with a :class:`ChunkRejected` warning naming it, set aside as ``*.rejected`` and recomputed;
    to stop instead, make the warning an error (``warnings.simplefilter("error",
    ChunkRejected)``, as the study's ``--strict`` does): the file is then left as it is."""
    devices = tuple(devices or engine.default_devices())
    budget.check_fits(env, cfg, len(params.seed), max_batch, what="this run",
                      state=engine.spec.state_bytes(env, cfg))
    if io.is_main_process():
        budget.announce(env, cfg, len(params.seed), cost=engine.spec.step_cost(env, cfg))
    unique, back = _dedupe(params) if dedupe else (params, np.arange(len(params.seed)))
    key = chunk_key() if cache_dir is not None else None  # a bad key file stops here

    def run_one(idx, per_dev):
        path = fp = None
        if cache_dir is not None:
            fp = _fingerprint(env, cfg, unique, idx)
            path = os.path.join(cache_dir, f"chunk-{fp}.npz")
            cached = _cached(path, lambda: load_chunk(path, env, cfg, unique, idx, fp, key=key))
            if cached is not None:
                return cached
        out = engine.run_chunk(env, cfg, unique, idx, devices, per_dev)
        if path is not None and io.is_main_process():
            _write_results(path, out, {"kind": "chunk", "fingerprint": fp},
                           chunks.chunk_params(unique, idx), key=key)
        return out

    # The queue order (longest agents first) comes from a short pilot of the run itself; it
    # changes speed only, never results (docs/design.md §4.2).
    order = engine.pilot_order(env, cfg, unique, devices,
                               shape=_loop_shape(len(unique.seed), cfg, len(devices), max_batch))
    res = engine.run_chunks(unique, len(devices), run_one, order=order, max_batch=max_batch,
                            slots=_slots, progress=progress)
    _check_finite(res, env)
    return res.take(back) if dedupe else res


def _check_finite(res: engine.Results, env) -> None:
    """Raise ``FloatingPointError`` if a run's returns, intrinsic returns or Q values left the
    float32 range (rewards, ``c`` or ``beta`` so large that their sums overflow): such numbers
    are never handed back as a result."""
    for k in ("returns", "intrinsic", "q"):
        a = getattr(res, k)
        if a is not None and not np.isfinite(a).all():
            raise FloatingPointError(
                f"the run's {k} are not finite: they overflowed float32 (largest reward "
                f"{float(np.abs(env.terminal_rewards).max(initial=0.0)):.3g}, wall "
                f"{env.wall_reward:g}, trap {env.trap_reward:g}); choose smaller rewards, c or "
                "beta")


def _cached(path: str, load: Callable):
    """The verified chunk at ``path``, or None to compute it. Process 0 decides (a call is
    collective, so every process must take the same decision: use it, compute it, or stop
    because a rejected chunk's warning is an error) and its answer is broadcast; the folder
    must then be one every process can read (one machine, or a shared disk)."""
    res, refused, decision = None, None, _COMPUTE
    if os.path.exists(path) and io.is_main_process():
        try:
            res, decision = load(), _USE
        except io.FileCheckError as e:
            try:
                warnings.warn(ChunkRejected(e.path, e.reason), stacklevel=4)
            except ChunkRejected as w:  # the warning is an error (--strict): leave the file
                refused, decision = w, _STOP
            else:
                os.replace(path, path + ".rejected")
    if jax.process_count() > 1:
        decision = int(multihost_utils.broadcast_one_to_all(np.array(decision, np.int32)))
    if decision == _STOP:
        raise refused or ChunkRejected(path, "process 0 refused it")
    if decision == _COMPUTE or res is not None:
        return res
    try:
        return load()
    except io.FileCheckError as e:
        raise RuntimeError(f"process 0 has the finished chunk {path} but process "
                           f"{jax.process_index()} cannot use it ({e.reason}): --resume "
                           "with several processes needs --out on a disk every process "
                           "sees") from None


_COMPUTE, _USE, _STOP = range(3)


def _slots(n: int) -> int:
    """Agent slots per device for ``n`` agents: the next power of two up to 1024, then the next
    multiple of 256. Empty slots cost no loop work (they are never queued), and rounding lets
    calls of nearby sizes share one compiled loop."""
    if n <= 1024:
        return 1 << max(3, (n - 1).bit_length())
    return -(-n // 256) * 256


def _loop_shape(total: int, cfg, n_devices: int, max_batch: int | None) -> tuple[int, int]:
    """The ``(slots per device, episode capacity)`` of the loop that ``run_chunks`` runs
    ``total`` agents in (the pilot shares it)."""
    chunk = total if max_batch is None else min(max_batch, total)
    return _slots(-(-chunk // n_devices)), engine.episode_capacity(cfg.episodes)


def _fingerprint(env, cfg, params, idx) -> str:
    """The name of a chunk (:func:`jaxim.io.chunks.fingerprint`)."""
    return chunks.fingerprint(env.content_key, chunks.config_fields(cfg), params, idx)


def _results_arrays(res: engine.Results, where: str) -> tuple[dict, dict]:
    """The arrays and the scalar fields of ``res``; refuses anything else."""
    if not isinstance(res, engine.Results):
        if isinstance(getattr(res, "results", None), engine.Results):
            raise TypeError(f"{where} takes a jaxim.engine.Results, got a "
                            f"{type(res).__name__}: save its .results (the arrays, agents in "
                            "flat grid order) and keep its .axes yourself (e.g. as JSON)")
        raise TypeError(f"{where} takes a jaxim.engine.Results, got {type(res).__name__}")
    arrays = {k: np.asarray(v) for k, v in res.arrays().items()}
    missing = [k for k in chunks.EPISODE_ARRAYS + chunks.STATE_ARRAYS if k not in arrays]
    if missing:
        raise ValueError(f"{where}: Results.{missing[0]} is None; only q may be left out")
    scalars = {"useful_steps": int(res.useful_steps), "lane_steps": int(res.lane_steps)}
    return arrays, scalars


def _write_results(path, res, meta: dict, extra: dict, key: bytes | None = None) -> None:
    arrays, scalars = _results_arrays(res, "save_results")
    chunks.write_results(path, arrays, scalars, meta, extra, key=key)


def save_results(path: str, res: engine.Results) -> None:
    """Write :class:`engine.Results` to an ``.npz`` file, atomically, with a record of every
    array's shape, dtype and checksum (:func:`jaxim.io.write_arrays`); the extras of a world's
    mechanic by name. ``q = None`` is recorded as left out. A :class:`GridResult` is refused:
    save its ``.results``."""
    _write_results(path, res, {"kind": "results"}, {})


def _read_results(path: str):
    fields, extras, meta, arrays = chunks.read_results(path)
    return engine.Results(**fields, extras=extras), meta, arrays


def load_results(path: str) -> engine.Results:
    """Read what :func:`save_results` wrote, verified (:func:`jaxim.io.read_arrays`); raises
    :class:`jaxim.io.FileCheckError` naming the file for anything else (a study's
    ``arrays.npz`` is a plain ``.npz``: read it with ``numpy.load``)."""
    return _read_results(path)[0]


def load_chunk(path: str, env, cfg: engine.Config, params: engine.Params, idx,
               fingerprint: str, key: bytes | None | str = "env") -> engine.Results:
    """A chunk file, used only if it is the chunk asked for: its record names this fingerprint
    and these agents' parameters and seeds, its arrays have the shapes and kinds this world and
    config give, and its numbers are possible (:func:`jaxim.io.chunks.check_chunk`). Raises
    :class:`jaxim.io.FileCheckError` naming the file and the first mismatch."""
    res, meta, arrays = _read_results(path)

    def bad(reason):
        raise io.FileCheckError(path, reason)

    chunks.check_chunk(res, arrays, meta, env, cfg, chunks.chunk_params(params, idx),
                       fingerprint, chunk_key() if key == "env" else key, bad)
    return res
