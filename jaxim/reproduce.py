"""``python -m jaxim.reproduce [--quick] [--out DIR] [--study-seeds N]``: every experiment behind
the thesis's findings, judged by explicit rules, written to ``DIR/reproduction.md`` (issue 6).

For each finding the report gives the thesis's claim, jaxim's numbers (seeds, mean, 95% CI) with
the thesis's published parameters (:func:`jaxim.thesis.published_setting`) and with the best settings
of a parameter study run here (or read from ``results/<scenario>/summary.json`` with
``--use-study-results``), a figure, and a verdict computed in code by the ``rule_*`` functions
below (each states its thresholds). Then the sensitivity to the choices the thesis leaves open
(docs/design.md §3) and the thesis's future work (§4.2, §5.3), evaluated.

The report is generated, never hand-edited; every file is written atomically.
"""

from __future__ import annotations

import argparse
import dataclasses
import datetime
import json
import os
import platform
import sys
import time

import numpy as np

from . import thesis

REPRODUCED, PARTLY, NOT = "reproduced", "partly", "not reproduced"
VERDICTS = (REPRODUCED, PARTLY, NOT)

EPISODES = thesis.EPISODES
SCENARIOS = thesis.SCENARIOS
THESIS5 = thesis.THESIS_METHODS
METHODS = thesis.METHODS_BY_SCENARIO
SOURCES = ("thesis", "study")
SOURCE_LABEL = {"thesis": "thesis parameters", "study": "study-best parameters"}

#: Section headings of the report, in order (the tests check each is present).
SECTIONS = ("Sizes and seeds", "Settings compared", "Verdicts", "Findings",
            "Sensitivity to the open choices", "The thesis's future work", "What is missing")
#: Finding ids and titles, in report order.
FINDINGS = {
    "F1": "First grid world: SARSA converges in about 30 episodes to a near-optimal path",
    "F2a": "Scenario 1: SARSA, TDE and CM converge to T1 (+10)",
    "F2b": "Scenario 1: IM converges to T0 (+100) by about episode 120",
    "F2c": "Scenario 1: CPM follows IM, then turns away from T0 around episode 100-130",
    "F3a": "Scenario 2: all methods converge to +100",
    "F3b": "Scenario 2: TDE needs less than half the steps",
    "F3c": "Scenario 2: SARSA needs high epsilon and gamma = 1 (Fig A.5)",
    "F4": "Scenario 3: all but TDE relocate the target 19 times, with 500+ steps per episode",
    "F5a": "Market: SARSA, TDE and CM converge to the apple (+10)",
    "F5b": "Market: IM and CPM end higher, around +50",
    "F5c": "Market: CPM sometimes learns the banana",
    "F6": "Fig 4.7: c = -200 instead of -100 pushes IM towards the banana, unstably",
    "F7": "CM converges faster than SARSA (scenario 1 and market)",
}

FULL = dict(seeds=50, market_seeds=20, sens_seeds=20, horizon=5000, study_seeds=5,
            study_horizon=5000, episodes=dict(EPISODES), bands=(0.0, 2.0, 5.0), trim=False,
            grid=None)  # None: the appendix grid (jaxim.thesis.STUDY_*)
QUICK = dict(seeds=3, market_seeds=3, sens_seeds=2, horizon=200, study_seeds=1,
             study_horizon=200, episodes={s: 12 for s in SCENARIOS}, bands=(0.0, 5.0), trim=True,
             grid=dict(epsilon=[0.01, 0.1], alpha=[0.5], gamma=[0.5, 1.0]))

C_SWEEP = (-25.0, -50.0, -100.0, -200.0, -400.0)
BANDS = (0.0, 2.0, 5.0)
BETAS = (0.1, 1.0)
FIG47 = thesis.FIG47_SETTING


# ============================================================================ statistics
def mean_ci(x):
    """Mean and 95% CI half-width over the first axis (normal approximation)."""
    from .plots import mean_ci as _mc

    return _mc(np.asarray(x, float), axis=0)


def wilson(k: int, n: int, z: float = 1.96):
    """A proportion k/n with its Wilson 95% interval ``(p, lo, hi)``."""
    if n == 0:
        return float("nan"), 0.0, 1.0
    p = k / n
    d = 1 + z * z / n
    centre = (p + z * z / (2 * n)) / d
    half = z * np.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / d
    return p, max(0.0, centre - half), min(1.0, centre + half)


last_k = thesis.final_window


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


def bootstrap_ci(stat, *arrays, reps: int = 200, seed: int = 0):
    """Percentile 95% interval of ``stat(*arrays)`` over resampled runs (first axis; each array
    resampled independently). ``None`` results (never) count as +inf."""
    rng = np.random.default_rng(seed)
    vals = []
    for _ in range(reps):
        res = [a[rng.integers(0, a.shape[0], a.shape[0])] for a in arrays]
        v = stat(*res)
        vals.append(np.inf if v is None else float(v))
    lo, hi = np.percentile(vals, [2.5, 97.5], method="nearest")
    return float(lo), float(hi)


def fmt(m, h=None, digits=2):
    if m is None:
        return "never"
    if h is None:
        return f"{m:.{digits}f}"
    return f"{m:.{digits}f} ± {h:.{digits}f}"


def fmt_ep(v):
    return "never" if v is None or not np.isfinite(v) else f"{int(v)}"


def fmt_ci_ep(ci):
    return f"[{fmt_ep(ci[0])}, {fmt_ep(ci[1])}]"


def combine(verdicts) -> str:
    """All reproduced -> reproduced; all not -> not reproduced; else partly."""
    verdicts = list(verdicts)
    if all(v == REPRODUCED for v in verdicts):
        return REPRODUCED
    if all(v == NOT for v in verdicts):
        return NOT
    return PARTLY


@dataclasses.dataclass
class Judgement:
    verdict: str
    reason: str
    lines: list  # markdown lines with the numbers


# ============================================================================ verdict rules
def rule_gridworld(steps, optimum: int, conv_by: int = 60, factor: float = 1.5,
                   extra_max: int = 6) -> Judgement:
    """F1. Convergence episode: the first episode from which the mean-over-runs steps curve stays
    within ``factor`` x its final level (mean of the last 20%); bootstrap CI over runs. Final path:
    median over runs of each run's median steps in the last 20%. Reproduced if it converges by
    episode ``conv_by`` (the thesis: ~30, allowed up to 2x) and the final path is longer than the
    optimum by 1 to ``extra_max`` steps (the thesis: 22 vs 19); partly if one of the two."""
    steps = np.asarray(steps, float)
    E = steps.shape[1]
    k = last_k(E)

    def conv(s):
        curve = s.mean(axis=0)
        return settle_episode(curve <= factor * curve[-k:].mean())

    c = conv(steps)
    ci = bootstrap_ci(conv, steps)
    final_median = float(np.median(np.median(steps[:, -k:], axis=1)))
    fm, fh = mean_ci(steps[:, -k:].mean(axis=1))
    conv_ok = c is not None and c <= conv_by
    path_ok = optimum < final_median <= optimum + extra_max
    lines = [f"convergence episode (mean steps stay within {factor}x of the final level): "
             f"**{fmt_ep(c)}** (bootstrap 95% CI {fmt_ci_ep(ci)})",
             f"final steps (last {k} episodes): median {final_median:.1f} (optimum {optimum}); "
             f"mean {fmt(fm, fh, 1)}"]
    parts = []
    parts.append(f"converges by episode {fmt_ep(c)} ({'<=' if conv_ok else 'not <='} {conv_by})")
    parts.append(f"final median path {final_median:.1f} vs optimum {optimum} "
                 f"({'within' if path_ok else 'outside'} +1..+{extra_max})")
    v = REPRODUCED if conv_ok and path_ok else PARTLY if (conv_ok or path_ok) else NOT
    return Judgement(v, "; ".join(parts), lines)


