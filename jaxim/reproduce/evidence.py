"""The arrays the findings read: :class:`Evidence`, a view of a runner that fetches each
finding's runs by world, settings source and method (memoised in the runner), the c sweep of
Fig 4.7, each episode's BFS optimum and the parameter study's per-cell convergence; and
:class:`CheckRunner`, the view of a runner that a robustness check (other layouts, seeds or
precision) reads its runs from."""

from __future__ import annotations

import numpy as np

from .. import thesis
from ..study.select import converged_runs, episode_optimum
from ..study.spec import scheduled_epsilon
from .figures import FIG47
from .runner import COMPARISON_SEED, _study_run
from .verdicts import final_mean

#: The constants of the report's c sweep (§5.3): Fig 4.7's two and their neighbours.
C_SWEEP = (-25.0, -50.0, thesis.C, thesis.FIG47_C, -400.0)
#: F2d: the random movement with which SARSA reaches T0 on two goals (§4.1: "about 50%").
EXPLORE_EPSILON = 0.5


def _sarsa_at(scen, epsilon):
    s = thesis.published_setting(scen, "sarsa")
    return (epsilon, s[1], s[2])


#: Settings of the sources that are not a column of the settings table:
#: ``{source: {(world, method): (epsilon, alpha, gamma)}}``.
EXTRA_SETTINGS = {"fig317": {("two-goals", "cpm"): thesis.FIG317_SETTING},
                  "explore": {("two-goals", "sarsa"): _sarsa_at("two-goals", EXPLORE_EPSILON)}}


class Evidence:
    """The arrays the findings read, fetched through a runner (memoised there)."""

    def __init__(self, runner, settings, traps_study, sizes):
        self.runner, self.settings, self.traps_study, self.sizes = (runner, settings, traps_study,
                                                                    sizes)

    def env(self, scen):
        return self.runner.env(scen)

    def setting(self, scen, src, method):
        """``(epsilon, alpha, gamma)`` of ``method`` at source ``src`` (TDE's epsilon: its
        schedule's start). ``tde-study``: the thesis's, but TDE at its study-best."""
        if src in EXTRA_SETTINGS:
            s = EXTRA_SETTINGS[src][(scen, method)]
        elif src == "tde-study":
            s = self.settings[scen]["study" if scheduled_epsilon(method) else "thesis"][method]
        elif src == "tde-gamma1":  # F4 at gamma = 1, where TDE's own study is best on the traps
            s = self.settings[scen]["thesis"][method]
            s = (s[0], s[1], 1.0) if scheduled_epsilon(method) else s
        else:
            s = self.settings[scen][src][method]
        return (thesis.TDE_EPSILON0 if scheduled_epsilon(method) else s[0], s[1], s[2])

    def res(self, scen, src, method):
        """The comparison runs of ``method`` at the ``src`` setting (c = jaxim.thesis.C)."""
        return self.runner.one(scen, method, self.setting(scen, src, method), label=src)

    def hit(self, scen, src, method, terminal):
        """``[runs, E]``: the episode ended at the terminal named ``terminal``."""
        return self.res(scen, src, method).terminal == self.env(scen).terminal_names.index(terminal)

    def final_frac(self, scen, src, method, terminal):
        return final_mean(self.hit(scen, src, method, terminal))

    def c_sweep(self):
        """IM on the market at Fig 4.7's setting for every c of :data:`C_SWEEP`, one grid."""
        e, a, g = FIG47
        return self.runner.grid("market", "im", [e], [a], [g], self.runner.seeds_for("market"),
                                c=list(C_SWEEP), label="c sweep (Fig 4.7)")

    def banana(self, c):
        res = self.c_sweep().sel(c=c).results
        return res.terminal == self.env("market").terminal_names.index("banana")

    def optimum(self, scen, res):
        """``[runs, E]``: each episode's BFS optimum (jaxim.study.select.episode_optimum)."""
        return episode_optimum(self.env(scen), res.terminal, getattr(res, "target_cell", None))

    def study(self, scen, method="sarsa"):
        """The parameter study's GridResult of ``method`` on ``scen``: the one that chose the
        settings if it ran in this process, else run here at the report's study sizes (the
        runner memoises it)."""
        res = self.runner.studies.get(scen)
        if res is not None and method in res.grids:
            return res.grids[method]
        return _study_run(self.runner, self.sizes, scen, [method]).grids[method]

    def converged(self, scen, method="sarsa"):
        """``(converged [epsilon, alpha, gamma, seed] bool, axes)`` of the study on ``scen``."""
        g = self.study(scen, method)
        axes = {k: list(v) for k, v in g.axes.items() if k != "seed"}
        steps, term = np.asarray(g.steps), np.asarray(g.terminal)
        cells = steps.shape[:-2]
        tc = getattr(g, "target_cell", None)
        out = np.zeros(steps.shape[:-1], bool)
        for idx in np.ndindex(cells):
            t = term[idx]
            p = episode_optimum(self.env(scen), t, None if tc is None else np.asarray(tc)[idx])
            out[idx] = converged_runs(steps[idx], t, p)
        return out, axes


