"""The parameter study's figure (Fig A.1): per parameter, return and steps per episode for
each of its values, and the criterion's score map with the chosen cell framed; laid out as
every page of :mod:`jaxim.plots` is."""

from __future__ import annotations

import numpy as np
from matplotlib.patches import Rectangle

from ..setting import setting_text
from . import (_BELOW, _TITLE, _log_y, adjust, covered, identical_to, inches, panel_title, plt,
               save_figure, suptitle)
from .parallel import deferrable


def _colour_range(s, axes, row, col) -> tuple:
    """``(vmin, vmax, note)`` of a score map: the range of the cells with alpha > 0 where the
    map has an alpha = 0 row or column (an agent that never learns scores far off the rest and
    would make every other cell one colour); its cells then take the scale's end colour, the
    colour bar is extended and ``note`` says so. Otherwise every cell's range and no note."""
    finite = s[np.isfinite(s)]
    lo, hi = (float(finite.min()), float(finite.max())) if finite.size else (0.0, 1.0)
    for k, name in ((0, row), (1, col)):
        if name != "alpha" or 0.0 not in [float(v) for v in axes["alpha"]]:
            continue
        keep = np.asarray([float(v) != 0.0 for v in axes["alpha"]])
        rest = s[keep] if k == 0 else s[:, keep]
        rest = rest[np.isfinite(rest)]
        if rest.size and (rest.min() > lo or rest.max() < hi):
            return float(rest.min()), float(rest.max()), "\n(colour: the alpha > 0 cells' range)"
    return lo, hi, ""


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
    lo, hi, clip = _colour_range(s, axes, row, col)
    im = ax.imshow(s, cmap="cividis", aspect="auto", origin="lower", vmin=lo, vmax=hi)
    extend = ("both" if np.nanmin(s) < lo and np.nanmax(s) > hi else "min"
              if np.nanmin(s) < lo else "max" if np.nanmax(s) > hi else "neither")
    ax.figure.colorbar(im, ax=ax, label=score_name + clip, fraction=0.04, extend=extend)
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
    for i in range(s.shape[0]):
        for j in range(s.shape[1]):
            light = (np.clip(s[i, j], lo, hi) - lo) / (hi - lo) > 0.5 if hi > lo else True
            ax.text(j, i, f"{s[i, j]:.3g}", ha="center", va="center", zorder=5,
                    fontsize=9 if s.size <= 36 else 7, fontweight="bold",
                    color="black" if light else "white")
    fixed = [n for n in names if n not in show]
    panel_title(ax, f"{score_name} per cell" + (f" at {setting_text({n: chosen[n] for n in fixed})}"
                                                if fixed else "") + " (chosen cell framed)",
                fontsize=9)


def _return_range(curves: dict, values, name: str) -> tuple:
    """``(low, high, notes)`` of a return panel: where ``name`` is alpha and the alpha = 0
    curve (an agent that never learns) lies beyond the others' range by more than that range,
    the panel shows the others' range and ``notes[j]`` says where alpha = 0's curve is
    instead; otherwise ``(None, None, {})`` (matplotlib's own limits)."""
    zero = [j for j, v in enumerate(values) if name == "alpha" and float(v) == 0.0]
    rest = [curves[j][0] for j in curves if j not in zero]
    if not zero or not rest:
        return None, None, {}
    lo = min(float(np.nanmin(r)) for r in rest)
    hi = max(float(np.nanmax(r)) for r in rest)
    span = max(hi - lo, 1e-9)
    z = curves[zero[0]][0]
    if float(np.nanmin(z)) >= lo - span and float(np.nanmax(z)) <= hi + span:
        return None, None, {}
    pad = 0.05 * span
    where = ("below" if float(np.nanmax(z)) < lo else "above" if float(np.nanmin(z)) > hi
             else "partly off")
    note = f"{where} the panel, mean {float(np.nanmean(z)):.3g}"
    return lo - pad, hi + pad, {zero[0]: note}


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
    legends = []
    for row, name in enumerate(names):
        k = all_axes.index(name)
        cmap = plt.get_cmap("viridis", len(axes[name]))
        n_avg = int(np.prod([len(axes[o]) for o in all_axes if o != name]))
        keep = tuple(range(returns.ndim - 2))
        curves = {j: (np.take(returns, j, axis=k).mean(axis=keep),
                      np.take(steps, j, axis=k).mean(axis=keep)) for j in range(len(axes[name]))}
        same = identical_to(curves)
        under = [{j: o for j, o in covered({i: c[k] for i, c in curves.items()},
                                            log=k == 1).items()
                  if o not in same and j not in same} for k in range(2)]
        over = set(under[0].values()) | set(under[1].values())
        low, high, off = _return_range(curves, axes[name], name)
        for j, v in enumerate(axes[name]):
            r, s = curves[j]
            pick = chosen is not None and np.isclose(v, chosen.get(name, np.nan))
            notes = ([f"identical to {axes[name][same[j]]:g}"] if j in same else []) + [
                f"{panel} under {name} = {axes[name][under[k][j]]:g}, dashed"
                for k, panel in enumerate(("return", "steps")) if j in under[k]] + (
                [off[j]] if j in off else [])
            label = (f"{name} = {v:g}" + (" (chosen)" if pick else "")
                     + (f" ({'; '.join(notes)})" if notes else ""))
            kw = dict(color=cmap(j), lw=2.6 if pick else 1.0, zorder=3 if pick else 2,
                      ls="--" if j in same or j in over else "-")
            grid[row, 0].plot(r, label=label, **kw)
            grid[row, 1].plot(s, label=label, **kw)
        if low is not None:
            grid[row, 0].set_ylim(low, high)
        grid[row, 0].set(xlabel="episode", ylabel="external return per episode")
        panel_title(grid[row, 0], f"{name}: return" + (" (the range of alpha > 0)"
                                                      if low is not None else ""))
        _log_y(grid[row, 1])
        grid[row, 1].set(xlabel="episode", ylabel="steps per episode (log scale)")
        panel_title(grid[row, 1], f"{name}: steps")
        # one legend per row, right of its two panels (off the data), saying what a curve is
        legends.append(grid[row, 1].legend(
            fontsize=7, loc="upper left", bbox_to_anchor=(1.02, 1.0), frameon=False,
            title=f"mean of {n_avg} runs per value\n({n_seeds} seeds x the other parameters)",
            title_fontsize=7, alignment="left"))
    fits = list(legends)
    if extra:
        _score_panel(grid[-1, 0], scores, axes, chosen, score_name)
        grid[-1, 1].axis("off")
        text = "\n".join([f"chosen: {setting_text(chosen)}"] + list(ranking or []))
        fits.append(grid[-1, 1].text(0, 0.5, text, fontsize=9, va="center",
                                     family="monospace"))
    fits.append(suptitle(fig, title))
    right = max(inches(fig, legend)[0] for legend in legends) + 0.3
    adjust(fig, len(names) + extra, 2, left=0.8, right=right,
           top=0.2 + inches(fig, fits[-1])[1] + _TITLE, bottom=_BELOW, wgap=0.95,
           hgap=_BELOW + _TITLE + 0.1)
    return save_figure(fig, path, fits=fits)
