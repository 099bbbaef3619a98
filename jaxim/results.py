"""Results you can keep and query: :class:`GridResult` (issue 13, items 2 and 3).

A ``GridResult`` is the engine's :class:`~jaxim.engine.Results` with named grid axes. It is
queried the NumPy/xarray way -- ``sel`` by value (a scalar drops the axis, a list keeps it),
``isel`` by index, the arrays listed by ``dir()`` -- and kept with ``save``/``load`` (one
``.npz``, every array, the axes, the method and the terminal names, verified on load) or as a
long-format table with ``to_dataframe()`` (pandas, an optional extra).
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import os
import zipfile

import numpy as np

from . import engine, io

PER_EPISODE = ("returns", "intrinsic", "steps", "terminal", "epsilon", "relocations",
               "target_cell")
PER_AGENT = ("visits", "last_visit", "q")
TOTALS = ("useful_fraction", "agent_steps", "useful_steps", "lane_steps")
#: The name of terminal index -1 (the episode reached the horizon).
TIMEOUT = "time-out"

FORMAT = "jaxim.GridResult"
VERSION = 1
_META = "__gridresult__"


@dataclasses.dataclass
class GridResult:
    """Engine results with named grid axes: ``axes`` maps each axis name (``epsilon``,
    ``alpha``, ``gamma``, ``c``, ``seed``; only the ones given) to its values; the per-episode
    arrays come back shaped ``[*axes, episode]``, the per-agent ones ``[*axes, ...]``.
    ``terminal_names`` name the values of ``terminal`` (-1 is a time-out)."""

    axes: dict
    results: engine.Results
    method: str = ""
    terminal_names: tuple = ()

    @property
    def shape(self) -> tuple:
        """Lengths of the grid axes, in ``axes`` order."""
        return tuple(len(v) for v in self.axes.values())

    def __getattr__(self, name):
        if name in PER_EPISODE or name in PER_AGENT:
            arr = getattr(self.results, name)
            return None if arr is None else arr.reshape(self.shape + arr.shape[1:])
        if name in TOTALS:
            return getattr(self.results, name)
        raise AttributeError(f"{type(self).__name__} has no attribute {name!r}; arrays: "
                             f"{', '.join(PER_EPISODE + PER_AGENT)}")

    def __dir__(self):
        return sorted(set(super().__dir__()) | set(PER_EPISODE + PER_AGENT + TOTALS))

    # ------------------------------------------------------------------ queries
    def sel(self, **values) -> "GridResult":
        """The sub-grid at the given axis values (by value): a scalar selects one value and
        drops the axis, a list keeps the axis with those values, in that order."""
        self._check_axes(values)
        picks = {}
        for name, want in values.items():
            have = np.asarray(self.axes[name], float)
            idx = []
            for v in np.atleast_1d(np.asarray(want, dtype=object)).tolist():
                hits = np.flatnonzero(np.isclose(have, _number(name, v)))
                if hits.size == 0:
                    raise ValueError(f"{name}={v!r} is not on the grid; {name} values: "
                                     f"{list(self.axes[name])}")
                idx.append(int(hits[0]))
            picks[name] = idx[0] if np.ndim(want) == 0 else idx
        return self._take(picks)

    def isel(self, **indices) -> "GridResult":
        """The sub-grid at the given axis positions: an int drops the axis, a list, range or
        slice keeps it (negative indices count from the end)."""
        self._check_axes(indices)
        picks = {}
        for name, want in indices.items():
            n = len(self.axes[name])
            if isinstance(want, slice):
                picks[name] = list(range(n))[want]
                continue
            idx = []
            for i in np.atleast_1d(np.asarray(want, dtype=object)).tolist():
                if isinstance(i, bool) or not isinstance(i, (int, np.integer)) or not -n <= i < n:
                    raise IndexError(f"{name} index {i!r} is out of range; {name} has {n} "
                                     f"values (indices 0..{n - 1}): {list(self.axes[name])}")
                idx.append(int(i) % n)
            picks[name] = idx[0] if np.ndim(want) == 0 else idx
        return self._take(picks)

    def _check_axes(self, given):
        unknown = [k for k in given if k not in self.axes]
        if unknown:
            raise ValueError(f"unknown axis {', '.join(map(repr, unknown))}; axes: "
                             f"{list(self.axes)}")

    def _take(self, picks: dict) -> "GridResult":
        lists, axes = [], {}
        for name, vals in self.axes.items():
            p = picks.get(name, list(range(len(vals))))
            lists.append([p] if isinstance(p, int) else p)
            if not isinstance(p, int):
                axes[name] = [vals[i] for i in p]
        for name, p in picks.items():
            if not isinstance(p, int) and not p:
                raise ValueError(f"{name}: an empty selection")
        flat = np.arange(int(np.prod(self.shape))).reshape(self.shape)[np.ix_(*lists)].ravel()
        return dataclasses.replace(self, axes=axes, results=self.results.take(flat))

    def settings(self) -> list[dict]:
        """Every grid cell's parameter values (seed excluded), in flat order."""
        names = [n for n in self.axes if n != "seed"]
        grids = np.meshgrid(*[np.asarray(self.axes[n]) for n in names], indexing="ij")
        return [dict(zip(names, (float(g.ravel()[i]) for g in grids)))
                for i in range(grids[0].size if grids else 1)]

    def terminal_name(self, index) -> np.ndarray:
        """Names of terminal indices (``-1`` -> ``"time-out"``), as a string array."""
        names = np.array(list(self.terminal_names) + [TIMEOUT], dtype=object)
        index = np.asarray(index)
        if index.size and (index.max() >= len(self.terminal_names) or index.min() < -1):
            raise ValueError(f"terminal index outside -1..{len(self.terminal_names) - 1}: "
                             f"terminal names are {list(self.terminal_names)}")
        return names[index]

    # ------------------------------------------------------------------ keeping
    def to_dataframe(self):
        """One row per agent and episode: the axis values, ``episode``, ``return``,
        ``intrinsic``, ``steps``, ``terminal`` (its name), ``episode_epsilon`` (the epsilon
        used) and ``relocations``. Needs pandas (``pip install 'jaxim[pandas]'``)."""
        try:
            import pandas as pd
        except ImportError as err:
            raise ImportError("GridResult.to_dataframe needs pandas, an optional extra: "
                              "pip install 'jaxim[pandas]' (or pip install pandas)") from err
        r = self.results
        agents, episodes = r.returns.shape
        cols = {}
        mesh = np.meshgrid(*[np.asarray(v) for v in self.axes.values()], indexing="ij")
        for name, m in zip(self.axes, mesh):
            cols[name] = np.repeat(m.ravel(), episodes)
        cols["episode"] = np.tile(np.arange(episodes), agents)
        cols["return"] = r.returns.ravel()
        cols["intrinsic"] = r.intrinsic.ravel()
        cols["steps"] = r.steps.ravel()
        terminal = r.terminal.ravel()
        cols["terminal"] = (self.terminal_name(terminal) if self.terminal_names else terminal)
        cols["episode_epsilon"] = r.epsilon.ravel()
        cols["relocations"] = r.relocations.ravel()
        return pd.DataFrame(cols)

    def save(self, path: str) -> None:
        """Write every array, the axes, the method and the terminal names to one ``.npz``
        (atomically; :meth:`load` reads it back and verifies it)."""
        arrays = {f.name: getattr(self.results, f.name) for f in dataclasses.fields(self.results)
                  if isinstance(getattr(self.results, f.name), np.ndarray)}
        meta = {"format": FORMAT, "version": VERSION, "axes": self.axes, "method": self.method,
                "terminal_names": list(self.terminal_names),
                "useful_steps": int(self.results.useful_steps),
                "lane_steps": int(self.results.lane_steps),
                "arrays": {k: {"shape": list(a.shape), "dtype": a.dtype.str, "sha256": _digest(a)}
                           for k, a in arrays.items()}}
        text = json.dumps(meta, default=_json_number)

        def write(tmp):
            with open(tmp, "wb") as f:
                np.savez(f, **{_META: np.array(text)}, **arrays)

        io.atomic_write(path, write)

    @classmethod
    def load(cls, path: str) -> "GridResult":
        """Read what :meth:`save` wrote; ``ValueError`` naming the file if it is not one, or if
        an array is missing or differs from what was written."""
        if not os.path.exists(path):
            raise FileNotFoundError(f"no GridResult file at {path!r}")
        if not zipfile.is_zipfile(path):
            raise ValueError(f"{path} is not a readable GridResult file (not an .npz archive)")
        try:
            with np.load(path, allow_pickle=False) as z:
                if _META not in z.files:
                    raise ValueError(f"{path} is not a saved GridResult (no {_META} entry; "
                                     f"entries: {sorted(z.files)[:8]})")
                meta = json.loads(str(z[_META]))
                arrays = {k: z[k] for k in meta.get("arrays", {}) if k in z.files}
        except (zipfile.BadZipFile, OSError, EOFError, json.JSONDecodeError) as err:
            raise ValueError(f"{path} is not a readable GridResult file: {err}") from err
        if meta.get("format") != FORMAT or meta.get("version") != VERSION:
            raise ValueError(f"{path}: format {meta.get('format')!r} version "
                             f"{meta.get('version')!r}; this jaxim reads {FORMAT!r} {VERSION}")
        for k, want in meta["arrays"].items():
            if k not in arrays:
                raise ValueError(f"{path}: array {k!r} is missing")
            a = arrays[k]
            if list(a.shape) != want["shape"] or a.dtype.str != want["dtype"] \
                    or _digest(a) != want["sha256"]:
                raise ValueError(f"{path}: array {k!r} differs from what was saved "
                                 f"(shape {list(a.shape)}, dtype {a.dtype.str}); the file is "
                                 "corrupt")
        fields = {f.name: arrays.get(f.name) for f in dataclasses.fields(engine.Results)
                  if f.name not in ("useful_steps", "lane_steps")}
        res = engine.Results(**fields, useful_steps=meta["useful_steps"],
                             lane_steps=meta["lane_steps"])
        out = cls(axes=meta["axes"], results=res, method=meta["method"],
                  terminal_names=tuple(meta["terminal_names"]))
        if res.returns.shape[0] != int(np.prod(out.shape)):
            raise ValueError(f"{path}: {res.returns.shape[0]} agents but the axes "
                             f"{ {k: len(v) for k, v in out.axes.items()} } make "
                             f"{int(np.prod(out.shape))}")
        return out


def _number(axis, v) -> float:
    if isinstance(v, (bool, np.bool_)) or not isinstance(v, (int, float, np.number)):
        raise ValueError(f"{axis} takes numbers, got {v!r}")
    return float(v)


def _digest(a: np.ndarray) -> str:
    return hashlib.sha256(np.ascontiguousarray(a).tobytes()).hexdigest()


def _json_number(o):
    if isinstance(o, np.integer):
        return int(o)
    if isinstance(o, np.floating):
        return float(o)
    raise TypeError(f"cannot write {o!r} ({type(o).__name__}) into a GridResult file")


def load_study_arrays(path: str) -> tuple[dict, dict]:
    """A study's ``arrays.npz`` as ``(arrays, schema)``: the arrays by name, and the schema
    the study wrote beside them (every array's dims, coordinates, units; the terminal names)."""
    with np.load(path, allow_pickle=False) as z:
        if "__schema__" not in z.files:
            raise ValueError(f"{path} has no __schema__ entry: it was written by a jaxim older "
                             "than the self-describing arrays.npz, or is not a study's file")
        schema = json.loads(str(z["__schema__"]))
        arrays = {k: z[k] for k in z.files if k != "__schema__"}
    return arrays, schema
