"""Nothing written through a link, nothing read from what is no file: the lock and the chunk
folder refuse a symlink, a folder, a FIFO or an undecodable lock with one clear line, and the
file a link points to keeps its content and mode."""

import json
import os
import stat
import subprocess
import sys

import pytest

from jaxim import io, study
from test_faults import QUICK


def snapshot(folder):
    """``{relative path: (bytes, mode)}`` of every file under ``folder`` (links not followed)."""
    out = {}
    for root, dirs, files in os.walk(folder):
        for name in files + dirs:
            p = os.path.join(root, name)
            st = os.lstat(p)
            data = open(p, "rb").read() if stat.S_ISREG(st.st_mode) else None
            out[os.path.relpath(p, folder)] = (data, stat.S_IMODE(st.st_mode), st.st_mode >> 12)
    return out


ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def tracked_files():
    """``{path: (sha256, mode)}`` of the repository's tracked files: a fault test's study must
    change none of them (they are outside every --out)."""
    import hashlib

    names = subprocess.run(["git", "-C", ROOT, "ls-files", "-z"], capture_output=True,
                           check=True).stdout.decode().split("\0")
    out = {}
    for n in filter(None, names):
        p = os.path.join(ROOT, n)
        if os.path.isfile(p) and not os.path.islink(p):
            out[n] = (hashlib.sha256(open(p, "rb").read()).hexdigest(),
                      stat.S_IMODE(os.stat(p).st_mode))
    return out


@pytest.fixture(scope="module")
def repo_unchanged():
    """No file of the repository changes, in content or mode, during a fault module."""
    before = tracked_files()
    yield
    after = tracked_files()
    changed = sorted(n for n in before if after.get(n) != before[n])
    assert not changed, f"fault tests changed files outside --out: {changed}"


pytestmark = pytest.mark.usefixtures("repo_unchanged")


@pytest.fixture
def victim(tmp_path):
    """A folder outside every --out, with a private file: it must not change in any test."""
    folder = tmp_path / "victim"
    folder.mkdir()
    secret = folder / "secret.txt"
    secret.write_text("another user's file\n")
    os.chmod(secret, 0o600)
    before = snapshot(folder)
    yield secret
    assert snapshot(folder) == before, "a file outside --out changed"


def _main_error(argv, capsys):
    with pytest.raises(SystemExit) as e:
        study.main(argv)
    err = capsys.readouterr().err
    return e.value.code, err


def test_a_lock_that_is_a_symlink_is_refused_and_its_target_untouched(tmp_path, victim):
    out = tmp_path / "out"
    out.mkdir()
    os.symlink(victim, out / io.LOCK_NAME)
    with pytest.raises(io.FolderLocked, match="is a symlink; .*never through a link"):
        io.FolderLock(str(out)).__enter__()
    with pytest.raises(io.FolderLocked, match="is a symlink"):
        io.lock_holder(str(out))
    assert os.path.islink(out / io.LOCK_NAME)  # refused, not removed either


def test_a_dangling_lock_symlink_creates_nothing(tmp_path, victim):
    out = tmp_path / "out"
    out.mkdir()
    target = victim.parent / "created-through-link"
    os.symlink(target, out / io.LOCK_NAME)
    with pytest.raises(io.FolderLocked, match="is a symlink"):
        io.FolderLock(str(out)).__enter__()
    assert not os.path.lexists(target)


@pytest.mark.parametrize("kind", ["folder", "fifo"])
def test_a_lock_that_is_no_file_is_refused_at_once(tmp_path, kind):
    out = tmp_path / "out"
    out.mkdir()
    lock = out / io.LOCK_NAME
    lock.mkdir() if kind == "folder" else os.mkfifo(lock)
    want = "a folder" if kind == "folder" else "not a regular file"
    with pytest.raises(io.FolderLocked, match=want):  # a FIFO would hang a plain open()
        io.FolderLock(str(out)).__enter__()
    with pytest.raises(io.FolderLocked, match=want):
        io.lock_holder(str(out))


def test_an_undecodable_lock_is_taken_over(tmp_path):
    out = tmp_path / "out"
    out.mkdir()
    (out / io.LOCK_NAME).write_bytes(b"\xff\xfe\x00garbage")
    assert io.lock_holder(str(out)) is None
    with io.FolderLock(str(out), command="me"):
        assert io.lock_holder(str(out))["command"] == "me"
    assert not os.path.exists(out / io.LOCK_NAME)


