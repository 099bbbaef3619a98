"""Matplotlib figures from result arrays (no JAX here; docs/design.md §1).

Every function takes plain NumPy arrays (and a parsed :class:`~jaxim.envs.layouts.Layout` for
the drawings), returns the ``Figure`` and, given ``path``, saves it as PNG. Each figure stands
alone: a title naming world, method and setting (the caller's ``title``), axis labels, a legend
on every panel with curves, one colour per method in every figure (:func:`method_colour`; a band
has its line's colour), Student-t bands that stay positive on log axes, walls in a grey no
colour map uses, and a layout legend listing only the cell kinds the world has.
"""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.colors import ListedColormap  # noqa: E402
from matplotlib.lines import Line2D  # noqa: E402
from matplotlib.patches import Patch, Rectangle  # noqa: E402

from ..envs.layouts import FRUITS, MOVES, Layout  # noqa: E402
from ..stats import mean_ci  # noqa: E402
from ..setting import setting_text  # noqa: E402
from .parallel import batch, deferrable  # noqa: E402,F401  (plots.batch(): figures on every core)

#: One colour per method, safe for colour-blind readers: the Okabe-Ito palette (Okabe & Ito,
#: "Color Universal Design", 2008) without its yellow (too pale on white), then Paul Tol's
#: wine and olive for the two methods beyond its seven.
METHOD_COLOURS = {"sarsa": "#0072B2", "tde": "#E69F00", "im": "#009E73", "cm": "#D55E00",
                  "cpm": "#CC79A7", "qlearning": "#56B4E9", "expected-sarsa": "#882255",
                  "count": "#999933"}
#: Colours for curves that are not a method (custom keys), in order of appearance (black, then
#: the rest of Paul Tol's colour-blind-safe palettes).
_OTHER_COLOURS = ("#000000", "#777777", "#44AA99", "#332288", "#DDCC77", "#117733")
#: Walls: a mid grey, hatched, that neither ``magma_r`` nor ``viridis`` (the heat maps) contains.
WALL_COLOUR = "#9a9a9a"
_METHOD_NAMES = {"sarsa": "SARSA", "tde": "TDE", "im": "IM", "cm": "CM", "cpm": "CPM",
                 "qlearning": "Q-learning", "expected-sarsa": "Expected SARSA",
                 "count": "count bonus"}


def method_colour(key: str, others: list | None = None) -> str:
    """The colour of method ``key`` (the same in every figure); a key that is not a method gets
    the next colour of a palette no method uses (``others``: keys already given one)."""
    if key in METHOD_COLOURS:
        return METHOD_COLOURS[key]
    others = [] if others is None else others
    if key not in others:
        others.append(key)
    return _OTHER_COLOURS[others.index(key) % len(_OTHER_COLOURS)]


def method_label(key: str) -> str:
    """``SARSA``, ``TDE``, ...; a key that is not a method as it is."""
    return _METHOD_NAMES.get(key, key)


def save_figure(fig, path):
    """Save ``fig`` as PNG at ``path`` (atomically; nothing when ``path`` is None) and return it."""
    if path is not None:
        from ..io import atomic_write

        atomic_write(path, lambda tmp: fig.savefig(tmp, dpi=110, bbox_inches="tight",
                                                    format="png"))
        plt.close(fig)
    return fig


def _band(ax, y, label, colour, log=False, ls="-"):
    """Mean over runs with its Student-t 95% band, both in ``colour``; on a log axis the band's
    lower edge is kept above 0 (at the smallest value of the data)."""
    y = np.asarray(y, np.float64)
    mean, half = mean_ci(y, axis=0)
    half = np.nan_to_num(half)  # one run: no band
    ep = np.arange(mean.shape[0])
    line, = ax.plot(ep, mean, label=label, color=colour, lw=1.3, ls=ls)
    low = mean - half
    if log:
        low = np.maximum(low, max(float(y.min()), 1e-9))
    ax.fill_between(ep, low, mean + half, color=line.get_color(), alpha=0.2, lw=0)
    return line


def identical_to(curves: dict) -> dict:
    """``{key: earlier key}`` for every curve whose arrays equal an earlier curve's exactly."""
    keys = list(curves)
    same = {}
    for i, k in enumerate(keys):
        for j in keys[:i]:
            if j not in same and all(np.array_equal(a, b) for a, b in zip(curves[k], curves[j])):
                same[k] = j
                break
    return same


