"""Files jaxim writes: atomically, with the permissions the umask allows, by process 0 only.

A reader never sees a half-written file: every write goes to a temporary file in the same
folder and is renamed over the target. ``tempfile.mkstemp`` creates files 0600; the mode is set
to what ``open()`` would have given (0666 less the umask) before the rename, so a shared results
folder stays readable to the people the user's umask allows.
"""

from __future__ import annotations

import os
import tempfile
from typing import Callable


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def atomic_write(path: str, write: Callable[[str], None]) -> None:
    """Write through a temporary file in the same folder, then rename: a reader never sees a
    half-written file, and an interrupted write leaves nothing behind under ``path``."""
    folder = os.path.dirname(os.path.abspath(path))
    os.makedirs(folder, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=folder, prefix=".tmp-", suffix=os.path.splitext(path)[1])
    os.close(fd)
    try:
        write(tmp)
        os.chmod(tmp, 0o666 & ~_umask())
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.remove(tmp)
        raise


def atomic_text(path: str, text: str) -> None:
    """:func:`atomic_write` of a text file."""

    def write(tmp):
        with open(tmp, "w") as f:
            f.write(text)

    atomic_write(path, write)


def is_main_process() -> bool:
    """True in process 0 (the one that writes files), and in a single-process run."""
    import jax

    return jax.process_index() == 0
