"""Figures drawn on every usable core: a study or a report writes tens of independent PNG files,
each single-threaded matplotlib work (about 1 s for a parameter-study figure), so
``with plots.batch(): ...`` queues them and draws them ``k`` at a time on ``k`` cores.

Inside the block, a figure function of :mod:`jaxim.plots` called with a ``path`` is queued and
returns None; the block's end draws the queue: a share in this process, the rest in ``k - 1``
fresh worker interpreters (``python -c`` running :func:`_worker`; no ``multiprocessing``, so a
user's script is never re-imported by a worker). The workers get the jobs, this process's
matplotlib ``rcParams`` and its ``sys.path`` through a temporary folder that this process
writes and removes; each process takes the next job no other has taken. A worker imports
jaxim's figure modules as any program does; they do not import JAX (``import jaxim`` is lazy),
which would cost 2 CPU-seconds of every worker's start. A job that cannot be pickled (its data,
or a function defined in ``__main__``) is drawn here. Called without a ``path``, or outside a
block, a figure function draws at once and returns the Figure. An error in a worker is raised
here with its traceback, after every worker has ended. Files are the same byte for byte
whichever process draws them.
"""

from __future__ import annotations

import contextlib
import contextvars
import functools
import os
import pickle
import subprocess
import sys
import tempfile

_QUEUE: contextvars.ContextVar = contextvars.ContextVar("jaxim_figure_queue", default=None)


def deferrable(fn):
    """Mark a figure function ``fn(..., path=None, ...)``: inside :func:`batch`, a call with a
    ``path`` is queued (and returns None) instead of drawn."""

    @functools.wraps(fn)
    def wrapper(*args, **kwargs):
        queue = _QUEUE.get()
        if queue is None or _path_of(fn, args, kwargs) is None:
            return fn(*args, **kwargs)
        queue.append((fn.__module__, fn.__qualname__, args, kwargs))
        return None

    return wrapper


def _path_of(fn, args, kwargs):
    import inspect

    bound = inspect.signature(fn).bind_partial(*args, **kwargs)
    return bound.arguments.get("path")


def _portable(job) -> bytes | None:
    module = job[0]
    if module == "__main__":
        return None
    try:
        return pickle.dumps(job)
    except Exception:  # a lambda, an open file, ...: drawn here
        return None


def _run(job) -> None:
    import importlib

    module, qualname, args, kwargs = job
    fn = importlib.import_module(module)
    for part in qualname.split("."):
        fn = getattr(fn, part)
    fn(*args, **kwargs)


def _default_workers() -> int:
    from ..devices import usable_cores

    return usable_cores()


@contextlib.contextmanager
def batch(workers: int | None = None):
    """Queue the figures drawn in the block and draw them on ``workers`` processes (default: one
    per usable core, this one included) when it ends; nothing is drawn if the block raises."""
    if _QUEUE.get() is not None:  # nested: the outer block draws
        yield
        return
    queue: list = []
    token = _QUEUE.set(queue)
    try:
        yield
    finally:
        _QUEUE.reset(token)
    draw_all(queue, _default_workers() if workers is None else int(workers))


def draw_all(jobs: list, workers: int) -> None:
    """Draw ``jobs`` (as queued by :func:`deferrable`) on ``workers`` processes. The portable
    jobs are shared through a temporary folder: every process takes the next job not yet taken
    (an exclusive create of its claim file), so a slow figure does not hold up the others."""
    workers = max(1, min(workers, len(jobs)))
    payloads = [_portable(j) for j in jobs]
    shared = [j for j, p in zip(jobs, payloads) if p is not None]
    if workers == 1 or len(shared) < 2:
        for job in jobs:
            _run(job)
        return
    folder = tempfile.mkdtemp(prefix="jaxim-figures-")
    try:
        import matplotlib

        rc = {k: v for k, v in matplotlib.rcParams.items() if k != "backend"}
        with open(os.path.join(folder, "jobs.pkl"), "wb") as f:
            pickle.dump((rc, sys.path, [p for p in payloads if p is not None]), f)
        procs = [subprocess.Popen([sys.executable, "-c", _WORKER, os.path.abspath(__file__),
                                   folder],
                                  stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
                 for _ in range(workers - 1)]
        error = None
        try:
            for job, p in zip(jobs, payloads):
                if p is None:
                    _run(job)
            _take_jobs(folder, shared)
        except BaseException as e:  # wait for the workers before raising
            error = e
        failures = []
        for proc in procs:
            _, err = proc.communicate()
            if proc.returncode:
                failures.append(f"(exit {proc.returncode})\n{err[-4000:]}")
        if error is not None:
            raise error
        if failures:
            raise RuntimeError("a figure worker failed:\n" + "\n".join(failures))
    finally:
        for name in os.listdir(folder):  # only what this function wrote there
            os.remove(os.path.join(folder, name))
        os.rmdir(folder)


def _take_jobs(folder: str, jobs: list) -> None:
    """Draw each job of ``jobs`` that no other process has claimed yet."""
    for i, job in enumerate(jobs):
        try:
            os.close(os.open(os.path.join(folder, f"{i}.taken"), os.O_CREAT | os.O_EXCL))
        except FileExistsError:
            continue
        _run(job)


#: A worker runs this file (``sys.argv[1]``, so the same jaxim as its parent's) as a script,
#: not as ``jaxim.plots.parallel``: importing it would run the package's ``__init__``.
_WORKER = ("import runpy, sys; "
           "runpy.run_path(sys.argv[1], run_name='jaxim_figure_worker')['_worker'](sys.argv[2])")


def _worker(folder: str) -> None:
    """A worker's life: the parent's rcParams and import path, then jobs until none is left."""
    import matplotlib

    matplotlib.use("Agg")
    with open(os.path.join(folder, "jobs.pkl"), "rb") as f:
        rc, path, payloads = pickle.load(f)  # each job pickled once, by _portable
    sys.path[:0] = [p for p in path if p not in sys.path]  # the figure functions' modules
    # and first the jaxim this file belongs to, wherever the worker's '' and installs point
    sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__)))))
    matplotlib.rcParams.update(rc)
    _take_jobs(folder, [pickle.loads(p) for p in payloads])
