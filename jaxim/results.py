"""Results you can keep and query: :class:`GridResult`.

A ``GridResult`` is the engine's :class:`~jaxim.engine.Results` with named grid axes, and says
what produced it: the world (name and layout text), every config value, the base seed and the
versions. It is queried the NumPy/xarray way -- ``sel`` by value (a scalar drops the axis, a
list keeps it), ``isel`` by index, the arrays listed by ``dir()`` -- and kept with
``save``/``load`` (one verified array file, :func:`jaxim.io.write_arrays`), as a long-format
table (``to_dataframe()``, pandas; :func:`to_dataframe` for several methods) or as an xarray
``Dataset`` (``to_xarray()``). A study's ``arrays.npz`` loads back as results with
:func:`load_study`.
"""

from __future__ import annotations

import dataclasses
import json
import os
import platform

import jax
import numpy as np

from . import __version__, engine, io
from .envs import registry

#: The per-episode arrays of every result; a world's mechanic adds its own (``extras``,
#: integers, read the same way).
PER_EPISODE = ("returns", "intrinsic", "steps", "terminal", "epsilon")
PER_AGENT = ("visits", "last_visit", "q")
TOTALS = ("useful_fraction", "agent_steps", "useful_steps", "lane_steps")
#: The name of terminal index -1 (the episode reached the horizon).
TIMEOUT = "time-out"

#: Each result array's units and what it holds (the ``attrs`` of :meth:`GridResult.to_xarray`'s
#: variables; a study's ``arrays.npz`` schema says the same).
UNITS = {"returns": ("reward", "external reward summed over the episode"),
         "intrinsic": ("reward", "intrinsic reward summed over the episode"),
         "steps": ("steps", "steps in the episode"),
         "terminal": ("index", "index into terminal_names; -1 = time-out (the horizon)"),
         "episode_epsilon": ("probability", "exploration rate epsilon at the episode's start"),
         "visits": ("count", "visits of the state over all episodes, starts included"),
         "last_visit": ("episode", "last episode the state was occupied; -1 = never"),
         "q": ("reward", "final action value")}

def _extra_units(world: str, name: str) -> tuple:
    """A mechanic's statistic's ``(units, description)``: as the registered world ``world``'s
    mechanic declares it (:attr:`jaxim.envs.Mechanic.units`), else a generic pair."""
    mech = registry.make(world).mechanic if world in registry.WORLDS else None
    return (mech.units.get(name) if mech is not None else None) or (
        "", "a per-episode statistic of the world's mechanic")


#: The ``kind`` a GridResult file's record carries (:func:`jaxim.io.write_arrays`).
KIND = "GridResult/2"
#: Per-episode arrays are float or int: the kind each must have in a file.
_KINDS = {"returns": "f", "intrinsic": "f", "epsilon": "f", "q": "f", "steps": "i",
          "terminal": "i", "visits": "i", "last_visit": "i"}
#: The kind of every extra (a world mechanic's per-episode statistic).
_EXTRA_KIND = "i"