def rule_converges_to(fractions: dict, target: str, threshold: float = 0.8,
                      partial: float = 0.5) -> Judgement:
    """'Method m converges to target': per run, the fraction of the last 20% of episodes ending
    at the target; a method reproduces if the mean over runs >= ``threshold``, partly if >=
    ``partial``; the finding combines its methods (all -> reproduced, none -> not)."""
    lines, vs, parts = [], [], []
    for m, f in fractions.items():
        f = np.asarray(f, float)
        mu, h = mean_ci(f)
        v = REPRODUCED if mu >= threshold else PARTLY if mu >= partial else NOT
        vs.append(v)
        lines.append(f"{m.upper()}: fraction of the last 20% of episodes ending at {target} "
                     f"**{fmt(mu, h)}** ({f.shape[0]} runs)")
        parts.append(f"{m.upper()} {mu:.2f}")
    reason = (f"{', '.join(parts)} (threshold {threshold}, partly from {partial})")
    return Judgement(combine(vs), reason, lines)


def rule_converges_by(hit, by: int, slack: float = 1.5, threshold: float = 0.8,
                      partial: float = 0.5, window: int = 10) -> Judgement:
    """F2b. ``hit`` [runs, E]: episode ended at the target. Final fraction: per run over the last
    20%. Convergence episode: the first from which the 10-episode moving average of the mean hit
    rate stays >= 0.8 x its final level. Reproduced if the final fraction >= ``threshold`` and
    the convergence episode <= ``slack`` x ``by``; partly if the final fraction >= ``partial``."""
    hit = np.asarray(hit, float)
    E = hit.shape[1]
    k = last_k(E)
    f = hit[:, -k:].mean(axis=1)
    mu, h = mean_ci(f)

    def conv(x):
        ma = trailing_mean(x.mean(axis=0), window)
        fin = x[:, -k:].mean()
        return settle_episode(ma >= 0.8 * fin) if fin > 0 else None

    c = conv(hit)
    ci = bootstrap_ci(conv, hit)
    limit = slack * by
    lines = [f"final fraction ending at the target (last {k} episodes): **{fmt(mu, h)}** "
             f"({hit.shape[0]} runs)",
             f"convergence episode (10-episode mean hit rate stays >= 0.8 x final): "
             f"**{fmt_ep(c)}** (bootstrap 95% CI {fmt_ci_ep(ci)})"]
    if mu >= threshold and c is not None and c <= limit:
        v = REPRODUCED
    elif mu >= partial:
        v = PARTLY
    else:
        v = NOT
    reason = (f"final fraction {mu:.2f} (threshold {threshold}), converged at episode "
              f"{fmt_ep(c)} (limit {limit:.0f} = {slack} x {by})")
    return Judgement(v, reason, lines)


def rule_rise_and_fall(hit, window=(60, 170), rise: float = 0.5, drop: float = 0.2,
                       smooth: int = 10) -> Judgement:
    """F2c. ``hit`` [runs, E]: episode ended at T0. The 10-episode moving average of the mean hit
    rate peaks at episode p with value P; final level F: mean of the last 20%. 'Follows IM'
    means P >= ``rise``; 'turns away around 100-130' means p in ``window`` and F <= P - ``drop``.
    Both: reproduced; only the rise: partly; else not."""
    hit = np.asarray(hit, float)
    E = hit.shape[1]
    k = last_k(E)
    ma = trailing_mean(hit.mean(axis=0), smooth)
    p = int(np.argmax(ma))
    peak = float(ma[p])
    final = float(hit[:, -k:].mean())
    fm, fh = mean_ci(hit[:, -k:].mean(axis=1))
    rises = peak >= rise
    falls = window[0] <= p <= window[1] and final <= peak - drop
    lines = [f"peak of the 10-episode mean T0 rate: **{peak:.2f} at episode {p}**",
             f"final T0 rate (last {k} episodes): **{fmt(fm, fh)}** ({hit.shape[0]} runs)"]
    v = REPRODUCED if rises and falls else PARTLY if (rises or falls) else NOT
    reason = (f"peak {peak:.2f} ({'>=' if rises else '<'} {rise}) at episode {p} "
              f"(window {window[0]}-{window[1]}), final {final:.2f} "
              f"({'a drop of >=' if falls else 'no drop of'} {drop} after a peak in the window)")
    return Judgement(v, reason, lines)


def rule_fewer_steps(steps_by_method: dict, method: str = "tde", ratio: float = 0.5) -> Judgement:
    """F3b. Mean steps per episode over all episodes, per run; ratio of ``method``'s mean to each
    other method's (bootstrap CI over runs). Reproduced if every ratio < ``ratio``; partly if
    every ratio < 1; else not."""
    base = np.asarray(steps_by_method[method], float).mean(axis=1)
    lines, rs = [], []
    for m, s in steps_by_method.items():
        if m == method:
            continue
        other = np.asarray(s, float).mean(axis=1)
        r = base.mean() / other.mean()
        ci = bootstrap_ci(lambda a, b: a.mean() / b.mean(), base, other)
        rs.append(r)
        lines.append(f"{method.upper()} / {m.upper()} mean steps per episode: **{r:.2f}** "
                     f"(95% CI [{ci[0]:.2f}, {ci[1]:.2f}])")
    bm, bh = mean_ci(base)
    lines.insert(0, f"{method.upper()} mean steps per episode: {fmt(bm, bh, 1)}")
    worst = max(rs)
    v = REPRODUCED if worst < ratio else PARTLY if worst < 1 else NOT
    return Judgement(v, f"largest ratio {worst:.2f} (threshold {ratio}; partly below 1)", lines)


def rule_study_preference(returns, axes: dict, eps_min: float = 0.05,
                          gamma_best: float = 1.0) -> Judgement:
    """F3c. ``returns`` [epsilon, alpha, gamma, seed, E] of the parameter study. Mean return by
    epsilon (and by gamma), averaged over the other parameters, the episodes and per seed (CI
    over seeds). Reproduced if the best epsilon is >= ``eps_min`` and the best gamma is
    ``gamma_best``; partly if one of the two."""
    r = np.asarray(returns, float)
    names = list(axes)
    lines = []
    best = {}
    for name in ("epsilon", "gamma"):
        k = names.index(name)
        s = names.index("seed")
        other = tuple(i for i in range(r.ndim) if i not in (k, s))
        per = r.mean(axis=other)  # [k, seed] or [seed, k]
        if k > s:
            per = per.T
        means = per.mean(axis=1)
        halves = [mean_ci(per[j])[1] for j in range(per.shape[0])]
        j = int(np.argmax(means))
        best[name] = axes[name][j]
        lines.append(f"mean return by {name}: " + ", ".join(
            f"{v:g}: {m:.1f} ± {h:.1f}" for v, m, h in zip(axes[name], means, halves))
            + f" (best {axes[name][j]:g}; {r.shape[names.index('seed')]} seeds)")
    e_ok = best["epsilon"] >= eps_min
    g_ok = np.isclose(best["gamma"], gamma_best)
    v = REPRODUCED if e_ok and g_ok else PARTLY if (e_ok or g_ok) else NOT
    return Judgement(v, f"best epsilon {best['epsilon']:g} (needs >= {eps_min}), best gamma "
                        f"{best['gamma']:g} (needs {gamma_best:g})", lines)


