"""Matplotlib figures from result arrays (no JAX here; docs/design.md §1).

Every function takes plain NumPy arrays (and a parsed :class:`~jaxim.envs.layouts.Layout` for
the drawings), returns the ``Figure`` and, given ``path``, saves it as PNG.
"""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.colors import ListedColormap  # noqa: E402
from matplotlib.patches import Patch  # noqa: E402

from ..envs.layouts import FRUITS, MOVES, Layout  # noqa: E402

_METHOD_COLOURS = {"sarsa": "tab:blue", "tde": "tab:orange", "im": "tab:green", "cm": "tab:red",
                   "cpm": "tab:purple", "qlearning": "tab:brown", "expected-sarsa": "tab:pink",
                   "count": "tab:olive"}


def mean_ci(x: np.ndarray, axis: int = 0, z: float = 1.96):
    """Mean and half-width of the normal 95% confidence interval of the mean along ``axis``."""
    x = np.asarray(x, dtype=np.float64)
    n = x.shape[axis]
    mean = x.mean(axis=axis)
    if n < 2:
        return mean, np.zeros_like(mean)
    return mean, z * x.std(axis=axis, ddof=1) / np.sqrt(n)


def _save(fig, path):
    if path is not None:
        from ..io import atomic_write

        atomic_write(path, lambda tmp: fig.savefig(tmp, dpi=110, bbox_inches="tight",
                                                    format="png"))
        plt.close(fig)
    return fig


def _band(ax, y, label, colour=None, floor=None):
    mean, half = mean_ci(y, axis=0)
    ep = np.arange(mean.shape[0])
    ax.plot(ep, mean, label=label, color=colour, lw=1.3)
    low = mean - half if floor is None else np.maximum(mean - half, floor)  # log axes
    ax.fill_between(ep, low, mean + half, color=colour, alpha=0.2, lw=0)


def comparison(curves: dict, title: str, path: str | None = None):
    """Fig 4.2-4.5: external reward and steps per episode for each method, mean over runs with a
    95% confidence band. ``curves``: method -> (returns [runs, E], steps [runs, E])."""
    fig, (a, b) = plt.subplots(1, 2, figsize=(12, 4.2))
    for m, (ret, steps) in curves.items():
        colour = _METHOD_COLOURS.get(m)
        _band(a, ret, m.upper() if m in _METHOD_COLOURS else m, colour)
        _band(b, steps, m, colour, floor=1.0)
    n = next(iter(curves.values()))[0].shape[0]
    a.set(xlabel="episode", ylabel="external reward per episode", title=f"reward ({n} runs, 95% CI)")
    b.set(xlabel="episode", ylabel="steps to terminate", title="steps per episode", yscale="log")
    a.legend(fontsize=8)
    fig.suptitle(title)
    return _save(fig, path)


def parameter_study(returns: np.ndarray, steps: np.ndarray, axes: dict, title: str,
                    path: str | None = None):
    """Fig A.1: for each parameter, reward and steps per episode for each of its values,
    averaged over the other parameters and the seeds. ``returns``, ``steps``: [*axes, E] with
    ``axes`` an ordered dict of axis name -> values, its last axis ``seed``."""
    names = [n for n in axes if n != "seed" and len(axes[n]) > 1]
    if not names:
        names = [n for n in axes if n != "seed"][:1]
    fig, grid = plt.subplots(len(names), 2, figsize=(12, 3.2 * len(names)), squeeze=False)
    all_axes = list(axes)
    for row, name in enumerate(names):
        k = all_axes.index(name)
        others = tuple(i for i in range(len(all_axes)) if i != k)
        cmap = plt.get_cmap("viridis", len(axes[name]))
        for j, v in enumerate(axes[name]):
            r = np.take(returns, j, axis=k).mean(axis=tuple(range(len(others))))
            s = np.take(steps, j, axis=k).mean(axis=tuple(range(len(others))))
            grid[row, 0].plot(r, color=cmap(j), label=f"{name} = {v:g}", lw=1.1)
            grid[row, 1].plot(s, color=cmap(j), lw=1.1)
        grid[row, 0].set(xlabel="episode", ylabel="reward per episode", title=f"{name}")
        grid[row, 1].set(xlabel="episode", ylabel="steps", yscale="log", title=f"{name}: steps")
        grid[row, 0].legend(fontsize=7, ncol=2)
    fig.suptitle(title)
    fig.tight_layout()
    return _save(fig, path)


def _draw_layout(ax, layout: Layout, shade=True):
    """Walls black, traps hatched, targets, fruits and merchants lettered, S marked."""
    h, w = layout.shape
    if shade:
        ax.imshow(np.where(layout.walls, 1.0, np.nan), cmap=ListedColormap(["black"]),
                  vmin=0, vmax=1, extent=(-0.5, w - 0.5, h - 0.5, -0.5))
    rows = layout.rows
    for x in range(h):
        for y in range(w):
            ch = rows[x][y]
            if ch == "^":
                ax.add_patch(plt.Rectangle((y - 0.5, x - 0.5), 1, 1, fill=False, hatch="xx",
                                           edgecolor="darkred", lw=0))
            elif ch in "STtAOBaob":
                label = {"T": "T0", "t": "T1", "a": "AM", "o": "OM", "b": "BM"}.get(ch, ch)
                ax.text(y, x, label, ha="center", va="center", fontsize=7, weight="bold",
                        color="white" if ch in "Tt" else "black",
                        bbox=dict(boxstyle="round,pad=0.1", fc={"T": "green", "t": "seagreen",
                                                                 "S": "gold"}.get(ch, "lightblue"),
                                  alpha=0.8, lw=0))
    ax.set_xticks(range(w))
    ax.set_yticks(range(h))
    ax.tick_params(labelsize=6)
    ax.set_xlim(-0.5, w - 0.5)
    ax.set_ylim(h - 0.5, -0.5)
    ax.set_xlabel("y (east)")
    ax.set_ylabel("x")


