"""Figures the reproduction report needs beside the study's: per-episode fractions of runs with
bands, relocation counts per method and performance profiles across worlds (no JAX here).

Each function takes NumPy arrays, returns the ``Figure`` and, given ``path``, saves it as PNG.
Bands are Student-t 95% intervals over runs (jaxim.stats), clipped to [0, 1] for fractions;
methods keep the colours of every other figure (``jaxim.plots``); a curve identical to an
earlier one says so in the legend instead of hiding under it.
"""

from __future__ import annotations

import numpy as np

from ..stats import mean_ci
from . import METHOD_COLOURS, covered, method_label, plt, save_figure
from .parallel import deferrable


_STYLES = ("-", "--", ":", "-.")


def _colour(label: str):
    """A method's colour where the label starts with a method name (``"IM c=-200"``)."""
    return METHOD_COLOURS.get(label.split()[0].lower()) if label else None


def _labels(series: dict, means: dict | None = None, span: float | None = None) -> tuple[list, set]:
    """Legend labels and the names to draw dashed: a series equal to an earlier one is marked
    ``(identical to X)``; one that a later series' mean covers at the figure's resolution
    (``means``: name -> the curve drawn, :func:`jaxim.plots.covered` at the panel's ``span``)
    ``(under X, dashed)``, and X is drawn dashed."""
    labels, seen = [], []
    under = covered(means, span=span) if means else {}
    for name, y in series.items():
        same = next((n for n, prev in seen if prev.shape == y.shape and np.array_equal(prev, y)),
                    None)
        if same is not None:
            labels.append(f"{name} (identical to {same})")
        elif name in under and not np.array_equal(series[under[name]], y):
            labels.append(f"{name} (under {under[name]}, dashed)")
        else:
            labels.append(name)
        seen.append((name, y))
    dashed = {n for n, text in zip(series, labels) if "(identical to" in text}
    dashed |= {under[n] for n, text in zip(series, labels) if "(under " in text}
    return labels, dashed


@deferrable
def mean_curves(panels, title: str, path: str | None = None, smoothing: str = "",
                limits: tuple | None = None, colours: str = "method"):
    """One panel per ``(subtitle, ylabel, {label: [runs, E]})``: the mean over runs with its 95%
    band (clipped to ``limits``, if given). The caller smooths the runs; ``smoothing`` names
    how, under the y label (``"10-episode mean"``).
    ``colours``: ``"method"`` (labels starting with a method name take its colour; a second
    curve of one method a new line style) or a colormap name (one colour per curve, in order,
    as for a parameter's values)."""
    fig, axes = plt.subplots(1, len(panels), figsize=(5.6 * len(panels), 4.6), squeeze=False)
    for ax, (sub, ylabel, series) in zip(axes[0], panels):
        series = {k: np.asarray(v, float) for k, v in series.items()}
        cmap = None if colours == "method" else plt.get_cmap(colours, max(len(series), 2))
        seen = {}
        bands = [mean_ci(y, axis=0) for y in series.values()]
        span = (max(float(np.nanmax(m + np.nan_to_num(h))) for m, h in bands)
                - min(float(np.nanmin(m - np.nan_to_num(h))) for m, h in bands))
        if limits is not None:
            span = min(span, limits[1] - limits[0])
        texts, dashed = _labels(series, {k: y.mean(axis=0) for k, y in series.items()}, span)
        for j, ((label, y), text) in enumerate(zip(series.items(), texts)):
            colour = _colour(label) if cmap is None else cmap(j)
            style = _STYLES[seen.get(colour, 0) % len(_STYLES)]  # same method: new line style
            seen[colour] = seen.get(colour, 0) + 1
            if label in dashed and style == "-":
                style = "--"
            m, h = mean_ci(y, axis=0)
            h = np.nan_to_num(h)  # one run: no band
            lo, hi = (m - h, m + h) if limits is None else (np.clip(m - h, *limits),
                                                            np.clip(m + h, *limits))
            ep = np.arange(m.shape[0])
            line, = ax.plot(ep, m, label=f"{text} (n = {y.shape[0]})", lw=1.3, color=colour,
                            ls=style)
            ax.fill_between(ep, lo, hi, color=line.get_color(), alpha=0.18, lw=0)
        ax.set(xlabel="episode", ylabel=f"{ylabel}\n({smoothing})" if smoothing else ylabel,
               title=sub)
        if limits is not None:
            pad = 0.02 * (limits[1] - limits[0])
            ax.set_ylim(limits[0] - pad, limits[1] + pad)
        ax.legend(fontsize=7, title="mean over runs, 95% CI band", title_fontsize=7,
                  loc="upper center", bbox_to_anchor=(0.5, -0.2), ncol=2)  # never over the data
    fig.suptitle(title)
    fig.tight_layout()
    return save_figure(fig, path)


@deferrable
def fraction_curves(panels, title: str, path: str | None = None, smoothing: str = ""):
    """:func:`mean_curves` of 0/1 or fraction arrays, on [0, 1]."""
    return mean_curves(panels, title, path, smoothing, limits=(0.0, 1.0))


