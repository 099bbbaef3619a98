"""Array files that record what they hold (shapes, dtypes, a SHA-256 checksum and a meta
mapping) and are verified, and size-checked before they are read, on load."""

from __future__ import annotations

import hashlib
import json
import os
import re
import zipfile

import numpy as np

from .. import io as _files  # atomic_write looked up at call time (tests replace it)
from . import FileCheckError
from .safe import open_regular, parse_json

#: The record every :func:`write_arrays` file carries (a JSON string array of this name).
RECORD = "__record__"
FORMAT = "jaxim-arrays/1"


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


def _entry_header(path: str, zf, info) -> tuple[tuple, np.dtype, int]:
    """``(shape, dtype, data bytes)`` an ``.npy`` entry's header claims, read without inflating
    more than the header; refuses Python objects and a claim that does not fill the entry
    exactly (so reading allocates no more than the entry's recorded size)."""
    with zf.open(info) as f:
        version = np.lib.format.read_magic(f)
        shape, _, dtype = (np.lib.format.read_array_header_1_0(f) if version == (1, 0)
                           else np.lib.format.read_array_header_2_0(f))
        header = f.tell()
    if dtype.hasobject:
        raise FileCheckError(path, f"entry {info.filename!r} holds Python objects")
    data = int(np.prod(shape, dtype=np.int64)) * dtype.itemsize
    if header + data != info.file_size:
        raise FileCheckError(path, f"entry {info.filename!r} claims {dtype.str}{list(shape)} "
                                   f"({data} bytes) but holds {info.file_size - header} "
                                   "(changed after writing)")
    return shape, dtype, data


def _open_zip(path: str, max_bytes: int, within: str | None):
    """The file object and :class:`zipfile.ZipFile` of the array file ``path``, opened by
    :func:`jaxim.io.safe.open_regular` (no FIFO, device, or link out of ``within``) and refused
    when empty, no zip, over ``max_bytes``, or with entries that would unpack to more."""
    if not os.path.exists(path):
        raise FileCheckError(path, "does not exist")
    f = os.fdopen(open_regular(path, "the array file", within), "rb")
    try:
        size = os.fstat(f.fileno()).st_size
        if size == 0:
            raise FileCheckError(path, "cannot be read as a jaxim .npz file: it is empty")
        if f.read(4) != b"PK\x03\x04":
            raise FileCheckError(path, "cannot be read as a jaxim .npz file: its bytes are no "
                                       ".npz archive (overwritten by something else?)")
        if size > max_bytes:
            raise FileCheckError(path, f"is {size} bytes, more than the {max_bytes} allowed "
                                       "(max_bytes)")
        f.seek(0)
        zf = zipfile.ZipFile(f)
        total = sum(i.file_size for i in zf.infolist())
        if total > max_bytes:
            raise FileCheckError(path, f"would unpack to {total} bytes, more than the "
                                       f"{max_bytes} allowed (max_bytes)")
        return f, zf
    except BaseException:
        f.close()
        raise


def _read_all(path: str, f) -> dict:
    f.seek(0)
    with np.load(f, allow_pickle=False) as z:
        return {k: z[k] for k in z.files}


def _guarded(path: str, body):
    """``body()``, with every failure but :class:`FileCheckError` turned into one naming
    ``path`` (zipfile.BadZipFile, EOFError, a bad header, zlib, a CRC ...)."""
    try:
        return body()
    except FileCheckError:
        raise
    except FileNotFoundError:
        raise FileCheckError(path, "does not exist") from None
    except Exception as e:
        raise FileCheckError(path, f"cannot be read as a jaxim .npz file: {_why(e)}") from None


def load_npz(path: str, max_bytes: int | None = None, within: str | None = None) -> dict:
    """Every array of an ``.npz`` file, read only after every entry's header is checked against
    its recorded size (so a damaged or hostile file costs no more memory than its own recorded
    size, at most ``max_bytes``, default :func:`max_read_bytes`). Raises
    :class:`FileCheckError` naming the file for any file that is not a readable ``.npz`` of
    plain arrays."""
    limit = max_read_bytes() if max_bytes is None else int(max_bytes)

    def body():
        f, zf = _open_zip(path, limit, within)
        with f, zf:
            for info in zf.infolist():
                _entry_header(path, zf, info)
            return _read_all(path, f)

    return _guarded(path, body)


#: The most a record entry may hold (it lists names, shapes and a small meta mapping).
_RECORD_MAX = 64 << 20