_LEGEND = [Patch(fc="black", label="wall"), Patch(fc="white", ec="darkred", hatch="xx",
                                                  label="trap"),
           Patch(fc="green", label="target"), Patch(fc="gold", label="start S"),
           Patch(fc="lightblue", label="fruit / merchant")]


def layout(layout_: Layout, title: str = "", path: str | None = None):
    """The world drawn with its legend."""
    fig, ax = plt.subplots(figsize=(8, 2.6))
    _draw_layout(ax, layout_)
    ax.legend(handles=_LEGEND, fontsize=7, loc="upper center", bbox_to_anchor=(0.5, -0.25),
              ncol=5)
    ax.set_title(title)
    return _save(fig, path)


def heatmaps(layout_: Layout, last_visit: np.ndarray, visits: np.ndarray, episodes: int,
             title: str, path: str | None = None):
    """Fig 3.3 top / A.2 bottom: the last episode each cell was visited (one run) and the visit
    counts (mean over runs), over the drawn layout. ``last_visit``: [cells] of one run;
    ``visits``: [runs, cells]."""
    h, w = layout_.shape
    fig, (a, b) = plt.subplots(2, 1, figsize=(8, 5.2))
    lv = np.where(last_visit < 0, np.nan, last_visit).reshape(h, w).astype(float)
    im = a.imshow(np.where(layout_.walls, np.nan, lv), cmap="magma_r", vmin=0, vmax=episodes - 1)
    fig.colorbar(im, ax=a, label="last episode visited", fraction=0.025)
    _draw_layout(a, layout_)
    a.set_title("last visit (one run; darker = later)")
    counts = np.asarray(visits, float).mean(axis=0).reshape(h, w)
    im2 = b.imshow(np.where(layout_.walls, np.nan, np.log10(1 + counts)), cmap="viridis")
    fig.colorbar(im2, ax=b, label="log10(1 + visits), mean over runs", fraction=0.025)
    _draw_layout(b, layout_)
    b.set_title("visit counts")
    fig.suptitle(title)
    fig.tight_layout()
    return _save(fig, path)


def _arrows(ax, layout_: Layout, q_cells: np.ndarray, threshold: float):
    h, w = layout_.shape
    best = q_cells.argmax(axis=-1)
    top = q_cells.max(axis=-1)
    for x in range(h):
        for y in range(w):
            if layout_.walls[x, y]:
                continue
            i = x * w + y
            a = int(best[i])
            colour = "red" if top[i] > threshold else "grey"
            if a >= len(MOVES) or a == 0:  # pick or wait: a dot
                ax.plot(y, x, "o", ms=3, color=colour)
                continue
            dx, dy = MOVES[a]
            ax.arrow(y - 0.3 * dy, x - 0.3 * dx, 0.5 * dy, 0.5 * dx, head_width=0.18,
                     head_length=0.15, length_includes_head=True, color=colour, lw=0.8)


def policy(layout_: Layout, q: np.ndarray, title: str, path: str | None = None,
           threshold: float = 0.01):
    """Fig 3.3 bottom: argmax-Q arrows per cell, red where max Q exceeds ``threshold``.
    ``q``: [cells, A]; in the market ``[cells * 8, A]`` and one panel per fruit-bit combination
    (Fig 3.21)."""
    h, w = layout_.shape
    n_cells = h * w
    combos = q.shape[0] // n_cells
    if combos == 1:
        fig, ax = plt.subplots(figsize=(8, 2.8))
        _draw_layout(ax, layout_)
        _arrows(ax, layout_, q, threshold)
        ax.set_title(title + f"  (red: max Q > {threshold:g}; dot: wait/pick)")
        return _save(fig, path)
    fig, axes = plt.subplots(4, 2, figsize=(14, 10))
    q5 = q.reshape(n_cells, combos, -1)
    for bits in range(combos):
        ax = axes.flat[bits]
        _draw_layout(ax, layout_)
        _arrows(ax, layout_, q5[:, bits], threshold)
        held = [f for i, f in enumerate(FRUITS) if bits & (1 << i)] or ["nothing"]
        ax.set_title("holding " + ", ".join(held), fontsize=9)
    fig.suptitle(title + f"  (red: max Q > {threshold:g}; dot: wait/pick)")
    fig.tight_layout()
    return _save(fig, path)


def relocations(per_method: dict, title: str, path: str | None = None, optimum: int | None = None):
    """Scenario 3: target relocations per run, one box per method."""
    fig, ax = plt.subplots(figsize=(7, 3.5))
    names = list(per_method)
    ax.boxplot([per_method[m] for m in names], tick_labels=names)
    if optimum is not None:
        ax.axhline(optimum, color="green", ls="--", lw=1, label=f"optimum {optimum}")
        ax.legend(fontsize=8)
    ax.set(ylabel="relocations per run", title=title)
    return _save(fig, path)
