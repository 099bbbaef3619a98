"""Matplotlib figures from result arrays (no JAX here; docs/design.md §1).

Every function takes plain NumPy arrays (and a parsed :class:`~jaxim.envs.layouts.Layout` for
the drawings), returns the ``Figure`` and, given ``path``, saves it as PNG. Each figure stands
alone: a title naming world, method and setting (the caller's ``title``), axis labels, a legend
on every panel with curves, one colour per method in every figure (:func:`method_colour`; a band
has its line's colour), Student-t bands that stay positive on log axes, walls in a grey no
colour map uses, and a layout legend listing only the cell kinds the world has.

A page is laid out once, from its known structure: margins in inches for the tick labels, axis
labels and titles, the legends and titles measured (their texts only; :func:`adjust`, and the
map pages of :mod:`jaxim.plots.maps`), and saved as it is when every text lies on it
(:func:`save_figure`), instead of ``tight_layout`` and a tight bounding box, which each measure
every text of the figure again. No text is math text: its parser is slow, and plain numbers
label the log axes (:class:`_PlainLogLabels`).
"""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib import ticker  # noqa: E402

from ..io import atomic_write  # noqa: E402
from ..stats import mean_ci  # noqa: E402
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


def inches(fig, artist) -> tuple[float, float]:
    """(wide, high) in inches of ``artist`` (a text, a legend) as drawn: measures its texts
    only, not the figure's."""
    box = artist.get_window_extent(fig.canvas.get_renderer())
    return box.width / fig.dpi, box.height / fig.dpi


def on_page(fig, artists) -> bool:
    """Whether every one of ``artists`` lies on ``fig``'s page (within a pixel)."""
    renderer = fig.canvas.get_renderer()
    page = fig.bbox
    for artist in artists:
        box = artist.get_window_extent(renderer)
        if (box.x0 < page.x0 - 1 or box.y0 < page.y0 - 1 or box.x1 > page.x1 + 1
                or box.y1 > page.y1 + 1):
            return False
    return True


def save_figure(fig, path, fits=None):
    """Save ``fig`` as PNG at ``path`` (atomically; nothing when ``path`` is None) and return it.
    The page is cropped or grown to its drawn content (``bbox_inches="tight"``, an extra
    drawing pass), unless ``fits`` lists the artists that could reach past a page laid out
    for them and every one of them lies on it."""
    if path is not None:
        tight = fits is None or not on_page(fig, fits)
        kw = {"bbox_inches": "tight"} if tight else {}
        atomic_write(path, lambda tmp: fig.savefig(tmp, dpi=110, format="png", **kw))
        plt.close(fig)
    return fig


def panel_title(ax, text: str, **kw):
    """``ax``'s title at its fixed place above the panel. Left to place itself, a title checks
    on every drawing whether x tick labels at the panel's top push it up (no panel here has
    any), measuring the axis's texts: a fifth of a parameter-study figure's drawing time."""
    return ax.set_title(text, y=1.0, **kw)


def suptitle(fig, title: str):
    """``fig``'s title, its top 0.12 inch under the page's top edge (wherever the page ends up
    after sizing: call it once the page has its size)."""
    return fig.suptitle(title, y=1 - 0.12 / fig.get_size_inches()[1])


def adjust(fig, rows: int, cols: int, left: float, right: float, top: float, bottom: float,
           wgap: float, hgap: float) -> None:
    """A ``rows`` x ``cols`` grid of subplots with margins and gaps in inches: the figure's
    known structure (tick labels, axis labels, titles, legends) sets them, in place of
    ``tight_layout``, which measures every text of the figure to find them."""
    wide, high = fig.get_size_inches()
    aw = (wide - left - right - (cols - 1) * wgap) / cols
    ah = (high - top - bottom - (rows - 1) * hgap) / rows
    fig.subplots_adjust(left=left / wide, right=1 - right / wide, top=1 - top / high,
                        bottom=bottom / high, wspace=wgap / aw, hspace=hgap / ah)


