"""Figures drawn over a world's grid: the layout, the visit heat maps and the greedy policy.

Each page is sized from the grid: a map's cells are square and the map's axes have exactly
the grid's shape, so the page has no blank band to crop and its geometry is known before
anything is drawn. The margins are the known heights and widths of tick labels, axis labels
and titles in inches; the legends and titles, whose size depends on their text, are measured
(their texts only) and the page made wide and tall enough for them. One drawing pass then
writes the file: no ``tight_layout`` and no tight bounding box, which each measured every
text of the figure again (:func:`jaxim.plots.save_figure` keeps the bounding box pass for a
page whose texts would still reach past its edge).
"""

from __future__ import annotations

import numpy as np
from matplotlib.colors import ListedColormap
from matplotlib.lines import Line2D
from matplotlib.patches import Patch
from matplotlib.path import Path

from ..envs.layouts import FRUITS, MOVES, Layout
from . import WALL_COLOUR, inches, panel_title, plt, save_figure
from .parallel import deferrable

#: The largest map, inches wide and high; a smaller or narrower grid gets smaller cells.
MAP_BOX = (6.6, 2.2)
#: Inches beside a map: left, its 6-point y tick labels and the y axis label; below, the x
#: tick labels and axis label; above, a 9-point panel title; a page's narrowest width; the
#: least height of a map's slot (its y axis label's length, for a grid of one or two rows).
_LEFT, _BELOW, _TITLE, _PAGE, _SLOT = 0.62, 0.5, 0.3, 8.0, 1.35
#: Inches right of a map with a colour bar: the gap, the bar, its tick labels and label.
_BAR_GAP, _BAR, _BAR_TEXT = 0.15, 0.15, 0.85
#: Least inches between two labelled ticks (6-point labels of up to two digits).
_TICK_X, _TICK_Y = 0.17, 0.11


def map_size(layout_: Layout, box=MAP_BOX) -> tuple[float, float]:
    """(wide, high) in inches of ``layout_``'s map: square cells, as large as fits ``box``."""
    h, w = layout_.shape
    cell = min(box[0] / w, box[1] / h)
    return cell * w, cell * h


class _Page:
    """A figure's size and its axes' rectangles in inches from the bottom left corner."""

    def __init__(self, fig, wide: float, high: float):
        fig.set_size_inches(wide, high)
        self.fig, self.wide, self.high = fig, wide, high

    def place(self, ax, x: float, y: float, w: float, h: float):
        ax.set_position([x / self.wide, y / self.high, w / self.wide, h / self.high])


#: Fill colours of the lettered cells, by character.
_CELL_FILL = {"T": "green", "t": "seagreen", "S": "gold", "A": "lightblue", "O": "lightblue",
              "B": "lightblue", "a": "plum", "o": "plum", "b": "plum"}
_CELL_TEXT = {"T": "T0", "t": "T1", "a": "AM", "o": "OM", "b": "BM"}


def _draw_layout(ax, layout: Layout, shade=True):
    """Walls grey and hatched, traps hatched red, targets, fruits and merchants lettered, S;
    a tick on every cell, or every k-th where the cells are smaller than their labels."""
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
    ax.tick_params(labelsize=6)
    cell = map_size(layout)[0] / w
    ax.set_xticks(range(0, w, int(np.ceil(_TICK_X / cell))))
    ax.set_yticks(range(0, h, int(np.ceil(_TICK_Y / cell))))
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


def _one_map(fig, ax, layout_, title, handles, ncol, fontsize):
    """Size the page of one map with ``title`` above it and a legend of ``handles`` under it
    (both measured), the map centred; returns the texts that could reach past the page."""
    mw, mh = map_size(layout_)
    slot = max(mh, _SLOT)
    title = panel_title(ax, title, **({} if fontsize is None else {"fontsize": fontsize}))
    legend = ax.legend(handles=handles, fontsize=7, loc="upper center", ncol=ncol)
    (tw, th), (lw, lh) = inches(fig, title), inches(fig, legend)
    wide = max(_PAGE, mw + 2 * _LEFT + 0.2, tw + 0.3, lw + 0.3)
    high = 0.12 + th + 0.09 + slot + _BELOW + lh + 0.12
    page = _Page(fig, wide, high)
    page.place(ax, (wide - mw) / 2, high - 0.21 - th - (slot + mh) / 2, mw, mh)
    legend.set_bbox_to_anchor((0.5, -((slot - mh) / 2 + _BELOW - 0.07) / mh),
                              transform=ax.transAxes)
    return [title, legend]


@deferrable
def layout(layout_: Layout, title: str = "", path: str | None = None):
    """The world drawn with its legend."""
    fig, ax = plt.subplots()
    _draw_layout(ax, layout_)
    handles = layout_legend(layout_)
    texts = _one_map(fig, ax, layout_, title, handles, len(handles), None)
    return save_figure(fig, path, fits=texts)