def rule_relocations(relocations: dict, steps: dict, optimum: int, excluded: str = "tde",
                     min_reloc: float | None = None, min_steps: float = 500.0,
                     bad_fraction: float = 0.8) -> Judgement:
    """F4. Per run: relocations (sum over episodes) and mean steps per episode. Every method but
    ``excluded`` must reach mean relocations >= ``optimum - 1`` (the thesis's 19; see the note on
    20) and mean steps >= ``min_steps``; ``excluded`` must do worse: mean relocations <
    ``bad_fraction`` x optimum. Reproduced if all three hold; partly if the relocations of the
    others hold; else not."""
    min_reloc = optimum - 1 if min_reloc is None else min_reloc
    lines = []
    reloc_ok = steps_ok = True
    tde_bad = True
    for m in relocations:
        rm, rh = mean_ci(relocations[m])
        sm, sh = mean_ci(np.asarray(steps[m], float).mean(axis=1))
        lines.append(f"{m.upper()}: relocations per run **{fmt(rm, rh)}**, mean steps per episode "
                     f"**{fmt(sm, sh, 0)}**")
        if m == excluded:
            tde_bad = rm < bad_fraction * optimum
        else:
            reloc_ok &= rm >= min_reloc
            steps_ok &= sm >= min_steps
    v = REPRODUCED if reloc_ok and steps_ok and tde_bad else PARTLY if reloc_ok else NOT
    reason = (f"others relocate >= {min_reloc:g}: {'yes' if reloc_ok else 'no'}; others need >= "
              f"{min_steps:g} steps: {'yes' if steps_ok else 'no'}; {excluded.upper()} below "
              f"{bad_fraction} x {optimum}: {'yes' if tde_bad else 'no'}")
    return Judgement(v, reason, lines)


def rule_higher_around(final_returns: dict, high: tuple, low: tuple, around: float = 50.0,
                       tol: float = 15.0) -> Judgement:
    """F5b. Per run the mean external return of the last 20%. 'Higher': for every method in
    ``high``, mean - CI > the largest mean + CI of ``low``. 'Around +50': |mean - around| <=
    ``tol`` for each of ``high``. Both: reproduced; only higher: partly; else not."""
    stats = {m: mean_ci(np.asarray(v, float)) for m, v in final_returns.items()}
    lines = [f"{m.upper()}: final return **{fmt(mu, h)}**" for m, (mu, h) in stats.items()]
    ceiling = max(stats[m][0] + stats[m][1] for m in low)
    higher = all(stats[m][0] - stats[m][1] > ceiling for m in high)
    near = all(abs(stats[m][0] - around) <= tol for m in high)
    v = REPRODUCED if higher and near else PARTLY if higher else NOT
    reason = (f"{'/'.join(m.upper() for m in high)} above {'/'.join(m.upper() for m in low)} "
              f"beyond the CIs: {'yes' if higher else 'no'}; within ±{tol:g} of {around:g}: "
              f"{'yes' if near else 'no'}")
    return Judgement(v, reason, lines)


def rule_sometimes(any_hit) -> Judgement:
    """F5c. ``any_hit`` [runs]: the run delivered a banana at least once in the window. Reproduced
    if some but not all runs did ('sometimes'); partly if all did; not if none did."""
    a = np.asarray(any_hit, bool)
    k, n = int(a.sum()), a.size
    p, lo, hi = wilson(k, n)
    lines = [f"runs with a banana delivery: **{k} of {n}** ({p:.2f}, Wilson 95% CI "
             f"[{lo:.2f}, {hi:.2f}])"]
    v = REPRODUCED if 0 < k < n else PARTLY if k == n else NOT
    return Judgement(v, f"{k} of {n} runs (rule: some but not all)", lines)


def rule_push_unstable(banana_base, banana_more, window: int = 50, phase: float = 0.5,
                       lost_share: float = 0.25) -> Judgement:
    """F6. ``banana_*`` [runs, E]: episode ended at the banana merchant, with c = -100 (base) and
    c = -200. 'Pushes': the difference of the per-run banana fractions over all episodes has a
    95% CI above 0. 'Unstably': of the c = -200 runs with a banana phase (a 50-episode window
    with >= ``phase`` banana), at least ``lost_share`` end (last 20%) below ``phase``.
    Reproduced if both; partly if the difference is positive or some run has a banana phase."""
    b0 = np.asarray(banana_base, float)
    b1 = np.asarray(banana_more, float)
    E = b1.shape[1]
    k = last_k(E)
    f0, f1 = b0.mean(axis=1), b1.mean(axis=1)
    m0, h0 = mean_ci(f0)
    m1, h1 = mean_ci(f1)
    diff = m1 - m0
    hd = float(np.sqrt(h0 ** 2 + h1 ** 2))
    pushes = diff - hd > 0
    w = min(window, E)
    peaks = trailing_mean(b1, w)[:, w - 1:].max(axis=1)
    has_phase = peaks >= phase
    lost = has_phase & (b1[:, -k:].mean(axis=1) < phase)
    n_phase, n_lost = int(has_phase.sum()), int(lost.sum())
    unstable = n_phase > 0 and n_lost / n_phase >= lost_share
    lines = [f"banana fraction over all episodes: c=-100 **{fmt(m0, h0, 3)}**, c=-200 "
             f"**{fmt(m1, h1, 3)}** (difference {diff:+.3f} ± {hd:.3f}; {b1.shape[0]} runs each)",
             f"c=-200 runs with a banana phase ({w}-episode window >= {phase}): {n_phase}; of "
             f"those ending below {phase} in the last {k} episodes: {n_lost}"]
    v = (REPRODUCED if pushes and unstable else
         PARTLY if (diff > 0 or n_phase > 0) else NOT)
    reason = (f"push (difference CI above 0): {'yes' if pushes else 'no'}; unstable (>= "
              f"{lost_share:.0%} of banana-phase runs lose it): {'yes' if unstable else 'no'}")
    return Judgement(v, reason, lines)


def conv_return_episode(returns, window: int = 10, tol: float = 0.1) -> int | None:
    """The first episode from which the 10-episode moving average of the mean return stays >=
    its final level (mean of the last 20%) minus ``tol`` x |final| (minus 0.5)."""
    r = np.asarray(returns, float)
    k = last_k(r.shape[1])
    ma = trailing_mean(r.mean(axis=0), window)
    final = r[:, -k:].mean()
    return settle_episode(ma >= final - tol * abs(final) - 0.5)


def rule_faster(pairs: dict) -> Judgement:
    """F7. ``pairs``: scenario -> (CM returns [runs, E], SARSA returns [runs, E]). Convergence
    episode by :func:`conv_return_episode`, bootstrap CI over runs. Reproduced if CM converges
    earlier than SARSA in every scenario; partly if in some; else not."""
    lines, wins = [], []
    for scen, (cm, sa) in pairs.items():
        c1, c0 = conv_return_episode(cm), conv_return_episode(sa)
        ci1, ci0 = bootstrap_ci(conv_return_episode, np.asarray(cm)), bootstrap_ci(
            conv_return_episode, np.asarray(sa))
        fin = lambda x: np.asarray(x, float)[:, -last_k(np.asarray(x).shape[1]):].mean()
        win = c1 is not None and (c0 is None or c1 < c0)
        wins.append(win)
        lines.append(f"{scen}: CM converges at episode **{fmt_ep(c1)}** (CI {fmt_ci_ep(ci1)}, "
                     f"final return {fin(cm):.1f}), SARSA at **{fmt_ep(c0)}** (CI "
                     f"{fmt_ci_ep(ci0)}, final {fin(sa):.1f})")
    v = REPRODUCED if all(wins) else PARTLY if any(wins) else NOT
    return Judgement(v, f"CM earlier in {sum(wins)} of {len(wins)} scenarios", lines)