class _PlainLogLabels(ticker.Formatter):
    """Tick labels of a log axis as plain numbers (10, 20, 100, 1000), on the ticks matplotlib's
    log formatter labels (the decades; the 2, 3, 4, 6 between them where the axis spans about a
    decade or less). Its default labels, ``10^2``, are math text, whose parser was a tenth of a
    parameter-study figure's drawing time."""

    def __init__(self, minor: bool):
        self._log = ticker.LogFormatter(labelOnlyBase=not minor)

    def set_axis(self, axis):
        super().set_axis(axis)
        self._log.set_axis(axis)

    def set_locs(self, locs):
        self._log.set_locs(locs)

    def __call__(self, x, pos=None):
        return f"{x:g}" if self._log(x, pos) else ""


def _log_y(ax):
    """``ax``'s y axis on a log scale, its ticks labelled by :class:`_PlainLogLabels`."""
    ax.set_yscale("log")
    ax.yaxis.set_major_formatter(_PlainLogLabels(minor=False))
    ax.yaxis.set_minor_formatter(_PlainLogLabels(minor=True))


#: Inches of the text around a panel of curves: below it its x tick labels and axis label,
#: above it a 12-point title.
_BELOW, _TITLE = 0.55, 0.35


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


def _band_span(runs: list, log: bool = False) -> float:
    """The data range of a panel of :func:`_band` curves (``runs``: each ``[runs, E]``): from
    the lowest band edge to the highest, in log10 units on a log axis (the lower edge kept
    above 0 as :func:`_band` keeps it)."""
    lows, highs = [], []
    for y in runs:
        y = np.asarray(y, np.float64)
        mean, half = mean_ci(y, axis=0)
        half = np.nan_to_num(half)
        low = np.maximum(mean - half, max(float(y.min()), 1e-9)) if log else mean - half
        lows.append(np.nanmin(low))
        highs.append(np.nanmax(mean + half))
    lo, hi = min(lows), max(highs)
    return float(np.log10(hi) - np.log10(lo)) if log else float(hi - lo)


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


#: Two curves closer than this fraction of their panel's data range at every point lie on one
#: another as drawn: a panel of about 3 inches is about 330 pixels high at the figures' 110 dpi,
#: and a line of 1.3 points is 2 pixels wide, so 1% (3 pixels) hides one line under the other.
COINCIDE = 0.01
#: ... at this fraction of the points or more: a few spikes where the lower curve shows do not
#: tell the reader it is there the rest of the way.
COVER_FRACTION = 0.9
#: The dash patterns of curves drawn over others, in turn: (offset, (on, off)) in points, so a
#: third and a fourth curve on the same line show through the gaps of the ones above them.
_DASHES = ((0, (5, 3)), (0, (2, 2)), (0, (8, 3, 2, 3)), (3, (3, 5)))


def covered(curves: dict, log: bool = False, tol: float = COINCIDE,
            span: float | None = None) -> dict:
    """``{key: later key}`` for every curve (1-d array) that a curve drawn after it covers:
    within ``tol`` of the panel's range at :data:`COVER_FRACTION` of the points or more
    (``span``, the panel's data range in its units, log10 units with ``log``; default the
    range of the curves themselves), exact equality included. Such a pair must be named in
    the legend or drawn so both show."""
    keys = list(curves)
    ys = {k: np.asarray(curves[k], np.float64) for k in keys}
    if log:
        ys = {k: np.log10(np.maximum(y, 1e-12)) for k, y in ys.items()}
    finite = [y[np.isfinite(y)] for y in ys.values()]
    finite = [y for y in finite if y.size]
    if span is None:
        span = (max(float(y.max()) for y in finite) - min(float(y.min()) for y in finite)
                if finite else 0.0)
    under = {}
    for i, k in enumerate(keys):
        for j in keys[i + 1:]:
            a, b = ys[k], ys[j]
            if a.shape == b.shape and (np.array_equal(a, b) or (
                    span > 0 and np.mean(np.abs(a - b) <= tol * span) >= COVER_FRACTION)):
                under[k] = j
                break
    return under