@deferrable
def comparison(curves: dict, title: str, path: str | None = None, labels: dict | None = None):
    """Fig 4.2-4.5: external reward and steps per episode for each method, mean over runs with a
    Student-t 95% band. ``curves``: method -> (returns [runs, E], steps [runs, E]); ``labels``:
    method -> legend text (default the method's name). A curve identical to an earlier one in
    its panel is drawn dashed and its label says so; one legend under both panels names each
    curve, and in which panel it is identical to another when it is in one only."""
    fig, (a, b) = plt.subplots(1, 2, figsize=(12, 4.2))
    labels = labels or {}
    others: list = []
    panels = ("return", "steps")
    same = [identical_to({m: (c[k],) for m, c in curves.items()}) for k in range(2)]
    handles = []
    for m, c in curves.items():
        for k, (ax, log) in enumerate(((a, False), (b, True))):
            label = labels.get(m, method_label(m))
            if m in same[k]:
                label += f" (identical to {method_label(same[k][m])})"
            line = _band(ax, c[k], label, method_colour(m, others), log=log,
                         ls="--" if m in same[k] else "-")
            if k == 0:
                handles.append(line)
    # One legend for both panels, under them (never on the data); a curve identical to an
    # earlier one is dashed where it is, and the legend says in which panel.
    texts = []
    for m in curves:
        label = labels.get(m, method_label(m))
        twins = [same[k].get(m) for k in range(2)]
        if twins[0] and twins[0] == twins[1]:
            label += f" (identical to {method_label(twins[0])})"
        else:
            for k in range(2):
                if twins[k]:
                    label += f" ({panels[k]} identical to {method_label(twins[k])})"
        texts.append(label)
    n = {r.shape[0] for r, _ in curves.values()}
    n_text = ", ".join(str(v) for v in sorted(n))
    a.set(xlabel="episode", ylabel="external return per episode",
          title=f"return (mean of n = {n_text} runs, 95% t-interval)")
    b.set(xlabel="episode", ylabel="steps per episode (log scale)", yscale="log",
          title=f"steps to terminate (mean of n = {n_text} runs, 95% t-interval)")
    ncol = min(len(texts), 3)
    rows = -(-len(texts) // ncol)
    fig.legend(handles, texts, loc="lower center", ncol=ncol, fontsize=8, frameon=False)
    fig.suptitle(title)
    fig.tight_layout(rect=(0, 0.045 * rows + 0.01, 1, 1))
    return save_figure(fig, path)


def _score_panel(ax, scores, axes, chosen, score_name):
    """Criterion scores of the cells over the two longest parameter axes (the others at the
    chosen values), the chosen cell framed."""
    names = [n for n in axes if n != "seed"]
    show = sorted(names, key=lambda n: -len(axes[n]))[:2]
    index = tuple(slice(None) if n in show else axes[n].index(chosen[n]) for n in names)
    s = np.asarray(scores, float)[index]
    if s.ndim == 1:  # one parameter only
        s = s[None, :]
    kept = [n for n in names if n in show]
    row, col = kept if len(kept) == 2 else (None, kept[0])
    im = ax.imshow(s, cmap="cividis", aspect="auto", origin="lower")
    ax.figure.colorbar(im, ax=ax, label=score_name, fraction=0.04)
    if row is not None:
        ax.set_yticks(range(len(axes[row])), [f"{v:g}" for v in axes[row]])
    ax.set_xticks(range(len(axes[col])), [f"{v:g}" for v in axes[col]])
    ax.set(ylabel=row or "", xlabel=col)
    r = axes[row].index(chosen[row]) if row is not None else 0
    c = axes[col].index(chosen[col])
    # The chosen cell framed (black outside, white inside: visible on any colour of the map),
    # so its number stays readable; numbers in bold, dark on the light half of the map.
    for colour, lw in (("black", 4.0), ("white", 1.6)):
        ax.add_patch(Rectangle((c - 0.5, r - 0.5), 1, 1, fill=False, ec=colour, lw=lw,
                               zorder=4))
    lo, hi = np.nanmin(s), np.nanmax(s)
    for i in range(s.shape[0]):
        for j in range(s.shape[1]):
            light = (s[i, j] - lo) / (hi - lo) > 0.5 if hi > lo else True
            ax.text(j, i, f"{s[i, j]:.3g}", ha="center", va="center", zorder=5,
                    fontsize=9 if s.size <= 36 else 7, fontweight="bold",
                    color="black" if light else "white")
    fixed = [n for n in names if n not in show]
    ax.set_title(f"{score_name} per cell" + (f" at {setting_text({n: chosen[n] for n in fixed})}"
                                             if fixed else "") + " (chosen cell framed)",
                 fontsize=9)


@deferrable
def parameter_study(returns: np.ndarray, steps: np.ndarray, axes: dict, title: str,
                    path: str | None = None, chosen: dict | None = None,
                    scores: np.ndarray | None = None, score_name: str = "score",
                    ranking: list | None = None):
    """Fig A.1: for each parameter, reward and steps per episode for each of its values,
    averaged over the other parameters and the seeds. ``returns``, ``steps``: [*axes, E] with
    ``axes`` an ordered dict of axis name -> values, its last axis ``seed``. ``chosen``: the
    selected cell (its values' curves drawn thick and labelled); ``scores`` ``[*axes without
    seed]``: the criterion's cell scores, drawn as a last panel with the chosen cell framed,
    beside ``ranking`` (lines of text, e.g. the top 5). A curve identical to another value's is
    dashed and labelled so."""
    names = [n for n in axes if n != "seed" and len(axes[n]) > 1]
    if not names:
        names = [n for n in axes if n != "seed"][:1]
    extra = scores is not None and chosen is not None
    fig, grid = plt.subplots(len(names) + extra, 2, figsize=(12, 3.2 * (len(names) + extra)),
                             squeeze=False)
    all_axes = list(axes)
    n_seeds = len(axes["seed"]) if "seed" in axes else 1
    for row, name in enumerate(names):
        k = all_axes.index(name)
        cmap = plt.get_cmap("viridis", len(axes[name]))
        n_avg = int(np.prod([len(axes[o]) for o in all_axes if o != name]))
        keep = tuple(range(returns.ndim - 2))
        curves = {j: (np.take(returns, j, axis=k).mean(axis=keep),
                      np.take(steps, j, axis=k).mean(axis=keep)) for j in range(len(axes[name]))}
        same = identical_to(curves)
        for j, v in enumerate(axes[name]):
            r, s = curves[j]
            pick = chosen is not None and np.isclose(v, chosen.get(name, np.nan))
            label = (f"{name} = {v:g}" + (" (chosen)" if pick else "")
                     + (f" (identical to {axes[name][same[j]]:g})" if j in same else ""))
            kw = dict(color=cmap(j), lw=2.6 if pick else 1.0, zorder=3 if pick else 2,
                      ls="--" if j in same else "-")
            grid[row, 0].plot(r, label=label, **kw)
            grid[row, 1].plot(s, label=label, **kw)
        grid[row, 0].set(xlabel="episode", ylabel="external return per episode",
                         title=f"{name}: return, mean of {n_avg} runs per value "
                               f"({n_seeds} seeds x the other parameters)")
        grid[row, 1].set(xlabel="episode", ylabel="steps per episode (log scale)", yscale="log",
                         title=f"{name}: steps")
        # one legend per row, right of its two panels (off the data)
        grid[row, 1].legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.02, 1.0),
                            frameon=False)
    if extra:
        _score_panel(grid[-1, 0], scores, axes, chosen, score_name)
        grid[-1, 1].axis("off")
        text = "\n".join([f"chosen: {setting_text(chosen)}"] + list(ranking or []))
        grid[-1, 1].text(0, 0.5, text, fontsize=9, va="center", family="monospace")
    fig.suptitle(title)
    fig.tight_layout()
    return save_figure(fig, path)


