"""Files jaxim writes and reads back: atomically, with the permissions the umask allows, by
process 0 only; array files that record what they hold and are verified on load; the lock that
gives a study its output folder to itself.

A reader never sees a half-written file: every write goes to a temporary file in the same
folder, created exclusively and written through its descriptor, and is renamed over the target.
Its mode is what ``open()`` gives (0666 less the umask), so a shared results folder stays
readable to the people the user's umask allows.
"""

from __future__ import annotations

import json
import math
import os
import secrets
from typing import BinaryIO, Callable
class FileCheckError(ValueError):
    """A file jaxim wrote cannot be used as it is; ``path`` names it, ``reason`` says why."""

    def __init__(self, path: str, reason: str):
        super().__init__(f"{path}: {reason}")
        self.path, self.reason = path, reason


class FolderLocked(RuntimeError):
    """Another live process holds the output folder's lock."""


def umask() -> int:
    """The process's umask, read without changing it where Linux reports it (``os.umask``
    alone must set it to read it, which races with other threads creating files)."""
    try:
        with open("/proc/self/status") as f:
            for line in f:
                if line.startswith("Umask:"):
                    return int(line.split()[1], 8)
    except OSError:
        pass
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


#: Every temporary file jaxim writes starts with this: the next run may remove such leftovers
#: of a killed one, and nothing else.
TMP_PREFIX = ".tmp-jaxim-"


def _create_temporary(folder: str, suffix: str) -> tuple[int, str]:
    """A new file in ``folder`` under a random :data:`TMP_PREFIX` name, created by this call
    (``O_CREAT | O_EXCL``: never an existing file; ``O_NOFOLLOW``: never through a link planted
    under that name), mode 0666 less the umask as ``open()`` gives; its descriptor and path."""
    flags = (os.O_WRONLY | os.O_CREAT | os.O_EXCL | getattr(os, "O_NOFOLLOW", 0)
             | getattr(os, "O_CLOEXEC", 0) | getattr(os, "O_BINARY", 0))
    for _ in range(100):
        tmp = os.path.join(folder, TMP_PREFIX + secrets.token_hex(8) + suffix)
        try:
            return os.open(tmp, flags, 0o666), tmp
        except FileExistsError:  # taken (by anything: a file, a link, a folder): another name
            continue
    raise FileExistsError(f"{folder}: no free name for a temporary file after 100 tries")


def unwritable(path: str) -> str | None:
    """Why a folder cannot be made or written at ``path`` (its nearest existing ancestor is
    not a folder, or is read-only for this user), as ``"(X is read-only)"``; None if it can."""
    probe = path
    while probe and not os.path.exists(probe):
        probe = os.path.dirname(os.path.abspath(probe))
    if probe and (not os.path.isdir(probe) or not os.access(probe, os.W_OK)):
        return f"({probe!r} is " + ("not a folder" if not os.path.isdir(probe)
                                    else "read-only") + ")"
    return None


def atomic_write(path: str, write: Callable[[BinaryIO], None]) -> None:
    """Write through a temporary file in the same folder, then rename: a reader never sees a
    half-written file, and an interrupted write leaves nothing behind under ``path``.

    ``write`` gets a binary file object on the temporary's descriptor, never its name, so no
    byte can go through a link someone puts under that name; the temporary is created by
    :func:`_create_temporary`. Before the rename the name must still be that same file, so one
    swapped while it was written is refused, not moved into place. The rename replaces ``path``
    itself: a symlink there is replaced, not followed."""
    folder = os.path.dirname(os.path.abspath(path))
    os.makedirs(folder, exist_ok=True)
    fd, tmp = _create_temporary(folder, os.path.splitext(path)[1])
    try:
        made = os.fstat(fd)
        with open(os.dup(fd), "wb") as f:
            write(f)
        now = os.lstat(tmp)
        if not os.path.samestat(made, now):
            raise FileCheckError(tmp, "was replaced by something else while jaxim wrote it; "
                                      "nothing was written through it")
        os.replace(tmp, path)
    except BaseException:
        try:
            if os.path.samestat(os.fstat(fd), os.lstat(tmp)):
                os.remove(tmp)
        except OSError:
            pass
        raise
    finally:
        os.close(fd)


def atomic_text(path: str, text: str) -> None:
    """:func:`atomic_write` of a UTF-8 text file."""
    atomic_write(path, lambda f: f.write(text.encode("utf-8")))


def strict_json(obj, default=None, **kw) -> str:
    """``json.dumps`` that writes only JSON: a NaN (an undefined statistic, such as the interval
    of a single run) becomes ``null``; an infinite number raises ValueError naming where it is
    (an overflow that must not be written down as a result)."""

    def clean(x, where):
        if isinstance(x, float) and not math.isfinite(x):
            if math.isnan(x):
                return None
            raise ValueError(f"{where or 'the value'} is {x}, which JSON cannot hold: a value "
                             "overflowed float32; choose smaller rewards, c or beta")
        if isinstance(x, dict):
            return {k: clean(v, f"{where}.{k}" if where else str(k)) for k, v in x.items()}
        if isinstance(x, list):
            return [clean(v, f"{where}[{i}]") for i, v in enumerate(x)]
        return x

    plain = json.loads(json.dumps(obj, default=default))
    return json.dumps(clean(plain, ""), allow_nan=False, **kw)


def read_text(path: str, limit: int, what: str, within: str | None = None) -> str:
    """The UTF-8 text of the regular file ``path`` (``what`` names it in errors, e.g.
    ``"--layout"``), refused up front when it is a device, a FIFO or a folder (a read could
    block or never end), larger than ``limit`` bytes, binary or not UTF-8, or (``within``) a
    link out of that folder: :class:`FileCheckError` says which (:mod:`jaxim.io.safe`)."""
    return safe.read_text(path, limit, what, within)


def is_main_process() -> bool:
    """True in process 0 (the one that writes files), and in a single-process run."""
    # lazy: jaxim.io is read by the worlds' layout files and the report's start, which import no
    # JAX (importing jax costs ~0.8 s, -X importtime); only a running study asks this
    import jax

    return jax.process_index() == 0


# The array files and the lock live in modules of their own; their names are jaxim.io's.
from .arrays import (FORMAT, RECORD, checksum, load_npz, max_read_bytes,  # noqa: E402
                     read_arrays, write_arrays)
from .lock import (LOCK_NAME, FolderLock, describe_holder, lock_holder)  # noqa: E402,F401
from . import safe  # noqa: E402
from .safe import load_json, parse_json, read_bytes, set_aside  # noqa: E402,F401
