"""The report's figures, drawn by :mod:`jaxim.plots` (and :mod:`jaxim.plots.report`) from the
findings' evidence: titles name the world, the methods and where the settings come from.

A :class:`Figure` is a file name and the function that draws it, ``draw(evidence, path)``; the
findings list their figures as such objects (:mod:`jaxim.reproduce.findings` imports this
module, never the reverse), and :func:`draw_findings` calls each once.
"""

from __future__ import annotations

import functools
from typing import Callable, NamedTuple

import numpy as np

from .. import plots, thesis
from ..setting import Setting
from ..plots import report as report_plots
from .runner import SOURCE_LABEL
from .verdicts import best_cells, cell_means, exploited_relocations, trailing_mean

#: Episodes in the moving average of the curve figures (as the rules' 10-episode means).
SMOOTH = 10
SMOOTHING = f"{SMOOTH}-episode mean"

FIG47 = thesis.FIG47_SETTING
FIG47_C = thesis.FIG47_C

#: Where a finding's settings come from, as the report names them.
LABELS = {**SOURCE_LABEL, "grid": "parameter study arrays",
          "fig47": f"Fig 4.7 setting ({Setting.of(tuple(FIG47)[:3]).text()})",
          "fig317": f"Fig 3.17 setting ({Setting.of(tuple(thesis.FIG317_SETTING)[:3]).text()})",
          "tde-study": "thesis parameters, TDE at its study-best α, γ"}



def world_label(name: str) -> str:
    """How the figures name a world: its :class:`jaxim.thesis.Scenario` record's label."""
    return thesis.scenario(name).label


class _Labels:
    """``WORLD[name]``: :func:`world_label`, for readers that index (a view of the records,
    not a table of its own)."""

    def __getitem__(self, name: str) -> str:
        return world_label(name)


WORLD = _Labels()


class Figure(NamedTuple):
    """A report figure: its file ``name`` and ``draw(evidence, path)``."""

    name: str
    draw: Callable


def _smoothed(panels):
    return [(sub, ylabel, {k: trailing_mean(v, SMOOTH) for k, v in series.items()})
            for sub, ylabel, series in panels]


def setting_text(s) -> str:
    """:meth:`jaxim.setting.Setting.text` of a setting tuple ``(epsilon, alpha, gamma, ...)``."""
    return Setting.of(tuple(s)[:3]).text()


def comparison(curves: dict, title: str, path):
    """:func:`jaxim.plots.comparison` of ``{label: Results}``."""
    plots.comparison({k: (r.returns, r.steps) for k, r in curves.items()}, title, path)


def _draw_comparison(ev, path, scen, src):
    methods = thesis.scenario(scen).methods
    who = methods[0].upper() if len(methods) == 1 else "every method"
    comparison({m: ev.res(scen, src, m) for m in methods},
               f"{WORLD[scen]}: {who} at {LABELS[src]}, {ev.runner.seeds_for(scen)} seeds", path)


def comparisons(scen, sources=("thesis", "study")) -> tuple:
    """The return and steps curves of every method of ``scen`` at each source's settings."""
    return tuple(Figure(f"{scen}_{s}.png", functools.partial(_draw_comparison, scen=scen, src=s))
                 for s in sources)


def _terminal_panels(ev, scen, src, terminals, methods):
    return [(f"ending at {t} ({LABELS[src]})", "fraction of runs",
             {m.upper(): ev.hit(scen, src, m, t) for m in methods}) for t in terminals]


def _draw_two_goals_t0(ev, path):
    panels = [p for s in ("thesis", "study") for p in _terminal_panels(
        ev, "two-goals", s, ["T0"], thesis.THESIS_METHODS)]
    panels += _terminal_panels(ev, "two-goals", "fig317", ["T0"], ("cpm",))
    report_plots.fraction_curves(
        _smoothed(panels), f"{WORLD['two-goals']}: episodes ending at T0 (+100), "
        f"{ev.runner.seeds_for('two-goals')} seeds", path, SMOOTHING)


def _draw_market_terminals(ev, path):
    report_plots.fraction_curves(
        _smoothed(_terminal_panels(ev, "market", "thesis", ev.env("market").terminal_names,
                                   thesis.THESIS_METHODS)),
        f"{WORLD['market']}: episodes ending at each merchant, thesis parameters, "
        f"{ev.runner.seeds_for('market')} seeds", path, SMOOTHING)


def _best_cell_panels(returns, axes):
    """F3c's view: for epsilon and gamma, the return curve of each value's best cell."""
    cells, names, _ = cell_means(returns, axes)
    per_seed = np.moveaxis(np.asarray(returns, float), list(axes).index("seed"), -2)
    panels = []
    for name in ("epsilon", "gamma"):
        series = {}
        for v, (idx, at) in best_cells(cells, names, axes, name).items():
            others = ", ".join(f"{n[0]}={at[n]:g}" for n in names if n != name)
            series[f"{name}={v:g} ({others})"] = per_seed[idx]
        panels.append((f"best cell per {name}", "external reward per episode", series))
    return panels


def _draw_traps_study(ev, path):
    r, axes = ev.traps_study
    report_plots.mean_curves(
        _smoothed(_best_cell_panels(r, axes)),
        f"{WORLD['traps']}: SARSA parameter study, the best cell per value (as F3c judges it), "
        f"{len(axes['seed'])} seed(s) per cell", path, SMOOTHING, colours="viridis")


def _draw_relocations(ev, path):
    panels = []
    for s in ("thesis", "study"):
        res = {m: ev.res("relocating", s, m) for m in thesis.THESIS_METHODS}
        panels.append((LABELS[s], {m: (exploited_relocations(r.relocations),
                                       r.relocations.sum(axis=1)) for m, r in res.items()}))
    E = ev.sizes.of("relocating").episodes
    report_plots.relocation_boxes(panels, f"{WORLD['relocating']}: target relocations per run",
                                  path, optimum=E // ev.env("relocating").relocate_every - 1)


def _draw_fig47_c(ev, path):
    sweep = ev.c_sweep()
    comparison({f"IM c={c:g}": sweep.sel(c=c).results for c in (thesis.C, FIG47_C)},
               f"{WORLD['market']}: IM ({setting_text(FIG47)}), c = {thesis.C:g} vs "
               f"{FIG47_C:g} as Fig 4.7, {ev.runner.seeds_for('market')} seeds", path)


def _draw_fig47_banana(ev, path):
    report_plots.fraction_curves(
        _smoothed([("episodes ending at the banana merchant", "fraction of runs",
                    {f"IM c={c:g}": ev.banana(c) for c in (thesis.C, FIG47_C)})]),
        f"{WORLD['market']}: IM ({setting_text(FIG47)}), banana deliveries by c, "
        f"{ev.runner.seeds_for('market')} seeds", path, SMOOTHING)


TWO_GOALS_T0 = Figure("two-goals_T0.png", _draw_two_goals_t0)
MARKET_TERMINALS = Figure("market_terminals.png", _draw_market_terminals)
TRAPS_STUDY = Figure("traps_study_sarsa.png", _draw_traps_study)
RELOCATIONS = Figure("relocating_relocations.png", _draw_relocations)
FIG47_CURVES = Figure("fig47_c.png", _draw_fig47_c)
FIG47_BANANA = Figure("fig47_banana.png", _draw_fig47_banana)


def draw_findings(ev, figures, fig):
    """Draw every :class:`Figure` of ``figures`` once (by name) at ``fig(name)``."""
    done = set()
    for f in figures:
        if f.name not in done:
            done.add(f.name)
            f.draw(ev, fig(f.name))