@dataclasses.dataclass(repr=False)
class GridResult:
    """Engine results with named grid axes: ``axes`` maps each axis name (``epsilon``,
    ``alpha``, ``gamma``, ``c``, ``seed``; only the ones given) to its values; the per-episode
    arrays come back shaped ``[*axes, episode]``, the per-agent ones ``[*axes, ...]``.
    ``terminal_names`` name the values of ``terminal`` (-1 is a time-out). What produced it:
    ``world`` (its name) and ``layout`` (its layout text), ``config`` (every
    :class:`~jaxim.engine.Config` value, the method's rules, and the per-agent constants that
    are not axes), ``seed`` (the base seed) and ``versions`` (jaxim, jax, numpy, Python)."""

    axes: dict
    results: engine.Results
    method: str = ""
    terminal_names: tuple = ()
    world: str = ""
    layout: str = ""
    config: dict = dataclasses.field(default_factory=dict)
    seed: int | None = None
    versions: dict = dataclasses.field(default_factory=dict)

    def __repr__(self) -> str:
        sizes = ", ".join(f"{k}: {len(v)}" for k, v in self.axes.items())
        e = self.results.returns.shape[1] if self.results.returns.ndim > 1 else 0
        return (f"GridResult(method={self.method!r}, world={self.world!r}, axes={{{sizes}}}, "
                f"agents={self.results.num_agents}, episodes={e}, seed={self.seed})")

    @property
    def shape(self) -> tuple:
        """Lengths of the grid axes, in ``axes`` order."""
        return tuple(len(v) for v in self.axes.values())

    def __getattr__(self, name):
        if name.startswith("__") or "results" not in self.__dict__:
            raise AttributeError(name)
        extras = self.results.extras
        if name in PER_EPISODE or name in PER_AGENT or name in extras:
            arr = extras[name] if name in extras else getattr(self.results, name)
            return None if arr is None else arr.reshape(self.shape + arr.shape[1:])
        if name in TOTALS:
            return getattr(self.results, name)
        raise AttributeError(f"{type(self).__name__} has no attribute {name!r}; arrays: "
                             f"{', '.join(PER_EPISODE + PER_AGENT + tuple(extras))}")

    def __dir__(self):
        return sorted(set(super().__dir__()) | set(PER_EPISODE + PER_AGENT + TOTALS)
                      | set(self.results.extras))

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
        """One row per agent and episode: ``method``, the axis values, ``episode``, ``return``,
        ``intrinsic``, ``steps``, ``terminal`` (its name), ``episode_epsilon`` (the epsilon
        used) and the world's extras by name; arrays a study did not record are left out. Needs pandas
        (``pip install 'jaxim[pandas]'``). Several methods: :func:`to_dataframe`."""
        pd = _optional("pandas", "GridResult.to_dataframe")
        r = self.results
        agents, episodes = r.returns.shape
        cols = {"method": np.full(agents * episodes, self.method, dtype=object)}
        mesh = np.meshgrid(*[np.asarray(v) for v in self.axes.values()], indexing="ij")
        for name, m in zip(self.axes, mesh):
            cols[name] = np.repeat(m.ravel(), episodes)
        cols["episode"] = np.tile(np.arange(episodes), agents)
        for col, name in (("return", "returns"), ("intrinsic", "intrinsic"), ("steps", "steps"),
                          ("terminal", "terminal"), ("episode_epsilon", "epsilon"),
                          *((k, k) for k in r.extras)):
            arr = r.extras[name] if name in r.extras else getattr(r, name)
            if arr is not None:
                cols[col] = arr.ravel()
        if self.terminal_names:
            cols["terminal"] = self.terminal_name(cols["terminal"])
        return pd.DataFrame(cols)

    def to_xarray(self):
        """An ``xarray.Dataset``: every array with its named dims (the axes, then ``episode``,
        ``state``, ``action``; the per-episode epsilon as ``episode_epsilon``), each with its
        ``units`` and ``description`` (:data:`UNITS`) in its attrs, and coordinates, and the provenance (method, world, layout,
        config as JSON, seed, versions) in ``attrs``. Needs xarray (``pip install
        'jaxim[xarray]'``)."""
        xr = _optional("xarray", "GridResult.to_xarray")
        axes = list(self.axes)
        tails = {"episode": PER_EPISODE + tuple(self.results.extras),
                 "state": ("visits", "last_visit")}
        data = {}
        for tail, names in tails.items():
            for name in names:
                arr = getattr(self, name)
                if arr is not None:  # the per-episode epsilon would clash with the axis
                    data["episode_epsilon" if name == "epsilon" else name] = (axes + [tail], arr)
        if self.results.q is not None:
            data["q"] = (axes + ["state", "action"], self.q)
        attrs = {"method": self.method, "world": self.world, "layout": self.layout,
                 "terminal_names": json.dumps(list(self.terminal_names)),
                 "config": json.dumps(self.config, default=_json_number),
                 "seed": -1 if self.seed is None else int(self.seed),
                 "versions": json.dumps(self.versions)}
        ds = xr.Dataset(data, coords={k: list(v) for k, v in self.axes.items()}, attrs=attrs)
        for name in ds.data_vars:
            ds[name].attrs.update(zip(("units", "description"),
                                      UNITS.get(name) or _extra_units(self.world, name)))
        return ds

    def save(self, path: str) -> None:
        """Every array, the axes, the method, the terminal names and the provenance in one
        verified array file (:func:`jaxim.io.write_arrays`: atomic, a checksum over it all);
        :meth:`load` reads it back."""
        arrays = {k: v for k, v in self.results.arrays().items() if isinstance(v, np.ndarray)}
        meta = {"kind": KIND, "axes": self.axes, "method": self.method,
                "terminal_names": list(self.terminal_names), "world": self.world,
                "layout": self.layout, "config": self.config, "seed": self.seed,
                "versions": self.versions, "useful_steps": int(self.results.useful_steps),
                "lane_steps": int(self.results.lane_steps)}
        json.dumps(meta, default=_json_number)  # refuse what cannot be written, before writing
        io.write_arrays(path, arrays, json.loads(json.dumps(meta, default=_json_number)))

    @classmethod
    def load(cls, path: str, max_bytes: int | None = None) -> "GridResult":
        """Read what :meth:`save` wrote, verified before it is trusted: the file's size first
        (at most ``max_bytes``, default half the machine's memory, and no entry larger than the
        file records), then the checksum, then every record field's type and every array's
        shape against the axes. Anything else raises :class:`jaxim.io.FileCheckError` (a
        ``ValueError``) naming the file and what is wrong."""
        arrays, meta = io.read_arrays(path, max_bytes)
        return _from_record(path, arrays, meta)


