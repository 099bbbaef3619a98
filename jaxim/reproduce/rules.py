"""The verdict rules: pure functions from result arrays to a :class:`Judgement`.

Each rule's docstring is printed in the report as its rule, so it states every condition, the
region its interval must lie in, and the thesis's words each threshold comes from. A rule
splits its claim into :class:`~jaxim.reproduce.verdicts.Condition` s and decides it by their
intervals alone (:func:`~jaxim.reproduce.verdicts.judged`): reproduced when every interval lies
inside its region, contradicted when one lies outside, inconclusive when one straddles an edge.
Comparisons take per-run arrays of runs on the same seeds and use the paired difference
(:func:`jaxim.stats.paired_difference`); absolute claims Student-t means over runs, fractions of
runs Wilson intervals, episodes a bootstrap over runs, each printed with its n.
"""

from __future__ import annotations

import math

import numpy as np

from .. import thesis
from .verdicts import (CONTRADICTED, INCONCLUSIVE, REPRODUCED, Condition, Judgement, best_cell,
                       best_cells, bootstrap_condition, cell_means, final_mean, fmt_ep,
                       fraction_condition, interval,
                       itext, judged, mean_condition, paired_condition, run_settle,
                       settle_episode, steps_interval, trailing_mean)

INF = math.inf


def rule_gridworld(steps, optimum: int, conv_by: int = 60, factor: float = 1.5,
                   extra_max: int = 6) -> Judgement:
    """F1. (1) Convergence episode: the first episode from which the mean-over-runs steps curve
    stays within ``factor`` x its final level (mean of the last 20%), with its bootstrap 95%
    interval over runs, in (-inf, ``conv_by`` + 0.5): "reaches convergence at about 30 episodes"
    (Fig A.2), "about" read as up to twice, 60. (2) Final path: the mean over runs of each run's
    median steps in the last 20% (bootstrap interval) in (``optimum``, ``optimum`` +
    ``extra_max``]: "22 actions 3 time-steps away from the optimum of 19" (Fig 4.1), read as
    longer than the optimum by 1 to 6 steps (twice the thesis's 3)."""
    steps = np.asarray(steps, float)
    k = thesis.final_window(steps.shape[1])

    def conv(s):
        curve = s.mean(axis=0)
        return settle_episode(curve <= factor * curve[-k:].mean())

    per_run = np.median(steps[:, -k:], axis=1)
    cs = [bootstrap_condition("convergence episode", conv, (steps,), high=conv_by + 0.5,
                              words="reaches convergence at about 30 episodes of learning",
                              tolerance=f"about 30: up to {conv_by}", digits=0),
          Condition("final path (per-run median steps, last 20%)", steps_interval(per_run),
                    optimum, optimum + extra_max + 0.5,
                    words="with 22 actions 3 time-steps away from the optimum of 19 actions",
                    tolerance=f"1 to {extra_max} steps above the optimum {optimum}", digits=1)]
    return judged(cs, [f"convergence episode (mean steps stay within {factor}x of the final "
                       f"level): {fmt_ep(conv(steps))}"])


def rule_converges_to(fractions: dict, target: str, threshold: float = 0.8) -> Judgement:
    """'Method m converges to target': per run, the fraction of the last 20% of episodes ending
    at the target; for every method its mean over runs (Student-t, Wilson where every run is 0
    or 1) in (``threshold``, inf): "converge" read as more than 0.8 of the final episodes, the
    share the study's convergence test asks of a run (docs/design.md §3.9). The claim holds for
    every method named or not at all."""
    cs = [mean_condition(f"{m.upper()} fraction of final episodes at {target}", f, threshold,
                         INF, unit=True, tolerance=f"converge: > {threshold} of the last 20%")
          for m, f in fractions.items()]
    return judged(cs)


