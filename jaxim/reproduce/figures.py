"""The report's figures, drawn by :mod:`jaxim.plots` (and :mod:`jaxim.plots.report`) from the
findings' evidence: titles name the world, the methods and where the settings come from."""

from __future__ import annotations

import numpy as np

from .. import plots, thesis
from ..setting import Setting
from ..plots import report as report_plots
from .findings import FIG47, FIG47_C, LABELS
from .verdicts import best_cells, cell_means, exploited_relocations, trailing_mean

#: Episodes in the moving average of the curve figures (as the rules' 10-episode means).
SMOOTH = 10
SMOOTHING = f"{SMOOTH}-episode mean"


def _smoothed(panels):
    return [(sub, ylabel, {k: trailing_mean(v, SMOOTH) for k, v in series.items()})
            for sub, ylabel, series in panels]

WORLD = {"gridworld": "first grid world", "two-goals": "scenario 1 (two goals)",
         "traps": "scenario 2 (traps)", "relocating": "scenario 3 (relocating target)",
         "market": "scenario 4 (market)"}


def setting_text(s) -> str:
    """:meth:`jaxim.setting.Setting.text` of a setting tuple ``(epsilon, alpha, gamma, ...)``."""
    return Setting.of(tuple(s)[:3]).text()


def comparison(curves: dict, title: str, path):
    """:func:`jaxim.plots.comparison` of ``{label: Results}``."""
    plots.comparison({k: (r.returns, r.steps) for k, r in curves.items()}, title, path)


def _methods_title(ev, scen, src):
    methods = thesis.METHODS_BY_SCENARIO[scen]
    who = methods[0].upper() if len(methods) == 1 else "every method"
    return f"{WORLD[scen]}: {who} at {LABELS[src]}, {ev.runner.seeds_for(scen)} seeds"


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


def _terminal_panels(ev, scen, src, terminals, methods):
    return [(f"ending at {t} ({LABELS[src]})", "fraction of runs",
             {m.upper(): ev.hit(scen, src, m, t) for m in methods}) for t in terminals]


def draw_findings(ev, names, fig):
    """Draw every figure in ``names`` (as the findings list them) at ``fig(name)``."""
    for name in sorted(names):
        stem = name[:-4]
        scen, _, src = stem.rpartition("_")
        if scen in WORLD and src in LABELS:
            comparison({m: ev.res(scen, src, m) for m in thesis.METHODS_BY_SCENARIO[scen]},
                       _methods_title(ev, scen, src), fig(name))
        elif name == "two-goals_T0.png":
            report_plots.fraction_curves(
                _smoothed([p for s in ("thesis", "study") for p in _terminal_panels(
                    ev, "two-goals", s, ["T0"], thesis.THESIS_METHODS)]),
                f"{WORLD['two-goals']}: episodes ending at T0 (+100), "
                f"{ev.runner.seeds_for('two-goals')} seeds", fig(name), SMOOTHING)
        elif name == "market_terminals.png":
            report_plots.fraction_curves(
                _smoothed(_terminal_panels(ev, "market", "thesis", ev.env("market").terminal_names,
                                           thesis.THESIS_METHODS)),
                f"{WORLD['market']}: episodes ending at each merchant, thesis parameters, "
                f"{ev.runner.seeds_for('market')} seeds", fig(name), SMOOTHING)
        elif name == "traps_study_sarsa.png":
            r, axes = ev.traps_study
            report_plots.mean_curves(
                _smoothed(_best_cell_panels(r, axes)),
                f"{WORLD['traps']}: SARSA parameter study, the best cell per value (as F3c "
                f"judges it), {len(axes['seed'])} seed(s) per cell", fig(name), SMOOTHING,
                colours="viridis")
        elif name == "relocating_relocations.png":
            panels = []
            for s in ("thesis", "study"):
                res = {m: ev.res("relocating", s, m) for m in thesis.THESIS_METHODS}
                panels.append((LABELS[s], {m: (exploited_relocations(r.relocations),
                                               r.relocations.sum(axis=1))
                                           for m, r in res.items()}))
            E = ev.sizes["episodes"]["relocating"]
            report_plots.relocation_boxes(
                panels, f"{WORLD['relocating']}: target relocations per run",
                fig(name), optimum=E // ev.env("relocating").relocate_every - 1)
        elif name == "fig47_c.png":
            sweep = ev.c_sweep()
            comparison({f"IM c={c:g}": sweep.sel(c=c).results for c in (thesis.C, FIG47_C)},
                       f"{WORLD['market']}: IM ({setting_text(FIG47)}), c = {thesis.C:g} vs "
                       f"{FIG47_C:g} as Fig 4.7, {ev.sizes['market_seeds']} seeds", fig(name))
        elif name == "fig47_banana.png":
            report_plots.fraction_curves(
                _smoothed([("episodes ending at the banana merchant", "fraction of runs",
                            {f"IM c={c:g}": ev.banana(c) for c in (thesis.C, FIG47_C)})]),
                f"{WORLD['market']}: IM ({setting_text(FIG47)}), banana deliveries by c, "
                f"{ev.sizes['market_seeds']} seeds",
                fig(name), SMOOTHING)
        else:
            raise ValueError(f"no drawing for figure {name!r}")
