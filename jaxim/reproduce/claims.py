"""The rules of the thesis's further claims: the side remarks of §3.3-§4.2 and the captions of
the appendix's parameter evaluations, one pure rule per claim (arrays in, a
:class:`~jaxim.reproduce.verdicts.Judgement` out), decided by intervals as the rules of
:mod:`jaxim.reproduce.rules` are. Each docstring quotes the thesis's words and states the
tolerance read into them; :mod:`jaxim.reproduce.findings` feeds them.
"""

from __future__ import annotations

import math

import numpy as np

from .. import thesis
from .verdicts import (CONTRADICTED, INCONCLUSIVE, Condition, Judgement, final_mean,
                       fraction_condition, interval, itext, judged, mean_condition,
                       paired_condition, run_settle, steps_interval)

INF = math.inf


def rule_reaches_with_exploration(explore, base, epsilon: float = 0.5,
                                  share: float = 0.1) -> Judgement:
    """F2d. ``explore``, ``base`` [runs, E]: the episode ended at T0, for SARSA at epsilon =
    ``epsilon`` and at its published setting, on the same seeds (the same alpha, gamma). Per
    run, the fraction of the last 20% of episodes ending at T0. "Evaluating ϵ does show the agent
    is able to reach the higher rewarding goal T0, with a random movement of about 50%" (§4.1):
    (1) at epsilon 0.5 that fraction in (``share``, inf), "able to reach" read as more than one
    final episode in ten; (2) epsilon 0.5 minus the published setting, paired, in (0, inf): it is
    the random movement that reaches T0."""
    e, b = final_mean(explore), final_mean(base)
    words = "Evaluating ϵ does show the agent is able to reach the higher rewarding goal T0, " \
            "with a random movement of about 50%"
    return judged([mean_condition(f"T0 fraction at ε = {epsilon:g}", e, share, INF, unit=True,
                                  words=words, tolerance=f"able to reach: > {share:g}"),
                   paired_condition(f"T0 fraction, ε = {epsilon:g} minus the published ε", e, b,
                                    low=0.0, words=words, tolerance="none")])


def rule_less_variance(cm, sarsa) -> Judgement:
    """F2e. ``cm``, ``sarsa`` [runs, E]: returns per episode on the same seeds. Per run, the
    standard deviation of its episode returns over all episodes; CM - SARSA, paired, in (-inf,
    0): "So the agent learns to reach T1 with less variance and faster than with the classic
    SARSA approach" (§3.4.2), "variance" read as the spread of the reward per episode that the
    thesis's learning curves plot."""
    sd_c = np.asarray(cm, float).std(axis=1, ddof=1)
    sd_s = np.asarray(sarsa, float).std(axis=1, ddof=1)
    return judged([paired_condition("CM - SARSA sd of the episode returns", sd_c, sd_s,
                                    high=0.0, words="the agent learns to reach T1 with less "
                                    "variance and faster than with the classic SARSA approach",
                                    tolerance="none")],
                  [f"sd of the episode returns per run: CM {itext(interval(sd_c))}, SARSA "
                   f"{itext(interval(sd_s))}"])


def rule_bit_later(returns: dict, method: str = "tde", bit: float = 0.25) -> Judgement:
    """F3d. ``returns``: method -> [runs, E] on the same seeds. Per run, the convergence episode
    of its return (the first from which its 10-episode mean stays within 10% of its final level,
    E if never; :func:`~jaxim.reproduce.verdicts.run_settle`). For each other method m,
    ``method`` - m, paired, in (0, ``bit`` x E): "The TDE approach achieves full convergence
    regarding the reward a bit later" (Fig 4.3), "a bit" read as by less than a quarter of the
    run (50 of 200 episodes)."""
    E = np.shape(returns[method])[1]
    base = run_settle(returns[method])
    cs = [paired_condition(f"{method.upper()} - {m.upper()} convergence episode", base,
                           run_settle(r), 0.0, bit * E, digits=1,
                           words="The TDE approach achieves full convergence regarding the "
                                 "reward a bit later",
                           tolerance=f"later, by less than {bit:g} x {E} episodes")
          for m, r in returns.items() if m != method]
    return judged(cs, [f"{method.upper()} convergence episode per run: "
                       f"{itext(interval(base), 1)}"])