def rule_converges_by(hit, by: int, slack: float = 1.5, threshold: float = 0.8,
                      window: int = 10) -> Judgement:
    """F2b. ``hit`` [runs, E]: episode ended at the target. (1) The final fraction (per run over
    the last 20%, mean over runs) in (``threshold``, inf): "converge" as more than 0.8 of the
    final episodes. (2) The convergence episode, the first from which the 10-episode moving
    average of the mean hit rate stays >= 0.8 x its final level, with its bootstrap interval, in
    (-inf, ``slack`` x ``by``): "at about 120 episodes", "about" read as up to 1.5 x 120."""
    hit = np.asarray(hit, float)
    k = thesis.final_window(hit.shape[1])

    def conv(x):
        ma = trailing_mean(x.mean(axis=0), window)
        fin = x[:, -k:].mean()
        return settle_episode(ma >= 0.8 * fin) if fin > 0 else None

    words = ("The IM approach is able to converge towards the higher reward of +100 at about "
             "120 episodes of learning")
    cs = [mean_condition("final fraction at the target", final_mean(hit), threshold, INF,
                         unit=True, words=words, tolerance=f"converge: > {threshold}"),
          bootstrap_condition("convergence episode", conv, (hit,), high=slack * by, words=words,
                              tolerance=f"about {by}: up to {slack * by:.0f}", digits=0)]
    return judged(cs)


def rule_rise_and_fall(hit, window=(60, 170), rise: float = 0.5, drop: float = 0.2,
                       smooth: int = 10) -> Judgement:
    """F2c. ``hit`` [runs, E]: episode ended at T0. The 10-episode moving average of the mean hit
    rate peaks at episode p with value P; F is the final level (mean of the last 20%); each with
    its bootstrap interval over runs. (1) P in (``rise``, inf): "does follow the IM approach",
    read as reaching T0 in more than half the episodes at its peak; (2) p in ``window``:
    "starts to avoid the higher reward at about 100 episodes", "starts to diverge at about 130",
    read as 60 to 170; (3) P - F in (``drop``, inf): it turns away by more than 0.2."""
    hit = np.asarray(hit, float)
    k = thesis.final_window(hit.shape[1])

    def curve(x):
        return trailing_mean(x.mean(axis=0), smooth)

    def peak(x):
        return float(curve(x).max())

    def at(x):
        return int(np.argmax(curve(x)))

    def fall(x):
        return peak(x) - float(x[:, -k:].mean())

    follow = "The CPM approach does follow the IM approach delayed first"
    cs = [bootstrap_condition(f"peak of the {smooth}-episode T0 rate", peak, (hit,), rise, INF,
                              words=follow, tolerance=f"follows IM: peak > {rise}"),
          bootstrap_condition("episode of the peak", at, (hit,), window[0] - 0.5,
                              window[1] + 0.5, words="starts to avoid the higher reward at "
                              "about 100 episodes; starts to diverge at about 130 episodes",
                              tolerance=f"about 100-130: {window[0]} to {window[1]}", digits=0),
          bootstrap_condition("peak minus final T0 rate", fall, (hit,), drop, INF,
                              words="starts to avoid the higher reward",
                              tolerance=f"turns away: a drop of more than {drop}")]
    return judged(cs, [f"final T0 rate (last {k} episodes): "
                       f"{itext(interval(final_mean(hit), unit=True))}"])


def rule_fewer_steps(steps_by_method: dict, method: str = "tde", ratio: float = 0.5) -> Judgement:
    """F3b. Per run, the mean steps per episode over all episodes ("since learning episode 0");
    runs paired by seed. For each other method m, the paired difference ``method - ratio x m`` in
    (-inf, 0): "with less than half of the time-steps required"."""
    base = np.asarray(steps_by_method[method], float).mean(axis=1)
    cs, lines = [], []
    for m, s in steps_by_method.items():
        if m == method:
            continue
        other = np.asarray(s, float).mean(axis=1)
        cs.append(paired_condition(f"{method.upper()} - {ratio:g} x {m.upper()} steps", base,
                                   ratio * other, high=0.0, digits=1,
                                   words="with less than half of the time-steps required, "
                                         "since learning episode 0",
                                   tolerance="none: below half, on the mean over all episodes"))
        lines.append(f"{method.upper()} / {m.upper()}: ratio of means "
                     f"{base.mean() / other.mean():.2f}")
    return judged(cs, [f"{method.upper()} mean steps per episode: "
                       f"{itext(steps_interval(base), 1)} (bootstrap)"] + lines)


