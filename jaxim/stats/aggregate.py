"""Aggregates across worlds (Agarwal et al. 2021): the IQM, the probability of improvement
with Holm's decisions and a smallest effect, performance profiles; every world weighs the same."""

from __future__ import annotations

import math
from collections.abc import Mapping

import numpy as np

from .bootstrap import BOOTSTRAP_REPS, BOOTSTRAP_SEED
from .intervals import LEVEL, Interval, _count, _finite, _level, _sample, _sp

#: The smallest effect a probability of improvement must show to be called better or worse:
#: ``|P - 0.5| >= 0.06``, the bound of a "small" effect for Vargha and Delaney's A (2000), which
#: is P(X > Y). A difference that is significant but smaller is "negligible".
MIN_EFFECT = 0.06
#: Stratified resamples drawn at a time (world by world within each block): memory
#: O(RESAMPLE_BLOCK x runs) whatever ``reps``, and a fixed number, so that the same seed gives
#: the same intervals at any size.
RESAMPLE_BLOCK = 100


def iqm(x) -> float:
    """Interquartile mean: the mean of the middle 50% (``scipy.stats.trim_mean(x, 0.25)``)."""
    return float(_sp.trim_mean(_sample(x, "iqm"), 0.25))


def weighted_iqm(values, weights) -> np.ndarray:
    """The interquartile mean of values carrying ``weights`` (``[N]``, summing to 1): the mean
    of the middle half of the weighted distribution, a value straddling a quartile counting with
    the part of its weight inside. Over worlds with unequal runs, each run of world w weighs
    ``1 / (W n_w)``, so every world weighs ``1 / W``, as in rliable's ``[runs, tasks]`` matrix
    with equal runs. ``values``: ``[..., N]`` (leading axes: resamples) -> ``[...]``."""
    values, w = np.asarray(values, np.float64), np.asarray(weights, np.float64)
    if values.ndim == 0 or w.shape != values.shape[-1:]:
        raise ValueError(f"weighted_iqm needs one weight per value, got weights of shape "
                         f"{w.shape} for values of shape {values.shape}")
    _finite(values, "weighted_iqm")
    if not ((w >= 0).all() and abs(w.sum() - 1.0) < 1e-9):
        raise ValueError(f"weighted_iqm needs weights >= 0 that sum to 1, got sum {float(w.sum())!r}")
    order = np.argsort(values, axis=-1, kind="stable")
    v = np.take_along_axis(values, order, axis=-1)
    w = w[order]
    top = np.cumsum(w, axis=-1)
    inside = np.clip(np.minimum(top, 0.75) - np.maximum(top - w, 0.25), 0.0, None)
    return np.sum(v * inside, axis=-1) / 0.5


def final_scores(result, top: float, bottom: float = 0.0, *, window: int) -> np.ndarray:
    """Per run, the mean external return of the last ``window`` episodes normalised so that
    ``bottom`` is 0 and ``top`` 1 (the report: 0 and the world's largest terminal reward).
    ``result``: a ``GridResult`` or engine ``Results`` (anything with ``.returns [..., E]``);
    runs are flattened over every axis but the episodes. ``window``: 1 to E episodes."""
    r = np.asarray(result.returns, np.float64)
    if r.ndim == 0 or r.size == 0:
        raise ValueError(f"final_scores needs at least one run of at least one episode "
                         f"(returns [..., episodes]), got shape {r.shape}")
    window = _count(window, "final_scores: window", least=1)
    if window > r.shape[-1]:
        raise ValueError(f"final_scores: window must be at most the {r.shape[-1]} episodes, "
                         f"got {window}")
    if not (math.isfinite(top) and math.isfinite(bottom) and top > bottom):
        raise ValueError(f"final_scores needs finite top > bottom, got top={top!r}, "
                         f"bottom={bottom!r}")
    r = _finite(r.reshape(-1, r.shape[-1])[:, -window:], "final_scores").mean(axis=1)
    return (r - bottom) / (top - bottom)


def as_scores(scores, name: str = "scores") -> dict:
    """``{world: per-run scores}`` (a dict) or a ``[runs, tasks]`` array (rliable's shape; its
    worlds are the column numbers) -> ``{world: 1-D float64 array}``, every world with at least
    one finite score."""
    if isinstance(scores, Mapping):
        if not scores:
            raise ValueError(f"{name} needs at least one world, got an empty dict")
        return {w: _sample(x, f"{name}[{w!r}]") for w, x in scores.items()}
    a = None
    if isinstance(scores, (np.ndarray, list, tuple)) or hasattr(scores, "__array__"):
        try:
            a = np.asarray(scores, np.float64)
        except (TypeError, ValueError):
            pass
    if a is None or a.ndim != 2:
        what = (f"an array of shape {a.shape}" if a is not None
                else f"a {type(scores).__name__}")
        raise ValueError(f"{name} must be a {{world: per-run scores}} dict or a [runs, tasks] "
                         f"array, got {what}")
    if a.size == 0:
        raise ValueError(f"{name} needs at least one run and one task, got shape {a.shape}")
    return {t: _sample(a[:, t], f"{name}[:, {t}]") for t in range(a.shape[1])}