# ============================================================================ running
class Runner:
    """Runs (and memoises) every batch, with progress lines and time accounting."""

    def __init__(self, sizes, cache_dir=None, quiet=False):
        self.sizes = sizes
        self.cache_dir = cache_dir
        self.quiet = quiet
        self.memo = {}
        self.t0 = time.perf_counter()
        self.agent_steps = 0
        self.envs = {}
        self.batches = 0
        self.reused = 0  # batches whose every chunk came from --cache-dir

    def log(self, text):
        if not self.quiet:
            print(f"[{time.perf_counter() - self.t0:7.1f} s] {text}", file=sys.stderr, flush=True)

    def env(self, scenario, **kw):
        from .envs import make

        key = (scenario, tuple(sorted(kw.items())))
        if key not in self.envs:
            self.envs[key] = make(scenario, **kw)
        return self.envs[key]

    def grid(self, scenario, method, epsilon, alpha, gamma, seeds, *, c=None, seed=1,
             horizon=None, env_kw=None, td=None, beta=0.1, label="", **cfg):
        from . import sweep
        from .study import default_max_batch

        env_kw = env_kw or {}
        episodes = self.sizes["episodes"][scenario]
        horizon = horizon or self.sizes["horizon"]
        key = (scenario, tuple(sorted(env_kw.items())), method, td, tuple(epsilon), tuple(alpha),
               tuple(gamma), None if c is None else tuple(c), beta, seeds, seed, horizon,
               tuple(sorted(cfg.items())))
        if key in self.memo:
            return self.memo[key]
        env = self.env(scenario, **env_kw)
        t = time.perf_counter()
        cache = None
        before = 0
        if self.cache_dir:
            cache = os.path.join(self.cache_dir, scenario)
            os.makedirs(cache, exist_ok=True)
            before = len(os.listdir(cache))
        g = sweep.run_grid(env, method, epsilon=list(epsilon), alpha=list(alpha),
                           gamma=list(gamma), c=None if c is None else list(c), seeds=seeds,
                           episodes=episodes, horizon=horizon, seed=seed, beta=beta, td=td,
                           max_batch=default_max_batch(env, episodes), cache_dir=cache,
                           return_q=False, **cfg)
        self.agent_steps += g.agent_steps
        self.batches += 1
        if cache is not None and len(os.listdir(cache)) == before:
            self.reused += 1
        self.log(f"{scenario} {method}{'/' + td if td else ''} {label}: "
                 f"{int(np.prod(g.shape))} agents, {g.agent_steps / 1e6:.1f} M steps, "
                 f"{time.perf_counter() - t:.1f} s")
        self.memo[key] = g
        return g

    def one(self, scenario, method, setting, seeds=None, *, c=-100.0, **kw):
        """Results of one setting ``(epsilon, alpha, gamma)`` over ``seeds`` comparison seeds."""
        if seeds is None:
            seeds = self.sizes["market_seeds" if scenario == "market" else "seeds"]
        e, a, g = setting[:3]
        if method == "tde":
            e = 0.5
        return self.grid(scenario, method, [e], [a], [g], seeds, c=[c], **kw).results


def _study_grid(sizes):
    from . import sweep

    if sizes["grid"] is not None:
        return {k: list(v) for k, v in sizes["grid"].items()}
    return thesis.study_grid()


def choose_settings(runner, args, sizes):
    """``settings[scenario][source][method] = (epsilon, alpha, gamma, note)`` and the traps SARSA
    study arrays (for F3c)."""
    from .study import best_setting

    settings = {}
    traps_study = None
    for scen in SCENARIOS:
        settings[scen] = {"thesis": {}, "study": {}}
        for m in METHODS[scen]:
            settings[scen]["thesis"][m] = thesis.published_setting(scen, m)
        loaded = None
        if args.use_study_results:
            path = os.path.join(args.results_dir, scen, "summary.json")
            if os.path.exists(path):
                with open(path) as f:
                    loaded = json.load(f)
        for m in METHODS[scen]:
            if loaded and m in loaded.get("chosen_settings", {}):
                s = loaded["chosen_settings"][m]
                settings[scen]["study"][m] = (s["epsilon"], s["alpha"], s["gamma"],
                                              f"{path}: {s.get('source', '')}")
                continue
            grid = _study_grid(sizes)
            if m == "tde":
                grid["epsilon"] = [0.5]
            g = runner.grid(scen, m, grid["epsilon"], grid["alpha"], grid["gamma"],
                            sizes["study_seeds"], seed=0, horizon=sizes["study_horizon"],
                            label="parameter study")
            best, ret, steps = best_setting(g, runner.env(scen))
            settings[scen]["study"][m] = (best["epsilon"], best["alpha"], best["gamma"],
                                          f"parameter study here (mean return {ret:.2f}, "
                                          f"steps {steps:.0f})")
            if scen == "traps" and m == "sarsa":
                traps_study = (g.returns, dict(g.axes), g.steps)
        if scen == "traps" and traps_study is None:
            arrays = os.path.join(args.results_dir, scen, "arrays.npz")
            if loaded and os.path.exists(arrays):
                with np.load(arrays) as z:
                    if "study_sarsa_returns" in z.files:
                        ax = dict(loaded["parameter_study"]["sarsa"]["grid"])
                        r = z["study_sarsa_returns"]
                        ax["seed"] = list(range(r.shape[-2]))
                        traps_study = (r, ax, z["study_sarsa_steps"]
                                       if "study_sarsa_steps" in z.files else None)
            if traps_study is None:
                grid = _study_grid(sizes)
                g = runner.grid(scen, "sarsa", grid["epsilon"], grid["alpha"], grid["gamma"],
                                sizes["study_seeds"], seed=0, horizon=sizes["study_horizon"],
                                label="parameter study (Fig A.5)")
                traps_study = (g.returns, dict(g.axes), g.steps)
    return settings, traps_study


# ============================================================================ figures
def _curves_figure(panels, title, path, smooth=1):
    """Panels of mean curves with 95% bands: ``panels`` = [(subtitle, ylabel, {label: [runs, E]})]."""
    from . import plots
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, len(panels), figsize=(6 * len(panels), 3.8), squeeze=False)
    for ax, (sub, ylabel, series) in zip(axes[0], panels):
        for label, y in series.items():
            m, h = plots.mean_ci(np.asarray(y, float), axis=0)
            m, lo, hi = (trailing_mean(v, smooth) for v in (m, m - h, m + h))
            ep = np.arange(m.shape[0])
            ax.plot(ep, m, label=label, lw=1.2)
            ax.fill_between(ep, lo, hi, alpha=0.18, lw=0)
        ax.set(xlabel="episode", ylabel=ylabel, title=sub)
        ax.legend(fontsize=7)
    fig.suptitle(title)
    fig.tight_layout()
    plots._save(fig, path)


def _comparison_figure(curves, title, path):
    from . import plots

    plots.comparison({k: (r.returns, r.steps) for k, r in curves.items()}, title, path)


# ============================================================================ the report
@dataclasses.dataclass
class FindingResult:
    key: str
    source_text: str
    claim: str
    rule: str
    judgements: dict  # setting label -> Judgement
    figures: list
    note: str = ""


def _hit(res, env, name):
    return res.terminal == env.terminal_names.index(name)


