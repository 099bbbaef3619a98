"""The verdict rules: pure functions from result arrays to a :class:`Judgement`.

Each rule's docstring is printed in the report as its rule, so it states every condition and
threshold. Rules that compare methods (or settings) take per-run arrays of runs on the same
seeds and hold only where the paired difference's 95% interval excludes 0
(:func:`jaxim.stats.paired_difference`); absolute claims use Student-t means over runs, fractions
of runs Wilson intervals, each printed with its n.
"""

from __future__ import annotations

import numpy as np

from .. import thesis
from ..stats import fraction_interval, paired_difference
from .verdicts import (NOT, PARTLY, REPRODUCED, Judgement, best_cell, best_cells, bootstrap_ci,
                       cell_means, combine, final_mean, fmt_ci_ep, fmt_ep, grade, interval, itext,
                       run_settle, settle_episode, steps_interval, trailing_mean, yes)


def rule_gridworld(steps, optimum: int, conv_by: int = 60, factor: float = 1.5,
                   extra_max: int = 6) -> Judgement:
    """F1. Convergence episode: the first episode from which the mean-over-runs steps curve stays
    within ``factor`` x its final level (mean of the last 20%); bootstrap CI over runs. Final path:
    median over runs of each run's median steps in the last 20%. Reproduced if it converges by
    episode ``conv_by`` (the thesis: ~30, allowed up to 2x) and the final path is longer than the
    optimum by 1 to ``extra_max`` steps (the thesis: 22 vs 19); partly if one of the two."""
    steps = np.asarray(steps, float)
    k = thesis.final_window(steps.shape[1])

    def conv(s):
        curve = s.mean(axis=0)
        return settle_episode(curve <= factor * curve[-k:].mean())

    c = conv(steps)
    ci = bootstrap_ci(conv, steps)
    final_median = float(np.median(np.median(steps[:, -k:], axis=1)))
    conv_ok = c is not None and c <= conv_by
    path_ok = optimum < final_median <= optimum + extra_max
    lines = [f"convergence episode (mean steps stay within {factor}x of the final level): "
             f"**{fmt_ep(c)}** (n = {steps.shape[0]}; bootstrap 95% CI {fmt_ci_ep(ci)})",
             f"final steps (last {k} episodes): median {final_median:.1f} (optimum {optimum}); "
             f"mean {itext(steps_interval(final_mean(steps)), 1)} (bootstrap)"]
    reason = (f"converges by episode {fmt_ep(c)} ({'<=' if conv_ok else 'not <='} {conv_by}); "
              f"final median path {final_median:.1f} vs optimum {optimum} "
              f"({'within' if path_ok else 'outside'} +1..+{extra_max})")
    return Judgement(grade(conv_ok and path_ok, conv_ok or path_ok), reason, lines,
                     f"convergence episode {fmt_ep(c)} (n = {steps.shape[0]}; bootstrap "
                     f"{fmt_ci_ep(ci)})")


def rule_converges_to(fractions: dict, target: str, threshold: float = 0.8,
                      partial: float = 0.5) -> Judgement:
    """'Method m converges to target': per run, the fraction of the last 20% of episodes ending
    at the target; a method reproduces if the mean over runs >= ``threshold``, partly if >=
    ``partial``; the finding combines its methods (all -> reproduced, none -> not)."""
    lines, vs, parts, ivs = [], [], [], {}
    for m, f in fractions.items():
        iv = ivs[m] = interval(f, unit=True)
        vs.append(grade(iv.value >= threshold, iv.value >= partial))
        lines.append(f"{m.upper()}: fraction of the last 20% of episodes ending at {target} "
                     f"**{itext(iv)}**")
        parts.append(f"{m.upper()} {iv.value:.2f}")
    worst = min(ivs, key=lambda m: ivs[m].value)
    return Judgement(combine(vs), f"{', '.join(parts)} (threshold {threshold}, partly from "
                                  f"{partial})", lines,
                     f"lowest: {worst.upper()} {itext(ivs[worst])}")