def rule_no_better_then_worse(first: tuple, third: tuple, margin: float) -> Judgement:
    """F8. ``first``, ``third``: (TDE, SARSA) final returns per run (mean of the last 20%) on
    scenario 1 and scenario 3, on common seeds. "While we are not able to achieve a better
    performance on scenario 1 with this approach, and an even worse performance on scenario 3"
    (§3.3.5): (1) scenario 1, TDE - SARSA paired in (-inf, ``margin``): no better, within a
    non-superiority margin of 5% of the world's largest reward; (2) scenario 3, TDE - SARSA
    paired in (-inf, 0): worse."""
    words = "we are not able to achieve a better performance on scenario 1 with this approach, " \
            "and an even worse performance on scenario 3"
    return judged([paired_condition("scenario 1: TDE - SARSA final return", *first,
                                    high=margin, words=words,
                                    tolerance=f"no better: below +{margin:g}"),
                   paired_condition("scenario 3: TDE - SARSA final return", *third, high=0.0,
                                    words=words, tolerance="none")])


def rule_as_bad_as(final_returns: dict, steps: dict, methods=("im", "cm", "cpm"),
                   ref: str = "sarsa", margin: float = 5.0, steps_share: float = 0.1) -> Judgement:
    """F3e. Per run, the final return (last 20%) and the mean steps per episode over all
    episodes, on common seeds. "Our approaches do perform as bad as SARSA on scenario 2 and get
    outperformed by the TDE approach" (§4.2): for each of ``methods``, minus ``ref``, paired,
    (1) final return in (-``margin``, ``margin``), equivalence within 5% of the largest reward,
    and (2) mean steps in (-s, s) with s = ``steps_share`` x ``ref``'s mean steps: as many steps,
    within 10% (a difference the thesis's curves of steps would not show)."""
    cs = []
    words = "Our approaches do perform as bad as SARSA on scenario 2"
    base_steps = np.asarray(steps[ref], float).mean(axis=1)
    s = steps_share * float(base_steps.mean())
    for m in methods:
        cs.append(paired_condition(f"{m.upper()} - {ref.upper()} final return",
                                   final_returns[m], final_returns[ref], -margin, margin,
                                   words=words, tolerance=f"equivalent within ±{margin:g}"))
        cs.append(paired_condition(f"{m.upper()} - {ref.upper()} mean steps",
                                   np.asarray(steps[m], float).mean(axis=1), base_steps, -s, s,
                                   words=words, digits=1,
                                   tolerance=f"equivalent within ±{steps_share:.0%} of "
                                             f"{ref.upper()}'s {base_steps.mean():.0f}"))
    return judged(cs)


def _cell_name(axes: dict, idx) -> str:
    return ", ".join(f"{n}={axes[n][i]:g}" for n, i in zip(axes, idx))


def rule_converges_only_in(converged, axes: dict, inside, words: str, region: str,
                           share: float = 0.8) -> Judgement:
    """F4b, F5d. ``converged`` [cells..., seeds] bool: whether each seed of each cell of the
    SARSA parameter study converged (jaxim.study.select's convergence test: 80% of the final
    episodes at one terminal with median steps at most 3x its optimum; docs/design.md §3.9);
    ``axes``: the cell axes (epsilon, alpha, gamma) in order; ``inside`` [cells...] bool: the
    region the thesis names (``region``, quoted in ``words``). A cell converges when the share
    of its converged seeds exceeds ``share`` (the study's 80% of seeds). (1) The best cell
    inside: its share (Wilson) in (``share``, inf); (2) every cell outside in (-inf, ``share``),
    judged on the outside cell that decides it (one whose interval lies above ``share``, else
    one that straddles it, else the highest); no correction for the number of cells, so (2) is
    the more demanding. Empty sides are not judged."""
    ok = np.asarray(converged, bool)
    inside = np.asarray(inside, bool)
    cells = ok.reshape(-1, ok.shape[-1])
    mask = inside.ravel()
    idx = list(np.ndindex(inside.shape))
    frac = cells.mean(axis=1)
    cs, lines = [], []
    tol = f"a cell converges when more than {share:.0%} of its seeds do"
    if mask.any():
        i = max(np.flatnonzero(mask), key=lambda j: frac[j])
        cs.append(fraction_condition(f"best cell inside ({_cell_name(axes, idx[i])})", cells[i],
                                     share, INF, words=words, tolerance=tol))
    else:
        lines.append(f"no cell of the grid lies in {region}: not judged")
    out = [fraction_condition(f"cell outside ({_cell_name(axes, idx[j])})", cells[j], -INF,
                              share, words=words, tolerance=tol) for j in np.flatnonzero(~mask)]
    if out:
        by = {o: [c for c in out if c.outcome == o] for o in (CONTRADICTED, INCONCLUSIVE)}
        pick = (by[CONTRADICTED] or by[INCONCLUSIVE] or
                [max(out, key=lambda c: c.interval.value)])[0]
        cs.append(pick)
        lines.append(f"cells outside {region}: {len(out)}, of which "
                     f"{len(by[CONTRADICTED])} converge and {len(by[INCONCLUSIVE])} are "
                     "undecided")
    lines.append(f"cells inside {region}: {int(mask.sum())}; seeds per cell {ok.shape[-1]}")
    return judged(cs, lines)