def _final_frac(res, env, name):
    k = last_k(res.terminal.shape[1])
    return _hit(res, env, name)[:, -k:].mean(axis=1)


def _setting_text(s):
    return f"ε={s[0]:g}, α={s[1]:g}, γ={s[2]:g}"


def run_findings(runner, settings, traps_study, sizes, fig):
    """Every finding's experiments and verdicts."""
    out = []
    cmp = {}
    for scen in SCENARIOS:
        cmp[scen] = {}
        for src in SOURCES:
            cmp[scen][src] = {m: runner.one(scen, m, settings[scen][src][m], label=src)
                              for m in METHODS[scen]}
    env = {s: runner.env(s) for s in SCENARIOS}

    # comparison figures
    figs = {}
    for scen in SCENARIOS:
        for src in SOURCES:
            name = f"{scen}_{src}.png"
            _comparison_figure(cmp[scen][src], f"{scen}: {SOURCE_LABEL[src]}", fig(name))
            figs[(scen, src)] = name

    # F1
    opt = env["gridworld"].optimal_steps_by_name()["T0"]
    js = {SOURCE_LABEL[s]: rule_gridworld(cmp["gridworld"][s]["sarsa"].steps, opt)
          for s in SOURCES}
    out.append(FindingResult(
        "F1", "§4.1, Fig 4.1, Fig A.2",
        "\"reaches convergence at about 30 episodes of learning\" (A.2); \"with 22 actions 3 "
        "time-steps away from the optimum of 19 actions\" (Fig 4.1)",
        rule_gridworld.__doc__, js, [figs[("gridworld", "thesis")], figs[("gridworld", "study")]],
        "Fig 4.1 itself uses ε = 0.001; the published setting of §3.2 is ε = 0.0001."))

    # F2
    tg = env["two-goals"]
    js = {SOURCE_LABEL[s]: rule_converges_to(
        {m: _final_frac(cmp["two-goals"][s][m], tg, "T1") for m in ("sarsa", "tde", "cm")}, "T1")
        for s in SOURCES}
    f2 = "two-goals_T0.png"
    _curves_figure([(SOURCE_LABEL[s], "fraction of runs ending at T0 (10-ep. mean)",
                     {m.upper(): _hit(cmp["two-goals"][s][m], tg, "T0") for m in THESIS5})
                    for s in SOURCES], "scenario 1: episodes ending at T0 (+100)", fig(f2),
                   smooth=10)
    out.append(FindingResult(
        "F2a", "§4.2, Fig 4.2", "\"a convergence towards the smaller reward for SARSA, TDE and "
        "CM\"", rule_converges_to.__doc__, js,
        [figs[("two-goals", "thesis")], figs[("two-goals", "study")], f2]))
    js = {SOURCE_LABEL[s]: rule_converges_by(_hit(cmp["two-goals"][s]["im"], tg, "T0"), by=120)
          for s in SOURCES}
    out.append(FindingResult(
        "F2b", "§4.2, Fig 4.2", "\"The IM approach is able to converge towards the higher reward "
        "of +100 at about 120 episodes of learning\"", rule_converges_by.__doc__, js, [f2]))
    js = {SOURCE_LABEL[s]: rule_rise_and_fall(_hit(cmp["two-goals"][s]["cpm"], tg, "T0"))
          for s in SOURCES}
    out.append(FindingResult(
        "F2c", "§4.2, Fig 4.2", "\"The CPM approach does follow the IM approach delayed first but "
        "starts to avoid the higher reward at about 100 episodes\"; \"starts to diverge at about "
        "130 episodes\"", rule_rise_and_fall.__doc__, js, [f2]))

    # F3
    tr = env["traps"]
    js = {SOURCE_LABEL[s]: rule_converges_to(
        {m: _final_frac(cmp["traps"][s][m], tr, "T0") for m in THESIS5}, "T0 (+100)")
        for s in SOURCES}
    out.append(FindingResult(
        "F3a", "§4.2, Fig 4.3", "\"All approaches converge towards the reward of +100\"",
        rule_converges_to.__doc__, js, [figs[("traps", "thesis")], figs[("traps", "study")]]))
    js = {SOURCE_LABEL[s]: rule_fewer_steps({m: cmp["traps"][s][m].steps for m in THESIS5})
          for s in SOURCES}
    out.append(FindingResult(
        "F3b", "§4.2, Fig 4.3", "\"The TDE approach achieves full convergence regarding the reward "
        "a bit later, but with less than half of the time-steps required, since learning episode "
        "0\"", rule_fewer_steps.__doc__, js, [figs[("traps", "thesis")], figs[("traps", "study")]]))
    from . import plots

    r_study, ax_study, s_study = traps_study
    f3c = "traps_study_sarsa.png"
    plots.parameter_study(r_study, np.ones_like(r_study) if s_study is None else s_study,
                          ax_study, "scenario 2: SARSA parameter study (as Fig A.5)", fig(f3c))
    j = rule_study_preference(r_study, ax_study)
    out.append(FindingResult(
        "F3c", "§3.3.2, §4.1, Fig A.5", "\"indicates the use of a high γ, while using a very high "
        "rate of random exploration (ϵ ≥ 0.05)\"; \"The best results are observed for γ = 1.0\"",
        rule_study_preference.__doc__, {"parameter study arrays": j}, [f3c],
        f"Study: {len(ax_study['seed'])} seed(s) per setting, horizon {sizes['study_horizon']}."))

    # F4
    rl = env["relocating"]
    f4 = "relocating_relocations.png"
    import matplotlib.pyplot as plt

    fig4, axs = plt.subplots(1, 2, figsize=(12, 3.6))
    for a, s in zip(axs, SOURCES):
        names = list(THESIS5)
        a.boxplot([cmp["relocating"][s][m].relocations.sum(axis=1) for m in names],
                  tick_labels=names)
        a.axhline(19, color="green", ls="--", lw=1, label="thesis optimum 19")
        a.set(title=SOURCE_LABEL[s], ylabel="relocations per run")
        a.legend(fontsize=7)
    plots._save(fig4, fig(f4))
    js = {SOURCE_LABEL[s]: rule_relocations(
        {m: cmp["relocating"][s][m].relocations.sum(axis=1) for m in THESIS5},
        {m: cmp["relocating"][s][m].steps for m in THESIS5}, optimum=19) for s in SOURCES}
    E3 = sizes["episodes"]["relocating"]
    out.append(FindingResult(
        "F4", "§4.2, Fig 4.4", "\"SARSA, IM, CM and CPM converge towards the reward of +10 and "
        "are able to reposition the terminal state 19 times which is the optimum. Though they "
        "need 500 or more time-steps in every episode\"; \"TDE performs surprisingly bad\"",
        rule_relocations.__doc__, js,
        [figs[("relocating", "thesis")], figs[("relocating", "study")], f4],
        f"With {E3} episodes and a relocation after every {rl.relocate_every} visits, an agent "
        f"that reaches the target in every episode relocates it {E3 // rl.relocate_every} times: "
        f"the {E3 // rl.relocate_every}th move happens on the final visit (episode {E3}), which "
        "the thesis apparently does not count (a move after the last episode is never seen). "
        "jaxim counts every move; the rule accepts >= 18."))

    # F5
    mk = env["market"]
    js = {SOURCE_LABEL[s]: rule_converges_to(
        {m: _final_frac(cmp["market"][s][m], mk, "apple") for m in ("sarsa", "tde", "cm")},
        "the apple merchant") for s in SOURCES}
    f5 = "market_terminals.png"
    _curves_figure([(f"{fr} ({SOURCE_LABEL['thesis']})", "fraction of runs (10-ep. mean)",
                     {m.upper(): _hit(cmp["market"]["thesis"][m], mk, fr) for m in THESIS5})
                    for fr in mk.terminal_names], "market: episodes ending at each merchant",
                   fig(f5), smooth=10)
    out.append(FindingResult(
        "F5a", "§4.2, Fig 4.5", "\"SARSA, TDE and CM are converging towards the terminal state "
        "which is the easiest to reach but provides the lowest reward of 10\"",
        rule_converges_to.__doc__, js, [figs[("market", "thesis")], figs[("market", "study")], f5]))

    def finals(res):
        return res.returns[:, -last_k(res.returns.shape[1]):].mean(axis=1)

    js = {SOURCE_LABEL[s]: rule_higher_around({m: finals(cmp["market"][s][m]) for m in THESIS5},
                                              high=("im", "cpm"), low=("sarsa", "tde", "cm"))
          for s in SOURCES}
    out.append(FindingResult(
        "F5b", "§4.2, Fig 4.5, Fig 4.6", "\"these approaches only seem to converge towards the "
        "medium reward of 50 ... picking up an orange\"; \"the superior performance of our IM and "
        "CPM approach regarding the observed reward\"", rule_higher_around.__doc__, js,
        [figs[("market", "thesis")], figs[("market", "study")], f5]))

    def banana_any(res):
        w = min(100, res.terminal.shape[1])
        return _hit(res, mk, "banana")[:, -w:].any(axis=1)

    js = {SOURCE_LABEL[s]: rule_sometimes(banana_any(cmp["market"][s]["cpm"])) for s in SOURCES}
    out.append(FindingResult(
        "F5c", "§3.5.5, §4.2, Fig A.40", "\"even manages to learn to bring a banana to the banana "
        "merchant\"", rule_sometimes.__doc__ + " Window: the last 100 episodes.", js, [f5]))

    # F6
    sweep_mk = runner.grid("market", "im", [FIG47[0]], [FIG47[1]], [FIG47[2]],
                           sizes["market_seeds"], c=list(C_SWEEP), label="c sweep (Fig 4.7)")
    r100 = sweep_mk.sel(c=-100.0).results
    r200 = sweep_mk.sel(c=-200.0).results
    f6 = "fig47_c.png"
    _curves_figure([("external reward", "reward per episode",
                     {"IM c=-100": r100.returns, "IM c=-200": r200.returns}),
                    ("banana deliveries", "fraction of runs (10-ep. mean)",
                     {"IM c=-100": _hit(r100, mk, "banana"), "IM c=-200": _hit(r200, mk, "banana")})],
                   f"market, IM {_setting_text(FIG47)}: c = -100 vs -200", fig(f6), smooth=10)
    j = rule_push_unstable(_hit(r100, mk, "banana"), _hit(r200, mk, "banana"))
    out.append(FindingResult(
        "F6", "§4.2, Fig 4.7", "\"The IM approach is starting to converge towards the highest "
        "reward of +100 provided by the banana merchant between episodes 130 and 230. The agent "
        "then goes randomly back\"", rule_push_unstable.__doc__,
        {f"Fig 4.7 setting ({_setting_text(FIG47)})": j}, [f6],
        "The thesis shows one run per c; here every run of both c values shares seeds."))

    # F7
    js = {SOURCE_LABEL[s]: rule_faster(
        {sc: (cmp[sc][s]["cm"].returns, cmp[sc][s]["sarsa"].returns)
         for sc in ("two-goals", "market")}) for s in SOURCES}
    out.append(FindingResult(
        "F7", "§4.2 (end), §3.4.2", "\"Our CM approach does not seem to bring many benefits, at "
        "best a faster convergence than SARSA towards the same reward in scenario 1 and scenario "
        "4\"", rule_faster.__doc__, js,
        [figs[("two-goals", "thesis")], figs[("market", "thesis")]]))
    return out, cmp


