"""Two report sections that judge the settings and the methods as a whole rather than one claim.

* :func:`picks_section`: every world's chosen ("study") setting beside the thesis's published
  one, on the thesis's own measures (final return, final steps, time-outs, relocations), on the
  comparison seeds (fresh: the study ran on other seeds), paired by seed; and the chosen cell's
  criterion score on those fresh seeds beside its study score (the winner's curse).
* :func:`aggregate_section`: across worlds, the IQM of each method's normalised final return
  with stratified bootstrap intervals, the probability of improvement of every pair with
  Holm-corrected decisions, and performance profiles (jaxim.stats).
"""

from __future__ import annotations

import numpy as np

from .. import stats, thesis
from ..plots import report as report_plots
from ..stats import fraction_interval
from ..study.spec import scheduled_epsilon
from ..study.select import converged_runs, criterion, episode_optimum, rank_settings, run_scores
from .figures import WORLD
from .robustness import run_robustness
from .runner import COMPARISON_SEED, STUDY_SEED
from .verdicts import (exploited_relocations, final_mean, interval, itext, return_bounds,
                       steps_interval)

#: The worlds the aggregate pools (the first grid world has SARSA only).
AGGREGATE_WORLDS = ("two-goals", "traps", "relocating", "market")
#: Thresholds of the performance profile (normalised final return).
PROFILE_TAUS = np.linspace(-0.2, 1.0, 61)

#: name -> (per-run values of Results and world, interval function, better direction)
#: measure -> (per-run values of a result, their interval given the world, +1 higher is better)
MEASURES = {
    "final return": (lambda r, e: final_mean(r.returns),
                     lambda x, e: interval(x, bounds=return_bounds(e)), +1),
    "final steps": (lambda r, e: final_mean(r.steps), lambda x, e: steps_interval(x), -1),
    "final time-outs": (lambda r, e: final_mean(r.terminal < 0),
                        lambda x, e: interval(x, unit=True), -1),
    "relocations": (lambda r, e: exploited_relocations(r.relocations),
                    lambda x, e: interval(x), +1),
    "converged": (lambda r, e: converged_runs(r.steps, r.terminal, episode_optimum(
        e, r.terminal, getattr(r, "target_cell", None))).astype(float),
                  lambda x, e: fraction_interval(x > 0), +1),
}


def _measures(env):
    return [k for k in MEASURES if k != "relocations" or env.relocate_every]


def table_setting(s, method) -> str:
    """A report table's cell for a setting ``(epsilon, alpha, gamma, ...)``: ``0.01, 0.5, 1``,
    with ``schedule`` for the epsilon of a method that follows TDE's schedule."""
    return ("schedule" if scheduled_epsilon(method) else f"{s[0]:g}") + f", {s[1]:g}, {s[2]:g}"


#: A second criterion whose picks the table shows beside the default's (jaxim.study.select).
ALTERNATIVE = "efficient-return"
#: How the table's text describes the criteria it names.
CRITERION_TEXT = {
    "efficient-rate": "the final return times the ratio of the optimal steps of what was "
                      "reached to all steps spent, time-outs included",
    "efficient-return": "the mean over final episodes of each episode's return times "
                        "min(1, optimum / steps), so a time-out costs one episode's score"}


def _study(runner, sizes, settings, scen, m):
    """The parameter study (GridResult) of ``m`` on ``scen`` that chose its setting, if it ran
    in this process (not read from results/), else None."""
    res = runner.studies.get(scen)
    return None if res is None else res.grids.get(m)


def _top(g, env, name=None):
    """The best cell of a study under criterion ``name``: ``(setting, score Interval)``."""
    top = rank_settings(g, env, name, top=1)[0]
    s = top["setting"]
    return ((s["epsilon"], s["alpha"], s["gamma"], name or "study"),
            stats.Interval(top["score"], top["score"] - top["score_ci95"],
                           top["score"] + top["score_ci95"], top["runs"]))


def is_worse(d: stats.Interval, sign: int) -> bool:
    """Whether a paired difference lies on the worse side of 0 (``sign``: +1 where more is
    better); a constant difference (no variation) by its sign."""
    if d.constant:
        return bool(d.value * sign < 0)
    return bool(d.high < 0) if sign > 0 else bool(d.low > 0)