@deferrable
def comparison(curves: dict, title: str, path: str | None = None, labels: dict | None = None):
    """Fig 4.2-4.5: external reward and steps per episode for each method, mean over runs with a
    Student-t 95% band. ``curves``: method -> (returns [runs, E], steps [runs, E]); ``labels``:
    method -> legend text (default the method's name). A curve identical to an earlier one in
    its panel is drawn dashed and its label says so; a curve that a later one covers at the
    figure's resolution (:func:`covered`) has the later one dashed over it and its label says
    which covers it ("under CM's dashed curve"). One legend under both panels names each curve,
    and in which panel it is identical to or under another when it is in one only."""
    fig, (a, b) = plt.subplots(1, 2, figsize=(12, 4.2))
    labels = labels or {}
    others: list = []
    panels = ("return", "steps")
    same = [identical_to({m: (c[k],) for m, c in curves.items()}) for k in range(2)]
    means = [{m: np.asarray(c[k], np.float64).mean(axis=0) for m, c in curves.items()}
             for k in range(2)]
    # at the panel's scale, which its bands set; an exact twin is noted as identical already
    # (its label names the earlier curve)
    under = [{m: o for m, o in covered(means[k], log=k == 1,
                                        span=_band_span([c[k] for c in curves.values()],
                                                        k == 1)).items()
              if o not in same[k] and m not in same[k]} for k in range(2)]
    over = [set(u.values()) for u in under]
    handles = []
    dashes = [[m for m in curves if m in same[k] or m in over[k]] for k in range(2)]
    for m, c in curves.items():
        for k, (ax, log) in enumerate(((a, False), (b, True))):
            dashed = m in same[k] or m in over[k]
            label = labels.get(m, method_label(m))
            if m in same[k]:
                label += f" (identical to {method_label(same[k][m])})"
            elif m in under[k]:
                label += f" (under {method_label(under[k][m])}'s dashed curve)"
            # several dashed curves on one another: each its own dash pattern, so all show
            line = _band(ax, c[k], label, method_colour(m, others), log=log,
                         ls=_DASHES[dashes[k].index(m) % len(_DASHES)] if dashed else "-")
            if k == 0:
                handles.append(line)
    # One legend for both panels, under them (never on the data); a curve identical to an
    # earlier one, or over one it covers, is dashed where it is, and the legend says in which
    # panel.
    texts = []
    for m in curves:
        note, label = _notes(m, same, under, panels), labels.get(m, method_label(m))
        texts.append(label + note if note else label)
    n = {r.shape[0] for r, _ in curves.values()}
    n_text = ", ".join(str(v) for v in sorted(n))
    a.set(xlabel="episode", ylabel="external return per episode")
    panel_title(a, f"return (mean of n = {n_text} runs, 95% t-interval)")
    _log_y(b)
    b.set(xlabel="episode", ylabel="steps per episode (log scale)")
    panel_title(b, f"steps to terminate (mean of n = {n_text} runs, 95% t-interval)")
    legend = fig.legend(handles, texts, loc="lower center", ncol=min(len(texts), 3),
                        fontsize=8, frameon=False)
    sup = suptitle(fig, title)
    th, lh = inches(fig, sup)[1], inches(fig, legend)[1]
    adjust(fig, 1, 2, left=0.8, right=0.2, top=0.2 + th + _TITLE, bottom=_BELOW + lh + 0.1,
           wgap=0.95, hgap=0)
    return save_figure(fig, path, fits=[sup, legend, a.title, b.title])


def _notes(m, same, under, panels) -> str:
    """The legend's note on curve ``m``: in which panels it is identical to an earlier curve
    or under a later one's dashed curve (both panels: said once)."""
    notes = []
    for kind, table, text in (("identical", same, "identical to {}"),
                              ("under", under, "under {}'s dashed curve")):
        who = [table[k].get(m) for k in range(len(panels))]
        if who[0] and all(w == who[0] for w in who):
            notes.append(text.format(method_label(who[0])))
        else:
            notes += [f"{panels[k]} " + text.format(method_label(w))
                      for k, w in enumerate(who) if w]
    return f" ({'; '.join(notes)})" if notes else ""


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


from .maps import heatmaps, layout, layout_legend, policy  # noqa: E402,F401
from .study import parameter_study  # noqa: E402,F401
