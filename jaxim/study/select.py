"""Stage (b): which setting of a parameter study is best, and the final-performance row.

A *criterion* scores every run of a grid cell; a cell's score is the mean over its seeds, the
best cell has the highest score, and ties (scores equal to 1e-9) go to fewer mean steps, then to
the first cell in grid order. The default, ``efficient-rate``, values what the thesis values
when it picks settings by where "convergence is reached best" (captions of Figs A.1-A.40): a
high return at the end of learning, reached in few steps counted over all the steps spent
(time-outs included), on every seed (a seed that never learns scores near 0 and pulls the mean
down). ``efficient-return`` averages the same ratio per episode, which lets a few 5000-step
time-outs cost little (docs/design.md §3.9). ``mean-return`` is the old rule (all episodes),
which prefers a random walker that now and then stumbles onto a far, rich terminal
(Fig A.31's warning: small gamma gives "a bit higher mean reward, but also much more
time-steps").
"""

from __future__ import annotations

from typing import Callable, NamedTuple

import numpy as np

from .. import stats, thesis

#: The convergence test (docs/design.md §3.9): in the final window, at least ``CONVERGED_SEEDS`` of the seeds end at
#: least ``CONVERGED_EPISODES`` of their episodes at one terminal, with median steps (of those
#: episodes) at most ``CONVERGED_SLACK`` x the optimum of the goal each episode had (in the
#: relocating world the target's cell during that episode, so a run is judged per target).
CONVERGED_SEEDS = 0.8
CONVERGED_EPISODES = 0.8
CONVERGED_SLACK = 3.0


def reference_steps(env) -> np.ndarray:
    """``p*_g`` per terminal index (§3.4's BFS optimum from S); in the relocating world the
    initial target's (use :func:`episode_optimum` there: the target moves)."""
    return np.asarray(list(env.optimal_steps_by_name().values()), np.float64)


def episode_optimum(env, terminal, target_cell=None) -> np.ndarray:
    """``[..., E]``: the BFS optimum ``p*`` of the goal each episode had. In the relocating world
    the goal is where the target stood during that episode (``Results.target_cell``), so an
    episode is measured against its own target, not the first one; elsewhere the terminal it
    reached (a time-out: terminal 0's, which never matters, its score being its return)."""
    terminal = np.asarray(terminal)
    if getattr(env, "relocate_every", 0):
        if target_cell is None:
            raise ValueError("the relocating world needs the episodes' target cells "
                             "(Results.target_cell) to know each episode's optimum")
        opt = np.asarray(env.optimal_steps, np.float64)
        return opt[np.maximum(np.asarray(target_cell), 0)]
    return reference_steps(env)[np.maximum(terminal, 0)]


def final_slice(episodes: int) -> slice:
    """The final window: the last 20% of the episodes (``thesis.final_window``)."""
    return slice(episodes - thesis.final_window(episodes), episodes)


def weighted_returns(returns, steps, terminal, p) -> np.ndarray:
    """Per episode ``G * min(1, p / T)`` with ``p`` the episode's own optimum ``[..., E]`` (see
    :func:`efficient_returns`)."""
    terminal = np.asarray(terminal)
    weight = np.minimum(1.0, np.asarray(p, np.float64)
                        / np.maximum(np.asarray(steps, np.float64), 1.0))
    g = np.asarray(returns, np.float64)
    return np.where((terminal >= 0) & (g >= 0), g * weight, g)


def efficient_returns(returns, steps, terminal, optimal) -> np.ndarray:
    """Per episode ``G * min(1, p*_g / T)``: the external return ``G`` weighted by how close the
    episode's ``T`` steps came to the optimum ``p*_g`` of the terminal ``g`` it reached. A
    negative ``G`` (and a time-out, whose ``G`` is its wall and trap costs, <= 0) is kept as it
    is: weighting must not make a bad episode look better by being longer (with the weight, an
    agent that bumps for 1000 steps in the relocating world scored near 0 and was chosen).
    Shapes ``[..., E]``; ``optimal`` ``[terminals]``."""
    terminal = np.asarray(terminal)
    p = np.asarray(optimal, np.float64)[np.maximum(terminal, 0)]
    return weighted_returns(returns, steps, terminal, p)


def _efficient(returns, steps, terminal, p):
    last = final_slice(returns.shape[-1])
    score = weighted_returns(returns[..., last], steps[..., last], terminal[..., last],
                             p[..., last])
    return score.mean(axis=-1), np.asarray(steps[..., last], np.float64).mean(axis=-1)


