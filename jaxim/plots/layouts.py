"""The report's figure of each finding's measure across the layouts sampled from the thesis's
text (jaxim.reproduce.robustness): one panel per finding, the measure on every sampled layout
(filled where the report's verdict holds there, hollow where it does not) and the thesis's
layout marked by a dashed line (no JAX here)."""

from __future__ import annotations

import math

import numpy as np
from matplotlib.ticker import MaxNLocator

from . import plt, save_figure
from .parallel import deferrable

#: Panels per row of the figure.
COLUMNS = 4


@deferrable
def measures_across_layouts(panels, path: str | None = None):
    """``panels``: ``[(title, measure name, values per layout, holds per layout, value on the
    thesis's layout)]``. Returns the ``Figure``; given ``path``, saves it as PNG."""
    n = max(len(panels), 1)
    cols = min(COLUMNS, n)
    rows = math.ceil(n / cols)
    fig, axes = plt.subplots(rows, cols, figsize=(4.2 * cols, 3.2 * rows), squeeze=False)
    for ax in axes.ravel()[len(panels):]:
        ax.set_axis_off()
    for ax, (title, measure, values, holds, thesis_value) in zip(axes.ravel(), panels):
        x = np.arange(1, len(values) + 1)
        y = np.asarray(values, float)
        ok = np.asarray(holds, bool)
        ax.scatter(x[ok], y[ok], color="tab:blue", label="verdict holds", zorder=3)
        ax.scatter(x[~ok], y[~ok], facecolors="none", edgecolors="tab:red",
                   label="verdict differs", zorder=3)
        if np.isfinite(thesis_value):
            ax.axhline(thesis_value, color="black", linestyle="--", linewidth=1,
                       label="thesis layout")
        ax.set_title(f"{title}\n{sum(ok)} of {len(ok)} hold", fontsize=8)
        ax.set_xlabel("sampled layout", fontsize=8)
        ax.set_ylabel(measure or "measure", fontsize=8)
        ax.tick_params(labelsize=7)
        ax.xaxis.set_major_locator(MaxNLocator(integer=True))
        ax.ticklabel_format(axis="y", useOffset=False)  # read values, not "+1" and offsets
    if panels:
        axes.ravel()[0].legend(fontsize=7, loc="best")
    fig.suptitle("each finding's measure across the sampled layouts", fontsize=10)
    fig.tight_layout()
    return save_figure(fig, path)
