"""Robustness of every verdict: the findings judged again on other layout reconstructions
(jaxim.envs.variants), on twice the seeds, and with float64 Q tables (``Config.precision``: the
learning arithmetic in float64, the random stream the same), at the same compared settings (the
parameter study is not re-run per check: the settings stay the ones chosen on the default
layouts in float32).

A verdict is *robust* when every check gives the same verdict; otherwise the report names the
checks that differ.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from .. import stats, thesis
from ..envs import variants
from .findings import FINDINGS, Evidence, judge
from .verdicts import final_mean


class CheckRunner:
    """A view of a :class:`~jaxim.reproduce.runner.Runner` whose worlds are the variants in
    ``layouts`` (world -> variant name; others the default) and whose comparisons run on
    ``seeds`` (world -> seeds; others the runner's) and in ``precision`` (world -> "float64";
    others float32). Runs are memoised in the runner."""

    def __init__(self, runner, layouts=None, seeds=None, precision=None):
        self.runner, self.layouts, self.seeds = runner, dict(layouts or {}), dict(seeds or {})
        self.precision = dict(precision or {})
        self.sizes = runner.sizes

    def _kw(self, scen, env_kw):
        kw = dict(env_kw or {})
        if scen in self.layouts:
            kw["variant"] = self.layouts[scen]
        return kw

    def env(self, scen, **kw):
        return self.runner.env(scen, **self._kw(scen, kw))

    def seeds_for(self, scen):
        return self.seeds.get(scen, self.runner.seeds_for(scen))

    def grid(self, scen, method, epsilon, alpha, gamma, seeds, *, env_kw=None, **kw):
        if scen in self.precision:
            kw["precision"] = self.precision[scen]
        return self.runner.grid(scen, method, epsilon, alpha, gamma, seeds,
                                env_kw=self._kw(scen, env_kw), **kw)

    def one(self, scen, method, setting, seeds=None, *, env_kw=None, **kw):
        seeds = self.seeds_for(scen) if seeds is None else seeds
        if scen in self.layouts:  # the progress line names the layout
            kw["label"] = f"{kw.get('label', '')} [{self.layouts[scen]} layout]"
        if scen in self.precision:
            kw["label"] = f"{kw.get('label', '')} [{self.precision[scen]}]"
            kw["precision"] = self.precision[scen]
        return self.runner.one(scen, method, setting, seeds, env_kw=self._kw(scen, env_kw), **kw)


def checks(runner, sizes) -> list:
    """``[(name, CheckRunner)]``: each layout variant (the i-th of every world at once; with
    ``sizes.trim`` only the first grid world's first, to keep --quick's compiles few), and
    twice the comparison seeds (``eval_seeds``), and float64 Q tables (with ``trim`` on the first
    grid world only)."""
    worlds = ("gridworld",) if sizes.trim else thesis.SCENARIOS
    count = 1 if sizes.trim else max(len(variants.names(w)) for w in worlds)
    out = []
    for i in range(count):
        lay = {w: variants.names(w)[i] for w in worlds if i < len(variants.names(w))}
        name = "layouts " + ", ".join(f"{w} {v}" for w, v in lay.items())
        out.append((f"layouts #{i + 1}", name, CheckRunner(runner, layouts=lay)))
    seeds = {w: 2 * runner.seeds_for(w) for w in thesis.SCENARIOS}
    other = {n for w, n in seeds.items() if w != "market"}
    n = f"{other.pop()}" if len(other) == 1 else "twice the"
    out.append((f"{n} seeds", f"{n} seeds ({seeds['market']} on the market)",
                CheckRunner(runner, seeds=seeds)))
    out.append(("float64", "float64 Q tables on " + ", ".join(worlds) + " (Q, returns, "
                "intrinsic rewards and per-agent numbers in float64; the same random stream, so "
                "the runs differ from the report's only through rounding)",
                CheckRunner(runner, precision=dict.fromkeys(worlds, "float64"))))
    return out


@dataclasses.dataclass
class Robustness:
    """Per finding and verdict row, each check's verdict (None: not re-run), the checks'
    descriptions, and the seeds note."""

    verdicts: dict  # key -> label -> {check: verdict or None}
    described: dict  # check -> description
    seeds_note: list


def run_robustness(runner, settings, traps_study, sizes, results) -> Robustness:
    """Judge every finding (but F3c, which reads the study's arrays) under each check."""
    out = {f.key: {label: {} for label in f.judgements} for f in results}
    described = {}
    for short, desc, view in checks(runner, sizes):
        described[short] = desc
        ev = Evidence(view, settings, traps_study, sizes)
        for f in FINDINGS:
            rows = out[f.key]
            if "grid" in f.sources:
                for label in rows:
                    rows[label][short] = None
                continue
            got = judge(f, ev).judgements
            for label in rows:
                rows[label][short] = got[label].verdict if label in got else None
    return Robustness(out, described, _seeds_note(runner, settings, sizes))


def robust_text(main_verdict: str, per_check: dict) -> str:
    """The verdict table's *robust* cell: "yes" if every check that ran agrees, else the
    checks that differ and what they say."""
    ran = {k: v for k, v in per_check.items() if v is not None}
    if not ran:
        return "not re-run (study arrays)"
    differ = [f"{k}: {v}" for k, v in ran.items() if v != main_verdict]
    return "yes" if not differ else "no — " + "; ".join(differ)


def differing(findings, rob: Robustness) -> dict:
    """Per check, the verdicts it changes: ``{check: ["F2c (label): main -> other", ...]}``,
    in finding order; a check that changes none maps to []."""
    out = {k: [] for k in rob.described}
    for f in findings:
        for label, j in f.judgements.items():
            for k, v in rob.verdicts[f.key][label].items():
                if v is not None and v != j.verdict:
                    out.setdefault(k, []).append(f"{f.key} ({label}): {j.verdict} → {v}")
    return out


def _seeds_note(runner, settings, sizes) -> list:
    """The smallest paired difference of final return the doubled seeds detect (80% power,
    5% two-sided), per world at the thesis's settings: SARSA against each other method."""
    lines = []
    for scen in thesis.SCENARIOS:
        ms = thesis.METHODS_BY_SCENARIO[scen]
        if len(ms) < 2:
            continue
        n = 2 * runner.seeds_for(scen)
        base = final_mean(runner.one(scen, "sarsa", settings[scen]["thesis"]["sarsa"], n,
                                     label="robustness seeds").returns)
        sds = []
        for m in ms[1:]:
            other = final_mean(runner.one(scen, m, settings[scen]["thesis"][m], n,
                                          label="robustness seeds").returns)
            sd = float(np.std(other - base, ddof=1))
            if sd > 0:  # identical runs (one setting for several methods) say nothing
                sds.append(sd)
        if not sds:
            lines.append(f"- {scen}: n = {n} paired runs; every pair with SARSA has the same "
                         "final return in every run (identical runs or no variation)")
            continue
        sd = float(np.median(sds))
        lines.append(f"- {scen}: n = {n} paired runs, median sd of the paired differences "
                     f"{sd:.2f} → smallest detectable difference in final return "
                     f"{stats.detectable_difference(sd, n):.2f} (at n = {n // 2}: "
                     f"{stats.detectable_difference(sd, n // 2):.2f})")
    return lines