def _resample(scores: dict, reps: int, rng) -> dict:
    """Stratified bootstrap resamples: for each world, ``[reps, n_world]`` runs drawn with
    replacement from that world's runs (never across worlds)."""
    return {w: x[rng.integers(0, x.size, (reps, x.size))] for w, x in scores.items()}


def _stratified(statistic, methods: list, reps: int, rng) -> np.ndarray:
    """``statistic(*resampled)`` of ``reps`` stratified resamples of each of ``methods`` (score
    dicts), :data:`RESAMPLE_BLOCK` resamples at a time -> ``[reps, ...]``."""
    return np.concatenate([statistic(*[_resample(s, min(RESAMPLE_BLOCK, reps - a), rng)
                                       for s in methods])
                           for a in range(0, reps, RESAMPLE_BLOCK)], axis=0)


def _iqm_over_worlds(s: dict) -> np.ndarray:
    """IQM with every world weighing the same: with equal runs per world rliable's
    ``trim_mean`` of the pooled ``[runs, tasks]`` scores, else :func:`weighted_iqm`."""
    pooled = np.concatenate(list(s.values()), axis=-1)
    sizes = [x.shape[-1] for x in s.values()]
    if len(set(sizes)) == 1:
        return _sp.trim_mean(pooled, 0.25, axis=-1)
    w = np.concatenate([np.full(k, 1.0 / (len(sizes) * k)) for k in sizes])
    return weighted_iqm(pooled, w)


def aggregate_iqm(scores, level: float = LEVEL, reps: int = BOOTSTRAP_REPS,
                  seed: int = BOOTSTRAP_SEED) -> Interval:
    """IQM of one method's runs over worlds (``scores``: world -> per-run normalised scores, or
    ``[runs, tasks]``), every world weighing the same, with its stratified bootstrap percentile
    interval (runs resampled within each world); ``n`` is the number of runs pooled."""
    scores, level = as_scores(scores), _level(level)
    boot = _stratified(_iqm_over_worlds, [scores], _count(reps, "reps", 1),
                       np.random.default_rng(seed))
    lo, hi = np.percentile(boot, [50 * (1 - level), 50 * (1 + level)])
    return Interval(float(_iqm_over_worlds(scores)), float(lo), float(hi),
                    int(sum(x.size for x in scores.values())))


def _same_worlds(x: dict, y: dict) -> None:
    """A ValueError unless both methods have scores for the same worlds (in any order)."""
    if set(x) != set(y):
        raise ValueError(f"both methods need the same worlds, got {list(x)} and {list(y)}")


def _poi(x: dict, y: dict):
    """P(X > Y) averaged over worlds, each weighing the same; arrays ``[..., n]`` (leading axes:
    resamples). Per world the Mann-Whitney U over n m, from mid-ranks (ties count half): memory
    O(n + m) per resample, not n m."""
    vals = []
    for w in x:
        n, m = x[w].shape[-1], y[w].shape[-1]
        ranks = _sp.rankdata(np.concatenate([x[w], y[w]], axis=-1), axis=-1)
        vals.append((ranks[..., :n].sum(axis=-1) - n * (n + 1) / 2.0) / (n * m))
    return np.mean(vals, axis=0)


def probability_of_improvement(x, y) -> float:
    """P(X > Y): over worlds, the mean of the chance that a random run of X scores above a
    random run of Y in that world (ties count half; the Mann-Whitney U over n m), as
    ``rliable.metrics.probability_of_improvement``. ``x``, ``y``: dicts or ``[runs, tasks]``."""
    x, y = as_scores(x, "x"), as_scores(y, "y")
    _same_worlds(x, y)
    return float(_poi(x, y))


def holm(pvalues, alpha: float = 1.0 - LEVEL) -> np.ndarray:
    """Holm's step-down decisions: which of the hypotheses with these p-values are rejected at
    family-wise level ``alpha`` (the i-th smallest against alpha / (m - i), stopping at the
    first that fails). Every p-value must be a number in [0, 1] (NaN is refused)."""
    alpha = _level(alpha, "alpha")
    p = np.asarray(pvalues, np.float64).ravel()
    bad = ~((p >= 0.0) & (p <= 1.0))
    if bad.any():
        raise ValueError(f"holm needs p-values in [0, 1], got {float(p[bad][0])!r}")
    order = np.argsort(p, kind="stable")
    reject = np.zeros(p.size, bool)
    for i, j in enumerate(order):
        if p[j] > alpha / (p.size - i):
            break
        reject[j] = True
    return reject


