"""What a rule returns, and the curve measurements the rules share (no JAX, no I/O).

A verdict is decided by intervals only. Each claim is split into :class:`Condition` s: an
interval (Student-t for means over runs, Wilson for fractions, the paired difference for
comparisons on common seeds, a bootstrap for episodes) and the region the claim puts it in,
with the thesis's words the region comes from and the tolerance read into them. A condition is
*reproduced* when its interval lies inside the region, *contradicted* when it lies outside, and
*inconclusive* when it straddles an edge; a claim's verdict is :func:`conjoin` of its
conditions. Every condition also carries the smallest difference its n detects (80% power, 5%
two-sided), so an inconclusive verdict says how large an effect the data could have missed.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from .. import thesis
from ..stats import (Interval, bootstrap_interval, detectable_difference, fraction_interval,
                     mean_interval, paired_difference)

REPRODUCED, CONTRADICTED, INCONCLUSIVE = "reproduced", "contradicted", "inconclusive"
VERDICTS = (REPRODUCED, CONTRADICTED, INCONCLUSIVE)


def decide(iv: Interval, low: float = -math.inf, high: float = math.inf) -> str:
    """The outcome of interval ``iv`` against the open region ``(low, high)`` of a claim:
    reproduced if ``low < iv.low`` and ``iv.high < high`` (inside), contradicted if
    ``iv.high <= low`` or ``iv.low >= high`` (no point of it inside), else inconclusive. A
    sample with no variation (:attr:`Interval.constant`: every run the same, such as identical
    runs of two methods, whose paired difference is exactly 0) is decided by its value, which the
    report prints as "no variation in n runs" so that its n is read with it; a missing interval
    (one run, NaN bounds) is inconclusive."""
    if not low < high:
        raise ValueError(f"a claim's region needs low < high, got ({low!r}, {high!r})")
    lo, hi = (iv.value, iv.value) if iv.constant else (iv.low, iv.high)
    if np.isnan(lo) or np.isnan(hi):
        return INCONCLUSIVE
    if low < lo and hi < high:
        return REPRODUCED
    if hi <= low or lo >= high:
        return CONTRADICTED
    return INCONCLUSIVE


def conjoin(outcomes) -> str:
    """A claim made of several conditions: contradicted if any is, reproduced if all are, else
    inconclusive (an empty list is inconclusive: nothing was judged)."""
    outcomes = list(outcomes)
    if any(o == CONTRADICTED for o in outcomes):
        return CONTRADICTED
    if outcomes and all(o == REPRODUCED for o in outcomes):
        return REPRODUCED
    return INCONCLUSIVE


def _bound(x: float) -> str:
    return "-∞" if x == -math.inf else "∞" if x == math.inf else f"{x:g}"


def _region(low, high, digits=2) -> str:
    """``(low, high)`` as the report prints a claim's open region."""
    del digits
    return f"({_bound(low)}, {_bound(high)})"


@dataclasses.dataclass(frozen=True)
class Condition:
    """One part of a claim: ``name``, its ``interval``, the open region ``(low, high)`` the claim
    puts it in, ``words`` (the thesis's words the region comes from), ``tolerance`` (how the
    region reads those words), ``sd`` (the spread of the per-run values behind the interval, for
    :attr:`detects`; None: not a mean over runs) and ``digits`` to print."""

    name: str
    interval: Interval
    low: float = -math.inf
    high: float = math.inf
    words: str = ""
    tolerance: str = ""
    sd: float | None = None
    digits: int = 2

    def __post_init__(self):
        if not self.low < self.high:
            raise ValueError(f"condition {self.name!r}: region needs low < high, got "
                             f"({self.low!r}, {self.high!r})")

    @property
    def outcome(self) -> str:
        return decide(self.interval, self.low, self.high)

    @property
    def detects(self) -> float | None:
        """The smallest difference in its mean that the condition's n detects (80% power, 5%
        two-sided; :func:`jaxim.stats.detectable_difference`), None where it is not a mean or
        its runs do not vary (no spread to scale it by)."""
        if self.sd is None or self.sd == 0:
            return None
        return detectable_difference(self.sd, self.interval.n)

    def text(self) -> str:
        det = self.detects
        return (f"{self.name}: {self.interval.text(self.digits)} in "
                f"{_region(self.low, self.high, self.digits)}? **{self.outcome}**"
                + (f" (detects differences of {det:.{self.digits}f} at n = "
                   f"{self.interval.n})" if det is not None and np.isfinite(det) else "")
                + (f" — tolerance: {self.tolerance}" if self.tolerance else "")
                + (f" — thesis: \"{self.words}\"" if self.words else ""))


def _sd(x) -> float | None:
    x = np.asarray(x, float).ravel()
    return float(np.std(x, ddof=1)) if x.size > 1 else None


def mean_condition(name, x, low=-math.inf, high=math.inf, unit=False, bounds=None,
                   **kw) -> Condition:
    """A condition on the mean of per-run values ``x`` (Student-t; ``unit``: fractions;
    ``bounds``: what the values can be, which the interval then stays inside)."""
    return Condition(name, interval(x, unit=unit, bounds=bounds), low, high, sd=_sd(x), **kw)


