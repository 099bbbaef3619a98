"""The study's files: ``summary.json``, ``curves.csv``, the figures and the table."""

from __future__ import annotations

import csv
import datetime
import io
import json
import os
import platform
import subprocess

import jax
import jaxlib
import numpy as np

from .. import __version__
from .. import io as jio
from ..results import TIMEOUT
from ..setting import Setting, setting_text
from ..stats import mean_ci
from .folder import write_manifest
from .select import cell_scores, criterion


def _plots():
    """jaxim.plots, imported when the first figure is drawn."""
    # lazy: a --no-figures study never imports matplotlib (jaxim.plots takes ~0.5 s to import:
    # python -X importtime -c "import jaxim.plots"; tests/test_import_rule.py checks)
    from .. import plots

    return plots


def versions() -> dict:
    """The versions behind a result: jaxim, jax, numpy, Python, the platform."""
    return {"jaxim": __version__, "jax": jax.__version__, "jaxlib": jaxlib.__version__,
            "numpy": np.__version__, "python": platform.python_version(),
            "platform": platform.platform()}


def git_commit() -> str | None:
    """The commit of the jaxim source checkout (with ``+dirty`` if it has changes), or None
    when jaxim is not run from a git checkout."""
    here = os.path.dirname(os.path.abspath(__file__))
    try:
        head = subprocess.run(["git", "-C", here, "rev-parse", "HEAD"], capture_output=True,
                              text=True, timeout=10)
        if head.returncode != 0:
            return None
        dirty = subprocess.run(["git", "-C", here, "status", "--porcelain", "--untracked-files=no"],
                               capture_output=True, text=True, timeout=10)
    except (OSError, subprocess.SubprocessError):
        return None
    return head.stdout.strip() + ("+dirty" if dirty.stdout.strip() else "")


def provenance(argv) -> dict:
    """What produced a result: the command line, the UTC time, versions, the git commit."""
    return {"argv": list(argv) if argv is not None else None,
            "utc": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
            "versions": versions(), "git_commit": git_commit()}


def json_default(o):
    """``json.dumps`` fallback for NumPy scalars and arrays."""
    if isinstance(o, (np.integer,)):
        return int(o)
    if isinstance(o, (np.floating,)):
        return float(o)
    if isinstance(o, np.ndarray):
        return o.tolist()
    return str(o)


def curves_csv(compare) -> str:
    """Per-episode means and Student-t 95% half-widths of every compared method (``runs``: n)."""
    buf = io.StringIO()
    w = csv.writer(buf)
    w.writerow(["method", "episode", "return_mean", "return_ci95", "steps_mean", "steps_ci95",
                "intrinsic_mean", "runs"])
    for m, r in compare.items():
        rm, rh = mean_ci(r.returns)
        sm, sh = mean_ci(r.steps)
        im, _ = mean_ci(r.intrinsic)
        for e in range(rm.shape[0]):
            w.writerow([m, e, f"{rm[e]:.6g}", f"{rh[e]:.6g}", f"{sm[e]:.6g}", f"{sh[e]:.6g}",
                        f"{im[e]:.6g}", r.returns.shape[0]])
    return buf.getvalue()


def _layout_figure(ctx, path):
    plots = _plots()
    env = ctx.env
    opt = ", ".join(f"{k} {v}" for k, v in env.optimal_steps_by_name().items())
    plots.layout(env.layout, f"{ctx.name}: {env.height}x{env.width} grid; terminals "
                 + ", ".join(f"{n} (reward {r:g})" for n, r in
                             zip(env.terminal_names, env.terminal_rewards.tolist()))
                 + f"\noptimal steps from S: {opt}", path("layout.png"))


def _comparison_figure(ctx, path):
    plots = _plots()
    labels = {m: f"{plots.method_label(m)} ({ctx.chosen[m].text()})" for m in ctx.compare}
    plots.comparison({m: (r.returns, r.steps) for m, r in ctx.compare.items()},
                     f"{ctx.name}: method comparison, each at its {chosen_source(ctx.chosen)}",
                     path("comparison.png"), labels=labels)


def _study_figures(ctx, path):
    plots = _plots()
    crit = criterion(ctx.spec.criterion)
    for m, g in ctx.grids.items():
        best, top = ctx.chosen[m], ctx.ranked[m]
        score, _ = cell_scores(g, ctx.env, crit.name)
        plots.parameter_study(g.returns, g.steps, dict(g.axes),
                              f"{ctx.name}: parameter study of {plots.method_label(m)} "
                              f"(chosen by {crit.name}: {best.text()})",
                              path(f"study_{m}.png"), chosen=best.values(),
                              scores=score.mean(axis=-1), score_name=crit.name,
                              ranking=[f"#{i} {setting_text(t['setting'])}: {t['score']:.3g} ± "
                                       f"{t['score_ci95']:.2g} (n = {t['runs']})"
                                       for i, t in enumerate(top, 1)])


