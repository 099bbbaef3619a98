"""Files jaxim writes and reads back: atomically, with the permissions the umask allows, by
process 0 only; array files that record what they hold and are verified on load; the lock that
gives a study its output folder to itself.

A reader never sees a half-written file: every write goes to a temporary file in the same
folder and is renamed over the target. ``tempfile.mkstemp`` creates files 0600; the mode is set
to what ``open()`` would have given (0666 less the umask) before the rename, so a shared results
folder stays readable to the people the user's umask allows.
"""

from __future__ import annotations

import errno
import hashlib
import json
import math
import os
import socket
import stat
import sys
import tempfile
import time
from typing import Callable

import numpy as np

#: The record every :func:`write_arrays` file carries (a JSON string array of this name).
RECORD = "__record__"
FORMAT = "jaxim-arrays/1"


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


# ----------------------------------------------------------------------------- verified arrays
def checksum(arrays: dict) -> str:
    """SHA-256 over every array's name, dtype, shape and bytes, in name order."""
    h = hashlib.sha256()
    for name in sorted(arrays):
        a = np.ascontiguousarray(arrays[name])
        h.update(f"{name}|{a.dtype.str}|{a.shape}|".encode())
        h.update(a.tobytes())
    return h.hexdigest()


def _why(e: Exception) -> str:
    """What an ``np.load`` failure means for a file jaxim wrote (NumPy's own words suggest
    unpickling, which is never the fix here)."""
    import zipfile

    if isinstance(e, EOFError) or "empty" in str(e):
        return "it is empty"
    if isinstance(e, zipfile.BadZipFile):
        return f"it is truncated or damaged ({e})"
    if "pickle" in str(e):
        return "its bytes are no .npz archive (overwritten by something else?)"
    return f"{type(e).__name__}: {e}"


def max_read_bytes() -> int:
    """The default ceiling on what :func:`load_npz` reads: half the machine's physical memory
    (16 GiB where the platform does not say)."""
    try:
        return os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES") // 2
    except (ValueError, OSError, AttributeError):
        return 16 << 30


def _check_npz_sizes(path: str, max_bytes: int) -> None:
    """Refuse, before any array is read, a file larger than ``max_bytes`` or whose entries would
    unpack to more, and an entry whose ``.npy`` header claims more (or less) data than the entry
    holds: reading then allocates no more than the entries' recorded sizes."""
    import zipfile

    size = os.path.getsize(path)
    if size == 0:
        raise FileCheckError(path, "cannot be read as a jaxim .npz file: it is empty")
    with open(path, "rb") as f:
        if f.read(4) != b"PK\x03\x04":
            raise FileCheckError(path, "cannot be read as a jaxim .npz file: its bytes are no "
                                       ".npz archive (overwritten by something else?)")
    if size > max_bytes:
        raise FileCheckError(path, f"is {size} bytes, more than the {max_bytes} allowed "
                                   "(max_bytes)")
    with zipfile.ZipFile(path) as zf:
        infos = zf.infolist()
        total = sum(i.file_size for i in infos)
        if total > max_bytes:
            raise FileCheckError(path, f"would unpack to {total} bytes, more than the "
                                       f"{max_bytes} allowed (max_bytes)")
        for info in infos:
            with zf.open(info) as f:
                version = np.lib.format.read_magic(f)
                shape, _, dtype = (np.lib.format.read_array_header_1_0(f) if version == (1, 0)
                                   else np.lib.format.read_array_header_2_0(f))
                header = f.tell()
            if dtype.hasobject:
                raise FileCheckError(path, f"entry {info.filename!r} holds Python objects")
            data = int(np.prod(shape, dtype=np.int64)) * dtype.itemsize
            if header + data != info.file_size:
                raise FileCheckError(path, f"entry {info.filename!r} claims {dtype.str}"
                                           f"{list(shape)} ({data} bytes) but holds "
                                           f"{info.file_size - header} (changed after writing)")


def load_npz(path: str, max_bytes: int | None = None) -> dict:
    """Every array of an ``.npz`` file, read only after :func:`_check_npz_sizes` (so a damaged
    or hostile file costs no more memory than its own recorded size, at most ``max_bytes``,
    default :func:`max_read_bytes`). Raises :class:`FileCheckError` naming the file for any
    file that is not a readable ``.npz`` of plain arrays."""
    limit = max_read_bytes() if max_bytes is None else int(max_bytes)
    try:
        _check_npz_sizes(path, limit)
        with np.load(path, allow_pickle=False) as z:
            return {k: z[k] for k in z.files}
    except FileCheckError:
        raise
    except FileNotFoundError:
        raise FileCheckError(path, "does not exist") from None
    except Exception as e:  # zipfile.BadZipFile, EOFError, pickled data, bad header, zlib ...
        raise FileCheckError(path, f"cannot be read as a jaxim .npz file: {_why(e)}") from None


