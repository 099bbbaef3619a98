"""Intervals and aggregates for the study, the figures and the report: one home for the statistics.

Means over runs get Student-t intervals (``scipy.stats.t``), proportions Wilson score intervals
(never outside [0, 1]), skewed or bounded quantities such as steps bootstrap intervals (BCa, the
numbers of ``scipy.stats.bootstrap``, computed in batches so that memory stays bounded: inside
the range of the data, so never a negative step count), and a claim that one method beats another
rests on the paired difference over common seeds (the sweep gives seed index i the same random
stream in every cell, so pairing removes the seed's share of the variance). A quantity with known
bounds (a return with a largest possible value, a fraction) gets its interval clipped inside
them (``bounds``). An interval never has zero width by accident: runs that are all equal say so
(:attr:`Interval.constant`), and all-0 or all-1 fractions get the Wilson interval of their count.
Every interval carries its ``n``. Every function checks its input first and refuses, in one line
naming the value and what is allowed, an empty sample, a NaN or infinite value (only
:func:`mean_ci`, which draws the figures' bands, lets NaN through to the band), a level outside
(0, 1) and a count that is not a whole number. One sample: ``intervals.py`` and
``bootstrap.py``; across worlds: ``aggregate.py``; every public name is imported from here.

Across worlds (Agarwal et al. 2021, "Deep RL at the edge of the statistical precipice", whose
``rliable.metrics`` gives the same point estimates): the interquartile mean (IQM) of normalised
scores with stratified bootstrap intervals (:func:`aggregate_iqm`), the probability of
improvement of every pair of methods with Holm-corrected decisions and a smallest effect
(:func:`improvement_table`) and performance profiles (:func:`performance_profile`). Scores are
``{world: per-run scores}`` dicts or ``[runs, tasks]`` arrays (rliable's shape). Every world
weighs the same in all three, however many runs it has (:func:`weighted_iqm` says how).
:func:`final_scores` turns any ``GridResult`` (or engine ``Results``) into the per-run normalised
final returns they take; for example, with ``runs[method][world]`` one setting's ``GridResult``
per method and world::

    scores = {m: {w: final_scores(g, top=100.0, window=40) for w, g in per.items()}
              for m, per in runs.items()}
    aggregate_iqm(scores["im"])      # Interval: IQM [stratified bootstrap 95%] (n runs)
    improvement_table(scores)        # every pair: P(X > Y), p, Holm decision, effect
"""

from .aggregate import (MIN_EFFECT, aggregate_iqm, as_scores, final_scores, holm,
                        improvement_table, iqm, performance_profile, probability_of_improvement,
                        weighted_iqm)
from .bootstrap import BOOTSTRAP_REPS, BOOTSTRAP_SEED, bootstrap_bytes, bootstrap_interval
from .intervals import (LEVEL, Interval, detectable_difference, fraction_interval, mean_ci,
                        mean_interval, paired_difference, t_cdf, t_quantile, wilson)

__all__ = ["BOOTSTRAP_REPS", "BOOTSTRAP_SEED", "LEVEL", "MIN_EFFECT", "Interval", "aggregate_iqm",
           "as_scores", "bootstrap_bytes", "bootstrap_interval", "detectable_difference",
           "final_scores",
           "fraction_interval", "holm", "improvement_table", "iqm", "mean_ci", "mean_interval",
           "paired_difference", "performance_profile", "probability_of_improvement", "t_cdf",
           "t_quantile", "weighted_iqm", "wilson"]