def rule_study_preference(returns, axes: dict, eps_min: float = 0.05,
                          gamma_best: float = 1.0) -> Judgement:
    """F3c. ``returns`` [epsilon, alpha, gamma, seed, E] of the parameter study (common seeds).
    A parameter value is judged by its best cell (highest mean return over episodes and seeds
    over the other parameters), never by an average that includes alpha = 0. (1) 'High
    epsilon': the best cell with epsilon >= ``eps_min`` minus the best cell with a smaller
    epsilon, paired over seeds, in (0, inf): "a very high rate of random exploration (ϵ ≥
    0.05)"; (2) 'gamma = 1': the best cell with gamma = ``gamma_best`` minus the best with another
    gamma likewise: "The best results are observed for γ = 1.0"."""
    cells, names, value = cell_means(returns, axes)
    lines, cs = [], []
    words = {"epsilon": "using a very high rate of random exploration (ϵ ≥ 0.05)",
             "gamma": "The best results are observed for γ = 1.0"}
    for name, good in (("epsilon", value["epsilon"] >= eps_min),
                       ("gamma", np.isclose(value["gamma"], gamma_best))):
        best = []
        for v, (idx, at) in best_cells(cells, names, axes, name).items():
            others = ", ".join(f"{n}={at[n]:g}" for n in names if n != name)
            best.append(f"{v:g}: {itext(interval(cells[idx]), 1)} at {others}")
        lines.append(f"best cell per {name}: " + "; ".join(best))
        hi, lo = best_cell(cells, names, axes, good), best_cell(cells, names, axes, ~good)
        if hi is None or lo is None:
            lines.append(f"{name}: the grid has no cell on one side; not judged")
            continue
        cs.append(paired_condition(f"{name}: best preferred cell - best other cell",
                                   cells[hi[0]], cells[lo[0]], low=0.0, digits=1,
                                   words=words[name], tolerance="none: better, paired by seed"))
    return judged(cs, lines)


def rule_relocations(relocations: dict, all_moves: dict, steps: dict, returns: dict,
                     optimum: int, excluded: str = "tde", shortfall: float = 1.0,
                     min_steps: float = 500.0) -> Judgement:
    """F4. Per run: relocations the agent could exploit (every move but the final episode's, as
    the thesis counts: ``relocations``; ``all_moves`` is shown beside it), mean steps per
    episode over all episodes, and the end-of-run return (mean external return of the last 20%);
    runs paired by seed. For every method but ``excluded``: (1) mean relocations in (``optimum``
    - ``shortfall``, inf): "able to reposition the terminal state 19 times which is the
    optimum", within one of it; (2) mean steps per episode in (``min_steps``, inf): "they need
    500 or more time-steps in every episode". And ``excluded`` "performs surprisingly bad":
    (3) its relocations minus each other's, paired, in (-inf, 0), and (4) its end-of-run return
    minus each other's, paired, in (-inf, 0) (the end of the run, where the thesis's Fig 4.4
    curves have settled)."""
    lines, cs = [], []
    base = np.asarray(relocations[excluded], float)
    base_ret = final_mean(returns[excluded])
    bad = "While all other algorithms perform very well on this domain ..., TDE performs " \
          "surprisingly bad"
    for m in relocations:
        lines.append(f"{m.upper()}: relocations per run {itext(interval(relocations[m]))} (all "
                     f"moves {itext(interval(all_moves[m]))}), mean steps per episode "
                     f"{itext(steps_interval(np.asarray(steps[m], float).mean(axis=1)), 0)} "
                     f"(bootstrap), final return {itext(interval(final_mean(returns[m])))}")
        if m == excluded:
            continue
        cs.append(mean_condition(f"{m.upper()} relocations", relocations[m],
                                 optimum - shortfall, INF, words="are able to reposition the "
                                 "terminal state 19 times which is the optimum",
                                 tolerance=f"within {shortfall:g} of the optimum {optimum}"))
        per_run_steps = np.asarray(steps[m], float).mean(axis=1)
        cs.append(Condition(f"{m.upper()} mean steps per episode", steps_interval(per_run_steps),
                            min_steps, INF, words="they need 500 or more time-steps in every "
                            "episode of learning", tolerance="none", digits=0))
        cs.append(paired_condition(f"{excluded.upper()} - {m.upper()} relocations", base,
                                   relocations[m], high=0.0, words=bad, tolerance="none"))
        cs.append(paired_condition(f"{excluded.upper()} - {m.upper()} final return", base_ret,
                                   final_mean(returns[m]), high=0.0, words=bad,
                                   tolerance="none: lower at the end of the run"))
    return judged(cs, lines)


