"""The serial numba loop in one process per core: the other way to use every core.

The agents are dealt round-robin (agent ``i`` to process ``i % P``, so every process gets a
like mix of short and long agents) to ``P`` worker processes, each pinned to its own core and
running :func:`.numba_loop.run_agents` (``threads="serial"``) on its share. Every agent seeds
its own generator, so the results are exactly the serial loop's.

:class:`Pool` starts the workers (``spawn``: the parent may have started JAX's threads, which a
``fork`` would copy mid-flight), loads the compiled loop in each and waits until all are ready,
so that :meth:`Pool.run_agents` times the work and the hand-over only, not the start-up.
"""

from __future__ import annotations

import multiprocessing as mp
import os

import numpy as np

from . import numba_loop

_STATE: dict = {}


def _start(tables, start, optimal, cores, barrier):
    """Worker initialiser: pin to a core, compile or load the loop, wait for the others."""
    if cores is not None:
        try:
            os.sched_setaffinity(0, {cores.get()})
        except (AttributeError, OSError):
            pass
    _STATE.update(tables=tables, start=start, optimal=optimal)
    numba_loop.run_agents(tables, start, [0.1], [0.5], [0.5], [0], 1, 10)  # warm-up
    barrier.wait()


def _share(job):
    epsilon, alpha, gamma, seed, c, episodes, horizon, random_ties, intrinsic = job
    return numba_loop.run_agents(_STATE["tables"], _STATE["start"], epsilon, alpha, gamma, seed,
                                 episodes, horizon, random_ties, intrinsic=intrinsic,
                                 optimal=_STATE["optimal"], c=c)


class Pool:
    """``processes`` workers (default: one per usable core) for one world's tables."""

    def __init__(self, tables, start, optimal=None, processes=None, pin=True):
        if not numba_loop.available():  # fail here, in the parent, not in every worker
            raise numba_loop.NumbaUnavailable("numba is not available; pip install numba")
        cpus = sorted(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else None
        self.processes = int(processes or (len(cpus) if cpus else os.cpu_count() or 1))
        ctx = mp.get_context("spawn")
        cores = None
        if pin and cpus and len(cpus) >= self.processes:
            cores = ctx.Queue()
            for cpu in cpus[: self.processes]:
                cores.put(cpu)
        barrier = ctx.Barrier(self.processes + 1)
        self._pool = ctx.Pool(self.processes, initializer=_start,
                              initargs=(tables, int(start), optimal, cores, barrier))
        barrier.wait()  # every worker has its compiled loop

    def run_agents(self, epsilon, alpha, gamma, seed, episodes, horizon, random_ties=True, *,
                   intrinsic="none", c=-100.0):
        """As :func:`.numba_loop.run_agents` on the pool's world; ``(steps, returns)``."""
        eps, al, ga, sd, cc = (np.atleast_1d(x) for x in np.broadcast_arrays(
            *(np.asarray(x) for x in (epsilon, alpha, gamma, seed, c))))
        n, p = eps.shape[0], self.processes
        jobs = [(eps[k::p], al[k::p], ga[k::p], sd[k::p], cc[k::p], int(episodes), int(horizon),
                 bool(random_ties), intrinsic) for k in range(p)]
        outs = self._pool.map(_share, jobs, chunksize=1)
        steps = np.zeros((n, episodes), dtype=np.int64)
        returns = np.zeros((n, episodes), dtype=np.float64)
        for k, (s, r) in enumerate(outs):
            steps[k::p], returns[k::p] = s, r
        return steps, returns

    def close(self):
        self._pool.close()
        self._pool.join()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