def _efficient_rate(returns, steps, terminal, p):
    last = final_slice(returns.shape[-1])
    g = np.asarray(returns[..., last], np.float64).mean(axis=-1)
    t = np.asarray(steps[..., last], np.float64)
    reached = np.asarray(terminal[..., last]) >= 0
    rate = np.where(reached, np.asarray(p[..., last], np.float64), 0.0).sum(axis=-1) / \
        np.maximum(t.sum(axis=-1), 1.0)
    return np.where(g >= 0, g * np.minimum(1.0, rate), g), t.mean(axis=-1)


def _final_return(returns, steps, terminal, p):
    last = final_slice(returns.shape[-1])
    return (np.asarray(returns[..., last], np.float64).mean(axis=-1),
            np.asarray(steps[..., last], np.float64).mean(axis=-1))


def _mean_return(returns, steps, terminal, p):
    return (np.asarray(returns, np.float64).mean(axis=-1),
            np.asarray(steps, np.float64).mean(axis=-1))


class Criterion(NamedTuple):
    """A selection rule: ``per_run(returns, steps, terminal, p)`` maps ``[..., E]`` arrays (``p``:
    each episode's own optimum, :func:`episode_optimum`) to per-run ``(score, steps)`` ``[...]``;
    ``needs_world``: whether it uses ``p``."""

    name: str
    formula: str
    per_run: Callable
    needs_world: bool


CRITERIA = {c.name: c for c in (
    Criterion("efficient-return",
              "mean over seeds of the mean over the last 20% of episodes of "
              "G * min(1, p*_g / T) (G external return, T steps, p*_g the BFS optimum of the "
              "terminal reached, in the relocating world of the target's cell in that episode; "
              "a negative G or a time-out scores its G); ties to fewer mean final steps",
              _efficient, True),
    Criterion("efficient-rate",
              "mean over seeds of: the mean external return G over the last 20% of episodes "
              "times min(1, sum of p*_g over the episodes that reached a terminal / sum of T "
              "over all of them) (the steps of time-outs count; p*_g as efficient-return's; "
              "a negative mean G scores itself); ties to fewer mean final steps",
              _efficient_rate, True),
    Criterion("final-return",
              "mean over seeds of the mean external return over the last 20% of episodes; "
              "ties to fewer mean final steps", _final_return, False),
    Criterion("mean-return",
              "mean external return over all episodes and seeds; ties to fewer mean steps",
              _mean_return, False),
)}
DEFAULT_CRITERION = "efficient-rate"


def criterion(name: str | None) -> Criterion:
    """The criterion called ``name`` (``None``: the default)."""
    name = DEFAULT_CRITERION if name is None else name
    if name not in CRITERIA:
        raise ValueError(f"unknown selection criterion {name!r}; allowed: {', '.join(CRITERIA)}")
    return CRITERIA[name]


def cell_scores(grid_result, env=None, criterion_name: str | None = None):
    """Per-run criterion ``(score, steps)``, each ``[*grid axes]`` (the last axis the seeds)."""
    crit = criterion(criterion_name)
    if crit.needs_world and env is None:
        raise ValueError(f"criterion {crit.name!r} needs the world (env=...) for p*_g; "
                         f"criteria that do not: "
                         + ", ".join(n for n, c in CRITERIA.items() if not c.needs_world))
    axes = list(grid_result.axes)
    if axes[-1] != "seed":
        raise ValueError(f"the grid's last axis must be 'seed', got axes {axes}")
    p = (episode_optimum(env, grid_result.terminal, getattr(grid_result, "target_cell", None))
         if env is not None else None)
    return crit.per_run(grid_result.returns, grid_result.steps, grid_result.terminal, p)


def rank_settings(grid_result, env=None, criterion_name: str | None = None, top: int = 5):
    """The ``top`` best cells of a parameter study, best first: dicts with the cell's
    ``setting``, its ``score`` (mean over seeds) with the Student-t ``score_ci95`` and its
    ``runs``, and its mean ``steps`` (over the criterion's episodes and the seeds)."""
    score, steps = cell_scores(grid_result, env, criterion_name)
    n = score.shape[-1]
    mean, half = stats.mean_ci(score.reshape(-1, n), axis=1)
    cell_steps = steps.reshape(-1, n).mean(axis=1)
    order = np.lexsort((cell_steps, -np.round(mean, 9)))  # stable: then the first cell
    settings = grid_result.settings()
    return [{"setting": settings[i], "score": float(mean[i]), "score_ci95": float(half[i]),
             "runs": int(n), "steps": float(cell_steps[i])} for i in order[:top]]