def _perf_row(label, res, env, extra=""):
    from .study import final_performance

    row = final_performance(res, env, res.returns.shape[1])
    cells = [label, fmt(row["final_return_mean"], row["final_return_ci95"]),
             fmt(row["final_steps_mean"], row["final_steps_ci95"], 1)]
    cells += [f"{row['terminal_fractions'][n]:.2f}" for n in env.terminal_names]
    cells.append(f"{row['terminal_fractions']['time-out']:.2f}")
    if env.relocate_every:
        cells.append(fmt(row["relocations_mean"], row["relocations_ci95"]))
    return cells, row


def _table(env, rows):
    head = ["variant", "final return", "final steps"] + [f"→{n}" for n in env.terminal_names] + [
        "time-out"] + (["relocations"] if env.relocate_every else [])
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    lines += ["| " + " | ".join(r) + " |" for r in rows]
    return lines


def run_sensitivity(runner, settings, sizes, fig):
    """Sections: [(title, text lines)]."""
    from . import engine

    sec = []
    n = sizes["sens_seeds"]
    th = lambda sc, m: settings[sc]["thesis"][m]

    def pick(seq):  # --quick: the first case of each block only (fewer compiles)
        return tuple(seq)[:1] if sizes.get("trim") else tuple(seq)

    def block(title, intro, scen, variants, figname, env_kw_default=None):
        env = runner.env(scen, **(env_kw_default or {}))
        rows, curves = [], {}
        for label, res, e in variants:
            cells, _ = _perf_row(label, res, e or env)
            rows.append(cells)
            curves[label] = res
        _comparison_figure(curves, f"{scen}: {title}", fig(figname))
        return [intro, ""] + _table(env, rows) + ["", f"![{title}](figures/{figname})", ""]

    # tie-breaking
    lines = []
    for scen, m in pick((("gridworld", "sarsa"), ("two-goals", "im"))):
        s = th(scen, m)
        v = [(f"{m.upper()} random ties", runner.one(scen, m, s, n, label="ties random"), None),
             (f"{m.upper()} first-index ties",
              runner.one(scen, m, s, n, random_ties=False, label="ties first"), None)]
        lines += block("tie-breaking", f"**{scen}, {m.upper()} ({_setting_text(s)}), {n} seeds.**",
                       scen, v, f"sens_ties_{scen}.png")
    sec.append(("Tie-breaking (docs/design.md §3.1: random_ties True vs False)", lines))

    # tau
    lines = []
    for scen in pick(("traps", "market")):
        s = th(scen, "tde")
        v = [(f"TDE tau={t:g}", runner.one(scen, "tde", s, n, tau=t, label=f"tau {t}"), None)
             for t in (0.1, 0.5)]
        lines += block("TDE tau", f"**{scen}, TDE (α={s[1]:g}, γ={s[2]:g}), {n} seeds.** tau = 0.1 "
                       "ends near 3e-4; tau = 0.5 keeps the printed denominator.", scen, v,
                       f"sens_tau_{scen}.png")
    sec.append(("TDE's tau (docs/design.md §3.7: 0.1 vs 0.5)", lines))

    # CPM first visits
    fields = {f.name for f in dataclasses.fields(engine.Config)}
    lines = []
    if "cpm_first" in fields:
        for scen in pick(("two-goals", "market")):
            s = th(scen, "cpm")
            v = [(f"CPM first={val}", runner.one(scen, "cpm", s, n, cpm_first=val,
                                                 label=f"cpm_first {val}"), None)
                 for val in ("zero-reward", "zero-mean")]
            lines += block("CPM first visits", f"**{scen}, CPM ({_setting_text(s)}), {n} seeds.**",
                           scen, v, f"sens_cpm_first_{scen}.png")
    else:
        lines = ["| variant | result |", "|---|---|",
                 "| CPM first visits: zero-reward vs zero-mean | not available in this engine "
                 "version (engine.Config has no field `cpm_first`) |", ""]
    sec.append(("CPM's first visits (docs/design.md §3.6)", lines))

    # relocation every 5 vs 10
    lines = []
    E = sizes["episodes"]["relocating"]
    for m in pick(("sarsa", "im")):
        s = th("relocating", m)
        v = []
        for k in (10, 5):
            res = runner.one("relocating", m, s, n, env_kw={"relocate_every": k},
                             label=f"relocate every {k}")
            v.append((f"{m.upper()} every {k} (max {E // k})", res,
                      runner.env("relocating", relocate_every=k)))
        lines += block("relocation interval", f"**relocating, {m.upper()} ({_setting_text(s)}), "
                       f"{n} seeds.**", "relocating", v, f"sens_relocate_{m}.png")
    sec.append(("Relocation after 5 vs 10 visits (docs/design.md §3.3)", lines))

    # SARSA vs Q-learning under IM
    lines = []
    for scen in pick(("two-goals", "market")):
        s = th(scen, "im")
        v = [("IM + SARSA", runner.one(scen, "im", s, n, label="im sarsa"), None),
             ("IM + Q-learning", runner.one(scen, "im", s, n, td="qlearning", label="im q"), None)]
        lines += block("IM: SARSA vs Q-learning", f"**{scen}, IM ({_setting_text(s)}), {n} "
                       "seeds.**", scen, v, f"sens_im_td_{scen}.png")
    sec.append(("SARSA vs Q-learning under IM", lines))
    return sec