def is_better(d: stats.Interval, sign: int) -> bool:
    """Whether a paired difference lies on the better side of 0 (the mirror of
    :func:`is_worse`)."""
    return is_worse(d, -sign)


#: Non-inferiority margins: how much worse than the thesis's setting a pick may be on each
#: measure and still count as "at least as good". Final return: 5% of the world's largest
#: terminal reward; final steps: 10% of the thesis's setting's mean final steps; time-outs: 2
#: points of the final episodes; relocations: 1 (the thesis counts 19 as "the optimum");
#: converged seeds: 10 points.
MARGINS = {"final return": ("reward", 0.05), "final steps": ("thesis", 0.10),
           "final time-outs": ("abs", 0.02), "relocations": ("abs", 1.0),
           "converged": ("abs", 0.10)}


def margin(name, env, thesis_values) -> float:
    """The non-inferiority margin of measure ``name`` (:data:`MARGINS`) in its own units, for
    world ``env`` and the thesis's setting's per-run values ``thesis_values``."""
    kind, m = MARGINS[name]
    if kind == "reward":
        return m * float(np.max(env.terminal_rewards))
    if kind == "thesis":
        return m * abs(float(np.mean(thesis_values)))
    return m


def worse_allowed(d: stats.Interval, sign: int) -> float:
    """How much worse than the thesis a paired difference ``d`` still allows: the bound on the
    worse side of 0, as a positive amount (0 if the whole interval is on the better side)."""
    bound = (d.value if d.constant else d.low) if sign > 0 else (
        d.value if d.constant else d.high)
    return max(0.0, -bound if sign > 0 else bound)


def _verdict(diffs, crit=None, margins=None):
    """"at least as good on every measure" (within each measure's non-inferiority margin of
    ``margins``, name -> margin; None: a margin of 0), or the measures on which the pick is worse
    (interval beyond 0 on the worse side) and those on which it is undecided (the interval
    allows more than the margin worse: by how much) and, as the reason the criterion still
    preferred it, those on which it is better. ``crit``: (name, paired difference of the
    criterion's score on the same seeds), named where no thesis measure is better: then the
    criterion alone preferred the pick, or (its difference inside its interval too) nothing did
    on fresh seeds, the winner's curse of the study."""
    margins = margins or {}
    worse = [f"{k} {itext(d, 1)}" for k, (d, sign) in diffs.items() if is_worse(d, sign)]
    open_ = [f"{k} {itext(d, 1)} allows up to {worse_allowed(d, sign):.2f} worse (margin "
             f"{margins.get(k, 0.0):.2f})" for k, (d, sign) in diffs.items()
             if not is_worse(d, sign) and 0.0 < worse_allowed(d, sign) >= margins.get(k, 0.0)]
    if not worse and not open_:
        return ("at least as good on every measure" + (" (within its non-inferiority margin)"
                                                       if margins else ""))
    better = [f"{k} {itext(d, 1)}" for k, (d, sign) in diffs.items() if is_better(d, sign)]
    head = ("**worse**: " + "; ".join(worse) if worse else "") + (
        ("; " if worse else "") + "**undecided**: " + "; ".join(open_) if open_ else "")
    if better:
        why = "; ".join(better)
    elif crit is None:
        why = "no measure better beyond its interval"
    elif is_better(crit[1], +1):
        why = (f"no measure better beyond its interval; only the criterion's score, "
               f"{crit[0]} {itext(crit[1], 2)}")
    else:
        why = (f"nothing: no measure better beyond its interval, nor the criterion's score "
               f"({crit[0]} {itext(crit[1], 2)}), so the study's pick does not hold on fresh "
               f"seeds (the winner's curse)")
    return head + " — traded for: " + why