def run_scores(res, env, criterion_name: str | None = None):
    """The criterion's per-run ``(score, steps)`` ``[runs]`` of one batch of runs (engine
    ``Results`` or anything with ``returns``, ``steps``, ``terminal`` ``[runs, E]``): a chosen
    cell's score on other seeds than the study's."""
    crit = criterion(criterion_name)
    p = episode_optimum(env, res.terminal, getattr(res, "target_cell", None))
    return crit.per_run(np.asarray(res.returns), np.asarray(res.steps),
                        np.asarray(res.terminal), p)


def best_setting(grid_result, env=None, criterion_name: str | None = None):
    """Stage (b): ``(setting, score, steps)`` of the best cell under the criterion (default
    ``efficient-rate``; see :data:`CRITERIA` and the module docstring)."""
    best = rank_settings(grid_result, env, criterion_name, top=1)[0]
    return best["setting"], best["score"], best["steps"]


def converged_runs(steps, terminal, optimal) -> np.ndarray:
    """Per run ``[runs]``: whether, in the final window, at least ``CONVERGED_EPISODES`` of its
    episodes end at one terminal with median ``T / p*`` (of those) at most ``CONVERGED_SLACK``.
    ``steps``, ``terminal``: ``[runs, E]``; ``optimal``: ``p*`` per terminal ``[terminals]``, or
    each episode's own ``[runs, E]`` (:func:`episode_optimum`; the relocating world's, where
    the target, and so the optimum, changes between episodes)."""
    last = final_slice(np.shape(terminal)[-1])
    t = np.asarray(terminal)[:, last]
    s = np.asarray(steps, np.float64)[:, last]
    optimal = np.asarray(optimal, np.float64)
    p = (optimal[:, last] if optimal.ndim == 2 else optimal[np.maximum(t, 0)])
    ratio = s / np.maximum(p, 1.0)
    out = np.zeros(t.shape[0], bool)
    for r in range(t.shape[0]):
        hit = t[r][t[r] >= 0]
        if hit.size == 0:
            continue
        g = int(np.bincount(hit).argmax())
        at = t[r] == g
        out[r] = (at.mean() >= CONVERGED_EPISODES
                  and np.median(ratio[r][at]) <= CONVERGED_SLACK)
    return out


def convergence(res, env) -> dict:
    """The convergence test of one method's runs: the fraction of converged seeds with its
    Wilson interval and ``n``, and whether it reaches ``CONVERGED_SEEDS``."""
    p = episode_optimum(env, res.terminal, getattr(res, "target_cell", None))
    ok = converged_runs(res.steps, res.terminal, p)
    iv = stats.fraction_interval(ok)
    return {"converged_fraction": iv.value, "converged_ci95": [iv.low, iv.high], "runs": iv.n,
            "converges": bool(iv.value >= CONVERGED_SEEDS)}


def _fraction_table(terminal, names):
    """Fraction of final-window episodes (all runs pooled) ending at each terminal and at the
    horizon (a description, not an estimate: episodes of one run are not independent)."""
    out = {n: float((terminal == i).mean()) for i, n in enumerate(names)}
    out["time-out"] = float((terminal < 0).mean())
    return out


def final_performance(res, env, episodes):
    """Final-performance row of one method: per-run means over the last 20% of episodes, then
    the mean over runs with its Student-t 95% half-width (``runs`` is its n); steps also with
    their bootstrap (BCa) interval, ``final_steps_interval`` (steps are skewed and >= 0, so a
    symmetric half-width can reach below 0)."""
    last = final_slice(episodes)
    m, half = stats.mean_ci(res.returns[:, last].mean(axis=1))
    per_run_steps = res.steps[:, last].mean(axis=1)
    sm, shalf = stats.mean_ci(per_run_steps)
    boot = stats.bootstrap_interval(per_run_steps)
    row = {"final_return_mean": float(m), "final_return_ci95": float(half),
           "final_steps_mean": float(sm), "final_steps_ci95": float(shalf),
           "final_steps_interval": [boot.low, boot.high],
           "last_episodes": thesis.final_window(episodes), "runs": int(res.returns.shape[0]),
           "terminal_fractions": _fraction_table(res.terminal[:, last], env.terminal_names),
           "mean_return_all_episodes": float(res.returns.mean()),
           "mean_steps_all_episodes": float(res.steps.mean())}
    row.update(convergence(res, env))
    if env.relocate_every:
        rm, rhalf = stats.mean_ci(res.relocations.sum(axis=1))
        row.update(relocations_mean=float(rm), relocations_ci95=float(rhalf))
    return row