@deferrable
def relocation_boxes(panels, title: str, path: str | None = None, optimum: int | None = None):
    """One panel per ``(subtitle, {method: (exploited [runs], all moves [runs])})``: a box per
    method of the relocations the thesis counts (every move but the final episode's), with the
    mean of all moves marked beside it."""
    fig, axes = plt.subplots(1, len(panels), figsize=(6 * len(panels), 3.8), squeeze=False)
    for ax, (sub, per_method) in zip(axes[0], panels):
        names = list(per_method)
        pos = np.arange(1, len(names) + 1)
        box = ax.boxplot([per_method[m][0] for m in names], positions=pos, widths=0.5,
                         patch_artist=True, medianprops=dict(color="black"))
        for patch, m in zip(box["boxes"], names):
            patch.set(facecolor=METHOD_COLOURS.get(m, "lightgrey"), alpha=0.5)
        ax.plot(pos + 0.33, [np.mean(per_method[m][1]) for m in names], "kx", ms=6,
                label="all moves (mean)")
        if optimum is not None:
            ax.axhline(optimum, color="green", ls="--", lw=1, label=f"thesis optimum {optimum}")
        n = len(next(iter(per_method.values()))[0])
        ax.set_xticks(pos, [m.upper() for m in names])
        ax.set(xlabel="method", ylabel="relocations per run (thesis count)",
               title=f"{sub} ({n} runs)")
        ax.legend(fontsize=7)
    fig.suptitle(title)
    fig.tight_layout()
    return save_figure(fig, path)


def profile_axes(ax, taus, profiles: dict, xlabel: str = "normalised score τ"):
    """Performance profiles on ``ax`` (rliable's ``plot_performance_profiles``): per method
    ``(profile [K], low [K], high [K])`` over ``taus``, the fraction of runs scoring above tau
    with its band, in the method's colour; a profile that a later one covers at the figure's
    resolution has that one dashed over it and its label says so. Returns the legend texts."""
    under = covered({m: np.asarray(p[0], float) for m, p in profiles.items()})
    over = set(under.values())
    texts = []
    for m, (prof, lo, hi) in profiles.items():
        text = method_label(m) + (f" (under {method_label(under[m])}, dashed)"
                                  if m in under else "")
        line, = ax.plot(taus, prof, label=text, color=METHOD_COLOURS.get(m), lw=1.4,
                        ls="--" if m in over else "-")
        ax.fill_between(taus, lo, hi, color=line.get_color(), alpha=0.18, lw=0)
        texts.append(text)
    ax.set(xlabel=xlabel, ylabel="fraction of runs with score > τ", ylim=(-0.02, 1.02))
    return texts


def interval_axes(ax, estimates: dict, xlabel: str = "score"):
    """Interval estimates on ``ax`` (rliable's ``plot_interval_estimates``): one row per
    method, its point estimate and its interval as a bar in the method's colour.
    ``estimates``: method -> an Interval-like object (``value``, ``low``, ``high``; ``n``
    where known) or a ``(value, low, high)`` tuple."""
    names = list(estimates)
    for i, m in enumerate(names):
        e = estimates[m]
        value, low, high = ((e.value, e.low, e.high) if hasattr(e, "value") else tuple(e)[:3])
        colour = METHOD_COLOURS.get(m, "grey")
        ax.barh(i, high - low, left=low, height=0.6, color=colour, alpha=0.55, lw=0)
        ax.plot([value, value], [i - 0.3, i + 0.3], color="black", lw=1.6)
        n = getattr(e, "n", None)
        ax.text(high, i, f"  {value:.3g} [{low:.3g}, {high:.3g}]" + (f", n = {n}" if n else ""),
                va="center", fontsize=7)
    ax.set_yticks(range(len(names)), [method_label(m) for m in names])
    ax.set_ylim(len(names) - 0.5, -0.5)
    ax.set_xlabel(xlabel)
    ax.margins(x=0.35)


@deferrable
def performance_profiles(panels, title: str, path: str | None = None, estimates=None,
                         estimate_name: str = "IQM of the normalised final return"):
    """One panel per ``(subtitle, taus [K], {method: (profile [K], low [K], high [K])})``: the
    fraction of runs whose normalised score exceeds tau (Agarwal et al. 2021's performance
    profile), with its stratified bootstrap 95% band, one curve per method in its colour
    (:func:`profile_axes`); each panel's legend under the figure's column. ``estimates``: per panel a dict
    method -> Interval (e.g. the IQM), drawn under its profile (:func:`interval_axes`)."""
    rows = 1 + (estimates is not None)
    fig, axes = plt.subplots(rows, len(panels), figsize=(5.6 * len(panels), 4.2 + 2.2 * (rows - 1)),
                             squeeze=False, height_ratios=[2, 1][:rows])
    texts = []
    for k, (sub, taus, per_method) in enumerate(panels):
        ax = axes[0, k]
        texts.append(profile_axes(ax, taus, per_method, xlabel="normalised final return τ (1 = "
                                  "the world's largest terminal reward)"))
        ax.set_title(sub)
        if estimates is not None:
            interval_axes(axes[1, k], estimates[k], xlabel=estimate_name
                          + " (stratified bootstrap 95%)")
    for ax in axes[-1]:  # each panel's legend under it, never over its curves
        ax.legend(handles=axes[0, list(axes[-1]).index(ax)].get_lines(), fontsize=7, ncol=2,
                  loc="upper center", bbox_to_anchor=(0.5, -0.22 * (1 + 1.3 * (rows - 1))),
                  frameon=False,
                  title="stratified bootstrap 95% bands", title_fontsize=7)
    fig.suptitle(title)
    fig.tight_layout()
    return save_figure(fig, path)