def _bar(fig, page, im, x, y, h, label):
    """A colour bar for ``im``, ``h`` inches high, its lower left corner at (x, y) inches."""
    cax = fig.add_axes([0, 0, 1, 1])
    page.place(cax, x, y, _BAR, h)
    fig.colorbar(im, cax=cax, label=label)


@deferrable
def heatmaps(layout_: Layout, last_visit: np.ndarray, visits: np.ndarray, episodes: int,
             title: str, path: str | None = None):
    """Fig 3.3 top / A.2 bottom: the last episode each cell was visited (one run) and the visit
    counts (mean over runs, log scale), over the drawn layout. ``last_visit``: [cells] of one
    run; ``visits``: [runs, cells]. Walls are drawn grey, never coloured by the data."""
    h, w = layout_.shape
    fig, (a, b) = plt.subplots(2, 1)
    lv = np.where(last_visit < 0, np.nan, last_visit).reshape(h, w).astype(float)
    late = ListedColormap(plt.get_cmap("magma_r")(np.linspace(0.15, 1.0, 256)))  # 0 not white
    im = a.imshow(np.where(layout_.walls, np.nan, lv), cmap=late, vmin=0, vmax=episodes - 1)
    _draw_layout(a, layout_)
    panel_title(a, "last visit, run 0 (darker = later; blank = never visited)", fontsize=9)
    counts = np.asarray(visits, float).mean(axis=0).reshape(h, w)
    n = np.shape(visits)[0]
    im2 = b.imshow(np.where(layout_.walls, np.nan, np.log10(1 + counts)), cmap="viridis")
    _draw_layout(b, layout_)
    panel_title(b, f"visits per cell over {episodes} episodes, mean of n = {n} runs", fontsize=9)
    sup = fig.suptitle(title)
    mw, mh = map_size(layout_)
    slot = max(mh, _SLOT)
    tw, th = inches(fig, sup)
    column = max([mw] + [inches(fig, ax.title)[0] + 0.1 for ax in (a, b)])
    content = _LEFT + column + _BAR_GAP + _BAR + _BAR_TEXT
    wide = max(_PAGE, content + 0.2, tw + 0.3)
    high = 0.12 + th + 2 * (_TITLE + slot + _BELOW) + 0.05
    page = _Page(fig, wide, high)
    sup.set_y(1 - 0.12 / high)
    x = (wide - content) / 2 + _LEFT
    for k, (ax, image, label) in enumerate(((a, im, "last episode visited"),
                                            (b, im2, "log10(1 + visits)"))):
        y = high - 0.12 - th - (k + 1) * (_TITLE + slot) - k * _BELOW
        page.place(ax, x + (column - mw) / 2, y + (slot - mh) / 2, mw, mh)
        _bar(fig, page, image, x + column + _BAR_GAP, y, slot, label)
    return save_figure(fig, path, fits=[sup])


_CONFIDENT, _UNSURE = "red", "tab:blue"


def _arrows(ax, layout_: Layout, q_cells: np.ndarray, threshold: float, seen=None):
    """One arrow per free cell, centred on it and pointing along the argmax-Q move; a dot for
    wait or pick; nothing where ``seen`` (``[cells]`` bool) is False: a state never visited
    keeps its Q row at 0, a tie that would read as a policy. Drawn as one ``quiver`` and one
    set of dots per panel: a market policy has about 700 cells, and an annotation per cell
    made it 3.3 s to draw instead of 2.4 s."""
    h, w = layout_.shape
    best = q_cells.argmax(axis=-1)
    free = ~layout_.walls
    if seen is not None:
        free = free & np.asarray(seen, bool).reshape(h, w)
    x, y = np.nonzero(free)
    a = best[x * w + y]
    colours = np.where(q_cells.max(axis=-1)[x * w + y] > threshold, _CONFIDENT, _UNSURE)
    moves = np.asarray(MOVES)
    # with the visits known, a visited state whose Q row is one value throughout (never
    # updated away from 0) prefers no action: a hollow ring, not the argmax's "wait"
    tie = (np.zeros(a.shape, bool) if seen is None
           else q_cells.max(axis=-1)[x * w + y] == q_cells.min(axis=-1)[x * w + y])
    dot = ((a == 0) | (a >= len(moves))) & ~tie  # wait or pick
    step = moves[np.where(dot | tie, 0, a)]  # [cells, (dx, dy)]
    arrow = ~dot & ~tie
    ax.quiver(y[arrow], x[arrow], 0.6 * step[arrow, 1], 0.6 * step[arrow, 0],
              color=colours[arrow], angles="xy", scale_units="xy", scale=1,
              pivot="middle", units="xy", width=0.05, headwidth=4, headlength=4,
              headaxislength=3.5, zorder=3)
    ax.scatter(y[dot], x[dot], s=9, c=colours[dot], zorder=3)
    if tie.any():
        ax.scatter(y[tie], x[tie], s=12, facecolors="none", edgecolors="grey", lw=0.6,
                   zorder=3)