def rule_converges_by(hit, by: int, slack: float = 1.5, threshold: float = 0.8,
                      partial: float = 0.5, window: int = 10) -> Judgement:
    """F2b. ``hit`` [runs, E]: episode ended at the target. Final fraction: per run over the last
    20%. Convergence episode: the first from which the 10-episode moving average of the mean hit
    rate stays >= 0.8 x its final level. Reproduced if the final fraction >= ``threshold`` and
    the convergence episode <= ``slack`` x ``by``; partly if the final fraction >= ``partial``."""
    hit = np.asarray(hit, float)
    k = thesis.final_window(hit.shape[1])
    iv = interval(final_mean(hit), unit=True)

    def conv(x):
        ma = trailing_mean(x.mean(axis=0), window)
        fin = x[:, -k:].mean()
        return settle_episode(ma >= 0.8 * fin) if fin > 0 else None

    c = conv(hit)
    ci = bootstrap_ci(conv, hit)
    limit = slack * by
    lines = [f"final fraction ending at the target (last {k} episodes): **{itext(iv)}**",
             f"convergence episode ({window}-episode mean hit rate stays >= 0.8 x final): "
             f"**{fmt_ep(c)}** (n = {hit.shape[0]}; bootstrap 95% CI {fmt_ci_ep(ci)})"]
    early = c is not None and c <= limit
    v = grade(iv.value >= threshold and early, iv.value >= partial)
    reason = (f"final fraction {iv.value:.2f} (threshold {threshold}), converged at episode "
              f"{fmt_ep(c)} (limit {limit:.0f} = {slack} x {by})")
    return Judgement(v, reason, lines, f"final fraction {itext(iv)}")


def rule_rise_and_fall(hit, window=(60, 170), rise: float = 0.5, drop: float = 0.2,
                       smooth: int = 10) -> Judgement:
    """F2c. ``hit`` [runs, E]: episode ended at T0. The 10-episode moving average of the mean hit
    rate peaks at episode p with value P; final level F: mean of the last 20%. 'Follows IM'
    means P >= ``rise``; 'turns away around 100-130' means p in ``window`` and F <= P - ``drop``.
    Both: reproduced; only one of the two: partly; else not."""
    hit = np.asarray(hit, float)
    k = thesis.final_window(hit.shape[1])
    ma = trailing_mean(hit.mean(axis=0), smooth)
    p = int(np.argmax(ma))
    peak = float(ma[p])
    iv = interval(final_mean(hit), unit=True)
    rises = peak >= rise
    in_window = window[0] <= p <= window[1]
    falls = in_window and iv.value <= peak - drop
    lines = [f"peak of the {smooth}-episode mean T0 rate: **{peak:.2f} at episode {p}**",
             f"final T0 rate (last {k} episodes): **{itext(iv)}**"]
    reason = (f"peak {peak:.2f} ({'>=' if rises else '<'} {rise}) at episode {p} "
              f"({'inside' if in_window else 'outside'} {window[0]}-{window[1]}), final "
              f"{iv.value:.2f} ({'a drop of >=' if falls else 'no drop of'} {drop} after a peak "
              "in the window)")
    return Judgement(grade(rises and falls, rises or falls), reason, lines,
                     f"peak {peak:.2f} at episode {p}; final {itext(iv)}")


def rule_fewer_steps(steps_by_method: dict, method: str = "tde", ratio: float = 0.5) -> Judgement:
    """F3b. Per run, the mean steps per episode over all episodes; runs paired by seed. For each
    other method m the paired differences ``method - ratio x m`` and ``method - m``. Reproduced if
    the 95% interval of the first lies below 0 for every m (fewer than ``ratio`` x the steps);
    partly if that of the second does for every m (fewer steps); else not."""
    base = np.asarray(steps_by_method[method], float).mean(axis=1)
    lines = [f"{method.upper()} mean steps per episode: {itext(steps_interval(base), 1)} "
             "(bootstrap)"]
    half, fewer, diffs = [], [], {}
    for m, s in steps_by_method.items():
        if m == method:
            continue
        other = np.asarray(s, float).mean(axis=1)
        d_half = paired_difference(base, ratio * other)
        d_one = paired_difference(base, other)
        half.append(d_half.high)
        fewer.append(d_one.high)
        diffs[m] = d_half
        lines.append(f"{method.upper()} / {m.upper()}: ratio of means "
                     f"{base.mean() / other.mean():.2f}"
                     f"; paired {method.upper()} - {ratio:g} x {m.upper()} {itext(d_half, 1)}; "
                     f"{method.upper()} - {m.upper()} {itext(d_one, 1)}")
    worst_half, worst_fewer = max(half), max(fewer)
    v = grade(worst_half < 0, worst_fewer < 0)
    reason = (f"fewer than {ratio:g} x every other's steps (paired CI below 0): "
              f"{yes(worst_half < 0)}; fewer steps than every other: {yes(worst_fewer < 0)}")
    m = max(diffs, key=lambda k: diffs[k].high)
    return Judgement(v, reason, lines, f"weakest: {method.upper()} - {ratio:g} x {m.upper()} "
                                       f"{itext(diffs[m], 1)}")


