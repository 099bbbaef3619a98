"""The study's files: ``summary.json``, ``curves.csv``, the figures and the table."""

from __future__ import annotations

import csv
import io
import os
import platform

import numpy as np


def versions() -> dict:
    """The versions behind a result: jaxim, jax, numpy, Python, the platform."""
    import jax

    from .. import __version__

    return {"jaxim": __version__, "jax": jax.__version__, "numpy": np.__version__,
            "python": platform.python_version(), "platform": platform.platform()}


def json_default(o):
    """``json.dumps`` fallback for NumPy scalars and arrays."""
    if isinstance(o, (np.integer,)):
        return int(o)
    if isinstance(o, (np.floating,)):
        return float(o)
    if isinstance(o, np.ndarray):
        return o.tolist()
    return str(o)


def curves_csv(compare) -> str:
    """Per-episode means and Student-t 95% half-widths of every compared method (``runs``: n)."""
    from ..stats import mean_ci

    buf = io.StringIO()
    w = csv.writer(buf)
    w.writerow(["method", "episode", "return_mean", "return_ci95", "steps_mean", "steps_ci95",
                "intrinsic_mean", "runs"])
    for m, r in compare.items():
        rm, rh = mean_ci(r.returns)
        sm, sh = mean_ci(r.steps)
        im, _ = mean_ci(r.intrinsic)
        for e in range(rm.shape[0]):
            w.writerow([m, e, f"{rm[e]:.6g}", f"{rh[e]:.6g}", f"{sm[e]:.6g}", f"{sh[e]:.6g}",
                        f"{im[e]:.6g}", r.returns.shape[0]])
    return buf.getvalue()


def setting_text(s: dict) -> str:
    """``ε=0.01, α=0.5, γ=1`` of a chosen setting."""
    return f"ε={s['epsilon']:g}, α={s['alpha']:g}, γ={s['gamma']:g}"


def write_figures(env, args, compare, study, chosen, episodes, out):
    """Every figure of a study into ``out``; returns the file names. Titles name the world, the
    method and its setting; the parameter-study figure rings the chosen cell."""
    from .. import plots
    from .select import cell_scores, criterion

    files = []

    def path(name):
        files.append(name)
        return os.path.join(out, name)

    lay = env.layout
    world = args.scenario
    opt = ", ".join(f"{k} {v}" for k, v in env.optimal_steps_by_name().items())
    plots.layout(lay, f"{world}: {env.height}x{env.width} grid; terminals "
                 + ", ".join(f"{n} (reward {r:g})" for n, r in
                             zip(env.terminal_names, env.terminal_rewards.tolist()))
                 + f"\noptimal steps from S: {opt}", path("layout.png"))
    labels = {m: f"{plots.method_label(m)} ({setting_text(chosen[m])})" for m in compare}
    plots.comparison({m: (r.returns, r.steps) for m, r in compare.items()},
                     f"{world}: method comparison, each at its {chosen_source(chosen)}",
                     path("comparison.png"), labels=labels)
    crit = criterion(args.select)
    for m, d in study.items():
        g = d["_grid_result"]
        score, _ = cell_scores(g, env, crit.name)
        plots.parameter_study(g.returns, g.steps, dict(g.axes),
                              f"{world}: parameter study of {plots.method_label(m)} "
                              f"(chosen by {crit.name}: {setting_text(d['best'])})",
                              path(f"study_{m}.png"), chosen=d["best"],
                              scores=score.mean(axis=-1), score_name=crit.name,
                              ranking=[f"#{i} {setting_text(t['setting'])}: {t['score']:.3g} ± "
                                       f"{t['score_ci95']:.2g} (n = {t['runs']})"
                                       for i, t in enumerate(d["top5"], 1)])
    fs = env.num_fruit_states
    for m, r in compare.items():
        cells_last = r.last_visit[0].reshape(-1, fs).max(axis=1)
        cells_visits = r.visits.reshape(r.visits.shape[0], -1, fs).sum(axis=2)
        label = f"{world}: {plots.method_label(m)} ({setting_text(chosen[m])})"
        plots.heatmaps(lay, cells_last, cells_visits, episodes, label, path(f"heatmap_{m}.png"))
        plots.policy(lay, r.q[0], label + ", greedy policy of run 0 after "
                     f"{episodes} episodes", path(f"policy_{m}.png"))
    if env.relocate_every:
        plots.relocations({m: r.relocations.sum(axis=1) for m, r in compare.items()},
                          f"{world}: target relocations per run over {episodes} episodes",
                          path("relocations.png"), optimum=episodes // env.relocate_every)
    return files


def chosen_source(chosen) -> str:
    """How the compared settings were chosen, in words."""
    sources = {s.get("source", "") for s in chosen.values()}
    return "parameter-study setting" if sources == {"parameter study"} else "thesis setting"


def format_table(summary) -> str:
    """The final-performance table as text: per method its setting, final return and steps
    (mean over n runs, Student-t 95%), terminal fractions, and converged seeds (Wilson 95%)."""
    names = None
    first = next(iter(summary["final_performance"].values()))
    lines = [f"final performance, {summary['scenario']} (last {first['last_episodes']} episodes; "
             f"mean over n = {first['runs']} runs with Student-t 95% half-width; converged: "
             f"fraction of runs with Wilson 95% interval)"]
    if "selection" in summary:
        lines.append(f"settings chosen by {summary['selection']['criterion']}: "
                     f"{summary['selection']['formula']}")
    for m, row in summary["final_performance"].items():
        if names is None:
            names = list(row["terminal_fractions"])
            lines.append(f"{'method':<15} {'setting':<26} {'return':>16} {'steps':>16}  "
                         + "  ".join(f"{n:>8}" for n in names) + f"  {'converged':>18}"
                         + ("  relocations" if "relocations_mean" in row else ""))
        s = summary["chosen_settings"][m]
        setting = f"e={s['epsilon']:g} a={s['alpha']:g} g={s['gamma']:g}"
        lo, hi = row["converged_ci95"]
        line = (f"{m:<15} {setting:<26} {row['final_return_mean']:8.2f} ± "
                f"{row['final_return_ci95']:5.2f} {row['final_steps_mean']:8.1f} ± "
                f"{row['final_steps_ci95']:5.1f}  "
                + "  ".join(f"{row['terminal_fractions'][n]:8.2f}" for n in names)
                + f"  {row['converged_fraction']:4.2f} [{lo:4.2f}, {hi:4.2f}]")
        if "relocations_mean" in row:
            line += f"  {row['relocations_mean']:6.2f} ± {row['relocations_ci95']:.2f}"
        lines.append(line)
    return "\n".join(lines)