def picks_section(runner, settings, sizes) -> list:
    """Markdown lines: per world and method, the thesis's setting and the chosen one on the
    thesis's measures and the criterion, the paired differences, and which is worse where."""
    crit = criterion(None).name
    L = ["Each world's chosen setting (the parameter study's best under the default criterion, "
         f"`{crit}`: {CRITERION_TEXT[crit]}) beside the thesis's published setting, on the comparison seeds (base seed "
         f"{COMPARISON_SEED}; the study ran on base seed {STUDY_SEED}, so these are fresh seeds), "
         "on the thesis's own measures over the last 20% of episodes, and the fraction of "
         "converged seeds (jaxim.study.select's convergence test, Wilson interval). "
         "Differences are chosen "
         "minus thesis, paired by seed; a difference whose 95% interval lies on the worse side "
         "of 0 is named in the last column as worse, and one whose interval still allows more "
         "than the measure's non-inferiority margin worse as undecided, with how much worse it "
         "allows (margins: final return 5% of the world's largest reward, final steps 10% of "
         "the thesis's setting's, time-outs 0.02, relocations 1, converged seeds 0.10); only a "
         "pick within every margin is \"at least as good\". *criterion* columns: the chosen "
         "cell's score in the "
         "study and on the fresh seeds (a drop is the winner's curse of picking the best of many "
         f"noisy cells). Where the study ran here, the pick of a second criterion, `{ALTERNATIVE}` "
         f"({CRITERION_TEXT[ALTERNATIVE]}), is shown beside it when it differs. Where a pick is "
         "worse on a measure, the verdict also names the measures on which it is better: the "
         "trade the criterion made; where none is, the criterion's own score on the same fresh "
         "seeds, paired: better, the criterion alone preferred the pick; not better, the pick "
         "was the study's luck (the winner's curse).", ""]
    for scen in thesis.SCENARIOS:
        env = runner.env(scen)
        names = _measures(env)
        head = (["method", "setting (ε, α, γ)"] + names + ["criterion: study", "criterion: fresh",
                                                         "− thesis (paired)", "verdict"])
        L += [f"**{WORLD[scen]}** ({runner.seeds_for(scen)} seeds)", "",
              "| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
        for m in thesis.scenario(scen).methods:
            th, st = settings[scen]["thesis"][m], settings[scen]["study"][m]
            g = _study(runner, sizes, settings, scen, m)
            rows = [("thesis", th, ""), ("chosen", st,
                                         "from results/" if g is None else itext(_top(g, env)[1]))]
            if g is not None:
                alt, alt_score = _top(g, env, ALTERNATIVE)
                if _same(alt, st, m):
                    rows[1] = ("chosen", st, rows[1][2] + f" ({ALTERNATIVE} picks the same)")
                else:
                    rows.append((f"{ALTERNATIVE}'s pick", alt, f"{ALTERNATIVE} {itext(alt_score)}"))
            r_th = runner.one(scen, m, th, label="thesis")
            for label, s_, study_text in rows:
                L.append(_row(runner, env, scen, m, names, label, s_, study_text, th, r_th))
        L.append("")
    return L


def _same(a, b, method) -> bool:
    return tuple(a[1:3]) == tuple(b[1:3]) and (scheduled_epsilon(method) or a[0] == b[0])


def _row(runner, env, scen, m, names, label, s, study_text, th, r_th) -> str:
    """One table row: the measures of setting ``s`` on the comparison seeds and, for a pick,
    its paired differences to the thesis's runs ``r_th`` and the verdict."""
    res = r_th if label == "thesis" else runner.one(scen, m, s, label=label)
    vals = [MEASURES[k][1](MEASURES[k][0](res, env), env) for k in names]
    # the criterion that picked the row's setting, scored on the comparison seeds (not the study's)
    name = ALTERNATIVE if label.startswith(ALTERNATIVE) else criterion(None).name
    score, _ = run_scores(res, env, name)
    cells = [f"{m.upper()} {label}", table_setting(s, m)] + [
        itext(v, 1 if k == "final steps" else 2) for k, v in zip(names, vals)]
    alt = f"{name} " if name == ALTERNATIVE else ""
    cells += [study_text, alt + itext(interval(score, bounds=return_bounds(env)))]
    if label == "thesis":
        cells += ["", ""]
    elif _same(s, th, m):
        cells += ["same setting", "same setting"]
    else:
        diffs = {k: (stats.paired_difference(MEASURES[k][0](res, env), MEASURES[k][0](r_th, env)),
                     MEASURES[k][2]) for k in names}
        crit = (name, stats.paired_difference(score, run_scores(r_th, env, name)[0]))
        margins = {k: margin(k, env, MEASURES[k][0](r_th, env)) for k in names}
        cells += ["; ".join(f"{k} {itext(d, 1)}" for k, (d, _) in diffs.items()),
                  _verdict(diffs, crit, margins)]
    return "| " + " | ".join(cells) + " |"


def normalised(runner, scen, res):
    """Per run, the final return over the world's largest terminal reward (0: nothing, 1: the
    richest terminal every episode without a wall bump)."""
    env = runner.env(scen)
    return stats.final_scores(res, float(np.max(env.terminal_rewards)),
                              window=thesis.final_window(res.returns.shape[-1]))


def aggregate_section(runner, settings, sizes, fig) -> list:
    """Markdown lines and the performance-profile figure: IQM per method across
    :data:`AGGREGATE_WORLDS`, probability of improvement per pair (Holm), at the thesis's and
    at the chosen settings."""
    methods = thesis.THESIS_METHODS
    L = ["Normalised final return: per run, the mean external return of the last 20% of "
         "episodes divided by the world's largest terminal reward (two goals 100, traps 100, "
         "relocating 10, market 100). Across the worlds "
         f"{', '.join(AGGREGATE_WORLDS)}, each weighted equally whatever its number of runs: the "
         "interquartile mean (IQM) per method with a "
         f"stratified bootstrap 95% interval ({stats.BOOTSTRAP_REPS} resamples, runs resampled "
         "within each world), and for every pair of methods the probability of improvement "
         "P(X > Y) (the chance that a run of X beats a run of Y in the same world, averaged over "
         "worlds) with its stratified bootstrap interval and a bootstrap p-value for P = 0.5; "
         f"decisions are Holm-corrected over the {len(methods) * (len(methods) - 1) // 2} pairs "
         "at family-wise level 0.05 (Agarwal et al. 2021), and a decided P counts as better or "
         f"worse only when it lies at least {stats.MIN_EFFECT:g} from 0.5 (the bound of a small "
         "effect for Vargha and Delaney's A), else negligible.", ""]
    panels, estimates = [], []
    for src in ("thesis", "study"):
        scores = {m: {w: normalised(runner, w, runner.one(w, m, settings[w][src][m], label=src))
                      for w in AGGREGATE_WORLDS} for m in methods}
        L += [f"**{src} settings.**", "", "| method | IQM of normalised final return |",
              "|---|---|"]
        iqm = {m: stats.aggregate_iqm(scores[m]) for m in methods}
        estimates.append(iqm)
        L += [f"| {m.upper()} | {itext(iqm[m])} |" for m in methods]
        L += ["", "| X | Y | P(X > Y) [95% CI] | p (P = 0.5) | decision (Holm, smallest effect) |",
              "|---|---|---|---|---|"]
        for row in stats.improvement_table(scores):
            d = {"better": "X better", "worse": "Y better"}.get(row["effect"], row["effect"])
            L.append(f"| {row['x'].upper()} | {row['y'].upper()} | {itext(row['poi'])} | "
                     f"{row['p']:.4f} | {d} |")
        L.append("")
        runs = sum(len(v) for v in scores[methods[0]].values())
        panels.append((f"{src} settings ({runs} runs per method)", PROFILE_TAUS,
                       {m: stats.performance_profile(scores[m], PROFILE_TAUS) for m in methods}))
    report_plots.performance_profiles(
        panels, "performance profiles over " + ", ".join(AGGREGATE_WORLDS) + " (each world "
        "weighted equally)", fig("aggregate_profiles.png"), estimates=estimates)
    return L + ["![performance profiles](figures/aggregate_profiles.png)", ""]


def run_evidence(runner, settings, traps_study, sizes, findings, fig) -> dict:
    """The report's sections beyond the findings: the chosen settings against the thesis's,
    the aggregate across worlds and the robustness checks (jaxim.reproduce.robustness)."""
    return {"picks": picks_section(runner, settings, sizes),
            "aggregate": aggregate_section(runner, settings, sizes, fig),
            "robustness": run_robustness(runner, settings, traps_study, sizes, findings, fig)}
