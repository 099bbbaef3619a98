"""Figure content, read back from the figures' own objects: curve values against the arrays,
colours per method (distinguishable under simulated colour-blindness), legends off the data,
arrows against the Q argmax, heat maps against visit counts, the chosen cell framed with its
number readable, the layout legend."""

import itertools

import matplotlib.colors as mcolors
import matplotlib.pyplot as plt
import numpy as np
import pytest
from PIL import Image
from matplotlib.collections import PathCollection
from matplotlib.patches import Rectangle
from matplotlib.quiver import Quiver

import jaxim
from jaxim import plots, stats
from jaxim.envs.layouts import MOVES

RNG = np.random.default_rng(3)


def _rgb(c):
    return np.asarray(mcolors.to_rgb(c))


def _lines(ax):
    return {ln.get_label(): ln for ln in ax.get_lines()}


def _legend_off_the_axes(fig):
    """Every legend of ``fig`` drawn where it covers no axes' plotting area."""
    fig.canvas.draw()
    renderer = fig.canvas.get_renderer()
    legends = list(fig.legends) + [ax.get_legend() for ax in fig.axes if ax.get_legend()]
    assert legends
    for leg in legends:
        box = leg.get_window_extent(renderer)
        for ax in fig.axes:
            if ax.get_label() == "<colorbar>" or not ax.axison:
                continue
            assert not box.overlaps(ax.get_window_extent(renderer)), (leg, ax)


# Machado, Oliveira & Fernandes (2009) simulation matrices, severity 1, on linear RGB.
_CVD = {"deuteranopia": [[0.367322, 0.860646, -0.227968], [0.280085, 0.672501, 0.047413],
                         [-0.011820, 0.042940, 0.968881]],
        "protanopia": [[0.152286, 1.052583, -0.204868], [0.114503, 0.786281, 0.099216],
                       [-0.003882, -0.048116, 1.051998]],
        "tritanopia": [[1.255528, -0.076749, -0.178779], [-0.078411, 0.930809, 0.147602],
                       [0.004733, 0.691367, 0.303900]]}


def _seen(colour, kind):
    c = _rgb(colour)
    lin = np.where(c <= 0.04045, c / 12.92, ((c + 0.055) / 1.055) ** 2.4)
    out = np.clip(np.asarray(_CVD[kind]) @ lin, 0, 1)
    return np.where(out <= 0.0031308, 12.92 * out, 1.055 * out ** (1 / 2.4) - 0.055)


def _closest_pair(palette, kind):
    return min(np.linalg.norm(_seen(a, kind) - _seen(b, kind))
               for a, b in itertools.combinations(palette, 2))


def test_method_colours_stay_apart_for_colour_blind_readers():
    palette = list(plots.METHOD_COLOURS.values())
    assert len(set(palette)) == len(palette)
    for kind in _CVD:
        assert _closest_pair(palette, kind) > 0.11, kind
    # matplotlib's default cycle, which the figures used before, does not
    tab = ["tab:blue", "tab:orange", "tab:green", "tab:red", "tab:purple", "tab:brown",
           "tab:pink", "tab:olive"]
    assert min(_closest_pair(tab, k) for k in _CVD) < 0.06


def test_comparison_curves_bands_and_colours():
    ret = {m: RNG.normal(size=(4, 12)) for m in ("sarsa", "cm", "mine")}
    steps = {m: RNG.integers(1, 300, size=(4, 12)) for m in ret}
    fig = plots.comparison({m: (ret[m], steps[m]) for m in ret}, "t",
                           labels={"cm": "CM custom", "mine": "my variant"})
    a, b = fig.axes[:2]
    for ax, data in ((a, ret), (b, steps)):
        lines = _lines(ax)
        assert set(lines) == {"SARSA", "CM custom", "my variant"}
        for m, label in (("sarsa", "SARSA"), ("cm", "CM custom"), ("mine", "my variant")):
            np.testing.assert_allclose(lines[label].get_ydata(), np.mean(data[m], axis=0))
        assert np.allclose(_rgb(lines["SARSA"].get_color()), _rgb(plots.METHOD_COLOURS["sarsa"]))
        assert np.allclose(_rgb(lines["CM custom"].get_color()), _rgb(plots.METHOD_COLOURS["cm"]))
        # each band has its line's colour
        bands = ax.collections
        assert len(bands) == 3
        for band, label in zip(bands, ("SARSA", "CM custom", "my variant")):
            assert np.allclose(band.get_facecolor()[0][:3], _rgb(lines[label].get_color()))
    # the band is the Student-t interval; on the log axis it stays positive
    m, h = stats.mean_ci(ret["sarsa"])
    top = a.collections[0].get_paths()[0].vertices[:, 1]
    assert np.isclose(top.max(), (m + h).max())
    assert b.get_yscale() == "log"
    low = b.collections[0].get_paths()[0].vertices[:, 1]
    assert low.min() > 0
    (legend,) = fig.legends  # one legend, under the panels
    assert [t.get_text() for t in legend.get_texts()] == ["SARSA", "CM custom", "my variant"]
    _legend_off_the_axes(fig)
    plt.close(fig)