def _visit_figures(ctx, path):
    plots = _plots()
    lay, fs = ctx.env.layout, ctx.env.num_fruit_states
    for m, r in ctx.compare.items():
        cells_last = r.last_visit[0].reshape(-1, fs).max(axis=1)
        cells_visits = r.visits.reshape(r.visits.shape[0], -1, fs).sum(axis=2)
        label = f"{ctx.name}: {plots.method_label(m)} ({ctx.chosen[m].text()})"
        plots.heatmaps(lay, cells_last, cells_visits, ctx.episodes, label,
                       path(f"visits_{m}.png"))
        plots.policy(lay, r.q[0], label + ", greedy policy of run 0 after "
                     f"{ctx.episodes} episodes", path(f"policy_{m}.png"), visits=r.visits[0])


def _relocation_figure(ctx, path):
    plots = _plots()
    if ctx.env.relocate_every:
        plots.relocations({m: r.relocations.sum(axis=1) for m, r in ctx.compare.items()},
                          f"{ctx.name}: target relocations per run over {ctx.episodes} "
                          "episodes", path("relocations.png"),
                          optimum=ctx.episodes // ctx.env.relocate_every)


#: The study's figures, in drawing order: ``draw(ctx, path)`` gets the
#: :class:`~jaxim.study.experiment.StudyResult` and
#: ``path(file_name) -> full path`` (which also records the file in ``summary.json``).
FIGURES = {"layout": _layout_figure, "comparison": _comparison_figure,
           "parameter-study": _study_figures, "visits-and-policy": _visit_figures,
           "relocations": _relocation_figure}


def register_figure(name: str, draw) -> None:
    """Add a figure to every study: the one place a new figure is added. ``draw(ctx, path)``
    draws from the :class:`~jaxim.study.experiment.StudyResult` and saves through ``path("my_figure.png")``; the
    files it writes are the study's own (listed in ``summary.json``, replaced by ``--force``)."""
    if not isinstance(name, str) or not name:
        raise ValueError(f"a figure needs a non-empty name, got {name!r}")
    if name in FIGURES:
        raise ValueError(f"a figure named {name!r} exists already: {', '.join(FIGURES)}")
    if not callable(draw):
        raise TypeError(f"draw must be a callable (ctx, path) -> None, got {draw!r}")
    FIGURES[name] = draw


def write_figures(result, out, intend=None) -> list:
    """Every figure of :data:`FIGURES` of ``result`` into ``out``; returns the file names.
    Titles name the world, the method and its setting; the parameter-study figure rings the
    chosen cell. ``intend(names)`` is called with every name before any is drawn."""
    plots = _plots()
    files = []

    def path(name):
        files.append(name)
        return os.path.join(out, name)

    with plots.batch():  # drawn at the block's end, on every usable core
        for draw in FIGURES.values():
            draw(result, path)
        if intend is not None:
            intend(list(files))
    return files


def chosen_source(chosen) -> str:
    """How the compared settings were chosen, in words."""
    sources = {Setting.of(s).source for s in chosen.values()}
    return "parameter-study setting" if sources == {"parameter study"} else "thesis setting"


def episodes_csv(compare, chosen, terminal_names) -> str:
    """The comparison in long format: one row per method, seed and episode, with the setting
    the method ran with, the external return, the intrinsic return, the steps and the name of
    the terminal reached (``time-out`` at the horizon). ``seed`` is the run's index (its RNG
    seed follows ``summary.json``'s ``agent_seed_rule``)."""
    names = np.array(list(terminal_names) + [TIMEOUT], dtype=object)
    buf = io.StringIO()
    w = csv.writer(buf)
    w.writerow(["method", "setting", "seed", "episode", "return", "intrinsic", "steps",
                "terminal"])
    for m, r in compare.items():
        setting = Setting.of(chosen[m]).text(names=True, sep=";")
        for seed in range(r.returns.shape[0]):
            for e in range(r.returns.shape[1]):
                w.writerow([m, setting, seed, e, f"{r.returns[seed, e]:.9g}",
                            f"{r.intrinsic[seed, e]:.9g}", int(r.steps[seed, e]),
                            names[int(r.terminal[seed, e])]])
    return buf.getvalue()


#: What each array of arrays.npz holds: (dims after the leading ones, units).
_ARRAY_KINDS = {
    "returns": (["episode"], "external reward summed over the episode"),
    "intrinsic": (["episode"], "intrinsic reward summed over the episode"),
    "steps": (["episode"], "steps in the episode"),
    "terminal": (["episode"], "index into terminal_names; -1 = time-out (the horizon)"),
    "relocations": (["episode"], "target relocations in the episode (count)"),
    "visits": (["state"], "visits of the state over all episodes (count, starts included)"),
    "last_visit": (["state"], "last episode the state was occupied; -1 = never"),
    "q": (["state", "action"], "final action value (reward units)"),
}


def arrays_schema(arrays, env, study_axes, provenance=None) -> str:
    """The ``__schema__`` entry of ``arrays.npz`` (JSON): for every array its ``dims``, the
    ``coords`` of its named axes (the parameter grid, the action names), ``units`` and a
    description; plus the world's ``terminal_names`` and the state-index rule. Index axes
    (``seed``, ``run``, ``episode``, ``state``) run 0..n-1. ``study_axes`` maps each studied
    method to its grid's axes (``GridResult.axes``); ``provenance``: per ``"<stage>/<method>"``
    what its run_grid call recorded (:attr:`jaxim.study.experiment.StudyResult.provenance`),
    which :func:`jaxim.results.load_study` gives back."""
    described = {}
    for key, arr in arrays.items():
        stage, rest = key.split("_", 1)
        kind = next(k for k in sorted(_ARRAY_KINDS, key=len, reverse=True)
                    if rest.endswith("_" + k))
        method = rest[: -len(kind) - 1]
        tail, units = _ARRAY_KINDS[kind]
        if stage == "study":
            lead = {k: list(v) for k, v in study_axes[method].items()}
        else:
            lead = {"run": None}
        dims = list(lead) + tail
        if len(dims) != arr.ndim:
            raise ValueError(f"arrays.npz entry {key!r} has shape {arr.shape}, dims {dims}")
        coords = {k: v for k, v in lead.items() if v is not None and k != "seed"}
        if "action" in dims:
            coords["action"] = list(env.action_names)
        described[key] = {"stage": "parameter study" if stage == "study" else "comparison",
                          "method": method, "dims": dims, "shape": list(arr.shape),
                          "coords": coords, "units": units, "dtype": arr.dtype.str}
    schema = {"format": "jaxim.study.arrays", "version": 1, "world": repr(env),
              "terminal_names": list(env.terminal_names), "timeout_index": -1,
              "state_index": "x * width + y; in the market (x * width + y) * 8 + fruit bits",
              "shape_hw": [env.height, env.width], "arrays": described,
              "provenance": dict(provenance or {})}
    return json.dumps(schema, default=json_default)


def study_arrays(result) -> dict:
    """The arrays of ``arrays.npz``: each studied method's grid (returns, steps, terminal) and
    each compared method's results, under ``<stage>_<method>_<kind>``."""
    arrays = {}
    for m, g in result.grids.items():
        arrays[f"study_{m}_returns"] = g.returns.astype(np.float32)
        arrays[f"study_{m}_steps"] = g.steps.astype(np.int32)
        arrays[f"study_{m}_terminal"] = g.terminal.astype(np.int8)
    for m, r in result.compare.items():
        for name in ("returns", "intrinsic", "steps", "terminal", "relocations", "visits",
                     "last_visit", "q"):
            if name in r.arrays():  # a world's extras (relocations) only where it has them
                arrays[f"compare_{m}_{name}"] = getattr(r, name)
    return arrays


def write_files(result, out: str, figures: bool = True) -> tuple[list, list]:
    """The study's files but ``summary.json``, written atomically into ``out``: arrays.npz,
    curves.csv, episodes.csv and (``figures``) the figures. Returns the paths written and the
    figures' file names."""
    arrays, env = study_arrays(result), result.env

    schema = arrays_schema(arrays, env, {m: g.axes for m, g in result.grids.items()},
                           getattr(result, "provenance", None))
    paths = [os.path.join(out, n) for n in ("arrays.npz", "curves.csv", "episodes.csv")]
    # jaxim's one array-file format (record and checksum), with the schema as an array of its
    # own so that plain numpy.load users read it too
    jio.write_arrays(paths[0], {**arrays, "__schema__": np.array(schema)},
                     meta={"kind": "study arrays"}, compressed=True)
    jio.atomic_text(paths[1], curves_csv(result.compare))
    jio.atomic_text(paths[2], episodes_csv(result.compare, result.chosen, env.terminal_names))
    def intend(names):  # a study killed while drawing leaves figures --force proves its own
        write_manifest(out, [os.path.basename(p) for p in paths], intended=names)

    names = write_figures(result, out, intend) if figures else []
    return paths + [os.path.join(out, n) for n in names], names
