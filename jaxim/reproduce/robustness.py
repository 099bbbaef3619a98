"""Robustness of every verdict: the findings judged again on layouts sampled from the thesis's
text (every sentence it gives about a world kept, checked by BFS, everything it leaves open
drawn: jaxim.study.layouts), on twice the seeds drawn fresh (base seed :data:`FRESH_SEED`,
which no other run of the report uses), and in float32 (``Config.precision``: the report's runs
are float64, the precision of record; float32 rounds the learning arithmetic differently on the
same random stream), at the same compared settings (the parameter study is not re-run per
check: the settings stay the ones chosen on the default layouts).

The sampled layouts give each verdict a share (:class:`LayoutShare`: on how many of
``sizes.layouts`` layouts per world it holds, with its Wilson interval and n) and the kind of
layout where it fails (:func:`failing_kind`: the feature value the failing layouts share most
and the holding ones least). The seeds and float32 checks agree or not; the report names the
checks that differ, with the interval each differing check rests on.
"""

from __future__ import annotations

import dataclasses
from collections import Counter

import numpy as np

from .. import stats, thesis
from ..study import layouts as sampled
from ..plots import layouts as layout_plots
from .evidence import CheckRunner  # noqa: F401 (the checks' view of the runner)
from .findings import FINDINGS, Evidence, judge, short_label
from .verdicts import CONTRADICTED, INCONCLUSIVE, final_mean

#: Base seed of the seeds check: fresh streams, disjoint from the comparisons' (base seed
#: runner.COMPARISON_SEED) and the parameter study's (runner.STUDY_SEED) for up to 1,000,003
#: seeds each
#: (jaxim.sweep.agent_seeds: seed i of base b is b * 1,000,003 + i).
FRESH_SEED = 2


def checked_worlds(sizes) -> tuple:
    """The worlds the float32 and sampled-layout checks re-run: every world, or with
    ``sizes.trim`` (the quick report: fewer compiles) the first grid world only."""
    return ("gridworld",) if sizes.trim else tuple(thesis.SCENARIOS)


def checks(runner, sizes) -> list:
    """``[(short, description, CheckRunner)]``: twice the comparison seeds (``eval_seeds``) from
    the fresh base seed :data:`FRESH_SEED`, and float32 (:func:`checked_worlds`). The layouts
    are judged apart, by share (:func:`run_layouts`)."""
    worlds = checked_worlds(sizes)
    out = []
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


def failing_kind(features, holds) -> str:
    """The kind of layout where a verdict fails: over every (feature, value) of ``features``
    (one dict per layout) the one whose share among the failing layouts (``holds`` False) most
    exceeds its share among the holding ones (ties: more failing layouts, then the feature with
    fewer values, then the first), as ``"S row = 0 (3 of 3 failing, 2 of 17 holding)"``; ""
    when none fails or none holds."""
    holds = [bool(h) for h in holds]
    fail = [f for f, h in zip(features, holds) if not h]
    keep = [f for f, h in zip(features, holds) if h]
    if not fail or not keep:  # no contrast: nothing tells the failing kind apart
        return ""
    best, best_key = "", None
    for name in dict.fromkeys(k for f in features for k in f):
        values = list(dict.fromkeys(f.get(name) for f in features))
        for v in values:
            a = sum(f.get(name) == v for f in fail)
            b = sum(f.get(name) == v for f in keep)
            key = (a / len(fail) - (b / len(keep) if keep else 0.0), a, -len(values))
            if best_key is None or key > best_key:
                best_key = key
                best = f"{name} = {v} ({a} of {len(fail)} failing, {b} of {len(keep)} holding)"
    return best


def measure_of(j, name: str | None = None) -> tuple:
    """``(name, value)``: the measure of a judgement that the figure draws: the condition named
    ``name``, or (None) the one its verdict rests on most (the first contradicted, else the
    first inconclusive, else the first, as its primary interval); ``("", nan)`` without one."""
    cs = tuple(getattr(j, "conditions", ()))
    if name is not None:
        cs = tuple(c for c in cs if c.name == name)
    if not cs:
        return name or "", float("nan")
    c = next((c for o in (CONTRADICTED, INCONCLUSIVE) for c in cs if c.outcome == o), cs[0])
    return c.name, float(c.interval.value)


