"""The one reader of every file jaxim reads back (JSON, text, the bytes of an array file).

Before a byte is read, the path must lead to a regular file: a FIFO would block, a device could
never end (``/dev/zero``), a folder is no file. With ``within`` a folder, the file must also be
inside it once links are resolved, so a link planted in a results folder cannot make jaxim read
elsewhere. The size is capped before reading and again while reading (a file that grows). JSON
is parsed strictly (no ``NaN`` or ``Infinity``, which jaxim never writes) and its nesting is
capped before it is parsed, so ``'[' * 100000`` is a refusal, not a RecursionError. Every failure
is a :class:`~jaxim.io.FileCheckError` naming the file and saying why.
"""

from __future__ import annotations

import json
import os
import re
import stat

from . import FileCheckError

#: The deepest JSON nesting read back: jaxim's files nest a handful of levels.
MAX_DEPTH = 64
_STRINGS = re.compile(r'"(?:[^"\\]|\\.)*"', re.S)
_BRACKETS = re.compile(r"[\[\]{}]")


def _outside(path: str, within: str) -> bool:
    real, root = os.path.realpath(path), os.path.realpath(within)
    return real != root and not real.startswith(root.rstrip(os.sep) + os.sep)


def open_regular(path: str, what: str, within: str | None = None) -> int:
    """A read-only descriptor of the regular file ``path``; :class:`FileCheckError` for a
    missing file, a FIFO, a device, a folder, or (``within``) a file outside that folder. The
    kind is checked before the open (opening some devices has effects) and again on the open
    descriptor (the name may have been swapped in between)."""
    try:
        before = os.stat(path)
    except FileNotFoundError:
        raise FileCheckError(path, f"{what} cannot be read: it does not exist") from None
    except OSError as e:
        raise FileCheckError(path, f"{what} cannot be read: {e.strerror}") from None
    if not stat.S_ISREG(before.st_mode):
        raise FileCheckError(path, f"{what} is not a regular file (a folder, device or FIFO); "
                                   "jaxim reads back only files")
    if within is not None and _outside(path, within):
        raise FileCheckError(path, f"{what} is a link to {os.path.realpath(path)!r}, outside "
                                   f"{within!r}; jaxim reads no file through a link out of its "
                                   "folder")
    try:
        fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK | getattr(os, "O_CLOEXEC", 0))
    except OSError as e:
        raise FileCheckError(path, f"{what} cannot be read: {e.strerror}") from None
    if not os.path.samestat(before, os.fstat(fd)):
        os.close(fd)
        raise FileCheckError(path, f"{what} was replaced while jaxim opened it")
    return fd


def read_bytes(path: str, limit: int, what: str, within: str | None = None) -> bytes:
    """The bytes of the regular file ``path`` (:func:`open_regular`), at most ``limit``."""
    fd = open_regular(path, what, within)
    try:
        size = os.fstat(fd).st_size
        if size > limit:
            raise FileCheckError(path, f"{what} is {size:,} bytes; at most {limit:,} are read")
        data = b""
        while len(data) <= limit and (block := os.read(fd, 1 << 20)):
            data += block
    except OSError as e:
        raise FileCheckError(path, f"{what} cannot be read: {e.strerror}") from None
    finally:
        os.close(fd)
    if len(data) > limit:
        raise FileCheckError(path, f"{what} grew past {limit:,} bytes while read")
    return data


def read_text(path: str, limit: int, what: str, within: str | None = None) -> str:
    """The UTF-8 text of ``path`` (:func:`read_bytes`); binary or non-UTF-8 is refused."""
    data = read_bytes(path, limit, what, within)
    if b"\0" in data:
        raise FileCheckError(path, f"{what} is a binary file, not text")
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as e:
        raise FileCheckError(path, f"{what} is not UTF-8 text (byte {e.start})") from None


def _reject_constant(name):
    raise ValueError(f"{name} is not JSON (jaxim writes no NaN or Infinity)")


def depth(text: str) -> int:
    """The deepest nesting of ``[`` and ``{`` in JSON ``text`` (brackets inside strings not
    counted); counted without recursion."""
    deepest = level = 0
    for m in _BRACKETS.finditer(_STRINGS.sub("", text)):
        level += 1 if m.group() in "[{" else -1
        deepest = max(deepest, level)
    return deepest


def parse_json(text: str, where: str, what: str = "it", max_depth: int = MAX_DEPTH):
    """``text`` parsed as strict JSON; :class:`FileCheckError` naming ``where`` for text that is
    not JSON, holds NaN or Infinity, or nests deeper than ``max_depth``."""
    if (d := depth(text)) > max_depth:
        raise FileCheckError(where, f"{what} nests {d} levels deep; jaxim's files nest at most "
                                    f"{max_depth}")
    try:
        return json.loads(text, parse_constant=_reject_constant)
    except (ValueError, RecursionError) as e:
        raise FileCheckError(where, f"{what} is not JSON ({type(e).__name__}: "
                                    f"{str(e)[:200]})") from None


def load_json(path: str, limit: int, what: str, within: str | None = None,
              kind: type | None = dict):
    """The strict JSON of the file ``path`` (:func:`read_text`, :func:`parse_json`); with
    ``kind``, a top level of that type (an object by default)."""
    value = parse_json(read_text(path, limit, what, within), path, what)
    if kind is not None and not isinstance(value, kind):
        raise FileCheckError(path, f"{what} holds a JSON {type(value).__name__}, not the "
                                   f"{'object' if kind is dict else kind.__name__} jaxim writes")
    return value


def set_aside(path: str) -> str:
    """Rename the damaged file ``path`` to ``path + '.rejected'`` (or a numbered name if that is
    taken), so that the next run neither reads it again nor loses it; returns the new name."""
    for i in range(100):
        target = f"{path}.rejected" + (f".{i}" if i else "")
        if not os.path.lexists(target):
            os.replace(path, target)
            return target
    raise FileCheckError(path, "is damaged and 100 set-aside names are taken; move it away")
