"""Array files that record what they hold (shapes, dtypes, a SHA-256 checksum and a meta
mapping) and are verified, and size-checked before they are read, on load."""

from __future__ import annotations

import hashlib
import json
import os

import numpy as np

from .. import io as _files  # atomic_write looked up at call time (tests replace it)
from . import FileCheckError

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