@dataclasses.dataclass(frozen=True)
class LayoutShare:
    """One verdict row on the sampled layouts: the report's verdict (``main``, on the thesis's
    layout), each layout's ``verdicts``, what each layout varies (``features``: one dict per
    layout, ``"world: feature"`` -> value), and the ``measure`` (name) of the row's first
    condition on each layout (``values``) and on the thesis's layout (``thesis_value``)."""

    main: str
    verdicts: tuple
    features: tuple
    measure: str = ""
    values: tuple = ()
    thesis_value: float = float("nan")

    @property
    def holds(self) -> tuple:
        return tuple(v == self.main for v in self.verdicts)

    @property
    def n(self) -> int:
        return len(self.verdicts)

    @property
    def interval(self) -> stats.Interval:
        """The share of layouts on which the verdict holds, with its Wilson interval."""
        return stats.wilson(sum(self.holds), self.n)

    @property
    def kind(self) -> str:
        return failing_kind(self.features, self.holds)

    def text(self) -> str:
        iv, k = self.interval, sum(self.holds)
        out = (f"layouts: holds on {k} of {self.n}, {iv.value:.2f} [{iv.low:.2f}, "
               f"{iv.high:.2f}] (Wilson, n = {self.n})")
        if k < self.n:
            out += f"; else {self.others()}, " + (f"most where {self.kind}" if k else
                                                  "on every layout")
        return out

    def others(self) -> str:
        """The other verdicts with their counts, most first (``"3 inconclusive, 1
        contradicted"``): a row that is only undecided on some layouts (their n is the
        comparison seeds') reads apart from one the layouts reverse."""
        counts = Counter(v for v in self.verdicts if v != self.main)
        return ", ".join(f"{n} {v}" for v, n in counts.most_common())


@dataclasses.dataclass
class Robustness:
    """Per finding and verdict row, each check's verdict (None: not re-run) and primary
    interval, the checks' descriptions, the seeds note, and the sampled layouts' shares
    (``layouts``: key -> label -> :class:`LayoutShare`, None where the row was not re-run) with
    the layouts themselves (``sampled``: world -> [jaxim.study.layouts.SampledLayout])."""

    verdicts: dict  # key -> label -> {check: verdict or None}
    described: dict  # check -> description
    seeds_note: list
    primaries: dict = dataclasses.field(default_factory=dict)  # key -> label -> {check: text}
    layouts: dict = dataclasses.field(default_factory=dict)
    sampled: dict = dataclasses.field(default_factory=dict)

    def cell(self, key: str, label: str, verdict: str) -> str:
        """The verdict table's *robust* cell of one row: the checks (:func:`robust_text`) and
        the layouts' share (:meth:`LayoutShare.text`)."""
        text = robust_text(verdict, self.verdicts[key][label])
        share = self.layouts.get(key, {}).get(label)
        return text if share is None else f"checks: {text}; {share.text()}"


def run_layouts(runner, settings, traps_study, sizes, results):
    """Every finding (but those read from the study's arrays) judged on each of
    ``sizes.layouts`` layouts per world of :func:`checked_worlds`, sampled from the thesis's
    sentences (jaxim.study.layouts, seed LAYOUT_SEED), at the compared settings: the i-th
    layout of every world at once. Returns ``({key: {label: LayoutShare or None}},
    {world: [SampledLayout]})``; a row none of whose worlds is sampled is None."""
    worlds = checked_worlds(sizes)
    lays = {w: sampled.sample(w, sizes.layouts) for w in worlds}
    main = {f.key: f for f in results}
    per = {f.key: {label: [] for label in main[f.key].judgements} for f in FINDINGS
           if f.key in main}
    for i in range(sizes.layouts):
        view = CheckRunner(runner, texts={w: lays[w][i].text for w in worlds},
                           tag=f"sampled layout {i + 1}")
        ev = Evidence(view, settings, traps_study, sizes)
        for f in FINDINGS:
            if f.key not in per or "grid" in f.sources or not set(f.worlds) & set(worlds):
                continue
            got = judge(f, ev).judgements
            feats = {f"{w}: {k}": v for w in f.worlds if w in lays
                     for k, v in lays[w][i].features.items()}
            for label, rows in per[f.key].items():
                if label in got:  # the measure the report's verdict rests on, on every layout
                    m = measure_of(main[f.key].judgements[label])[0]
                    rows.append((got[label].verdict, feats, measure_of(got[label], m)))
    out = {}
    for key, rows in per.items():
        out[key] = {}
        for label, got in rows.items():
            j = main[key].judgements[label]
            out[key][label] = None if not got else LayoutShare(
                j.verdict, tuple(g[0] for g in got), tuple(g[1] for g in got),
                measure_of(j)[0], tuple(g[2][1] for g in got), measure_of(j)[1])
    return out, lays