def rule_study_preference(returns, axes: dict, eps_min: float = 0.05,
                          gamma_best: float = 1.0) -> Judgement:
    """F3c. ``returns`` [epsilon, alpha, gamma, seed, E] of the parameter study (common seeds).
    A parameter value is judged by its best cell (highest mean return over episodes and seeds
    over the other parameters), never by an average that includes alpha = 0. 'High epsilon': the
    best cell with epsilon >= ``eps_min`` beats the best cell with a smaller epsilon (paired over
    seeds, 95% interval above 0); 'gamma = 1': the best cell with gamma = ``gamma_best`` beats
    the best with another gamma likewise. Both: reproduced; one: partly; else not."""
    cells, names, value = cell_means(returns, axes)
    lines, ok, prim = [], {}, []
    for name, good in (("epsilon", value["epsilon"] >= eps_min),
                       ("gamma", np.isclose(value["gamma"], gamma_best))):
        best = []
        for v, (idx, at) in best_cells(cells, names, axes, name).items():
            others = ", ".join(f"{n}={at[n]:g}" for n in names if n != name)
            best.append(f"{v:g}: {itext(interval(cells[idx]), 1)} at {others}")
        lines.append(f"best cell per {name}: " + "; ".join(best))
        hi, lo = best_cell(cells, names, axes, good), best_cell(cells, names, axes, ~good)
        if hi is None or lo is None:
            ok[name] = False
            continue
        d = paired_difference(cells[hi[0]], cells[lo[0]])
        ok[name] = d.low > 0
        prim.append(f"{name} {itext(d, 1)}")
        lines.append(f"{name}: best preferred cell minus best other cell, paired over seeds: "
                     f"{itext(d, 1)}")
    v = grade(ok["epsilon"] and ok["gamma"], ok["epsilon"] or ok["gamma"])
    return Judgement(v, f"best cell with epsilon >= {eps_min} beats the rest: "
                        f"{yes(ok['epsilon'])}; best cell with gamma = {gamma_best:g} beats the "
                        f"rest: {yes(ok['gamma'])}", lines, "; ".join(prim))


