"""Parameter grids x seeds as one batch: ``run_grid`` (PureJaxRL's ``vmap(vmap(train))`` idea,
with the grid flattened into the engine's agent axis).

>>> import jaxim
>>> from jaxim.sweep import run_grid
>>> res = run_grid(jaxim.make("gridworld"), "sarsa", epsilon=[0.01, 0.1], alpha=[0.5],
...                gamma=[0.5, 1.0], seeds=3, episodes=5, horizon=200)
>>> res.returns.shape        # [epsilon, alpha, gamma, seed, episode]
(2, 1, 2, 3, 5)
>>> res.sel(epsilon=0.1, gamma=1.0).returns.shape
(1, 3, 5)
>>> res.sel(epsilon=[0.1, 0.01]).isel(seed=0).returns.shape   # a list keeps the axis
(2, 1, 2, 5)
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import os
from typing import Callable

import numpy as np

from . import engine, io
from .envs.grid import GridWorld
from .results import GridResult  # noqa: F401  (its home is jaxim.results; kept importable here)


def agent_seeds(base_seed: int, n: int) -> np.ndarray:
    """RNG seeds of seed indices ``0..n-1`` under ``base_seed``. The same index gets the same
    stream in every grid cell (common random numbers across settings)."""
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
                beta: float = 0.1):
    """The Cartesian product ``epsilon x alpha x gamma (x c) x seeds`` as flat per-agent
    :class:`engine.Params`, and the axes dict. Each axis takes a number or a list of numbers."""
    seeds = engine._positive_int("seeds", seeds)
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
        seed=agent_seeds(base_seed, seeds)[flat["seed"].astype(np.int64)])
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
    ``lanes``, ``return_q``). With ``cache_dir`` each finished call is saved there and reused
    when the same call is asked for again (resume). Agents that cannot learn (``alpha = 0``) are
    identical for every gamma: they run once and are copied (exact).
    """
    m = engine.resolve_method(method, td)
    cfg = engine.validate_config(engine.Config(method=m, episodes=episodes, horizon=horizon,
                                               **config))
    params, axes = grid_params(epsilon, alpha, gamma, seeds, seed, c, beta)
    res = run_agents(env, cfg, params, max_batch=max_batch, devices=devices,
                     cache_dir=cache_dir, progress=progress)
    return GridResult(axes=axes, results=res, method=method if isinstance(method, str) else "",
                      terminal_names=tuple(env.terminal_names))


def _dedupe(params: engine.Params):
    """Unique agents and the map back. With alpha = 0 the Q table never changes, so gamma has no
    effect on anything an agent does or reports: such agents share one run per other values."""
    gamma = np.where(params.alpha == 0, 0.0, params.gamma).astype(np.float32)
    keys = np.stack([params.epsilon.view(np.uint32), params.alpha.view(np.uint32),
                     gamma.view(np.uint32), params.c.view(np.uint32),
                     params.beta.view(np.uint32), params.seed], axis=1)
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
    called after every chunk."""
    devices = tuple(devices or engine.default_devices())
    unique, back = _dedupe(params) if dedupe else (params, np.arange(len(params.seed)))
    want_q = cfg.return_q
    # One compile serves calls with and without Q tables, and small calls of similar size.
    cfg = dataclasses.replace(cfg, return_q=True)

    def run_one(idx, per_dev):
        path = None
        if cache_dir is not None:
            path = os.path.join(cache_dir, f"chunk-{_fingerprint(env, cfg, unique, idx)}.npz")
        if path is not None and _cached(path):
            return load_results(path)
        out = engine.run_chunk(env, cfg, unique, idx, devices, per_dev)
        if not want_q:
            out.q = None
        if path is not None and io.is_main_process():
            save_results(path, out)
        return out

    res = engine.run_chunks(unique, len(devices), run_one, max_batch=max_batch, slots=_slots,
                            progress=progress)
    return res.take(back) if dedupe else res


def _cached(path: str) -> bool:
    """Whether a chunk file exists, as process 0 sees it: with several processes every one must
    take the same decision (a call is collective), so process 0's answer is broadcast; the folder
    must then be one every process can read (one machine, or a shared disk)."""
    import jax

    have = os.path.exists(path)
    if jax.process_count() == 1:
        return have
    from jax.experimental import multihost_utils

    main_has = bool(multihost_utils.broadcast_one_to_all(np.array(have)))
    if main_has and not have:
        raise RuntimeError(f"process 0 has the finished chunk {path} but process "
                           f"{jax.process_index()} cannot read it: --resume with several "
                           "processes needs --out on a disk every process sees")
    return main_has


def _slots(n: int) -> int:
    """Agent slots per device for ``n`` agents: the next power of two up to 1024, then the next
    multiple of 256. Empty slots cost no loop work (they are never queued), and rounding lets
    calls of nearby sizes share one compiled loop."""
    if n <= 1024:
        return 1 << max(3, (n - 1).bit_length())
    return -(-n // 256) * 256


def _fingerprint(env, cfg, params, idx) -> str:
    h = hashlib.sha256()
    h.update(repr(env.content_key).encode())
    h.update(repr(dataclasses.asdict(cfg)).encode())
    for p in params:
        h.update(np.ascontiguousarray(np.asarray(p)[idx]).tobytes())
    return h.hexdigest()[:20]


def save_results(path: str, res: engine.Results) -> None:
    """Write :class:`engine.Results` to an ``.npz`` file, atomically."""
    arrays = {f.name: getattr(res, f.name) for f in dataclasses.fields(res)
              if isinstance(getattr(res, f.name), np.ndarray)}
    meta = json.dumps({"useful_steps": res.useful_steps, "lane_steps": res.lane_steps})

    def write(tmp):
        with open(tmp, "wb") as f:
            np.savez(f, __meta__=np.array(meta), **arrays)

    io.atomic_write(path, write)


def load_results(path: str) -> engine.Results:
    """Read what :func:`save_results` wrote."""
    with np.load(path) as z:
        meta = json.loads(str(z["__meta__"]))
        fields = {f.name: (z[f.name] if f.name in z.files else None)
                  for f in dataclasses.fields(engine.Results)
                  if f.name not in ("useful_steps", "lane_steps")}
    return engine.Results(**fields, **meta)