def run_robustness(runner, settings, traps_study, sizes, results, fig=None) -> Robustness:
    """Judge every finding (but F3c, F4b and F5d, which read the study's arrays) under each
    check and on the sampled layouts (:func:`run_layouts`); ``fig``: figure name -> path, where
    the measures across the layouts are drawn (None: not drawn)."""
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
    shares, lays = run_layouts(runner, settings, traps_study, sizes, results)
    rob = Robustness(out, described, _seeds_note(runner, settings, sizes), prim, shares, lays)
    if fig is not None:
        layout_plots.measures_across_layouts(layout_panels(results, rob), fig(LAYOUTS_FIGURE))
    return rob


#: The file name of the figure of each finding's measure across the sampled layouts.
LAYOUTS_FIGURE = "layouts_measures.png"


def layout_panels(results, rob: Robustness) -> list:
    """One panel per finding re-run on the sampled layouts, its first row's:
    ``(title, measure, values per layout, holds per layout, the thesis layout's value)``."""
    panels = []
    for f in results:
        rows = [(label, s) for label, s in rob.layouts.get(f.key, {}).items() if s is not None]
        if rows:
            label, s = rows[0]
            panels.append((f"{f.key} ({short_label(label)})", s.measure, s.values, s.holds,
                           s.thesis_value))
    return panels


def layouts_section(rob: Robustness) -> list:
    """The report's lines on the sampled layouts: how they were drawn, what each world's vary,
    and the figure."""
    if not rob.sampled:
        return []
    n = len(next(iter(rob.sampled.values())))
    L = [f"**Sampled layouts.** Every finding (but those read from the parameter study's "
         f"arrays) is judged again on {n} layouts per world ({', '.join(rob.sampled)}), drawn "
         "from the thesis's sentences (`jaxim.study.layouts`, seed "
         f"{sampled.LAYOUT_SEED}: every sentence kept, each checked by BFS; docs/design.md "
         "§2.5), at the compared settings, the i-th layout of every world together. The "
         "*robust* column gives the share of layouts on which the report's verdict holds, "
         "with its Wilson interval and n, and, where it fails, the feature value the failing "
         "layouts share most and the holding ones least. What the layouts vary:", ""]
    for w, lays in rob.sampled.items():
        names = list(dict.fromkeys(k for lay in lays for k in lay.features))
        varied = [k for k in names if len({str(lay.features.get(k)) for lay in lays}) > 1]
        L.append(f"- {w}: " + (", ".join(varied) or "nothing (one layout)"))
    return L + ["", f"![measures across the sampled layouts](figures/{LAYOUTS_FIGURE})", ""]


def robust_text(main_verdict: str, per_check: dict) -> str:
    """The verdict table's *robust* cell: "yes" if every check that ran agrees, else the
    checks that differ and what they say."""
    ran = {k: v for k, v in per_check.items() if v is not None}
    if not ran:
        return "not re-run (study arrays)"
    differ = [f"{k}: {v}" for k, v in ran.items() if v != main_verdict]
    return "yes" if not differ else "no — " + "; ".join(differ)


def differing(findings, rob: Robustness, brief: bool = False) -> dict:
    """Per check, the verdicts it changes: ``{check: ["F2c (label): main -> other (the check's
    primary interval; the report's)", ...]}``, in finding order, so that the numbers behind a
    changed verdict are printed (float32's where they differ from float64's); a check that
    changes none maps to []. ``brief``: each row's short label and no intervals (the
    summary's)."""
    out = {k: [] for k in rob.described}
    for f in findings:
        for label, j in f.judgements.items():
            for k, v in rob.verdicts[f.key][label].items():
                if v is not None and v != j.verdict:
                    p = None if brief else rob.primaries.get(f.key, {}).get(label, {}).get(k)
                    out.setdefault(k, []).append(
                        f"{f.key} ({short_label(label) if brief else label}): {j.verdict} → {v}"
                        + (f" ({k}: {p}; the report's: {j.primary})" if p else ""))
    return out


def _seeds_note(runner, settings, sizes) -> list:
    """The smallest paired difference of final return the doubled seeds detect (80% power,
    5% two-sided), per world at the thesis's settings: SARSA against each other method."""
    lines = []
    for scen in thesis.SCENARIOS:
        ms = thesis.scenario(scen).methods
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