#: Fill colours of the lettered cells, by character.
_CELL_FILL = {"T": "green", "t": "seagreen", "S": "gold", "A": "lightblue", "O": "lightblue",
              "B": "lightblue", "a": "plum", "o": "plum", "b": "plum"}
_CELL_TEXT = {"T": "T0", "t": "T1", "a": "AM", "o": "OM", "b": "BM"}


def _draw_layout(ax, layout: Layout, shade=True):
    """Walls grey and hatched, traps hatched red, targets, fruits and merchants lettered, S."""
    h, w = layout.shape
    if shade:
        ax.imshow(np.where(layout.walls, 1.0, np.nan), cmap=ListedColormap([WALL_COLOUR]),
                  vmin=0, vmax=1, extent=(-0.5, w - 0.5, h - 0.5, -0.5))
    rows = layout.rows
    for x in range(h):
        for y in range(w):
            ch = rows[x][y]
            if layout.walls[x, y] and shade:
                ax.add_patch(plt.Rectangle((y - 0.5, x - 0.5), 1, 1, fill=False, hatch="///",
                                           edgecolor="white", lw=0))
            elif ch == "^":
                ax.add_patch(plt.Rectangle((y - 0.5, x - 0.5), 1, 1, fill=False, hatch="xx",
                                           edgecolor="darkred", lw=0))
            elif ch in _CELL_FILL:
                ax.text(y, x, _CELL_TEXT.get(ch, ch), ha="center", va="center", fontsize=7,
                        weight="bold", color="white" if ch in "Tt" else "black",
                        bbox=dict(boxstyle="round,pad=0.1", fc=_CELL_FILL[ch], alpha=0.8, lw=0))
    ax.set_xticks(range(w))
    ax.set_yticks(range(h))
    ax.tick_params(labelsize=6)
    ax.set_xlim(-0.5, w - 0.5)
    ax.set_ylim(h - 0.5, -0.5)
    ax.set_xlabel("y (column, east →)")
    ax.set_ylabel("x (row, south ↓)")


