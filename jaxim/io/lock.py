"""The lock that gives a study its output folder to itself: opened without following links,
only as a regular file, written and chmod-ed through its descriptor."""

from __future__ import annotations

import errno
import fcntl
import json
import os
import socket
import stat
import sys
import time

from . import FileCheckError, FolderLocked, umask
from .safe import parse_json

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
    """The holder's record in a lock file's ``text``; ``{}`` for anything that is not one (a
    damaged or hostile lock file names no holder, so a stale one is taken over)."""
    try:
        d = parse_json(text, LOCK_NAME, "the lock file")
    except FileCheckError:
        return {}
    return d if isinstance(d, dict) else {}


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