def test_identical_curves_are_labelled_so():
    r, s = RNG.normal(size=(3, 5)), RNG.integers(1, 9, size=(3, 5))
    fig = plots.comparison({"sarsa": (r, s), "cm": (r.copy(), s.copy()),
                            "tde": (r + 1, s)}, "t")
    labels = set(_lines(fig.axes[0]))
    assert labels == {"SARSA", "CM (identical to SARSA)", "TDE"}
    assert _lines(fig.axes[0])["CM (identical to SARSA)"].get_linestyle() == "--"
    # per panel: TDE's steps equal SARSA's, its returns do not
    assert set(_lines(fig.axes[1])) == {"SARSA", "CM (identical to SARSA)",
                                        "TDE (identical to SARSA)"}
    # the one legend says which panel a curve is identical in
    assert [t.get_text() for t in fig.legends[0].get_texts()] == [
        "SARSA", "CM (identical to SARSA)", "TDE (steps identical to SARSA)"]
    plt.close(fig)


def test_policy_arrows_point_along_the_q_argmax():
    env = jaxim.make("gridworld")
    lay = env.layout
    h, w = lay.shape
    q = RNG.uniform(0, 1, size=(h * w, env.num_actions))
    q[:, 0] = -1.0  # never wait: every free cell gets an arrow
    q[::7] *= 0.001  # some cells below the threshold
    q[3, :] = -1.0
    q[3, 0] = 0.5  # one cell waits: a dot, not an arrow
    fig = plots.policy(lay, q, "t", threshold=0.01)
    ax = fig.axes[0]
    (arrows,) = [c for c in ax.collections if isinstance(c, Quiver)]
    (dots,) = [c for c in ax.collections if isinstance(c, PathCollection)]
    free = {(int(x), int(y)) for x, y in zip(*np.nonzero(~lay.walls))}
    tails = [(int(round(x)), int(round(y))) for y, x in arrows.get_offsets()]
    assert set(tails) | {(0, 3)} == free and len(tails) == len(free) - 1
    assert [tuple(p[::-1].round().astype(int)) for p in dots.get_offsets()] == [(0, 3)]
    colours = arrows.get_facecolors()
    for k, ((x, y), u, v) in enumerate(zip(tails, arrows.U, arrows.V)):
        dx, dy = MOVES[int(q[x * w + y].argmax())]
        assert np.sign(v) == dx and np.sign(u) == dy and np.isclose(np.hypot(u, v),
                                                                   0.6 * np.hypot(dx, dy))
        colour = "red" if q[x * w + y].max() > 0.01 else "tab:blue"
        assert np.allclose(colours[k][:3], _rgb(colour)), (x, y)
    assert arrows.pivot == "middle" and arrows.angles == "xy"
    plt.close(fig)


def test_heatmaps_show_the_visit_counts_and_last_visits():
    env = jaxim.make("two-goals")
    lay = env.layout
    cells = lay.walls.size
    visits = RNG.integers(0, 50, size=(3, cells))
    last = RNG.integers(-1, 10, size=cells)
    fig = plots.heatmaps(lay, last, visits, 10, "t")
    top, bottom = fig.axes[:2]  # then the two colour bars
    lv = top.images[0].get_array()
    want = np.where(last < 0, np.nan, last).reshape(lay.shape).astype(float)
    want[lay.walls] = np.nan
    np.testing.assert_array_equal(np.ma.filled(lv, np.nan), want)
    counts = np.ma.filled(bottom.images[0].get_array(), np.nan)
    want = np.log10(1 + visits.mean(axis=0)).reshape(lay.shape)
    want[lay.walls] = np.nan
    np.testing.assert_allclose(counts, want)
    plt.close(fig)


def test_walls_use_a_colour_no_heat_map_uses():
    wall = _rgb(plots.WALL_COLOUR)
    for name in ("magma_r", "viridis", "cividis"):
        cmap = plt.get_cmap(name)(np.linspace(0, 1, 256))[:, :3]
        assert np.min(np.linalg.norm(cmap - wall, axis=1)) > 0.08, name


@pytest.mark.parametrize("scenario, kinds", [
    ("gridworld", {"wall", "target T0", "start S"}),
    ("two-goals", {"wall", "target T0", "target T1", "start S"}),
    ("traps", {"wall", "trap (-1)", "target T0", "start S"}),
    ("market", {"wall", "start S", "fruit A/O/B", "merchant AM/OM/BM"})])
