"""What a rule returns, and the curve measurements the rules share (no JAX, no I/O).

Every interval comes from :mod:`jaxim.stats` (Student-t for means over runs, Wilson for
fractions, the paired difference for comparisons on common seeds) and is printed with its n.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from .. import thesis
from ..stats import Interval, bootstrap_interval, mean_interval

REPRODUCED, PARTLY, NOT = "reproduced", "partly", "not reproduced"
VERDICTS = (REPRODUCED, PARTLY, NOT)


@dataclasses.dataclass
class Judgement:
    """A rule's verdict, the one-line reason naming each condition, the numbers behind it
    (markdown lines), and ``primary``: the interval the verdict rests on most, with its n (the
    verdict table prints it)."""

    verdict: str
    reason: str
    lines: list
    primary: str = ""


def combine(verdicts) -> str:
    """All reproduced -> reproduced; all not -> not reproduced; else partly."""
    verdicts = list(verdicts)
    if all(v == REPRODUCED for v in verdicts):
        return REPRODUCED
    if all(v == NOT for v in verdicts):
        return NOT
    return PARTLY


def grade(full: bool, some: bool) -> str:
    """Reproduced if ``full``; partly if ``some``; else not reproduced."""
    return REPRODUCED if full else PARTLY if some else NOT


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
def interval(x, unit: bool = False) -> Interval:
    """Student-t interval of per-run values (jaxim.stats.mean_interval; ``unit``: per-run
    fractions, so all-0 / all-1 runs get a Wilson interval and the bounds stay in [0, 1])."""
    return mean_interval(np.asarray(x, float), unit=unit)


def steps_interval(x) -> Interval:
    """Bootstrap (BCa) interval of per-run steps: skewed and >= 0, so never a negative bound
    (jaxim.stats.bootstrap_interval)."""
    return bootstrap_interval(np.asarray(x, float))


def itext(iv: Interval, digits: int = 2) -> str:
    """``m [lo, hi] (n = N)``; one run: ``m (n = 1, no interval)``; equal runs: ``m (no
    variation in N runs)`` (jaxim.stats.Interval.text)."""
    return iv.text(digits)


def fmt_ep(v) -> str:
    return "never" if v is None or not np.isfinite(v) else f"{int(v)}"


def fmt_ci_ep(ci) -> str:
    """A bootstrap interval of episodes; one that every resample agrees on says so (no
    interval of zero width)."""
    if ci[0] == ci[1]:
        return f"(every resample gives {fmt_ep(ci[0])})"
    return f"[{fmt_ep(ci[0])}, {fmt_ep(ci[1])}]"