#: The legend's arrow: a shaft and a head pointing right, as a marker path (a math-text arrow
#: would start matplotlib's math text parser for one glyph).
_ARROW = Path([(-1, -0.16), (0.2, -0.16), (0.2, -0.5), (1, 0), (0.2, 0.5), (0.2, 0.16),
               (-1, 0.16), (-1, -0.16)], closed=True)


def _policy_legend(threshold, blank: bool):
    return ([Patch(fc="white", ec="lightgrey", label="blank: never visited (run 0)"),
             Line2D([], [], color="grey", marker="o", ls="", ms=4, mfc="none", mew=0.6,
                    label="ring: visited, every action's Q equal")]
            if blank else []) + [Line2D([], [], color=_CONFIDENT, marker=_ARROW, ls="", ms=11, mew=0,
                   label=f"argmax Q, max Q > {threshold:g}"),
            Line2D([], [], color=_UNSURE, marker=_ARROW, ls="", ms=11, mew=0,
                   label=f"argmax Q, max Q ≤ {threshold:g}"),
            Line2D([], [], color="grey", marker="o", ls="", ms=3,
                   label="dot: argmax is wait / pick (coloured as arrows)")]


@deferrable
def policy(layout_: Layout, q: np.ndarray, title: str, path: str | None = None,
           threshold: float = 0.01, visits: np.ndarray | None = None):
    """Fig 3.3 bottom: argmax-Q arrows per cell, red where max Q exceeds ``threshold``.
    ``q``: [cells, A]; in the market ``[cells * 8, A]`` and one panel per fruit-bit combination
    (Fig 3.21). ``visits`` (the same states as ``q``'s rows, of the same run): a state never
    visited is left blank."""
    h, w = layout_.shape
    n_cells = h * w
    combos = q.shape[0] // n_cells
    seen = None if visits is None else np.asarray(visits).reshape(-1) > 0
    handles = _policy_legend(threshold, seen is not None) + layout_legend(layout_)
    if combos == 1:
        fig, ax = plt.subplots()
        _draw_layout(ax, layout_)
        _arrows(ax, layout_, q, threshold, seen)
        texts = _one_map(fig, ax, layout_, title, handles, 4, 9)
        return save_figure(fig, path, fits=texts)
    # The panels share their axes, coordinates on the outer panels only: every text is
    # measured when drawn, and with fewer tick labels a market policy figure takes less time.
    rows, cols = -(-combos // 2), 2
    fig, axes = plt.subplots(rows, cols, sharex=True, sharey=True, squeeze=False)
    q5 = q.reshape(n_cells, combos, -1)
    for bits in range(combos):
        ax = axes.flat[bits]
        _draw_layout(ax, layout_)
        _arrows(ax, layout_, q5[:, bits], threshold,
                None if seen is None else seen.reshape(n_cells, combos)[:, bits])
        held = [f for i, f in enumerate(FRUITS) if bits & (1 << i)] or ["nothing"]
        panel_title(ax, "holding " + ", ".join(held), fontsize=9)
        ax.label_outer()
    for ax in axes.flat[combos:]:
        ax.axis("off")
    sup = fig.suptitle(title)
    legend = fig.legend(handles=handles, fontsize=8, loc="lower center", ncol=5)
    mw, mh = map_size(layout_)
    slot = max(mh, _SLOT)
    (tw, th), (lw, lh) = inches(fig, sup), inches(fig, legend)
    column = max([mw] + [inches(fig, t)[0] + 0.15 for ax in axes.flat
                         for t in (ax.title, ax.xaxis.label)])
    gap = 0.25  # between the columns: tick marks only, their labels on the left column
    grid_w = _LEFT + cols * column + (cols - 1) * gap
    wide = max(grid_w + 0.25, tw + 0.3, lw + 0.3)
    bottom = 0.12 + lh + 0.1 + _BELOW
    row_h = _TITLE + slot + 0.08
    high = 0.12 + th + rows * row_h - 0.08 + bottom
    page = _Page(fig, wide, high)
    sup.set_y(1 - 0.12 / high)
    legend.set_bbox_to_anchor((0.5, 0.12 / high), transform=fig.transFigure)
    x0 = (wide - grid_w) / 2 + _LEFT + (column - mw) / 2
    for k, ax in enumerate(axes.flat):
        r, c = divmod(k, cols)
        page.place(ax, x0 + c * (column + gap), bottom + (rows - 1 - r) * row_h
                   + (slot - mh) / 2, mw, mh)
    return save_figure(fig, path, fits=[sup, legend])