def write_arrays(path: str, arrays: dict, meta: dict) -> None:
    """Write NumPy ``arrays`` and a JSON-able ``meta`` to an ``.npz`` file, atomically, with a
    record of every array's shape and dtype and a checksum of them all."""
    arrays = {k: np.asarray(v) for k, v in arrays.items()}
    record = {"format": FORMAT, "meta": meta, "checksum": checksum(arrays),
              "arrays": {k: [list(a.shape), a.dtype.str] for k, a in arrays.items()}}

    def write(tmp):
        with open(tmp, "wb") as f:
            np.savez(f, **{RECORD: np.array(json.dumps(record))}, **arrays)

    atomic_write(path, write)


def read_arrays(path: str, max_bytes: int | None = None) -> tuple[dict, dict]:
    """``(arrays, meta)`` of a :func:`write_arrays` file, after checking that every recorded
    array is there with its shape and dtype and that the checksum matches. Raises
    :class:`FileCheckError` naming the file and the problem (missing, truncated, too large, not
    such a file, a missing or extra array, changed contents); reads through :func:`load_npz`."""
    arrays = load_npz(path, max_bytes)
    if RECORD not in arrays:
        raise FileCheckError(path, "has no jaxim record (not written by jaxim's "
                                   "write_arrays/save_results, or by an older version)")
    try:
        record = json.loads(str(arrays.pop(RECORD)))
    except ValueError as e:
        raise FileCheckError(path, f"its record is not JSON ({e})") from None
    if not isinstance(record, dict) or record.get("format") != FORMAT:
        raise FileCheckError(path, f"record format is not {FORMAT!r}")
    want = record.get("arrays", {})
    if not isinstance(want, dict) or not all(
            isinstance(v, list) and len(v) == 2 and isinstance(v[0], list)
            and isinstance(v[1], str) for v in want.values()):
        raise FileCheckError(path, "its record's array list is malformed")
    missing = sorted(set(want) - set(arrays))
    extra = sorted(set(arrays) - set(want))
    if missing or extra:
        raise FileCheckError(path, f"arrays missing {missing}, unexpected {extra}")
    for k, (shape, dtype) in want.items():
        if list(arrays[k].shape) != shape or arrays[k].dtype.str != dtype:
            got = f"{arrays[k].dtype.str}{list(arrays[k].shape)}"
            raise FileCheckError(path, f"array {k!r} is {got}, the record says {dtype}{shape}")
    if checksum(arrays) != record.get("checksum"):
        raise FileCheckError(path, "checksum does not match its contents (changed after writing)")
    meta = record.get("meta", {})
    if not isinstance(meta, dict):
        raise FileCheckError(path, "its record's meta is not a mapping")
    return arrays, meta


# ----------------------------------------------------------------------------- the folder lock
LOCK_NAME = ".jaxim.lock"


def _pid_alive(pid: int) -> bool:
    if pid <= 0:  # os.kill(0, ...) would signal the process group
        return False
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


#: The most of a lock file read back: a holder's record is a few hundred bytes.
_LOCK_READ = 1 << 16


def _open_lock(path: str, create: bool) -> int:
    """A descriptor of the lock file ``path`` (read-write with ``create``, else read-only),
    never through a link and never anything but a regular file (a FIFO would block, a device
    would be written to): :class:`FolderLocked` names what is there instead. A missing file
    raises FileNotFoundError when ``create`` is false."""
    flags = ((os.O_RDWR if create else os.O_RDONLY) | os.O_NONBLOCK
             | getattr(os, "O_NOFOLLOW", 0) | getattr(os, "O_CLOEXEC", 0))
    try:
        fd = os.open(path, flags | (os.O_CREAT if create else 0), 0o666)
    except FileNotFoundError:
        raise
    except OSError as e:
        if os.path.islink(path):
            what = "a symlink"
        elif os.path.isdir(path):
            what = "a folder"
        else:
            what = f"not openable ({e.strerror})"
        raise FolderLocked(_unsafe_lock(path, what)) from None
    st = os.fstat(fd)
    if not stat.S_ISREG(st.st_mode):
        os.close(fd)
        what = "a folder" if stat.S_ISDIR(st.st_mode) else "not a regular file"
        raise FolderLocked(_unsafe_lock(path, what))
    return fd


def _unsafe_lock(path: str, what: str) -> str:
    return (f"the lock file {path!r} is {what}; jaxim writes its lock only as a regular file of "
            "its own and never through a link: remove it (it is not jaxim's) and run again")


def _read_fd(fd: int) -> str:
    os.lseek(fd, 0, os.SEEK_SET)
    return os.read(fd, _LOCK_READ).decode("utf-8", errors="replace")