def rule_far_from_optimal(steps: dict, optimum: dict, far: float = 3.0) -> Judgement:
    """F5e. ``steps``, ``optimum``: method -> [runs, E], the steps of each episode and the BFS
    optimum of the terminal it reached (time-outs: the nearest terminal's). Per run, the mean
    over the last 20% of T / p*; for each method its mean over runs (bootstrap) in (``far``,
    inf): "they are far from optimal regarding the amount of primitive actions or time-steps
    needed to terminate" (§4.2), "far" read as more than 3 times the optimum, the slack within
    which the study's convergence test counts a run as converged (docs/design.md §3.9)."""
    cs = []
    for m in steps:
        ratio = final_mean(np.asarray(steps[m], float) / np.maximum(optimum[m], 1.0))
        cs.append(Condition(f"{m.upper()} final steps / optimum", steps_interval(ratio), far,
                            INF, words="they are far from optimal regarding the amount of "
                                       "primitive actions or time-steps needed to terminate",
                            tolerance=f"far: more than {far:g}x the optimum", digits=1))
    return judged(cs)


def rule_misachievement_range(steps, terminal, optimum, band=(1, 5), often: float = 0.5,
                              seldom: float = 0.1) -> Judgement:
    """F1b. ``steps``, ``terminal``, ``optimum`` [runs, E]: SARSA on the first grid world, each
    episode's steps, terminal (-1: time-out) and its terminal's BFS optimum. l_g = |p*_g - p_g|
    (docs/design.md §3.5) of the final episodes (last 20%) that reached the terminal. Per run,
    the share with l_g in ``band`` and the share with l_g = 0. "SARSA does very seldom come close
    to l_g = 0, even for domains with a single terminal-state ... We observe a level of
    misachievement of l_g ∈ [1, 5] very often" (§4.2): (1) the share in [1, 5] in (``often``,
    inf), "very often" read as in more than half of them; (2) the share at 0 in (-inf,
    ``seldom``), "very seldom" as fewer than one in ten."""
    steps = np.asarray(steps, float)
    k = thesis.final_window(steps.shape[1])
    t = np.asarray(terminal)[:, -k:]
    lg = np.abs(np.asarray(optimum, float)[:, -k:] - steps[:, -k:])
    reached = np.maximum((t >= 0).sum(axis=1), 1)
    in_band = ((lg >= band[0]) & (lg <= band[1]) & (t >= 0)).sum(axis=1) / reached
    zero = ((lg == 0) & (t >= 0)).sum(axis=1) / reached
    w = "We observe a level of misachievement of l_g ∈ [1, 5] very often"
    return judged([mean_condition(f"share of final episodes with l_g in [{band[0]}, {band[1]}]",
                                  in_band, often, INF, unit=True, words=w,
                                  tolerance=f"very often: > {often:g}"),
                   mean_condition("share of final episodes with l_g = 0", zero, -INF, seldom,
                                  unit=True, words="SARSA does very seldom come close to "
                                  "l_g = 0", tolerance=f"very seldom: < {seldom:g}")])