def layout_legend(layout_: Layout) -> list:
    """Legend handles for the cell kinds this world has (and only those)."""
    text = layout_.text
    kinds = [(layout_.walls.any(), Patch(fc=WALL_COLOUR, ec="white", hatch="///", label="wall")),
             ("^" in text, Patch(fc="white", ec="darkred", hatch="xx", label="trap (-1)")),
             ("T" in text, Patch(fc="green", label="target T0")),
             ("t" in text, Patch(fc="seagreen", label="target T1")),
             ("S" in text, Patch(fc="gold", label="start S")),
             (any(c in text for c in "AOB"), Patch(fc="lightblue", label="fruit A/O/B")),
             (any(c in text for c in "aob"), Patch(fc="plum", label="merchant AM/OM/BM"))]
    return [p for has, p in kinds if has]


@deferrable
def layout(layout_: Layout, title: str = "", path: str | None = None):
    """The world drawn with its legend."""
    fig, ax = plt.subplots(figsize=(8, 2.8))
    _draw_layout(ax, layout_)
    handles = layout_legend(layout_)
    ax.legend(handles=handles, fontsize=7, loc="upper center", bbox_to_anchor=(0.5, -0.3),
              ncol=len(handles))
    ax.set_title(title)
    return save_figure(fig, path)


@deferrable
def heatmaps(layout_: Layout, last_visit: np.ndarray, visits: np.ndarray, episodes: int,
             title: str, path: str | None = None):
    """Fig 3.3 top / A.2 bottom: the last episode each cell was visited (one run) and the visit
    counts (mean over runs, log scale), over the drawn layout. ``last_visit``: [cells] of one
    run; ``visits``: [runs, cells]. Walls are drawn grey, never coloured by the data."""
    h, w = layout_.shape
    fig, (a, b) = plt.subplots(2, 1, figsize=(8, 5.6))
    lv = np.where(last_visit < 0, np.nan, last_visit).reshape(h, w).astype(float)
    late = ListedColormap(plt.get_cmap("magma_r")(np.linspace(0.15, 1.0, 256)))  # 0 not white
    im = a.imshow(np.where(layout_.walls, np.nan, lv), cmap=late, vmin=0, vmax=episodes - 1)
    fig.colorbar(im, ax=a, label="last episode visited", fraction=0.025)
    _draw_layout(a, layout_)
    a.set_title("last visit, run 0 (darker = later; blank = never visited)", fontsize=9)
    counts = np.asarray(visits, float).mean(axis=0).reshape(h, w)
    n = np.shape(visits)[0]
    im2 = b.imshow(np.where(layout_.walls, np.nan, np.log10(1 + counts)), cmap="viridis")
    fig.colorbar(im2, ax=b, label="log10(1 + visits)", fraction=0.025)
    _draw_layout(b, layout_)
    b.set_title(f"visits per cell over {episodes} episodes, mean of n = {n} runs", fontsize=9)
    fig.suptitle(title)
    fig.tight_layout()
    return save_figure(fig, path)


_CONFIDENT, _UNSURE = "red", "tab:blue"


