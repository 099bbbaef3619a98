"""What a study owns in its ``--out`` folder: the only files ``--force`` may remove.

A finished study lists every file it wrote, with its SHA-256, in :data:`MANIFEST` beside its
results (written before ``summary.json``, so a study that has a summary has its manifest).
``--force`` removes exactly the listed files whose content still matches; a study killed before
its manifest leaves chunk files, which are removed only if they verify as jaxim chunks (the
record :func:`jaxim.io.write_arrays` writes, of kind ``chunk``, named by its own fingerprint),
and temporaries named :data:`jaxim.io.TMP_PREFIX`. Anything else under a name the study writes
is refused by name, before anything is removed; a name read from ``summary.json`` is never
trusted. Links are never followed and never removed.

Figures are listed under ``intended`` before they are drawn (their content is not known yet): a
study killed while drawing leaves figures that ``--force`` still proves its own, if each is a
regular PNG file under a figure name the study writes. The final manifest replaces the list
with the figures' checksums.
"""

from __future__ import annotations

import hashlib
import json
import os
import re
import stat
import sys

from .. import io
from ..io.chunks import check_chunk_mac, chunk_key


class StudyError(Exception):
    """A bad argument found after parsing (reported argparse-style, exit code 2)."""


#: The list of what a finished study wrote: ``{"format", "files": {relative path: sha256}}``.
MANIFEST = "jaxim-manifest.json"
MANIFEST_FORMAT = "jaxim-manifest/1"
#: The names a study writes into --out (figures: these names and prefixes, plus registered ones).
OWN_FILES = ("summary.json", "curves.csv", "episodes.csv", "arrays.npz", MANIFEST)
OWN_DIRS = ("chunks",)
OWN_FIGURES = ("layout.png", "comparison.png", "relocations.png")
OWN_FIGURE_PREFIXES = ("study_", "visits_", "policy_")
_CHUNK = re.compile(r"chunk-([0-9a-f]{20})\.npz")
_REJECTED = re.compile(r"chunk-[0-9a-f]{20}\.npz\.rejected")
_LISTED = re.compile(r"(chunks/)?[^/\\]+")
_PNG = b"\x89PNG\r\n\x1a\n"
#: The largest manifest read back (a study lists tens of files, a resumed one some thousands).
_MANIFEST_MAX = 16 << 20


def own_name(name: str) -> bool:
    """Whether ``name`` (in --out) is one a study writes."""
    if name in OWN_FILES or name in OWN_DIRS or name in OWN_FIGURES:
        return True
    return name.endswith(".png") and name.startswith(OWN_FIGURE_PREFIXES)


def _is_figure_name(name: str) -> bool:
    """A figure name a study may write: a ``.png`` under a study's name, in --out itself (no
    registered figure may be named after a results file)."""
    return (name.endswith(".png") and own_name(name) and _LISTED.fullmatch(name) is not None
            and "/" not in name)


def _is_png(path: str) -> bool:
    """Whether ``path`` is a regular file (not followed if a link) that starts as a PNG does."""
    try:
        fd = os.open(path, os.O_RDONLY | getattr(os, "O_NOFOLLOW", 0) | os.O_NONBLOCK)
    except OSError:
        return False
    try:
        return stat.S_ISREG(os.fstat(fd).st_mode) and os.read(fd, len(_PNG)) == _PNG
    finally:
        os.close(fd)


def regular_file(path: str) -> bool:
    """Whether ``path`` is a regular file itself (a link to one is not)."""
    try:
        return stat.S_ISREG(os.lstat(path).st_mode)
    except OSError:
        return False


_regular = regular_file


def sha256_file(path: str) -> str:
    """SHA-256 of the regular file ``path``, opened without following a link."""
    h = hashlib.sha256()
    fd = os.open(path, os.O_RDONLY | getattr(os, "O_NOFOLLOW", 0) | os.O_NONBLOCK)
    try:
        if not stat.S_ISREG(os.fstat(fd).st_mode):
            raise OSError(f"{path} is not a regular file")
        while block := os.read(fd, 1 << 20):
            h.update(block)
    finally:
        os.close(fd)
    return h.hexdigest()


def read_manifest(out: str, damaged: str = "raise") -> dict | None:
    """``{relative path: sha256}`` of ``out``'s manifest, None without one. A manifest that is
    a link, no regular file, too large, not JSON or not this format is damaged: ``damaged``
    says what then happens: ``"raise"`` a :class:`StudyError`, ``"ignore"`` read as none,
    ``"set aside"`` renamed to ``*.rejected`` (with a warning) and read as none."""
    record = _read_record(out, damaged)
    return None if record is None else record["files"]


def read_intended(out: str, damaged: str = "raise") -> list[str]:
    """The figure names ``out``'s manifest lists as about to be drawn (none without one)."""
    record = _read_record(out, damaged)
    return [] if record is None else list(record.get("intended", []))