def paired_condition(name, a, b, low=-math.inf, high=math.inf, **kw) -> Condition:
    """A condition on the mean of ``a - b`` over runs paired by seed."""
    d = np.asarray(a, float).ravel() - np.asarray(b, float).ravel()
    return Condition(name, paired_difference(a, b), low, high, sd=_sd(d), **kw)


def fraction_condition(name, ok, low=-math.inf, high=math.inf, **kw) -> Condition:
    """A condition on the share of runs for which ``ok`` holds (Wilson interval; no runs:
    inconclusive)."""
    ok = np.asarray(ok, bool).ravel()
    if ok.size == 0:  # no run to count: no interval, so inconclusive
        return Condition(name, Interval(math.nan, 0.0, 1.0, 0), low, high, **kw)
    p = ok.mean()
    return Condition(name, fraction_interval(ok), low, high,
                     sd=float(np.sqrt(p * (1 - p))) if ok.size > 1 else None, **kw)


def bootstrap_condition(name, stat, arrays, low=-math.inf, high=math.inf, **kw) -> Condition:
    """A condition on ``stat(*arrays)`` (runs on the first axis) with its percentile bootstrap
    interval (:func:`bootstrap_ci`; "never", None, counts as +inf)."""
    v = stat(*arrays)
    v = math.inf if v is None else float(v)
    lo, hi = bootstrap_ci(stat, *arrays)
    n = int(np.shape(arrays[0])[0])
    return Condition(name, Interval(v, lo, hi, n), low, high, **kw)


@dataclasses.dataclass
class Judgement:
    """A rule's verdict, the one-line reason naming each condition, the numbers behind it
    (markdown lines), ``primary``: the interval the verdict rests on most, with its n (the
    verdict table prints it), and the ``conditions`` it was decided on."""

    verdict: str
    reason: str
    lines: list
    primary: str = ""
    conditions: tuple = ()
    larger: "Judgement | None" = None  # the same claim at the larger n, where it ran


def with_larger_n(j: Judgement, more: Judgement, n_text: str) -> Judgement:
    """``j`` (judged at the report's n) with ``more`` (the same claim on more seeds, ``n_text``
    naming its n) beside it: the verdict stays ``j``'s; the reason, lines and primary interval
    add the larger n's verdict and conditions, each with the difference its n detects."""
    return dataclasses.replace(
        j, reason=f"{j.reason}; at {n_text}: {more.verdict}",
        lines=list(j.lines) + [f"at {n_text} (more seeds, up to the report's cap): "
                               f"**{more.verdict}**"] + [f"at {n_text}: {c.text()}"
                                                         for c in more.conditions],
        primary=f"{j.primary}; at {n_text}: {more.primary} ({more.verdict})", larger=more)


def judged(conditions, lines=(), primary=None) -> Judgement:
    """The :class:`Judgement` of a claim made of ``conditions``: :func:`conjoin` of their
    outcomes; the reason names each condition's outcome; the primary interval is the first
    condition that keeps the verdict from being reproduced (else the first)."""
    cs = tuple(conditions)
    verdict = conjoin(c.outcome for c in cs)
    reason = "; ".join(f"{c.name} {c.interval.text(c.digits)} in "
                       f"{_region(c.low, c.high, c.digits)}: {c.outcome}" for c in cs)
    if primary is None:
        weak = [c for c in cs if c.outcome == CONTRADICTED] or [
            c for c in cs if c.outcome == INCONCLUSIVE] or list(cs[:1])
        primary = "" if not weak else f"{weak[0].name} {weak[0].interval.text(weak[0].digits)}"
    return Judgement(verdict, reason, [c.text() for c in cs] + list(lines), primary, cs)


def yes(flag: bool) -> str:
    return "yes" if flag else "no"


# ----------------------------------------------------------------------------- per-run values
def final_mean(x) -> np.ndarray:
    """Per run, the mean over the final window (the last 20% of episodes, jaxim.thesis;
    docs/design.md §3.10)."""
    x = np.asarray(x, float)
    return x[:, -thesis.final_window(x.shape[1]):].mean(axis=1)


def exploited_relocations(relocations) -> np.ndarray:
    """Per run, the target moves the agent could exploit: every move but those of the final
    episode (a move happens on the step that reaches the target, after that step's update, so a
    move in the last episode is never acted on). The thesis's count (§4.2: 19 is "the optimum"
    of 200 episodes with a move every 10 visits; docs/design.md §3.3)."""
    r = np.asarray(relocations)
    return r[:, :-1].sum(axis=1)


def trailing_mean(x, w: int):
    """Trailing moving average over the last axis (window ``w``, shorter at the start)."""
    x = np.asarray(x, float)
    c = np.cumsum(x, axis=-1)
    out = c.copy()
    if x.shape[-1] > w:
        out[..., w:] = c[..., w:] - c[..., :-w]
    n = np.minimum(np.arange(1, x.shape[-1] + 1), w)
    return out / n