def _effect(decided: bool, poi: Interval, min_effect: float) -> str:
    """``better`` / ``worse``: Holm rejects P = 0.5 and P is at least ``min_effect`` from 0.5;
    ``negligible``: Holm rejects with a smaller P, or the whole interval lies within
    ``min_effect`` of 0.5; else ``inconclusive``."""
    d = poi.value - 0.5
    if decided and abs(d) >= min_effect - 1e-12:
        return "better" if d > 0 else "worse"
    if decided or (poi.low > 0.5 - min_effect and poi.high < 0.5 + min_effect):
        return "negligible"
    return "inconclusive"


def improvement_table(scores: dict, level: float = LEVEL, reps: int = BOOTSTRAP_REPS,
                      seed: int = BOOTSTRAP_SEED, min_effect: float = MIN_EFFECT) -> list:
    """Every pair of methods (``scores``: method -> world -> per-run scores, or method ->
    ``[runs, tasks]``): P(X > Y) with its stratified bootstrap interval and a bootstrap p-value
    for P = 0.5 (twice the smaller share of resamples on either side of 0.5), and the
    Holm-corrected decision over all pairs, which counts only with an effect of at least
    ``min_effect`` (:data:`MIN_EFFECT`). Rows ``dict(x, y, poi: Interval, p, effect, better,
    worse, min_effect)``; ``effect``: ``"better"`` / ``"worse"`` (X above / below Y),
    ``"negligible"`` or ``"inconclusive"`` (:func:`_effect`); ``better`` / ``worse`` say the
    same as booleans. The interval's ``n`` is the smallest number of runs per world."""
    if not isinstance(scores, Mapping) or len(scores) < 2:
        got = f"{len(scores)} methods" if isinstance(scores, Mapping) else type(scores).__name__
        raise ValueError(f"improvement_table needs a dict of at least two methods, got {got}")
    level, reps = _level(level), _count(reps, "reps", 1)
    if not 0.0 <= min_effect < 0.5:
        raise ValueError(f"min_effect must be in [0, 0.5), got {min_effect!r}")
    arrays = {m: as_scores(s, f"scores[{m!r}]") for m, s in scores.items()}
    methods = list(arrays)
    rng = np.random.default_rng(seed)
    rows = []
    for i, mx in enumerate(methods):
        for my in methods[i + 1:]:
            sx, sy = arrays[mx], arrays[my]
            _same_worlds(sx, sy)
            boot = _stratified(_poi, [sx, sy], reps, rng)
            lo, hi = np.percentile(boot, [50 * (1 - level), 50 * (1 + level)])
            p = min(1.0, 2.0 * min((boot <= 0.5).mean(), (boot >= 0.5).mean()))
            n = min(v.size for v in list(sx.values()) + list(sy.values()))
            rows.append(dict(x=mx, y=my, poi=Interval(float(_poi(sx, sy)), float(lo), float(hi),
                                                      int(n)), p=float(p)))
    for r, d in zip(rows, holm([r["p"] for r in rows], 1.0 - level)):
        r.update(effect=_effect(bool(d), r["poi"], min_effect), min_effect=float(min_effect))
        r["better"], r["worse"] = r["effect"] == "better", r["effect"] == "worse"
    return rows


def performance_profile(scores, taus, level: float = LEVEL, reps: int = BOOTSTRAP_REPS,
                        seed: int = BOOTSTRAP_SEED) -> tuple:
    """The fraction of runs with a normalised score above each ``tau``, each world weighing the
    same (the mean over worlds of each world's fraction; rliable's score distribution of a
    ``[runs, tasks]`` matrix): ``(profile [taus], low, high)`` with the stratified bootstrap
    percentile band."""
    taus = _sample(taus, "performance_profile: taus")
    scores, level = as_scores(scores), _level(level)

    def prof(s):  # arrays [..., n] -> [..., taus], one tau at a time (memory O(reps n))
        return np.mean([np.stack([(x > t).mean(axis=-1) for t in taus], axis=-1)
                        for x in s.values()], axis=0)

    boot = _stratified(prof, [scores], _count(reps, "reps", 1), np.random.default_rng(seed))
    lo, hi = np.percentile(boot, [50 * (1 - level), 50 * (1 + level)], axis=0)
    return prof(scores), lo, hi