def lock_holder(folder: str) -> dict | None:
    """Who holds ``folder``'s lock (``{"pid", "host", "since", "command"}``), or None when it is
    free: no lock file, or one left by a process that is gone. A lock path that is a link, a
    folder, a FIFO or a device raises :class:`FolderLocked` saying so."""
    path = os.path.join(folder, LOCK_NAME)
    try:
        fd = _open_lock(path, create=False)
    except FileNotFoundError:
        return None
    try:
        text = _read_fd(fd)
        try:
            import fcntl

            try:
                fcntl.flock(fd, fcntl.LOCK_SH | fcntl.LOCK_NB)
            except BlockingIOError:
                return _parse_holder(text)
            return None  # nobody holds it: whatever the file says is stale
        except (ImportError, OSError):
            pass
    finally:
        os.close(fd)
    holder = _parse_holder(text)  # no flock here: the pid decides, on this host
    if not isinstance(holder.get("pid"), int) or "host" not in holder:
        return None  # empty or unreadable: no process records itself as holding it
    if holder["host"] == socket.gethostname() and not _pid_alive(holder["pid"]):
        return None
    return holder


def _parse_holder(text: str) -> dict:
    try:
        d = json.loads(text)
        return d if isinstance(d, dict) else {}
    except ValueError:
        return {}


def describe_holder(holder: dict) -> str:
    return (f"process {holder.get('pid', '?')} on host {holder.get('host', '?')} since "
            f"{holder.get('since', '?')} ({holder.get('command', '?')})")


class FolderLock:
    """An exclusive lock on an output folder while a study writes into it: a ``.jaxim.lock``
    file holding the pid, host, start time and command, locked with ``flock`` (released by the
    kernel if the process dies). A lock left by a process that is gone is taken over, saying
    so on ``stream``. Use as a context manager; raises :class:`FolderLocked` naming the holder."""

    def __init__(self, folder: str, command: str = "", stream=None):
        self.folder, self.command = folder, command
        self.stream = stream or sys.stderr
        self.path = os.path.join(folder, LOCK_NAME)
        self._f = None

    def __enter__(self):
        import fcntl

        os.makedirs(self.folder, exist_ok=True)
        for _ in range(10):  # retry if the file was replaced between open and flock
            fd = _open_lock(self.path, create=True)
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                holder = _parse_holder(_read_fd(fd))
                os.close(fd)
                raise FolderLocked(f"{self.folder!r} is in use by another study: "
                                   f"{describe_holder(holder)}; wait for it to finish, or choose "
                                   "another --out") from None
            except OSError as e:
                os.close(fd)
                if e.errno not in (errno.ENOLCK, errno.EOPNOTSUPP, errno.ENOSYS):
                    raise
                return self._enter_without_flock()
            if self._still_ours(fd):
                break
            os.close(fd)
        else:
            raise FolderLocked(f"cannot take the lock {self.path}: it keeps changing")
        self._report_stale(_parse_holder(_read_fd(fd)))
        self._f = fd
        self._write(fd)
        return self

    def _still_ours(self, fd: int) -> bool:
        """Whether the lock's name still leads to the file ``fd`` (not replaced, not a link)."""
        try:
            return os.path.samestat(os.fstat(fd), os.lstat(self.path))
        except FileNotFoundError:
            return False

    def _enter_without_flock(self):
        """Filesystems without ``flock`` (some network disks): the pid check alone."""
        holder = lock_holder(self.folder)
        if holder is not None:
            raise FolderLocked(f"{self.folder!r} is in use by another study: "
                               f"{describe_holder(holder)}; wait for it to finish, or remove "
                               f"{self.path} if that process is gone")
        fd = _open_lock(self.path, create=True)
        self._report_stale(_parse_holder(_read_fd(fd)))
        self._f = fd
        self._write(fd)
        return self

    def _report_stale(self, old: dict) -> None:
        if old:
            print(f"note: taking over the lock on {self.folder!r} left by "
                  f"{describe_holder(old)}, which is no longer running", file=self.stream)

    def _write(self, fd: int) -> None:
        """The holder's record, through the descriptor only (no name is reopened or chmod-ed)."""
        record = json.dumps({"pid": os.getpid(), "host": socket.gethostname(),
                             "since": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
                             "command": self.command}).encode()
        os.ftruncate(fd, 0)
        os.pwrite(fd, record, 0)
        os.fchmod(fd, 0o666 & ~umask())

    def __exit__(self, *exc):
        if self._f is not None:
            try:
                if self._still_ours(self._f):  # still holding the lock: nobody else can have it
                    os.remove(self.path)
            except OSError:
                pass
            os.close(self._f)
            self._f = None
        return False