def test_layout_legend_lists_only_the_kinds_the_world_has(scenario, kinds):
    lay = jaxim.make(scenario).layout
    fig = plots.layout(lay, scenario)
    got = {t.get_text() for t in fig.axes[0].get_legend().get_texts()}
    assert got == kinds
    plt.close(fig)


def test_parameter_study_curves_chosen_value_and_cell():
    axes = {"epsilon": [0.01, 0.1], "alpha": [0.25, 0.5, 1.0], "gamma": [0.5], "seed": [0, 1]}
    ret = RNG.normal(size=(2, 3, 1, 2, 6))
    steps = RNG.integers(1, 99, size=(2, 3, 1, 2, 6))
    scores = RNG.normal(size=(2, 3, 1))
    chosen = {"epsilon": 0.1, "alpha": 0.5, "gamma": 0.5}
    fig = plots.parameter_study(ret, steps, axes, "t", chosen=chosen, scores=scores,
                                score_name="s", ranking=["#1 x"])
    eps_ret, _, alpha_ret = fig.axes[:3]
    lines = _lines(eps_ret)
    np.testing.assert_allclose(lines["epsilon = 0.01"].get_ydata(), ret[0].mean(axis=(0, 1, 2)))
    np.testing.assert_allclose(lines["epsilon = 0.1 (chosen)"].get_ydata(),
                               ret[1].mean(axis=(0, 1, 2)))
    np.testing.assert_allclose(_lines(alpha_ret)["alpha = 1"].get_ydata(),
                               ret[:, 2].mean(axis=(0, 1, 2)))
    assert lines["epsilon = 0.1 (chosen)"].get_linewidth() > lines["epsilon = 0.01"].get_linewidth()
    score_ax = fig.axes[4]
    np.testing.assert_allclose(np.asarray(score_ax.images[0].get_array()), scores[:, :, 0])
    # the chosen cell (alpha index 1, epsilon index 1) framed, its number drawn above the frame
    frames = [p for p in score_ax.patches if isinstance(p, Rectangle)]
    assert {p.get_xy() for p in frames} == {(0.5, 0.5)}
    assert all((p.get_width(), p.get_height()) == (1, 1) for p in frames)
    texts = {t.get_position(): t for t in score_ax.texts}
    assert set(texts) == {(j, i) for i in range(2) for j in range(3)}
    chosen_text = texts[(1, 1)]
    assert chosen_text.get_text() == f"{scores[1, 1, 0]:.3g}"
    assert chosen_text.get_zorder() > max(p.get_zorder() for p in frames)
    assert min(t.get_fontsize() for t in texts.values()) >= 9
    assert "chosen cell framed" in score_ax.get_title()
    _legend_off_the_axes(fig)
    plt.close(fig)


def test_parameter_study_says_when_two_values_give_identical_curves():
    axes = {"epsilon": [0.1], "alpha": [0.0, 0.5], "gamma": [0.5, 1.0], "seed": [0]}
    ret = RNG.normal(size=(1, 2, 2, 1, 4))
    ret[:, :, 1] = ret[:, :, 0]
    fig = plots.parameter_study(ret, np.ones_like(ret), axes, "t")
    labels = set(_lines(fig.axes[2]))
    assert labels == {"gamma = 0.5", "gamma = 1 (identical to 0.5)"}
    plt.close(fig)


def test_relocation_boxes_take_the_method_colours():
    fig = plots.relocations({"sarsa": [1, 2, 3], "cpm": [4, 5, 6]}, "t", optimum=20)
    boxes = fig.axes[0].patches
    assert np.allclose(boxes[0].get_facecolor()[:3], _rgb(plots.METHOD_COLOURS["sarsa"]))
    assert np.allclose(boxes[1].get_facecolor()[:3], _rgb(plots.METHOD_COLOURS["cpm"]))
    plt.close(fig)


def _every_study_figure(path=lambda: None):
    """One of each figure the study draws (saved at ``path()``), with a log axis spanning one
    decade (labelled between decades) and one spanning four, and a market policy of eight
    panels."""
    two, market = jaxim.make("two-goals"), jaxim.make("market")
    few = RNG.integers(6, 60, size=(3, 8))
    many = RNG.integers(1, 20000, size=(3, 8))
    yield plots.comparison({"sarsa": (RNG.normal(size=(3, 8)), few),
                            "cm": (RNG.normal(size=(3, 8)), many)}, "t", path())
    axes = {"epsilon": [0.01, 0.1], "alpha": [0.5, 1.0], "seed": [0, 1]}
    yield plots.parameter_study(RNG.normal(size=(2, 2, 2, 8)),
                                RNG.integers(6, 60, size=(2, 2, 2, 8)), axes, "t", path(),
                                chosen={"epsilon": 0.1, "alpha": 0.5},
                                scores=RNG.normal(size=(2, 2)), ranking=["#1 x"])
    for env in (two, market):
        yield from _maps(env.layout, 8 if env is market else 1, path)
    yield plots.relocations({"sarsa": [1, 2, 3], "cm": [4, 5, 6]}, "t", path(), optimum=9)


