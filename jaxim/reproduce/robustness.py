"""Robustness of every verdict: the findings judged again on other layout reconstructions
(jaxim.envs.variants), on twice the seeds drawn fresh (base seed :data:`FRESH_SEED`, which no
other run of the report uses), and in float32 (``Config.precision``: the report's runs are
float64, the precision of record; float32 rounds the learning arithmetic differently on the
same random stream), at the same compared settings (the parameter study is not re-run per
check: the settings stay the ones chosen on the default layouts).

A verdict is *robust* when every check gives the same verdict; otherwise the report names the
checks that differ, with the interval each differing check rests on.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from .. import stats, thesis
from ..envs import variants
from .findings import FINDINGS, Evidence, judge
from .runner import COMPARISON_SEED
from .verdicts import final_mean

#: Base seed of the seeds check: fresh streams, disjoint from the comparisons' (base seed
#: runner.COMPARISON_SEED) and the parameter study's (runner.STUDY_SEED) for up to 1,000,003
#: seeds each
#: (jaxim.sweep.agent_seeds: seed i of base b is b * 1,000,003 + i).
FRESH_SEED = 2


class CheckRunner:
    """A view of a :class:`~jaxim.reproduce.runner.Runner` whose worlds are the variants in
    ``layouts`` (world -> variant name; others the default) and whose comparisons run on
    ``seeds`` (world -> seeds; others the runner's), from ``base_seed`` (None: the runner's
    comparison seed) and in ``precision`` (world -> "float32" or "float64"; others the
    runner's). Runs are memoised in the runner; ``studies`` are the runner's."""

    def __init__(self, runner, layouts=None, seeds=None, precision=None, base_seed=None):
        self.runner, self.layouts, self.seeds = runner, dict(layouts or {}), dict(seeds or {})
        self.precision = dict(precision or {})
        self.base_seed = base_seed
        self.sizes = runner.sizes
        self.studies = runner.studies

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
        if self.base_seed is not None and kw.get("seed", COMPARISON_SEED) == COMPARISON_SEED:
            kw["seed"] = self.base_seed
        return self.runner.grid(scen, method, epsilon, alpha, gamma, seeds,
                                env_kw=self._kw(scen, env_kw), **kw)

    def one(self, scen, method, setting, seeds=None, *, env_kw=None, **kw):
        seeds = self.seeds_for(scen) if seeds is None else seeds
        if scen in self.layouts:  # the progress line names the layout
            kw["label"] = f"{kw.get('label', '')} [{self.layouts[scen]} layout]"
        if scen in self.precision:
            kw["label"] = f"{kw.get('label', '')} [{self.precision[scen]}]"
            kw["precision"] = self.precision[scen]
        if self.base_seed is not None and kw.get("seed", COMPARISON_SEED) == COMPARISON_SEED:
            kw["seed"] = self.base_seed
        return self.runner.one(scen, method, setting, seeds, env_kw=self._kw(scen, env_kw), **kw)


def checks(runner, sizes) -> list:
    """``[(short, description, CheckRunner)]``: each layout variant (the i-th of every world at
    once; with ``sizes.trim`` only the first grid world's first, to keep --quick's compiles
    few), twice the comparison seeds (``eval_seeds``) from the fresh base seed
    :data:`FRESH_SEED`, and float32 (with ``trim`` on the first grid world only)."""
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
    out.append((f"{n} fresh seeds", f"{n} seeds ({seeds['market']} on the market) from base "
                f"seed {FRESH_SEED}, which no other run of the report uses: an independent "
                "replication", CheckRunner(runner, seeds=seeds, base_seed=FRESH_SEED)))
    out.append(("float32", "float32 on " + ", ".join(worlds) + " (Q, returns, intrinsic "
                "rewards and per-agent numbers in float32, the report's being float64; the "
                "same random stream, so the runs differ from the report's only through "
                "rounding)", CheckRunner(runner, precision=dict.fromkeys(worlds, "float32"))))
    return out


@dataclasses.dataclass
class Robustness:
    """Per finding and verdict row, each check's verdict (None: not re-run) and primary
    interval, the checks' descriptions, and the seeds note."""

    verdicts: dict  # key -> label -> {check: verdict or None}
    described: dict  # check -> description
    seeds_note: list
    primaries: dict = dataclasses.field(default_factory=dict)  # key -> label -> {check: text}


def run_robustness(runner, settings, traps_study, sizes, results) -> Robustness:
    """Judge every finding (but F3c, which reads the study's arrays) under each check."""
    out = {f.key: {label: {} for label in f.judgements} for f in results}
    prim = {f.key: {label: {} for label in f.judgements} for f in results}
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
                if label in got:
                    prim[f.key][label][short] = got[label].primary
    return Robustness(out, described, _seeds_note(runner, settings, sizes), prim)


def robust_text(main_verdict: str, per_check: dict) -> str:
    """The verdict table's *robust* cell: "yes" if every check that ran agrees, else the
    checks that differ and what they say."""
    ran = {k: v for k, v in per_check.items() if v is not None}
    if not ran:
        return "not re-run (study arrays)"
    differ = [f"{k}: {v}" for k, v in ran.items() if v != main_verdict]
    return "yes" if not differ else "no — " + "; ".join(differ)


def differing(findings, rob: Robustness) -> dict:
    """Per check, the verdicts it changes: ``{check: ["F2c (label): main -> other (the check's
    primary interval; the report's)", ...]}``, in finding order, so that the numbers behind a
    changed verdict are printed (float32's where they differ from float64's); a check that
    changes none maps to []."""
    out = {k: [] for k in rob.described}
    for f in findings:
        for label, j in f.judgements.items():
            for k, v in rob.verdicts[f.key][label].items():
                if v is not None and v != j.verdict:
                    p = rob.primaries.get(f.key, {}).get(label, {}).get(k)
                    out.setdefault(k, []).append(
                        f"{f.key} ({label}): {j.verdict} → {v}"
                        + (f" ({k}: {p}; the report's: {j.primary})" if p else ""))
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
                                     seed=FRESH_SEED, label="robustness seeds").returns)
        sds = []
        for m in ms[1:]:
            other = final_mean(runner.one(scen, m, settings[scen]["thesis"][m], n,
                                          seed=FRESH_SEED, label="robustness seeds").returns)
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