def _arrows(ax, layout_: Layout, q_cells: np.ndarray, threshold: float):
    """One arrow per free cell, centred on it and pointing along the argmax-Q move; a dot for
    wait or pick. Drawn as one ``quiver`` and one set of dots per panel: a market policy has
    about 700 cells, and an annotation per cell made it 3.3 s to draw instead of 2.4 s."""
    h, w = layout_.shape
    best = q_cells.argmax(axis=-1)
    x, y = np.nonzero(~layout_.walls)
    a = best[x * w + y]
    colours = np.where(q_cells.max(axis=-1)[x * w + y] > threshold, _CONFIDENT, _UNSURE)
    moves = np.asarray(MOVES)
    dot = (a == 0) | (a >= len(moves))  # wait or pick
    step = moves[np.where(dot, 0, a)]  # [cells, (dx, dy)]
    arrow = ~dot
    ax.quiver(y[arrow], x[arrow], 0.6 * step[arrow, 1], 0.6 * step[arrow, 0],
              color=colours[arrow], angles="xy", scale_units="xy", scale=1,
              pivot="middle", units="xy", width=0.05, headwidth=4, headlength=4,
              headaxislength=3.5, zorder=3)
    ax.scatter(y[dot], x[dot], s=9, c=colours[dot], zorder=3)


def _policy_legend(threshold):
    return [Line2D([], [], color=_CONFIDENT, marker=r"$\rightarrow$", ls="", ms=9,
                   label=f"argmax Q, max Q > {threshold:g}"),
            Line2D([], [], color=_UNSURE, marker=r"$\rightarrow$", ls="", ms=9,
                   label=f"argmax Q, max Q ≤ {threshold:g}"),
            Line2D([], [], color="grey", marker="o", ls="", ms=3,
                   label="dot: argmax is wait / pick (coloured as arrows)")]


@deferrable
def policy(layout_: Layout, q: np.ndarray, title: str, path: str | None = None,
           threshold: float = 0.01):
    """Fig 3.3 bottom: argmax-Q arrows per cell, red where max Q exceeds ``threshold``.
    ``q``: [cells, A]; in the market ``[cells * 8, A]`` and one panel per fruit-bit combination
    (Fig 3.21)."""
    h, w = layout_.shape
    n_cells = h * w
    combos = q.shape[0] // n_cells
    if combos == 1:
        fig, ax = plt.subplots(figsize=(8, 3.2))
        _draw_layout(ax, layout_)
        _arrows(ax, layout_, q, threshold)
        ax.set_title(title, fontsize=9)
        ax.legend(handles=_policy_legend(threshold) + layout_legend(layout_), fontsize=7,
                  loc="upper center", bbox_to_anchor=(0.5, -0.3), ncol=4)
        return save_figure(fig, path)
    # The panels share their axes, coordinates on the outer panels only: tight_layout, the tight
    # bounding box and the drawing each measure every text again, and with fewer tick labels a
    # market policy figure takes 2.9 CPU-seconds instead of 3.7.
    fig, axes = plt.subplots(4, 2, figsize=(14, 10.5), sharex=True, sharey=True)
    q5 = q.reshape(n_cells, combos, -1)
    for bits in range(combos):
        ax = axes.flat[bits]
        _draw_layout(ax, layout_)
        _arrows(ax, layout_, q5[:, bits], threshold)
        held = [f for i, f in enumerate(FRUITS) if bits & (1 << i)] or ["nothing"]
        ax.set_title("holding " + ", ".join(held), fontsize=9)
        ax.label_outer()
    fig.suptitle(title)
    fig.legend(handles=_policy_legend(threshold) + layout_legend(layout_), fontsize=8,
               loc="lower center", ncol=5)
    fig.tight_layout(rect=(0, 0.04, 1, 1))
    return save_figure(fig, path)


@deferrable
def relocations(per_method: dict, title: str, path: str | None = None, optimum: int | None = None):
    """Scenario 3: target relocations per run, one box per method in the method's colour."""
    fig, ax = plt.subplots(figsize=(7, 3.5))
    names = list(per_method)
    box = ax.boxplot([per_method[m] for m in names], tick_labels=[method_label(m) for m in names],
                     patch_artist=True)
    others: list = []
    for patch, m in zip(box["boxes"], names):
        patch.set(facecolor=method_colour(m, others), alpha=0.5)
    if optimum is not None:
        ax.axhline(optimum, color="green", ls="--", lw=1,
                   label=f"most possible: {optimum}")
    n = ", ".join(str(v) for v in sorted({len(per_method[m]) for m in names}))
    ax.plot([], [], "s", color="grey", alpha=0.5, label=f"runs per box: n = {n}")
    ax.legend(fontsize=8)
    top = max([float(np.max(per_method[m])) for m in names] + [float(optimum or 0), 1.0])
    ax.set_ylim(-0.05 * top - 0.5, 1.08 * top + 0.5)  # all-zero data: no offset axis
    ax.set(ylabel="target relocations per run (count)", xlabel="method", title=title)
    return save_figure(fig, path)