def rule_higher_around(final_returns: dict, high: tuple, low: tuple, around: float = 50.0,
                       tol: float = 15.0, top: float = math.inf) -> Judgement:
    """F5b. Per run the mean external return of the last 20%; runs paired by seed. (1) For every
    h in ``high`` and l in ``low`` the paired difference h - l in (0, inf): "the superior
    performance of our IM and CPM approach regarding the observed reward". (2) Each of ``high``'s
    mean in (``around`` - ``tol``, ``around`` + ``tol``): "only seem to converge towards the
    medium reward of 50", read as within 15 of 50 (closer to the orange's 50 than to the apple's
    10 or the banana's 100 once time-outs and bumps are counted)."""
    cs = []
    for h in high:
        for lo in low:
            cs.append(paired_condition(f"{h.upper()} - {lo.upper()} final return",
                                       final_returns[h], final_returns[lo], low=0.0,
                                       words="the superior performance of our IM and CPM "
                                             "approach regarding the observed reward",
                                       tolerance="none"))
    for h in high:
        cs.append(mean_condition(f"{h.upper()} final return", final_returns[h], around - tol,
                                 around + tol, bounds=(-math.inf, top), words="these approaches only seem to converge "
                                 "towards the medium reward of 50",
                                 tolerance=f"within ±{tol:g} of {around:g}"))
    return judged(cs, [f"{m.upper()}: final return {itext(interval(v, bounds=(-math.inf, top)))}"
                       for m, v in final_returns.items()])


def rule_banana_phase(cpm, sarsa, phase=(100, 250), episodes: int = 300) -> Judgement:
    """F5c. ``cpm``, ``sarsa`` [runs, E]: the episode ended at the banana merchant, on the same
    seeds. The mid-run phase is episodes ``phase`` of the thesis's ``episodes`` (scaled to E):
    "learning a policy which leads the agent towards the banana merchant at about 150 episodes
    but dismisses it at about 250 episodes" (§4.2) and "trying to learn to get rewarded by the
    banana merchant (r=+100) between episodes 100 and 200" (Fig A.40), read as 100 to 250.
    Per run, the banana fraction in the phase and in the last 20%. (1) CPM - SARSA in the phase,
    paired, in (0, inf): a banana phase SARSA does not have; (2) CPM at the end minus CPM in the
    phase, paired, in (-inf, 0): then dismissed."""
    cpm, sarsa = np.asarray(cpm, float), np.asarray(sarsa, float)
    E = cpm.shape[1]
    a, b = (int(round(p * E / episodes)) for p in phase)
    b = max(b, a + 1)
    mid_c, mid_s = cpm[:, a:b].mean(axis=1), sarsa[:, a:b].mean(axis=1)
    cs = [paired_condition(f"CPM - SARSA banana fraction, episodes {a}-{b - 1}", mid_c, mid_s,
                           low=0.0, words="CPM is actually learning a policy which leads the "
                           "agent towards the banana merchant at about 150 episodes",
                           tolerance=f"none; the phase read as episodes {phase[0]}-{phase[1]} "
                                     f"of {episodes}", digits=3),
          paired_condition("CPM banana fraction, last 20% minus the phase", final_mean(cpm),
                           mid_c, high=0.0, words="but dismisses it at about 250 episodes",
                           tolerance="none", digits=3)]
    return judged(cs, [f"banana fraction in episodes {a}-{b - 1}: CPM "
                       f"{itext(interval(mid_c, unit=True), 3)}, SARSA "
                       f"{itext(interval(mid_s, unit=True), 3)}; last 20%: CPM "
                       f"{itext(interval(final_mean(cpm), unit=True), 3)}"])