def _optional(name: str, what: str):
    try:
        # lazy: an optional extra, imported by its name only where a call asks for it (an
        # ImportError becomes the one-line install hint)
        return __import__(name)
    except ImportError as err:
        raise ImportError(f"{what} needs {name}, an optional extra: pip install "
                          f"'jaxim[{name}]' (or pip install {name})") from err


def _from_record(path: str, arrays: dict, meta: dict) -> GridResult:
    """A :class:`GridResult` from a verified file's arrays and record; FileCheckError for any
    field of the wrong type or any array that does not fit the axes."""
    def bad(reason):
        raise io.FileCheckError(path, f"is not a usable GridResult file: {reason}")

    if meta.get("kind") != KIND:
        bad(f"its record's kind is {meta.get('kind')!r}, not {KIND!r}")
    types = {"axes": dict, "method": str, "terminal_names": list, "world": str, "layout": str,
             "config": dict, "versions": dict, "useful_steps": int, "lane_steps": int}
    for k, t in types.items():
        if not isinstance(meta.get(k), t) or isinstance(meta.get(k), bool):
            bad(f"record field {k!r} is {meta.get(k)!r}, not a {t.__name__}")
    if meta.get("seed") is not None and (not isinstance(meta["seed"], int)
                                         or isinstance(meta["seed"], bool)):
        bad(f"record field 'seed' is {meta['seed']!r}, not an int")
    for k, v in meta["axes"].items():
        if not isinstance(v, list) or not v or not all(
                isinstance(x, (int, float)) and not isinstance(x, bool) for x in v):
            bad(f"axis {k!r} is {v!r}, not a non-empty list of numbers")
    if not all(isinstance(n, str) for n in meta["terminal_names"]):
        bad(f"terminal_names {meta['terminal_names']!r} are not all strings")
    names = list(PER_EPISODE + PER_AGENT)
    missing = [n for n in names if n != "q" and n not in arrays]
    if missing:
        bad(f"arrays missing {missing}")
    extras = {k: a for k, a in arrays.items() if k not in names}
    n = int(np.prod([len(v) for v in meta["axes"].values()]))
    ref = arrays["returns"]
    if ref.ndim != 2 or ref.shape[0] != n:
        bad(f"returns has shape {list(ref.shape)}; the axes make {n} agents")
    states = arrays["visits"].shape[-1]
    for k, a in arrays.items():
        per_episode = k in PER_EPISODE or k in extras
        kind = _KINDS.get(k, _EXTRA_KIND)
        lead = ref.shape if per_episode else (n, states)
        if a.ndim != (3 if k == "q" else 2) or a.shape[:2] != tuple(lead) or a.dtype.kind != kind:
            fits = f"{ref.shape[1]} episodes" if per_episode else f"{states} states (visits)"
            bad(f"array {k!r} is {a.dtype.str}{list(a.shape)}, which does not fit {n} agents x "
                f"{fits} (a {'float' if kind == 'f' else 'integer'} array)")
    term = arrays["terminal"]
    if term.size and (term.min() < -1 or term.max() >= len(meta["terminal_names"])):
        bad(f"terminal values outside -1..{len(meta['terminal_names']) - 1}")
    res = engine.Results(**{k: arrays.get(k) for k in names}, extras=extras,
                         useful_steps=meta["useful_steps"], lane_steps=meta["lane_steps"])
    return GridResult(axes=meta["axes"], results=res, method=meta["method"],
                      terminal_names=tuple(meta["terminal_names"]), world=meta["world"],
                      layout=meta["layout"], config=meta["config"], seed=meta.get("seed"),
                      versions=meta["versions"])