def run_future(runner, settings, sizes, fig):
    sec = []
    th = lambda sc, m: settings[sc]["thesis"][m]

    def seeds_for(scen):
        return sizes["market_seeds"] if scen == "market" else sizes["seeds"]

    # bands
    lines = ["Ranged misachievement: l_g <= band counts as full competence (l_g = 0). Thesis "
             "parameters; the best final return per row block is named.", ""]
    for scen in ("two-goals", "market"):
        env = runner.env(scen)
        for m in ("im", "cpm"):
            s = th(scen, m)
            rows, curves, best = [], {}, None
            for b in sizes["bands"]:
                res = runner.one(scen, m, s, seeds_for(scen), band=b, label=f"band {b}")
                cells, row = _perf_row(f"{m.upper()} band={b:g}", res, env)
                rows.append(cells)
                curves[f"band={b:g}"] = res
                if best is None or row["final_return_mean"] > best[1]:
                    best = (b, row["final_return_mean"])
            name = f"future_band_{scen}_{m}.png"
            _comparison_figure(curves, f"{scen}: {m.upper()} with ranged misachievement",
                               fig(name))
            lines += [f"**{scen}, {m.upper()} ({_setting_text(s)}), {seeds_for(scen)} seeds.** "
                      f"Highest final return with band = {best[0]:g}.", ""] + _table(env, rows) + [
                "", f"![band](figures/{name})", ""]
    sec.append(("Ranged levels of misachievement (§4.2, §5.3)", lines))

    # count
    env = runner.env("traps")
    n = sizes["sens_seeds"]
    rows, curves = [], {}
    tde = runner.one("traps", "tde", th("traps", "tde"), n, label="tde (count block)")
    cells, _ = _perf_row("TDE (thesis)", tde, env)
    rows.append(cells)
    curves["TDE"] = tde
    for eps in (0.01, 0.1):
        s = (eps, 0.5, 1.0)
        res = runner.one("traps", "sarsa", s, n, label=f"sarsa eps {eps} (count block)")
        rows.append(_perf_row(f"SARSA ε={eps:g}", res, env)[0])
        curves[f"SARSA ε={eps:g}"] = res
        for beta in BETAS:
            res = runner.one("traps", "count", s, n, beta=beta, label=f"count eps {eps} b {beta}")
            rows.append(_perf_row(f"count ε={eps:g} β={beta:g}", res, env)[0])
            curves[f"count ε={eps:g} β={beta:g}"] = res
    _comparison_figure(curves, "traps: count-based bonus vs SARSA and TDE", fig("future_count.png"))
    sec.append(("Count-based intrinsic reward on the traps (§4.2's suggestion)", [
        f"r_i = -β log(1 + n(s')) on every step (jaxim.agents.intrinsic.count_reward); α = 0.5, "
        f"γ = 1.0; {n} seeds.", ""] + _table(env, rows) + ["", "![count](figures/future_count.png)",
                                                            ""]))

    # c sweep
    lines = []
    for scen, s in (("market", FIG47), ("two-goals", th("two-goals", "im"))):
        env = runner.env(scen)
        nseeds = sizes["market_seeds"] if scen == "market" else n
        g = runner.grid(scen, "im", [s[0]], [s[1]], [s[2]], nseeds, c=list(C_SWEEP),
                        label="c sweep")
        rows, curves = [], {}
        for cval in C_SWEEP:
            res = g.sel(c=cval).results
            rows.append(_perf_row(f"IM c={cval:g}", res, env)[0])
            curves[f"c={cval:g}"] = res
        name = f"future_c_{scen}.png"
        _comparison_figure(curves, f"{scen}: IM, constant c", fig(name))
        lines += [f"**{scen}, IM ({_setting_text(s)}), {nseeds} seeds.**", ""] + _table(
            env, rows) + ["", f"![c](figures/{name})", ""]
    sec.append(("The constant c (§5.3)", lines))
    return sec


def _environment_text():
    import jax

    from .study.outputs import versions

    v = versions()
    devs = jax.devices()
    return (f"jaxim {v['jaxim']}, JAX {v['jax']}, NumPy {v['numpy']}, Python {v['python']}; "
            f"{v['platform']}; {os.cpu_count()} CPU core(s); {len(devs)} JAX device(s) "
            f"({devs[0].platform})")