class CheckRunner:
    """A view of a :class:`~jaxim.reproduce.runner.Runner` whose worlds are the variants in
    ``layouts`` (world -> variant name; others the default) or the layout texts in ``texts``
    (world -> text, e.g. sampled from the thesis's sentences; ``tag`` names them in the progress
    lines) and whose comparisons run on
    ``seeds`` (world -> seeds; others the runner's), from ``base_seed`` (None: the runner's
    comparison seed) and in ``precision`` (world -> "float32" or "float64"; others the
    runner's). Runs are memoised in the runner; ``studies`` are the runner's."""

    def __init__(self, runner, layouts=None, seeds=None, precision=None, base_seed=None,
                 texts=None, tag=""):
        self.runner, self.layouts, self.seeds = runner, dict(layouts or {}), dict(seeds or {})
        self.texts, self.tag = dict(texts or {}), tag
        self.precision = dict(precision or {})
        self.base_seed = base_seed
        self.sizes = runner.sizes
        self.studies = runner.studies

    def _kw(self, scen, env_kw):
        kw = dict(env_kw or {})
        if scen in self.layouts:
            kw["variant"] = self.layouts[scen]
        if scen in self.texts:
            kw["layout"] = self.texts[scen]
        return kw

    def env(self, scen, **kw):
        return self.runner.env(scen, **self._kw(scen, kw))

    def seeds_for(self, scen):
        return self.seeds.get(scen, self.runner.seeds_for(scen))

    def grid(self, scen, method, epsilon, alpha, gamma, seeds, *, env_kw=None, **kw):
        if scen in self.precision:
            kw["precision"] = self.precision[scen]
        if self.base_seed is not None and kw.get("seed", COMPARISON_SEED) == COMPARISON_SEED:
            kw["seed"] = self.base_seed
        return self.runner.grid(scen, method, epsilon, alpha, gamma, seeds,
                                env_kw=self._kw(scen, env_kw), **kw)

    def one(self, scen, method, setting, seeds=None, *, env_kw=None, **kw):
        seeds = self.seeds_for(scen) if seeds is None else seeds
        if scen in self.layouts:  # the progress line names the layout
            kw["label"] = f"{kw.get('label', '')} [{self.layouts[scen]} layout]"
        if scen in self.texts:
            kw["label"] = f"{kw.get('label', '')} [{self.tag or 'sampled layout'}]"
        if scen in self.precision:
            kw["label"] = f"{kw.get('label', '')} [{self.precision[scen]}]"
            kw["precision"] = self.precision[scen]
        if self.base_seed is not None and kw.get("seed", COMPARISON_SEED) == COMPARISON_SEED:
            kw["seed"] = self.base_seed
        return self.runner.one(scen, method, setting, seeds, env_kw=self._kw(scen, env_kw), **kw)
