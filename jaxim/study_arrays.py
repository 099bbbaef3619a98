"""A study's ``arrays.npz`` read back as :class:`~jaxim.results.GridResult` objects: the
arrays verified against the schema the study wrote beside them, each stage's provenance as its
:func:`jaxim.sweep.run_grid` call gave it (docs/design.md §1.1)."""

from __future__ import annotations

import os

import numpy as np

from . import engine, io
from .results import PER_AGENT, PER_EPISODE, GridResult


def load_study_arrays(path: str, max_bytes: int | None = None) -> tuple[dict, dict]:
    """A study's ``arrays.npz`` as ``(arrays, schema)``: the arrays by name, and the schema
    the study wrote beside them (every array's dims, coordinates, units; the terminal names).
    Read through :func:`jaxim.io.read_arrays` (sizes checked before anything is read, then
    the record and the checksum); every array must be the shape and dtype its schema entry
    says. Raises :class:`jaxim.io.FileCheckError`."""
    arrays, _ = io.read_arrays(path, max_bytes)
    if "__schema__" not in arrays:
        raise io.FileCheckError(path, "has no __schema__ entry: it was written by a jaxim older "
                                      "than the self-describing arrays.npz, or is not a study's "
                                      "file")
    try:
        schema = io.parse_json(str(arrays.pop("__schema__")), path, "its __schema__")
        described = schema["arrays"]
        ok = set(described) == set(arrays) and all(
            described[k]["shape"] == list(a.shape) and described[k]["dtype"] == a.dtype.str
            for k, a in arrays.items())
    except (ValueError, KeyError, TypeError) as e:
        raise io.FileCheckError(path, f"its __schema__ is malformed ({e!r})") from None
    if not ok:
        raise io.FileCheckError(path, "its arrays do not match the shapes and dtypes its "
                                      "__schema__ records")
    return arrays, schema


def load_study(path: str, max_bytes: int | None = None) -> dict:
    """A study's ``arrays.npz`` (or its folder) as results: ``{"study": {method: GridResult},
    "compare": {method: GridResult}}``, the parameter study's grids and the comparison runs
    (axis ``seed``). The arrays a study does not write stay None (the parameter study keeps
    returns, steps and terminals; no stage keeps the per-episode epsilon). ``world``,
    ``layout``, ``config``, ``seed`` (the stage's base seed) and ``versions`` are those its
    :func:`jaxim.sweep.run_grid` call gave, as the schema records them."""
    if os.path.isdir(path):
        path = os.path.join(path, "arrays.npz")
    arrays, schema = load_study_arrays(path, max_bytes)
    summary = {}
    beside = os.path.join(os.path.dirname(path), "summary.json")
    if os.path.lexists(beside):  # the one safe reader: no FIFO, device or link out of it
        summary = io.load_json(beside, 64 << 20, "the study's summary.json",
                               within=os.path.dirname(os.path.abspath(path)))
    try:
        return _study_results(path, arrays, schema, summary)
    except (KeyError, TypeError, ValueError, IndexError) as e:
        if isinstance(e, io.FileCheckError):
            raise
        raise io.FileCheckError(path, f"its __schema__ does not describe its arrays ({e!r})") \
            from None


def _study_results(path, arrays, schema, summary) -> dict:
    out = {"study": {}, "compare": {}}
    groups: dict = {}
    for key, info in schema["arrays"].items():
        stage = "study" if info["stage"] == "parameter study" else "compare"
        kind = key[len(stage) + 2 + len(info["method"]):]
        groups.setdefault((stage, info["method"]), {})[kind] = (arrays[key], info)
    for (stage, method), got in groups.items():
        if "returns" not in got:
            raise io.FileCheckError(path, f"the {stage} of {method!r} has no returns array "
                                          f"(it has {sorted(got)})")
        ref, info = got["returns"]
        dims = info["dims"][:-1]
        axes = {d: (list(info["coords"][d]) if d in info["coords"] else list(range(n)))
                for d, n in zip(dims, ref.shape)}
        if stage == "compare":
            axes = {"seed": axes.pop("run")}
        n = int(np.prod(ref.shape[:-1]))
        fields = {k: None for k in PER_EPISODE + PER_AGENT}
        extras = {}
        for kind, (a, _) in got.items():
            a = a.reshape((n,) + a.shape[len(dims):]).astype(
                np.int32 if kind == "terminal" else a.dtype)
            (fields if kind in fields else extras)[kind] = a
        res = engine.Results(**fields, extras=extras)
        out[stage][method] = GridResult(
            axes=axes, results=res, method=method,
            terminal_names=tuple(schema.get("terminal_names", ())),
            **_provenance(path, schema.get("provenance", {}).get(f"{stage}/{method}"),
                          schema, summary))
    return out


def _provenance(path, rec, schema, summary) -> dict:
    """A stage's world, layout, config, base seed and versions as its run_grid call gave them
    (the schema's record); a study written without one: the schema's world description and
    the summary beside it."""
    if rec is None:
        return dict(world=str(schema.get("world", "")), config=summary,
                    seed=summary.get("seed") if isinstance(summary.get("seed"), int) else None)
    types = {"world": str, "layout": str, "config": dict, "seed": int, "versions": dict}
    for k, t in types.items():
        if not isinstance(rec.get(k), t) or isinstance(rec.get(k), bool):
            raise io.FileCheckError(path, f"its provenance field {k!r} is {rec.get(k)!r}, "
                                          f"not a {t.__name__}")
    return {k: rec[k] for k in types}