def write_report(path, args, argv, sizes, settings, findings, sens, future, runner, seconds):
    now = datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%d %H:%M UTC")
    cmd = "python -m jaxim.reproduce" + ("" if not argv else " " + " ".join(argv))
    L = ["# Reproduction report: the thesis's findings in jaxim", ""]
    L += [f"> **Generated file — do not edit by hand.** Written by `{cmd}` on {now}, in "
          f"{seconds / 60:.1f} min ({runner.agent_steps / 1e6:.0f} M agent-steps; "
          f"{runner.reused} of {runner.batches} batches reused from --cache-dir).",
          f"> Versions and machine: {_environment_text()}.", ""]
    if args.quick:
        L += ["> **QUICK MODE**: tiny sizes (few seeds, few episodes, short horizon, a tiny "
              "parameter grid). The numbers and verdicts are meaningless; this run only checks "
              "that every section is produced.", ""]
    L += ["Each finding: the thesis's claim (quoted, with its section or figure), the rule that "
          "judges it (written in code: `jaxim/reproduce.py`, the `rule_*` functions), jaxim's "
          "numbers (mean over runs with the 95% CI, normal approximation unless named "
          "bootstrap or Wilson) and a verdict, once with the thesis's published parameters "
          "and once with the best settings of the parameter study.", ""]
    L += ["## Sizes and seeds", "",
          "| item | value |", "|---|---|",
          f"| comparison seeds | {sizes['seeds']} per method ({sizes['market_seeds']} on the market, "
          "as Fig 4.5); base seed 1 |",
          f"| sensitivity / count / two-goals c-sweep seeds | {sizes['sens_seeds']} |",
          f"| episodes | " + ", ".join(f"{k} {v}" for k, v in sizes["episodes"].items()) + " |",
          f"| horizon | {sizes['horizon']} steps (comparisons, sensitivity, future work) |",
          f"| parameter study | {sizes['study_seeds']} seed(s) per setting (base seed 0), horizon "
          f"{sizes['study_horizon']}, grid " + (
              "ε {0.0001, 0.001, 0.01, 0.05, 0.1, 0.5} × α {0, .25, .5, .75, 1} × γ "
              "{0, .25, .5, .75, 1} (TDE: α × γ)" if sizes["grid"] is None else
              json.dumps(sizes["grid"])) + (" — chosen settings read from results/ where "
                                            "present (--use-study-results)"
                                            if args.use_study_results else "") + " |",
          "| best setting | highest mean external return over all episodes and seeds, ties to "
          "fewer steps (jaxim.study.best_setting) |", ""]
    if sizes["study_horizon"] < sizes["horizon"] or sizes["study_seeds"] < 5:
        L += [f"The parameter study is smaller than the thesis's (20 seeds, horizon 5000) to fit "
              f"the time budget of the full run: {sizes['study_seeds']} seed(s), horizon "
              f"{sizes['study_horizon']}. Its settings only choose what the comparisons run; "
              "every comparison runs the full horizon.", ""]
    L += ["## Settings compared", "", "| scenario | method | thesis (ε, α, γ) | note | study best "
          "(ε, α, γ) | note |", "|---|---|---|---|---|---|"]
    for scen in SCENARIOS:
        for m in METHODS[scen]:
            t, s = settings[scen]["thesis"][m], settings[scen]["study"][m]
            te = "schedule" if m == "tde" else f"{t[0]:g}"
            se = "schedule" if m == "tde" else f"{s[0]:g}"
            L.append(f"| {scen} | {m.upper()} | {te}, {t[1]:g}, {t[2]:g} | {t[3]} | {se}, "
                     f"{s[1]:g}, {s[2]:g} | {s[3]} |")
    L += ["", "TDE's ε is its schedule: 0.5 for the first quarter of the episodes, then "
          "0.5·exp(-(t - E/4)/(τE)) with τ = 0.1 (docs/design.md §3.7).", ""]
    L += ["## Verdicts", "", "| finding | thesis | jaxim | verdict |", "|---|---|---|---|"]
    for f in findings:
        for label, j in f.judgements.items():
            L.append(f"| {f.key}: {FINDINGS[f.key]} | {f.source_text} | {label}: {j.reason} | "
                     f"**{j.verdict}** |")
    L += ["", "## Findings", ""]
    for f in findings:
        L += [f"### {f.key}. {FINDINGS[f.key]}", "",
              f"**Thesis** ({f.source_text}): {f.claim}.", "",
              f"**Rule:** {' '.join(f.rule.split())}", ""]
        for label, j in f.judgements.items():
            L.append(f"**jaxim, {label}:**")
            L.append("")
            L += [f"- {line}" for line in j.lines]
            L += ["", f"**Verdict ({label}): {j.verdict}** — {j.reason}.", ""]
        if f.note:
            L += [f"*Note:* {f.note}", ""]
        for name in dict.fromkeys(f.figures):
            L += [f"![{f.key}](figures/{name})", ""]
    L += ["## Sensitivity to the open choices", "",
          "docs/design.md §3 lists the choices the thesis leaves open. Each table: final return and "
          "steps (last 20% of episodes, mean ± 95% CI over runs), the fraction of those episodes "
          "ending at each terminal or timing out, with the thesis's parameters.", ""]
    for title, lines in sens:
        L += [f"### {title}", ""] + lines
    L += ["## The thesis's future work", ""]
    for title, lines in future:
        L += [f"### {title}", ""] + lines
    L += ["## What is missing", "",
          "- The thesis's per-run detail figures (A.2-A.40: reward per time-step, heat maps, "
          "Q-function arrows) are not redrawn here; `python -m jaxim.study` draws them.",
          "- Fig 4.1's drawn paths (optimal vs learnt) are summarised by the final steps only.",
          "- The thesis's parameter study used 20 seeds per setting; see the sizes above.",
          "- Where the thesis publishes no setting (TDE on scenarios 1 and 3) the 'thesis' row "
          "uses SARSA's α, γ (named in the settings table).", ""]
    text = "\n".join(L)
    from .io import atomic_text

    atomic_text(path, text)
    return text


# ============================================================================ CLI
def build_parser():
    p = argparse.ArgumentParser(prog="python -m jaxim.reproduce",
                                description="Run every experiment behind the thesis's findings "
                                            "and write DIR/reproduction.md with figures.")
    p.add_argument("--quick", action="store_true", help="tiny sizes (< 60 s): checks the report")
    p.add_argument("--out", default="docs", help="output folder (default docs/): the report at "
                   "DIR/reproduction.md, figures at DIR/figures/")
    p.add_argument("--study-seeds", type=int, default=None,
                   help="seeds per setting of the parameter study (default 5)")
    p.add_argument("--study-horizon", type=int, default=None,
                   help="horizon of the parameter study (default 5000, as the comparisons)")
    p.add_argument("--seeds", type=int, default=None, help="comparison seeds (default 50)")
    p.add_argument("--market-seeds", type=int, default=None,
                   help="comparison seeds on the market (default 20, as Fig 4.5)")
    p.add_argument("--sens-seeds", type=int, default=None,
                   help="seeds of the sensitivity runs (default 20)")
    p.add_argument("--use-study-results", action="store_true",
                   help="take chosen_settings from RESULTS/<scenario>/summary.json of "
                        "`python -m jaxim.study` where present, instead of running the study")
    p.add_argument("--results-dir", default="results", help="where --use-study-results looks")
    p.add_argument("--cache-dir", default=None,
                   help="keep finished chunks here so an interrupted run resumes")
    p.add_argument("--quiet", action="store_true", help="no progress lines")
    return p


def main(argv=None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    parser = build_parser()
    args = parser.parse_args(argv)
    sizes = dict(QUICK if args.quick else FULL)
    sizes["episodes"] = dict(sizes["episodes"])
    for name in ("study_seeds", "study_horizon", "seeds", "market_seeds", "sens_seeds"):
        v = getattr(args, name)
        if v is not None:
            if v < 1:
                parser.error(f"--{name.replace('_', '-')} must be a positive integer, got {v}")
            sizes[name] = v
    from .devices import configure_cpu_devices

    configure_cpu_devices()
    t0 = time.perf_counter()
    out = args.out
    figdir = os.path.join(out, "figures")
    os.makedirs(figdir, exist_ok=True)

    def fig(name):
        return os.path.join(figdir, name)

    runner = Runner(sizes, cache_dir=args.cache_dir, quiet=args.quiet)
    runner.log(f"reproduce: {'QUICK ' if args.quick else ''}sizes {sizes}")
    settings, traps_study = choose_settings(runner, args, sizes)
    findings, _ = run_findings(runner, settings, traps_study, sizes, fig)
    sens = run_sensitivity(runner, settings, sizes, fig)
    future = run_future(runner, settings, sizes, fig)
    seconds = time.perf_counter() - t0
    write_report(os.path.join(out, "reproduction.md"), args, argv, sizes, settings, findings,
                 sens, future, runner, seconds)
    runner.log(f"wrote {os.path.join(out, 'reproduction.md')} in {seconds:.1f} s")
    for f in findings:
        for label, j in f.judgements.items():
            print(f"{f.key:4s} {label:28s} {j.verdict}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