def _valid_record(record) -> bool:
    if not isinstance(record, dict) or record.get("format") != MANIFEST_FORMAT:
        return False
    files, intended = record.get("files"), record.get("intended", [])
    return isinstance(files, dict) and all(
        isinstance(k, str) and _LISTED.fullmatch(k) and k not in ("chunks/.", "chunks/..")
        and k not in (".", "..") and isinstance(v, str) and re.fullmatch(r"[0-9a-f]{64}", v)
        for k, v in files.items()) and isinstance(intended, list) and all(
        isinstance(n, str) and _is_figure_name(n) for n in intended)


def _read_record(out: str, damaged: str = "raise") -> dict | None:
    path = os.path.join(out, MANIFEST)
    if not os.path.lexists(path):
        return None
    try:
        if os.path.islink(path):
            raise io.FileCheckError(path, "is a link")
        record = io.load_json(path, _MANIFEST_MAX, "the manifest", within=out)
        if not _valid_record(record):
            raise io.FileCheckError(path, f"is not {MANIFEST_FORMAT} with relative names and "
                                          "SHA-256 sums")
    except io.FileCheckError as e:
        if damaged == "ignore":
            return None
        if damaged == "set aside" and not os.path.islink(path) and _regular(path):
            moved = io.set_aside(path)
            print(f"warning: {path!r} is not a jaxim manifest ({e.reason}); set aside as "
                  f"{os.path.basename(moved)!r}, and nothing it lists is trusted", file=sys.stderr)
            return None
        raise StudyError(f"{path!r} is not a jaxim manifest ({e.reason}); --force will not "
                         "trust it: move it away or choose another --out") from None
    return record


def is_jaxim_chunk(path: str) -> bool:
    """Whether ``path`` verifies as a chunk jaxim wrote: a :func:`jaxim.io.read_arrays` file
    (record, shapes, checksum) of kind ``chunk`` whose fingerprint is its own name's, and with
    a chunk key set (``JAXIM_CHUNK_KEY``) one whose HMAC is that key's."""
    m = _CHUNK.fullmatch(os.path.basename(path))
    if not m or not _regular(path):
        return False
    def bad(reason):
        raise io.FileCheckError(path, reason)

    try:
        arrays, meta = io.read_arrays(path)
        check_chunk_mac(arrays, meta, chunk_key(), bad)  # with a chunk key: keyed by it
    except (io.FileCheckError, OSError):
        return False
    return meta.get("kind") == "chunk" and meta.get("fingerprint") == m.group(1)


def _chunk_entries(out: str, proven: set, foreign: list) -> None:
    folder = os.path.join(out, "chunks")
    if os.path.islink(folder) or not os.path.isdir(folder):
        foreign.append("chunks")
        return
    for name in sorted(os.listdir(folder)):
        rel = f"chunks/{name}"
        path = os.path.join(folder, name)
        if rel in proven:
            continue
        if _regular(path) and (is_jaxim_chunk(path) or _REJECTED.fullmatch(name)
                               or name.startswith(io.TMP_PREFIX)):
            proven.add(rel)
        else:
            foreign.append(rel)


def _listed_own(out: str, rel: str) -> bool:
    """Whether the manifest entry ``rel`` is under a name a study writes (a name in a manifest
    is not enough): one of its own names, a chunk's name, or a registered figure's ``.png``
    that is a PNG file. Any other entry is left alone, neither removed nor refused."""
    if "/" in rel:
        return rel.startswith("chunks/") and _CHUNK.fullmatch(rel[len("chunks/"):]) is not None
    if own_name(rel):
        return True
    return rel.endswith(".png") and _is_png(os.path.join(out, rel))


def force_plan(out: str, damaged: str = "ignore") -> list[str]:
    """The relative paths ``--force`` removes from ``out``: the files under a study's names
    whose content still matches its manifest, verified chunks, jaxim's temporaries. Raises
    :class:`StudyError` naming every file under a study's name that is none of these (nothing
    is removed then). A damaged manifest proves nothing (``damaged``: :func:`read_manifest`)."""
    if not os.path.isdir(out):
        return []
    listed = read_manifest(out, damaged)
    broken = listed is None and os.path.lexists(os.path.join(out, MANIFEST))
    listed, proven, foreign = listed or {}, set(), []
    for rel, digest in sorted(listed.items()):
        path = os.path.join(out, *rel.split("/"))
        if not os.path.lexists(path) or not _listed_own(out, rel):
            continue
        try:
            same = _regular(path) and sha256_file(path) == digest
        except OSError:
            same = False
        (proven.add(rel) if same else foreign.append(f"{rel} (changed since the study wrote "
                                                     "it)"))
    for name in read_intended(out, "ignore"):  # drawn, or half-drawn, by a killed study
        if name not in listed and _is_png(os.path.join(out, name)):
            proven.add(name)
    if listed or (os.path.lexists(os.path.join(out, MANIFEST))
                  and _regular(os.path.join(out, MANIFEST))):
        proven.add(MANIFEST)  # replaced by the study's own (a damaged one is set aside first)
    for name in sorted(os.listdir(out)):
        if name in proven or name == io.LOCK_NAME:
            continue
        path = os.path.join(out, name)
        if name == "chunks":
            _chunk_entries(out, proven, foreign)
        elif name.startswith(io.TMP_PREFIX) and _regular(path):
            proven.add(name)
        elif own_name(name):
            foreign.append(name)
    foreign = sorted(set(foreign) - proven)
    if foreign:
        shown = ", ".join(repr(n) for n in foreign[:5]) + (" ..." if len(foreign) > 5 else "")
        raise StudyError(f"--force removes only files this project wrote into {out!r} (listed "
                         f"in its {MANIFEST} unchanged, or verified chunks); not proven its own: "
                         f"{shown}" + (f" (its {MANIFEST} is damaged and proves nothing)"
                                       if broken else "")
                         + "; nothing was removed: move them away or choose another --out")
    return sorted(proven)