def settle_episode(ok) -> int | None:
    """The first episode from which ``ok`` holds to the end; None if it fails at the end."""
    ok = np.asarray(ok, bool)
    if ok.size == 0 or not ok[-1]:
        return None
    bad = np.flatnonzero(~ok)
    return int(bad[-1] + 1) if bad.size else 0


def return_settle(returns, window: int = 10, tol: float = 0.1) -> int | None:
    """The first episode from which the ``window``-episode moving average of a return curve
    (mean over the rows of ``returns`` [runs, E]) stays >= its final level (mean of the last
    20%) minus ``tol`` x |final| minus 0.5; None if it never settles."""
    r = np.asarray(returns, float)
    k = thesis.final_window(r.shape[1])
    ma = trailing_mean(r.mean(axis=0), window)
    final = r[:, -k:].mean()
    return settle_episode(ma >= final - tol * abs(final) - 0.5)


def run_settle(returns, window: int = 10, tol: float = 0.1) -> np.ndarray:
    """:func:`return_settle` of each run alone; a run that never settles counts as E (censored
    at the end), so per-run episodes can be paired across methods."""
    r = np.asarray(returns, float)
    out = [return_settle(row[None], window, tol) for row in r]
    return np.array([r.shape[1] if v is None else v for v in out], float)


def bootstrap_ci(stat, runs, reps: int = 200, seed: int = 0):
    """Percentile 95% interval of ``stat(runs)`` over resampled runs (first axis;
    jaxim.stats.bootstrap_interval). ``None`` results (never) count as +inf."""
    iv = bootstrap_interval(np.asarray(runs), lambda r: np.inf if (v := stat(r)) is None
                            else float(v), method="percentile", reps=reps, seed=seed,
                            vectorized=False)
    return (iv.value, iv.value) if iv.n == 1 else (iv.low, iv.high)


# ----------------------------------------------------------------------------- parameter studies
def cell_means(returns, axes: dict):
    """A study's per-seed mean return of every cell ``[cells..., seed]`` (seed axis moved
    last), the cell axis names, and each cell's parameter values ``{name: array[cells...]}``."""
    names = list(axes)
    cells = np.moveaxis(np.asarray(returns, float).mean(axis=-1), names.index("seed"), -1)
    rest = [n for n in names if n != "seed"]
    grids = np.meshgrid(*[np.asarray(axes[n], float) for n in rest], indexing="ij")
    return cells, rest, dict(zip(rest, grids))


def best_cell(cells, names, axes, mask):
    """Among the cells where ``mask`` holds, the one with the highest mean over seeds:
    ``(index, {name: value})``; None if the mask is empty."""
    means = np.where(mask, cells.mean(axis=-1), -np.inf)
    if not np.isfinite(means).any():
        return None
    idx = np.unravel_index(int(np.argmax(means)), means.shape)
    return idx, {n: axes[n][i] for n, i in zip(names, idx)}


def best_cells(cells, names, axes, name) -> dict:
    """For each value of parameter ``name``, :func:`best_cell` over the other parameters."""
    value = np.meshgrid(*[np.asarray(axes[n], float) for n in names], indexing="ij")[
        names.index(name)]
    return {v: best_cell(cells, names, axes, np.isclose(value, v)) for v in axes[name]}


# ----------------------------------------------------------------------------- text
def interval(x, unit: bool = False, bounds=None) -> Interval:
    """Student-t interval of per-run values (jaxim.stats.mean_interval; ``unit``: per-run
    fractions, so all-0 / all-1 runs get a Wilson interval and the bounds stay in [0, 1];
    ``bounds``: ``(low, high)`` the values cannot leave, e.g. a return's largest value)."""
    return mean_interval(np.asarray(x, float), unit=unit, bounds=bounds)


def return_bounds(env) -> tuple:
    """What a per-run mean return can be: no more than the world's largest terminal reward (one
    reached every episode without a wall bump), so no interval of it reaches beyond that."""
    return (-math.inf, float(np.max(env.terminal_rewards)))


def steps_interval(x) -> Interval:
    """Bootstrap (BCa) interval of per-run steps: skewed and >= 0, so never a negative bound
    (jaxim.stats.bootstrap_interval)."""
    return bootstrap_interval(np.asarray(x, float))


def itext(iv: Interval, digits: int = 2) -> str:
    """``m [lo, hi] (n = N)``; one run: ``m (n = 1, no interval)``; equal runs: ``m (no
    variation in N runs)`` (jaxim.stats.Interval.text)."""
    return iv.text(digits)


def fmt_ep(v) -> str:
    """An episode number, rounded to the nearest (a bootstrap bound is interpolated between
    resamples, so 71.975 is episode 72, not 71)."""
    return "never" if v is None or not np.isfinite(v) else f"{v:.0f}"


def fmt_ci_ep(ci) -> str:
    """A bootstrap interval of episodes; one that every resample agrees on says so (no
    interval of zero width)."""
    if ci[0] == ci[1]:
        return f"(every resample gives {fmt_ep(ci[0])})"
    return f"[{fmt_ep(ci[0])}, {fmt_ep(ci[1])}]"