def _record(path: str, zf) -> dict:
    """The parsed record of an open array file, read before any other entry is inflated."""
    name = RECORD + ".npy"
    try:
        info = zf.getinfo(name)
    except KeyError:
        raise FileCheckError(path, "has no jaxim record (not written by jaxim's "
                                   "write_arrays/save_results, or by an older version)") from None
    if info.file_size > _RECORD_MAX:
        raise FileCheckError(path, f"its record entry is {info.file_size} bytes; at most "
                                   f"{_RECORD_MAX} are read")
    shape, dtype, _ = _entry_header(path, zf, info)
    if shape != () or dtype.kind != "U":
        raise FileCheckError(path, "its record entry is not one string")
    with zf.open(info) as f:
        text = str(np.lib.format.read_array(f, allow_pickle=False))
    record = parse_json(text, path, "its record")
    if not isinstance(record, dict) or record.get("format") != FORMAT:
        raise FileCheckError(path, f"record format is not {FORMAT!r}")
    want = record.get("arrays", {})
    if not isinstance(want, dict) or not all(
            isinstance(v, list) and len(v) == 2 and isinstance(v[0], list)
            and all(isinstance(n, int) and not isinstance(n, bool) and n >= 0 for n in v[0])
            and isinstance(v[1], str) for v in want.values()):
        raise FileCheckError(path, "its record's array list is malformed")
    meta = record.get("meta", {})
    if not isinstance(meta, dict):
        raise FileCheckError(path, "its record's meta is not a mapping")
    if "hmac" in meta and not (isinstance(meta["hmac"], str)
                               and re.fullmatch(r"[0-9a-f]{64}", meta["hmac"])):
        raise FileCheckError(path, "its record's hmac is not a SHA-256 hex digest")
    return record


def _check_entries(path: str, zf, want: dict) -> None:
    """Every entry of the open array file is one the record lists, with the record's shape and
    dtype, checked on the headers alone (nothing inflated): an entry the record does not list,
    such as a zip bomb added after writing, is refused before it costs memory."""
    entries = {i.filename: i for i in zf.infolist()}
    names = {n[:-4] for n in entries if n.endswith(".npy")} - {RECORD}
    odd = sorted(n for n in entries if not n.endswith(".npy"))
    missing, extra = sorted(set(want) - names), sorted((names - set(want)) | set(odd))
    if missing or extra or len(entries) != len(want) + 1:
        raise FileCheckError(path, f"arrays missing {missing}, unexpected {extra}")
    for k, (shape, dtype) in want.items():
        got_shape, got_dtype, _ = _entry_header(path, zf, entries[k + ".npy"])
        if list(got_shape) != shape or got_dtype.str != dtype:
            got = f"{got_dtype.str}{list(got_shape)}"
            raise FileCheckError(path, f"array {k!r} is {got}, the record says {dtype}{shape}")


def write_arrays(path: str, arrays: dict, meta: dict, compressed: bool = False) -> None:
    """Write NumPy ``arrays`` and a JSON-able ``meta`` to an ``.npz`` file (zip-deflated with
    ``compressed``), atomically, with a record of every array's shape and dtype and a checksum
    of them all. The one format of every array file jaxim writes: chunks, saved GridResults, a
    study's arrays.npz."""
    arrays = {k: np.asarray(v) for k, v in arrays.items()}
    record = {"format": FORMAT, "meta": meta, "checksum": checksum(arrays),
              "arrays": {k: [list(a.shape), a.dtype.str] for k, a in arrays.items()}}

    def write(f):
        save = np.savez_compressed if compressed else np.savez
        save(f, **{RECORD: np.array(json.dumps(record, allow_nan=False))}, **arrays)

    _files.atomic_write(path, write)


def read_arrays(path: str, max_bytes: int | None = None,
                within: str | None = None) -> tuple[dict, dict]:
    """``(arrays, meta)`` of a :func:`write_arrays` file, after checking, before any array is
    inflated, that its record is strict JSON and that every entry is one the record lists with
    its shape and dtype; then that the checksum matches. Raises :class:`FileCheckError` naming
    the file and the problem (missing, truncated, too large, a FIFO, device or link out of
    ``within``, not such a file, a missing or extra array, changed contents)."""
    limit = max_read_bytes() if max_bytes is None else int(max_bytes)

    def body():
        f, zf = _open_zip(path, limit, within)
        with f, zf:
            record = _record(path, zf)
            _check_entries(path, zf, record.get("arrays", {}))
            arrays = _read_all(path, f)
        arrays.pop(RECORD)
        return arrays, record

    arrays, record = _guarded(path, body)
    if checksum(arrays) != record.get("checksum"):
        raise FileCheckError(path, "checksum does not match its contents (changed after writing)")
    return arrays, record.get("meta", {})
