"""``learn``: the engine in one call (validation, the learned queue order, chunks, devices)."""

from __future__ import annotations

from .. import budget
from ..envs.grid import GridWorld
from .order import pilot_order
from .results import Results
from .schedule import default_devices, run_chunk, run_chunks
from .spec import Config, Params, episode_capacity, validate_config


def learn(env: GridWorld, config: Config, params: Params, devices=None,
          max_batch: int | None = None, progress=None, order=None) -> Results:
    """Run every agent's learning life; returns :class:`Results` in the order of ``params``.

    The batch is queued in ``order`` (a permutation of the agents; default the order
    :func:`jaxim.engine.pilot_order` learns), dealt round-robin over ``devices`` (default all
    of ``jax.devices()``), and split into calls of at most ``max_batch`` agents (one compile:
    every call has the same shape). ``progress(done, total)`` is called after each call. The
    order changes speed only, never results. A batch that would not fit in the memory available
    is refused before anything compiles (:func:`jaxim.budget.check_fits`).
    """
    validate_config(config)
    if not isinstance(params, Params):
        raise TypeError("params must be a jaxim.engine.Params (see make_params)")
    budget.check_fits(env, config, len(params.seed), max_batch, what="this learn call")
    devices = tuple(devices or default_devices())
    if order is None:
        chunk = min(max_batch or len(params.seed), len(params.seed))
        order = pilot_order(env, config, params, devices, shape=(
            -(-chunk // len(devices)), episode_capacity(config.episodes)))

    def run_one(idx, per_dev):
        return run_chunk(env, config, params, idx, devices, per_dev)

    def report(done, total, seconds, steps):
        if progress is not None:
            progress(done, total)

    return run_chunks(params, len(devices), run_one, order=order, max_batch=max_batch,
                      progress=report)