def provenance(env, cfg, *, seed: int, **constants) -> dict:
    """The description :func:`jaxim.sweep.run_grid` attaches to its :class:`GridResult`: the
    world's name and layout text, every ``cfg`` value (the method as its rules) with the
    per-agent ``constants`` that are not grid axes, the base seed and the versions."""
    config = dataclasses.asdict(cfg)
    config.update({k: v for k, v in constants.items() if v is not None})
    return {"world": env.name, "layout": env.layout.text, "config": config, "seed": int(seed),
            "versions": {"jaxim": __version__, "jax": jax.__version__,
                         "numpy": np.__version__, "python": platform.python_version()}}


def to_dataframe(results):
    """One long table of several results: a list of :class:`GridResult` (each row's ``method``
    its own) or a dict ``{label: GridResult}`` (the label as ``method``). Axes one result has
    and another lacks are empty (NaN) where missing."""
    pd = _optional("pandas", "jaxim.results.to_dataframe")
    items = results.items() if isinstance(results, dict) else ((None, r) for r in results)
    frames = []
    for label, r in items:
        if not isinstance(r, GridResult):
            raise TypeError(f"to_dataframe takes GridResults, got {type(r).__name__}")
        df = r.to_dataframe()
        if label is not None:
            df["method"] = label
        frames.append(df)
    if not frames:
        raise ValueError("to_dataframe needs at least one GridResult")
    return pd.concat(frames, ignore_index=True)


def _number(axis, v) -> float:
    if isinstance(v, (bool, np.bool_)) or not isinstance(v, (int, float, np.number)):
        raise ValueError(f"{axis} takes numbers, got {v!r}")
    return float(v)


def _json_number(o):
    if isinstance(o, np.integer):
        return int(o)
    if isinstance(o, np.floating):
        return float(o)
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, tuple):
        return list(o)
    raise TypeError(f"cannot write {o!r} ({type(o).__name__}) into a GridResult file")


# A study's arrays.npz read back as GridResults lives beside this module (results.py holds the
# GridResult itself); the names stay importable from here.
from .study_arrays import load_study, load_study_arrays  # noqa: E402,F401