def check_force_target(out: str) -> None:
    """Refuse ``--force`` on a folder jaxim would not have written: the current directory or an
    ancestor of it, a non-empty folder holding nothing a study wrote, or a folder whose files
    under a study's names are not proven the study's (:func:`force_plan`)."""
    real = os.path.realpath(out)
    cwd = os.path.realpath(os.getcwd())
    if cwd == real or cwd.startswith(real.rstrip(os.sep) + os.sep):
        raise StudyError(f"--out {out!r} is the current directory or one of its parents; "
                         "--force never clears it: name a results folder of its own")
    if not os.path.isdir(out):
        return
    plan = force_plan(out)
    names = [n for n in os.listdir(out) if n != io.LOCK_NAME]
    if names and not plan:
        raise StudyError(f"--out {out!r} is not empty and holds no study results "
                         f"(found e.g. {sorted(names)[0]!r}); --force only replaces a study's "
                         "own files: choose another --out")


def remove_own_outputs(out: str) -> None:
    """Delete what :func:`force_plan` proves a study wrote, nothing else; an emptied
    ``chunks/`` goes too."""
    for rel in force_plan(out, "set aside"):
        path = os.path.join(out, *rel.split("/"))
        if _regular(path):
            os.remove(path)
    chunks = os.path.join(out, "chunks")
    if os.path.isdir(chunks) and not os.path.islink(chunks) and not os.listdir(chunks):
        os.rmdir(chunks)


def clean_leftovers(out: str) -> list[str]:
    """Remove the temporaries (:data:`jaxim.io.TMP_PREFIX`, regular files) a killed study left
    in ``out`` and its ``chunks/``; call while holding ``out``'s lock, so no live study owns
    them. Returns the relative paths removed."""
    removed = []
    for rel in ("", "chunks"):
        folder = os.path.join(out, rel) if rel else out
        if os.path.islink(folder) or not os.path.isdir(folder):
            continue
        for name in os.listdir(folder):
            path = os.path.join(folder, name)
            if name.startswith(io.TMP_PREFIX) and _regular(path):
                os.remove(path)
                removed.append(f"{rel}/{name}" if rel else name)
    return sorted(removed)


def write_manifest(out: str, names, pending: dict | None = None, intended=()) -> None:
    """Write ``out``'s manifest: the SHA-256 of each file in ``names`` (relative to ``out``)
    and of every chunk in ``chunks/``, plus ``pending`` (``{name: text}`` of files about to be
    written, hashed from that text), so that ``--force`` can later prove each its own (and the
    earlier manifest's files that are still there unchanged, such as the figures of a run
    resumed with ``--no-figures``); and the
    figure names ``intended`` to be drawn next. Only names under a study's figure names are
    kept there (a registered figure's own name is proven by its checksum once drawn)."""
    intended = sorted({n for n in intended if _is_figure_name(n)})
    files = {}
    for rel in list(names) + sorted(f"chunks/{n}" for n in _listdir(os.path.join(out, "chunks"))
                                    if _CHUNK.fullmatch(n)):
        path = os.path.join(out, *rel.split("/"))
        if _regular(path):
            files[rel] = sha256_file(path)
    for rel, text in (pending or {}).items():
        files[rel] = hashlib.sha256(text.encode()).hexdigest()
    for rel, digest in (read_manifest(out, "ignore") or {}).items():  # still there, unchanged:
        path = os.path.join(out, *rel.split("/"))  # figures drawn before a --no-figures resume
        if rel not in files and "/" not in rel and _listed_own(out, rel) and _regular(path) \
                and sha256_file(path) == digest:
            files[rel] = digest
    record = {"format": MANIFEST_FORMAT, "files": files}
    if intended:
        record["intended"] = intended
    io.atomic_text(os.path.join(out, MANIFEST), json.dumps(record, indent=1, sort_keys=True,
                                                           allow_nan=False))


def _listdir(folder: str) -> list:
    if os.path.islink(folder) or not os.path.isdir(folder):
        return []
    return os.listdir(folder)
