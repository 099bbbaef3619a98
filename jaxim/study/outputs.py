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

    import jaxlib

    return {"jaxim": __version__, "jax": jax.__version__, "jaxlib": jaxlib.__version__,
            "numpy": np.__version__, "python": platform.python_version(),
            "platform": platform.platform()}


def git_commit() -> str | None:
    """The commit of the jaxim source checkout (with ``+dirty`` if it has changes), or None
    when jaxim is not run from a git checkout."""
    import subprocess

    here = os.path.dirname(os.path.abspath(__file__))
    try:
        head = subprocess.run(["git", "-C", here, "rev-parse", "HEAD"], capture_output=True,
                              text=True, timeout=10)
        if head.returncode != 0:
            return None
        dirty = subprocess.run(["git", "-C", here, "status", "--porcelain", "--untracked-files=no"],
                               capture_output=True, text=True, timeout=10)
    except (OSError, subprocess.SubprocessError):
        return None
    return head.stdout.strip() + ("+dirty" if dirty.stdout.strip() else "")


def provenance(argv) -> dict:
    """What produced a result: the command line, the UTC time, versions, the git commit."""
    import datetime

    return {"argv": list(argv) if argv is not None else None,
            "utc": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
            "versions": versions(), "git_commit": git_commit()}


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
    """Per-episode means and 95% half-widths of every compared method."""
    from ..plots import mean_ci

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


def write_figures(env, args, compare, study, chosen, episodes, out):
    """Every figure of a study into ``out``; returns the file names."""
    from .. import plots

    files = []

    def path(name):
        files.append(name)
        return os.path.join(out, name)

    lay = env.layout
    title = f"{args.scenario}"
    plots.layout(lay, f"{args.scenario}: {env!r}", path("layout.png"))
    plots.comparison({m: (r.returns, r.steps) for m, r in compare.items()},
                     f"{title}: method comparison", path("comparison.png"))
    for m, d in study.items():
        g = d["_grid_result"]
        axes = dict(g.axes)
        plots.parameter_study(g.returns, g.steps, axes, f"{title}: parameter study, {m}",
                              path(f"study_{m}.png"))
    fs = env.num_fruit_states
    for m, r in compare.items():
        cells_last = r.last_visit[0].reshape(-1, fs).max(axis=1)
        cells_visits = r.visits.reshape(r.visits.shape[0], -1, fs).sum(axis=2)
        s = chosen[m]
        label = f"{title}: {m} (eps={s['epsilon']:g}, alpha={s['alpha']:g}, gamma={s['gamma']:g})"
        plots.heatmaps(lay, cells_last, cells_visits, episodes, label, path(f"heatmap_{m}.png"))
        plots.policy(lay, r.q[0], label + ", run 0", path(f"policy_{m}.png"))
    if env.relocate_every:
        plots.relocations({m: r.relocations.sum(axis=1) for m, r in compare.items()},
                          f"{title}: target relocations per run", path("relocations.png"),
                          optimum=episodes // env.relocate_every)
    return files


def format_table(summary) -> str:
    """The final-performance table as text."""
    names = None
    lines = [f"final performance, {summary['scenario']} (last "
             f"{next(iter(summary['final_performance'].values()))['last_episodes']} episodes, "
             f"mean over runs with 95% CI)"]
    for m, row in summary["final_performance"].items():
        if names is None:
            names = list(row["terminal_fractions"])
            lines.append(f"{'method':<15} {'setting':<26} {'return':>16} {'steps':>16}  "
                         + "  ".join(f"{n:>8}" for n in names)
                         + ("  relocations" if "relocations_mean" in row else ""))
        s = summary["chosen_settings"][m]
        setting = f"e={s['epsilon']:g} a={s['alpha']:g} g={s['gamma']:g}"
        line = (f"{m:<15} {setting:<26} {row['final_return_mean']:8.2f} ± "
                f"{row['final_return_ci95']:5.2f} {row['final_steps_mean']:8.1f} ± "
                f"{row['final_steps_ci95']:5.1f}  "
                + "  ".join(f"{row['terminal_fractions'][n]:8.2f}" for n in names))
        if "relocations_mean" in row:
            line += f"  {row['relocations_mean']:6.2f} ± {row['relocations_ci95']:.2f}"
        lines.append(line)
    return "\n".join(lines)

