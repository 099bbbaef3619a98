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
or a function defined in ``__main__``) is drawn here. A worker ends as soon as its parent does
(it watches its parent's pid, :func:`_die_with`), and Ctrl-C in the parent kills the workers,
so a study stopped by any signal leaves no process writing into its folder (the last worker to
go removes the jobs folder of a killed parent). A jobs folder holds an owner file naming the
process that made it; one left by a process that no longer runs (every worker killed with it)
is removed by the next :func:`draw_all` (:func:`remove_stale_folders`). Called without a ``path``, or outside a block,
a figure function draws at once and returns the Figure. An error in a worker is raised
here with its traceback, after every worker has ended. Files are the same byte for byte
whichever process draws them.
"""

from __future__ import annotations

import contextlib
import contextvars
import functools
import importlib
import inspect
import os
import pickle
import subprocess
import sys
import tempfile
import threading
import time

import matplotlib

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
    module, qualname, args, kwargs = job
    fn = importlib.import_module(module)  # lazy: a job names its function's module (a worker's too)
    for part in qualname.split("."):
        fn = getattr(fn, part)
    fn(*args, **kwargs)


def _default_workers() -> int:
    # lazy: a figure worker runs this file as a script (runpy.run_path, see _WORKER), where a
    # relative import at the top has no package to resolve against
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
    remove_stale_folders()
    folder = _make_folder()
    try:
        rc = {k: v for k, v in matplotlib.rcParams.items() if k != "backend"}
        with open(os.path.join(folder, "jobs.pkl"), "wb") as f:
            pickle.dump((rc, sys.path, [p for p in payloads if p is not None]), f)
        procs = [subprocess.Popen([sys.executable, "-c", _WORKER, os.path.abspath(__file__),
                                   folder, str(os.getpid())],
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
            if not isinstance(e, Exception):  # Ctrl-C, SystemExit: no figure is wanted now
                for proc in procs:
                    proc.kill()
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
        _remove_folder(folder)


#: Every jobs folder's name starts with this, in the temporary directory; its owner file holds
#: ``OWNER_TAG pid`` of the process that made it.
FOLDER_PREFIX = "jaxim-figures-"
OWNER = "owner"
OWNER_TAG = "jaxim figure jobs of process"


def _make_folder() -> str:
    # 0700, a name no one had: the owner file is created in it exclusively (O_EXCL, no link
    # followed), so nothing of a user's can be there to overwrite; jaxim.io's atomic writes and
    # lock are for the folders a user names
    folder = tempfile.mkdtemp(prefix=FOLDER_PREFIX)
    fd = os.open(os.path.join(folder, OWNER), os.O_WRONLY | os.O_CREAT | os.O_EXCL
                 | getattr(os, "O_NOFOLLOW", 0), 0o600)
    with open(fd, "w") as f:
        f.write(f"{OWNER_TAG} {os.getpid()}\n")
    return folder


def _ours(name: str) -> bool:
    """A name :func:`draw_all` or a worker writes into a jobs folder."""
    return name in ("jobs.pkl", OWNER) or (name.endswith(".taken") and name[:-6].isdigit())


def _remove_folder(folder: str) -> None:
    """Remove ``folder``'s files that jaxim writes there, then the folder if that emptied it
    (anything else in it stays, and so does the folder)."""
    for name in os.listdir(folder):
        path = os.path.join(folder, name)
        if _ours(name) and not os.path.islink(path):
            os.remove(path)
    with contextlib.suppress(OSError):
        os.rmdir(folder)


def _owner_pid(folder: str) -> int | None:
    """The pid in ``folder``'s owner file; None where it is not a jobs folder jaxim made (not
    this user's, a link, no owner file, other content)."""
    try:
        st = os.lstat(folder)
        if not os.path.isdir(folder) or os.path.islink(folder) or st.st_uid != os.getuid():
            return None
        fd = os.open(os.path.join(folder, OWNER), os.O_RDONLY | getattr(os, "O_NOFOLLOW", 0)
                     | os.O_NONBLOCK)
        with open(fd, "rb") as f:
            text = f.read(200).decode("ascii")
    except (OSError, UnicodeDecodeError, AttributeError):
        return None
    head, _, pid = text.strip().rpartition(" ")
    return int(pid) if head == OWNER_TAG and pid.isdigit() else None


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except OSError:  # someone else's process: alive
        return True
    return True


def remove_stale_folders(root: str | None = None) -> list[str]:
    """Remove the jobs folders in ``root`` (the temporary directory) whose owner process no
    longer runs: what a study killed with all its workers leaves. Only folders jaxim made (this
    user's, with an owner file) and only the files it writes there; returns the folders."""
    root = tempfile.gettempdir() if root is None else root
    removed = []
    try:
        names = [n for n in os.listdir(root) if n.startswith(FOLDER_PREFIX)]
    except OSError:
        return removed
    for name in sorted(names):
        folder = os.path.join(root, name)
        pid = _owner_pid(folder)
        if pid is None or pid == os.getpid() or _alive(pid):
            continue
        with contextlib.suppress(OSError):
            _remove_folder(folder)
        if not os.path.lexists(folder):
            removed.append(folder)
    return removed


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
_WORKER = ("import runpy, sys; runpy.run_path(sys.argv[1], run_name='jaxim_figure_worker')"
           "['_worker'](sys.argv[2], *map(int, sys.argv[3:4]))")


def _die_with(parent: int, folder: str, interval: float = 0.1) -> None:
    """End this process (at once, mid-figure) as soon as ``parent`` is no longer its parent:
    a study killed by a signal leaves no worker writing into its folder. The jobs ``folder``
    the parent can no longer remove goes too (only the names :func:`draw_all` writes there)."""
    def orphaned():
        try:
            _remove_folder(folder)
        except OSError:  # another worker got there first, or the parent is still at it
            pass
        os._exit(1)

    def watch():
        while os.getppid() == parent:
            time.sleep(interval)
        orphaned()

    if os.getppid() != parent:
        orphaned()
    threading.Thread(target=watch, daemon=True, name="jaxim-parent-watch").start()


def _worker(folder: str, parent: int | None = None) -> None:
    """A worker's life: ended when ``parent`` is gone (:func:`_die_with`); the parent's rcParams
    and import path, then jobs until none is left."""
    if parent is not None:
        _die_with(parent, folder)
    matplotlib.use("Agg")
    with open(os.path.join(folder, "jobs.pkl"), "rb") as f:
        rc, path, payloads = pickle.load(f)  # each job pickled once, by _portable
    sys.path[:0] = [p for p in path if p not in sys.path]  # the figure functions' modules
    # and first the jaxim this file belongs to, wherever the worker's '' and installs point
    sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__)))))
    matplotlib.rcParams.update(rc)
    _take_jobs(folder, [pickle.loads(p) for p in payloads])