def rule_relocations(relocations: dict, all_moves: dict, steps: dict, returns: dict,
                     optimum: int, excluded: str = "tde", shortfall: float = 1.0,
                     min_steps: float = 500.0) -> Judgement:
    """F4. Per run: relocations the agent could exploit (every move but the final episode's, as
    the thesis counts: ``relocations``; ``all_moves`` is shown beside it), mean steps per
    episode and mean external return per episode (all episodes); runs paired by seed. (1) Every
    method but ``excluded`` reaches a mean of at least ``optimum - shortfall`` relocations;
    (2) each of them needs a mean of at least ``min_steps`` steps; (3) ``excluded`` "performs
    surprisingly bad": it relocates less than each other method *and* earns a lower return than
    each (both paired 95% intervals below 0). Reproduced if all three hold; partly if (1) and
    one of (2), (3) hold, or (3) alone; else not."""
    lines, worst = [], {}
    reloc_ok = steps_ok = fewer = poorer = True
    base = np.asarray(relocations[excluded], float)
    base_ret = np.asarray(returns[excluded], float).mean(axis=1)
    for m in relocations:
        r = interval(relocations[m])
        s = steps_interval(np.asarray(steps[m], float).mean(axis=1))
        g = interval(np.asarray(returns[m], float).mean(axis=1))
        lines.append(f"{m.upper()}: relocations per run **{itext(r)}** (all moves "
                     f"{itext(interval(all_moves[m]))}), mean steps per episode "
                     f"**{itext(s, 0)}** (bootstrap), mean return per episode **{itext(g)}**")
        if m == excluded:
            continue
        reloc_ok &= r.value >= optimum - shortfall
        steps_ok &= s.value >= min_steps
        d = paired_difference(base, relocations[m])
        dr = paired_difference(base_ret, np.asarray(returns[m], float).mean(axis=1))
        fewer &= d.high < 0
        poorer &= dr.high < 0
        worst.setdefault("r", (m, d))
        worst.setdefault("g", (m, dr))
        if d.high > worst["r"][1].high:
            worst["r"] = (m, d)
        if dr.high > worst["g"][1].high:
            worst["g"] = (m, dr)
        lines.append(f"{excluded.upper()} - {m.upper()}, paired: relocations {itext(d)}; "
                     f"return per episode {itext(dr)}")
    bad = fewer and poorer
    v = grade(reloc_ok and steps_ok and bad, (reloc_ok and (steps_ok or bad)) or bad)
    reason = (f"others relocate >= {optimum - shortfall:g}: {yes(reloc_ok)}; others need >= "
              f"{min_steps:g} steps: {yes(steps_ok)}; {excluded.upper()} fewer relocations "
              f"than each other (paired): {yes(fewer)}, lower return than each (paired): "
              f"{yes(poorer)}")
    (mr, dr_), (mg, dg) = worst["r"], worst["g"]
    return Judgement(v, reason, lines, f"weakest {excluded.upper()} - {mr.upper()} relocations "
                                       f"{itext(dr_)}; {excluded.upper()} - {mg.upper()} return "
                                       f"{itext(dg)}")


def rule_higher_around(final_returns: dict, high: tuple, low: tuple, around: float = 50.0,
                       tol: float = 15.0) -> Judgement:
    """F5b. Per run the mean external return of the last 20%; runs paired by seed. 'Higher': for
    every method h in ``high`` and every l in ``low`` the paired difference h - l has its 95%
    interval above 0 (the floor, the smallest lower bound over all pairs, is > 0). 'Around +50':
    |mean - around| <= ``tol`` for each of ``high``. Both: reproduced; only higher: partly; else
    not."""
    lines = [f"{m.upper()}: final return **{itext(interval(v))}**"
             for m, v in final_returns.items()]
    lows, diffs = [], []
    for h in high:
        for lo in low:
            d = paired_difference(final_returns[h], final_returns[lo])
            lows.append(d.low)
            diffs.append((d.low, f"{h.upper()} - {lo.upper()} {itext(d)}"))
            lines.append(f"{h.upper()} - {lo.upper()}, paired: {itext(d)}")
    floor = min(lows)
    higher = bool(floor > 0)
    near = all(abs(interval(final_returns[m]).value - around) <= tol for m in high)
    reason = (f"{'/'.join(m.upper() for m in high)} above {'/'.join(m.upper() for m in low)} "
              f"(every paired CI above 0): {yes(higher)}; within ±{tol:g} of {around:g}: "
              f"{yes(near)}")
    return Judgement(grade(higher and near, higher), reason, lines,
                     f"weakest pair: {min(diffs)[1]}")


def rule_sometimes(any_hit, ever_hit=None) -> Judgement:
    """F5c. ``any_hit`` [runs]: the run delivered a banana at least once in the window (the last
    episodes); ``ever_hit`` [runs]: at least once in any episode. 'Sometimes learns' holds where
    some run still delivers bananas at the end: reproduced if the Wilson 95% interval of that
    fraction lies above 0 (at least one run; every run is the strongest case, not a weaker
    one); partly if no run does at the end but some did earlier (learnt, then lost); not if no
    run ever did."""
    a = np.asarray(any_hit, bool)
    ever = a if ever_hit is None else np.asarray(ever_hit, bool) | a
    iv = fraction_interval(a)
    k, n, k_ever = int(a.sum()), a.size, int(ever.sum())
    lines = [f"runs with a banana delivery in the window: **{k} of {n}** (Wilson 95% CI: "
             f"{itext(iv)}); in any episode: {k_ever} of {n}"]
    return Judgement(grade(iv.low > 0, k_ever > 0),
                     f"{k} of {n} runs at the end, {k_ever} of {n} ever (rule: the fraction at "
                     "the end above 0)", lines, f"runs delivering at the end {itext(iv)}")