def test_the_cli_names_a_symlinked_lock_in_one_line(tmp_path, victim, capsys):
    out = tmp_path / "out"
    out.mkdir()
    os.symlink(victim, out / io.LOCK_NAME)
    code, err = _main_error(QUICK + ["--out", str(out)], capsys)
    assert code == 2 and "is a symlink" in err and "Traceback" not in err


def test_a_symlinked_chunks_folder_is_never_followed(tmp_path, victim, capsys):
    out = tmp_path / "out"
    out.mkdir()
    os.symlink(victim.parent, out / "chunks")
    for extra in ([], ["--resume"], ["--force"]):
        code, err = _main_error(QUICK + ["--out", str(out)] + extra, capsys)
        assert code == 2 and "is a symlink; a study never follows a link" in err, extra


def test_an_atomic_write_replaces_a_symlink_instead_of_following_it(tmp_path, victim):
    out = tmp_path / "out"
    out.mkdir()
    os.symlink(victim, out / "summary.json")
    io.atomic_text(str(out / "summary.json"), "{}")
    assert not os.path.islink(out / "summary.json")
    assert (out / "summary.json").read_text() == "{}"


def _temporaries(folder):
    return sorted(str(p) for p in folder.iterdir() if p.name.startswith(io.TMP_PREFIX))


def _write_like_a_library(target, data: bytes):
    """What matplotlib's savefig or NumPy's save do with what they are given: write to a file
    object, or open a path (and so follow whatever link is under it)."""
    if hasattr(target, "write"):
        target.write(data)
    else:
        with open(target, "wb") as f:
            f.write(data)


def test_an_atomic_write_refuses_a_temporary_swapped_while_writing(tmp_path, victim):
    out = tmp_path / "out"
    out.mkdir()

    def swap(target):  # someone replaces the temporary by a link to the victim, then we write
        (tmp,) = _temporaries(out)
        os.remove(tmp)
        os.symlink(victim, tmp)
        _write_like_a_library(target, b"not the victim's content")

    with pytest.raises(io.FileCheckError, match="was replaced by something else"):
        io.atomic_write(str(out / "x.txt"), swap)
    assert not os.path.exists(out / "x.txt")  # (the victim fixture checks the victim)


def test_an_atomic_write_never_opens_its_temporary_by_name(tmp_path, victim):
    """The writer gets the descriptor jaxim created, so a link planted under the temporary's
    name between its creation and the write takes nothing; the planted link stays untouched
    (jaxim removes only what it made)."""
    out = tmp_path / "out"
    out.mkdir()
    planted = []

    def swap_then_write(target):
        (tmp,) = _temporaries(out)
        os.remove(tmp)
        os.symlink(victim, tmp)
        planted.append(tmp)
        assert not isinstance(target, (str, os.PathLike))
        _write_like_a_library(target, b"data")

    with pytest.raises(io.FileCheckError):
        io.atomic_write(str(out / "y.bin"), swap_then_write)
    assert os.path.islink(planted[0]) and os.readlink(planted[0]) == str(victim)


def test_a_link_planted_under_the_next_temporary_name_is_skipped(tmp_path, victim, monkeypatch):
    out = tmp_path / "out"
    out.mkdir()
    names = iter(["0" * 16, "1" * 16])
    monkeypatch.setattr(io.secrets, "token_hex", lambda n: next(names))
    trap = out / (io.TMP_PREFIX + "0" * 16 + ".txt")
    os.symlink(victim, trap)
    io.atomic_text(str(out / "z.txt"), "mine")
    assert (out / "z.txt").read_text() == "mine"
    assert os.path.islink(trap) and _temporaries(out) == [str(trap)]


@pytest.mark.parametrize("mask", [0o022, 0o027, 0o077, 0o002])
def test_an_atomic_write_gives_the_mode_the_umask_allows(tmp_path, mask):
    old = os.umask(mask)
    try:
        io.atomic_text(str(tmp_path / "a.txt"), "x")
        with open(tmp_path / "b.txt", "w") as f:  # what open() gives, the reference
            f.write("x")
    finally:
        os.umask(old)
    mode = os.stat(tmp_path / "a.txt").st_mode & 0o777
    assert mode == os.stat(tmp_path / "b.txt").st_mode & 0o777 == 0o666 & ~mask