def rule_push_unstable(banana_base, banana_more, window: int = 50, phase: float = 0.5,
                       lost_share: float = 0.25) -> Judgement:
    """F6. ``banana_*`` [runs, E]: episode ended at the banana merchant, with c = -100 (base) and
    c = -200, on the same seeds. (1) 'Pushes': the per-run banana fraction over all episodes,
    c = -200 minus c = -100, paired, in (0, inf): "The IM approach is starting to converge
    towards the highest reward of +100 provided by the banana merchant between episodes 130 and
    230". (2) 'Unstably': of the c = -200 runs with a banana phase (a 50-episode window with
    >= ``phase`` banana), the share that end (last 20%) below ``phase``, Wilson interval, in
    (``lost_share``, inf): "The agent then goes randomly back", read as at least a quarter of
    the runs that found the banana losing it (the thesis shows one run)."""
    b0 = np.asarray(banana_base, float)
    b1 = np.asarray(banana_more, float)
    E = b1.shape[1]
    w = min(window, E)
    peaks = trailing_mean(b1, w)[:, w - 1:].max(axis=1)
    has_phase = peaks >= phase
    lost = (final_mean(b1) < phase)[has_phase]
    cs = [paired_condition("banana fraction, c=-200 minus c=-100", b1.mean(axis=1),
                           b0.mean(axis=1), low=0.0, words="The IM approach is starting to "
                           "converge towards the highest reward of +100 provided by the banana "
                           "merchant", tolerance="none", digits=3),
          fraction_condition(f"share of the {int(has_phase.sum())} banana-phase runs (c=-200) "
                             "that lose it", lost, lost_share, INF,
                             words="The agent then goes randomly back",
                             tolerance=f"at least {lost_share:.0%} of them")]
    return judged(cs, [f"banana fraction over all episodes: c=-100 "
                       f"{itext(interval(b0.mean(axis=1), unit=True), 3)}, c=-200 "
                       f"{itext(interval(b1.mean(axis=1), unit=True), 3)}"])


def rule_faster(pairs: dict, window: int = 10, tol: float = 0.1) -> Judgement:
    """F7. ``pairs``: scenario -> (CM returns [runs, E], SARSA returns [runs, E]) on the same
    seeds. Per run, the convergence episode: the first from which its ``window``-episode moving
    average return stays >= its final level (last 20%) minus ``tol`` x |final| minus 0.5 (E if
    never). In every scenario, CM - SARSA paired in (-inf, 0): "at best a faster convergence than
    SARSA towards the same reward in scenario 1 and scenario 4"."""
    cs, lines = [], []
    for scen, (cm, sa) in pairs.items():
        c1, c0 = run_settle(cm, window, tol), run_settle(sa, window, tol)
        cs.append(paired_condition(f"{scen}: CM - SARSA convergence episode", c1, c0, high=0.0,
                                   words="at best a faster convergence than SARSA towards the "
                                         "same reward in scenario 1 and scenario 4",
                                   tolerance="none", digits=1))
        lines.append(f"{scen}: convergence episode per run, CM {itext(interval(c1), 1)}, SARSA "
                     f"{itext(interval(c0), 1)}; final return CM - SARSA "
                     f"{itext(interval(final_mean(cm) - final_mean(sa)), 1)}")
    return judged(cs, lines)


from .claims import (rule_as_bad_as, rule_bit_later, rule_converges_only_in,  # noqa: E402
                     rule_far_from_optimal, rule_less_variance, rule_misachievement_range,
                     rule_no_better_then_worse, rule_reaches_with_exploration)

__all__ = ["CONTRADICTED", "INCONCLUSIVE", "REPRODUCED", "rule_as_bad_as", "rule_banana_phase",
           "rule_bit_later", "rule_converges_by", "rule_converges_only_in", "rule_converges_to",
           "rule_far_from_optimal", "rule_faster", "rule_fewer_steps", "rule_gridworld",
           "rule_higher_around", "rule_less_variance", "rule_misachievement_range",
           "rule_no_better_then_worse", "rule_push_unstable", "rule_reaches_with_exploration",
           "rule_relocations", "rule_rise_and_fall", "rule_study_preference"]
