"""Stage (b): which setting of a parameter study is best, and the final-performance row."""

from __future__ import annotations

import numpy as np

from .. import thesis

def _fraction_table(terminal, names):
    """Fraction of episodes ending at each terminal, and at the horizon."""
    out = {n: float((terminal == i).mean()) for i, n in enumerate(names)}
    out["time-out"] = float((terminal < 0).mean())
    return out


def final_performance(res, env, episodes):
    """Final-performance row of one method: last 20% of episodes."""
    from ..plots import mean_ci

    k = thesis.final_window(episodes)
    last = slice(episodes - k, episodes)
    per_run = res.returns[:, last].mean(axis=1)
    m, half = mean_ci(per_run)
    steps_run = res.steps[:, last].mean(axis=1)
    sm, shalf = mean_ci(steps_run)
    row = {"final_return_mean": float(m), "final_return_ci95": float(half),
           "final_steps_mean": float(sm), "final_steps_ci95": float(shalf),
           "last_episodes": k, "runs": int(res.returns.shape[0]),
           "terminal_fractions": _fraction_table(res.terminal[:, last], env.terminal_names),
           "mean_return_all_episodes": float(res.returns.mean()),
           "mean_steps_all_episodes": float(res.steps.mean())}
    if env.relocate_every:
        rel = res.relocations.sum(axis=1)
        rm, rhalf = mean_ci(rel)
        row.update(relocations_mean=float(rm), relocations_ci95=float(rhalf))
    return row


def best_setting(grid_result):
    """Stage (b): the grid cell with the highest mean external return over all episodes and
    seeds; ties (within 1e-9) go to fewer mean steps."""
    ret = grid_result.returns.mean(axis=(-2, -1)).ravel()
    steps = grid_result.steps.mean(axis=(-2, -1)).ravel()
    order = np.lexsort((steps, -np.round(ret, 9)))
    i = int(order[0])
    settings = grid_result.settings()
    return settings[i], float(ret[i]), float(steps[i])

