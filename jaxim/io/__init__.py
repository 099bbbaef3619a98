"""Files jaxim writes and reads back: atomically, with the permissions the umask allows, by
process 0 only; array files that record what they hold and are verified on load; the lock that
gives a study its output folder to itself.

A reader never sees a half-written file: every write goes to a temporary file in the same
folder and is renamed over the target. ``tempfile.mkstemp`` creates files 0600; the mode is set
to what ``open()`` would have given (0666 less the umask) before the rename, so a shared results
folder stays readable to the people the user's umask allows.
"""

from __future__ import annotations

import json
import math
import os
import stat
import tempfile
from typing import Callable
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


def atomic_write(path: str, write: Callable[[str], None]) -> None:
    """Write through a temporary file in the same folder, then rename: a reader never sees a
    half-written file, and an interrupted write leaves nothing behind under ``path``.

    The temporary file is created exclusively (``mkstemp``: never through an existing name or
    link) and given its mode through its descriptor; before the rename it must still be that
    same file, so one swapped under its name while it was written is refused, not moved into
    place. The rename replaces ``path`` itself: a symlink there is replaced, not followed."""
    folder = os.path.dirname(os.path.abspath(path))
    os.makedirs(folder, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=folder, prefix=TMP_PREFIX, suffix=os.path.splitext(path)[1])
    try:
        os.fchmod(fd, 0o666 & ~umask())
        made = os.fstat(fd)
        write(tmp)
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
    """:func:`atomic_write` of a text file."""

    def write(tmp):
        with open(tmp, "w") as f:
            f.write(text)

    atomic_write(path, write)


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


def read_text(path: str, limit: int, what: str) -> str:
    """The UTF-8 text of the regular file ``path`` (``what`` names it in errors, e.g.
    ``"--layout"``), refused up front when it is a device, a FIFO or a folder (a read could
    block or never end), larger than ``limit`` bytes, binary or not UTF-8:
    :class:`FileCheckError` says which."""
    try:
        fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK | getattr(os, "O_CLOEXEC", 0))
    except OSError as e:
        raise FileCheckError(path, f"{what} cannot be read: {e.strerror}") from None
    try:
        st = os.fstat(fd)
        if not stat.S_ISREG(st.st_mode):
            raise FileCheckError(path, f"{what} is not a regular file (a folder, device or "
                                       "FIFO); name a text file")
        if st.st_size > limit:
            raise FileCheckError(path, f"{what} is {st.st_size:,} bytes; at most {limit:,} "
                                       "are read")
        data = b""
        while len(data) <= limit and (block := os.read(fd, 1 << 20)):
            data += block
    finally:
        os.close(fd)
    if len(data) > limit:
        raise FileCheckError(path, f"{what} grew past {limit:,} bytes while read")
    if b"\0" in data:
        raise FileCheckError(path, f"{what} is a binary file, not text")
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as e:
        raise FileCheckError(path, f"{what} is not UTF-8 text (byte {e.start})") from None


def is_main_process() -> bool:
    """True in process 0 (the one that writes files), and in a single-process run."""
    import jax

    return jax.process_index() == 0


# The array files and the lock live in modules of their own; their names are jaxim.io's.
from .arrays import (FORMAT, RECORD, checksum, load_npz, max_read_bytes,  # noqa: E402
                     read_arrays, write_arrays)
from .lock import (LOCK_NAME, FolderLock, describe_holder, lock_holder)  # noqa: E402,F401