def rule_push_unstable(banana_base, banana_more, window: int = 50, phase: float = 0.5,
                       lost_share: float = 0.25) -> Judgement:
    """F6. ``banana_*`` [runs, E]: episode ended at the banana merchant, with c = -100 (base) and
    c = -200, on the same seeds. 'Pushes': the paired difference of the per-run banana fractions
    over all episodes (c = -200 minus c = -100) has its 95% interval above 0. 'Unstably': of the
    c = -200 runs with a banana phase (a 50-episode window with >= ``phase`` banana), at least
    ``lost_share`` end (last 20%) below ``phase``. Reproduced if both; partly if it pushes (an
    interval that excludes 0) but not unstably; else not (a positive mean difference whose
    interval includes 0, or banana phases without a push, are no evidence)."""
    b0 = np.asarray(banana_base, float)
    b1 = np.asarray(banana_more, float)
    E = b1.shape[1]
    f0, f1 = b0.mean(axis=1), b1.mean(axis=1)
    d = paired_difference(f1, f0)
    pushes = bool(d.low > 0)
    w = min(window, E)
    peaks = trailing_mean(b1, w)[:, w - 1:].max(axis=1)
    has_phase = peaks >= phase
    lost = has_phase & (final_mean(b1) < phase)
    n_phase, n_lost = int(has_phase.sum()), int(lost.sum())
    unstable = n_phase > 0 and n_lost / n_phase >= lost_share
    i0, i1 = interval(f0, unit=True), interval(f1, unit=True)
    lines = [f"banana fraction over all episodes: c=-100 **{itext(i0, 3)}**, c=-200 "
             f"**{itext(i1, 3)}**; paired difference {itext(d, 3)}",
             f"c=-200 runs with a banana phase ({w}-episode window >= {phase}): {n_phase}; of "
             f"those ending below {phase} in the last {thesis.final_window(E)} episodes: "
             f"{n_lost}"]
    reason = (f"push (paired difference CI above 0): {yes(pushes)}; unstable (>= "
              f"{lost_share:.0%} of banana-phase runs lose it): {yes(unstable)}")
    return Judgement(grade(pushes and unstable, pushes), reason, lines,
                     f"banana fraction c=-200 minus c=-100, paired {itext(d, 3)}; "
                     f"{n_lost} of {n_phase} banana-phase runs lost it")


def rule_faster(pairs: dict, window: int = 10, tol: float = 0.1) -> Judgement:
    """F7. ``pairs``: scenario -> (CM returns [runs, E], SARSA returns [runs, E]) on the same
    seeds. Per run, the convergence episode: the first from which its ``window``-episode moving
    average return stays >= its final level (last 20%) minus ``tol`` x |final| minus 0.5 (E if
    never). CM is faster in a scenario if the paired difference CM - SARSA has its 95% interval
    below 0. Reproduced if faster in every scenario; partly if in some; else not."""
    lines, wins, prim = [], [], []
    for scen, (cm, sa) in pairs.items():
        c1, c0 = run_settle(cm, window, tol), run_settle(sa, window, tol)
        d = paired_difference(c1, c0)
        fin = paired_difference(final_mean(cm), final_mean(sa))
        wins.append(bool(d.high < 0))
        prim.append(f"{scen} CM - SARSA {itext(d, 1)}")
        lines.append(f"{scen}: convergence episode per run, CM **{itext(interval(c1), 1)}**, "
                     f"SARSA **{itext(interval(c0), 1)}**; CM - SARSA paired {itext(d, 1)} "
                     f"(final return CM - SARSA {itext(fin, 1)})")
    return Judgement(grade(all(wins), any(wins)), f"CM earlier (paired CI below 0) in "
                                                  f"{sum(wins)} of {len(wins)} scenarios", lines,
                     "; ".join(prim))


__all__ = ["NOT", "PARTLY", "REPRODUCED", "rule_converges_by", "rule_converges_to",
           "rule_faster", "rule_fewer_steps", "rule_gridworld", "rule_higher_around",
           "rule_push_unstable", "rule_relocations", "rule_rise_and_fall", "rule_sometimes",
           "rule_study_preference"]