def _maps(lay, combos, path):
    cells = lay.walls.size
    yield plots.layout(lay, "a world", path())
    yield plots.heatmaps(lay, RNG.integers(-1, 8, size=cells),
                         RNG.integers(0, 50, size=(3, cells)), 8, "t", path())
    yield plots.policy(lay, RNG.uniform(size=(cells * combos, 10)), "t", path())


def _drawn_texts(fig, monkeypatch):
    """The non-empty texts ``fig`` draws (tick labels out of view are not drawn), with their
    boxes in pixels."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.text import Text

    if not hasattr(fig.canvas, "get_renderer"):  # saved, so closed: a canvas of its own
        FigureCanvasAgg(fig)
    drawn = []
    real = Text.draw

    def draw(self, renderer):
        if self.get_visible() and self.get_text().strip():
            drawn.append(self)
        return real(self, renderer)

    with monkeypatch.context() as m:
        m.setattr(Text, "draw", draw)
        fig.canvas.draw()
    renderer = fig.canvas.get_renderer()
    return [(t.get_text(), t.get_window_extent(renderer)) for t in drawn]


def _odd_worlds(path):
    """Maps of a tall, a one-row and a large grid (cells smaller than their tick labels)."""
    from jaxim.envs.layouts import parse_layout

    for text in ("T..\n.#.\n...\n...\n.#.\n...\n...\n...\n...\n..S\n", "T" + "." * 28 + "S\n",
                 "T" + "." * 39 + "\n" + ("." * 40 + "\n") * 28 + "." * 39 + "S\n"):
        yield from _maps(parse_layout(text), 8, path)


def test_every_text_is_plain_and_lies_on_the_page_apart_from_the_others(monkeypatch, tmp_path):
    """The pages are laid out from their known structure and saved as they are, without a
    pass that crops or grows the page to what was drawn: each is saved at its page's size,
    and every text drawn on it lies on the page and overlaps no other, in the study's figures
    and on maps of odd shapes. And none is math text (``10^2`` tick labels, a
    ``$\\rightarrow$`` marker), which costs matplotlib's parser per figure: the log axes'
    labels are plain numbers. (One drawing of every figure checks both: drawing is the cost.)"""
    import matplotlib.mathtext

    parsed = []
    real = matplotlib.mathtext.MathTextParser.parse

    def spy(self, s, *args, **kwargs):
        parsed.append(s)
        return real(self, s, *args, **kwargs)

    monkeypatch.setattr(matplotlib.mathtext.MathTextParser, "parse", spy)
    png = tmp_path / "f.png"
    figures = itertools.chain(_every_study_figure(lambda: str(png)), _odd_worlds(lambda: str(png)))
    log_labels = []
    for k, fig in enumerate(figures):  # each just saved at png
        for ax in fig.axes:
            if ax.get_yscale() == "log":
                log_labels.append({t.get_text() for t in ax.get_yticklabels(which="both")
                                   if t.get_visible() and t.get_text()})
        if fig.axes[0].get_xlabel() == "method":  # relocations: the tight box's page
            continue
        want = (fig.get_size_inches() * 110).astype(int)
        assert np.abs(np.subtract(Image.open(png).size, want)).max() <= 1, k
        boxes = _drawn_texts(fig, monkeypatch)
        page = fig.bbox
        off = [t for t, b in boxes if b.x0 < -1 or b.y0 < -1 or b.x1 > page.x1 + 1
               or b.y1 > page.y1 + 1]
        assert off == [], (k, off)
        apart = [(s, t) for i, (s, a) in enumerate(boxes) for t, b in boxes[i + 1:]
                 if a.overlaps(b)]
        assert apart == [], (k, apart[:5])
    assert parsed == []
    # the labels of the one-decade axis are numbers, some between the decades
    assert all(float(t) > 0 for labels in log_labels for t in labels)
    assert any({"20", "30"} <= labels for labels in log_labels), log_labels


def test_a_page_a_text_leaves_is_saved_at_what_was_drawn(tmp_path):
    """A page laid out for its texts is saved as it is; one a text still leaves is saved at
    the box of what was drawn (the tight bounding box), the text in it whole."""
    for x, on_page in ((0.5, True), (0.9, False)):
        fig = plt.figure(figsize=(4, 3))
        text = fig.text(x, 0.5, "a text of some length")
        plots.save_figure(fig, str(tmp_path / "f.png"), fits=[text])
        size = Image.open(tmp_path / "f.png").size
        assert (size == (440, 330)) == on_page, (x, size)
        if not on_page:
            assert size[0] > 0.1 * 440 * 2  # the whole text, not the part left on the page
