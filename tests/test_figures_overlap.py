"""No figure hides a curve: where two curves of a panel lie on one another at the figure's
resolution (:func:`jaxim.plots.covered`), they are drawn so both show (another line style or
marker) or the legend names the pair ("identical to", "under"). Also: the score map's colour
scale is not set by an alpha = 0 row, unvisited states are blank in the policy maps, and the
interval-estimate helper draws what it is given."""

import numpy as np
import pytest
from matplotlib.collections import PathCollection
from matplotlib.quiver import Quiver

import jaxim
from jaxim import plots
from jaxim.plots import plt, report
from jaxim.stats import Interval

RNG = np.random.default_rng(3)


def hidden(fig) -> list:
    """``(label, label)`` of every pair of curves in a panel of ``fig`` that coincide
    (:func:`jaxim.plots.covered`) with the same line style and marker and no note in their
    labels or in any legend of the figure."""
    legends = list(fig.legends) + [ax.get_legend() for ax in fig.axes if ax.get_legend()]
    texts = [t.get_text() for lg in legends for t in lg.get_texts()]
    bad = []
    for ax in fig.axes:
        lines = [ln for ln in ax.get_lines() if len(ln.get_ydata()) > 1]
        ys = {i: np.asarray(ln.get_ydata(), float) for i, ln in enumerate(lines)}
        for i, j in plots.covered(ys, log=ax.get_yscale() == "log").items():
            a, b = lines[i], lines[j]
            if (a.get_linestyle(), a.get_marker()) != (b.get_linestyle(), b.get_marker()):
                continue
            names = [a.get_label(), b.get_label()]
            noted = [t for t in texts + names if any(n.split(" (")[0] in t for n in names)
                     and ("identical" in t or "under" in t)]
            if not noted:
                bad.append(tuple(names))
    return bad


def test_the_checker_finds_two_coinciding_solid_curves_without_a_note():
    fig, ax = plt.subplots()
    y = np.linspace(0, 10, 50)
    ax.plot(y, label="SARSA")
    ax.plot(y + 0.02, label="CM")
    ax.plot(-y, label="TDE")
    ax.legend()
    assert hidden(fig) == [("SARSA", "CM")]
    plt.close(fig)


def _near(shape, scale=100.0):
    r = RNG.normal(size=shape) * scale
    return r, r + RNG.uniform(-0.3, 0.3, size=shape)  # 0.3 of a range of hundreds: one line


def test_the_comparison_names_a_curve_a_later_one_covers():
    r, r2 = _near((5, 40))
    s = RNG.integers(5, 500, size=(5, 40))
    fig = plots.comparison({"sarsa": (r, s), "cm": (r2, s + 1), "tde": (r - 80, s * 3)}, "t")
    assert hidden(fig) == []
    texts = [t.get_text() for t in fig.legends[0].get_texts()]
    assert texts[0] == "SARSA (under CM's dashed curve)"
    assert plots.covered({"a": r.mean(0), "b": r2.mean(0)}) == {"a": "b"}
    plt.close(fig)


def test_the_parameter_study_names_values_whose_curves_coincide():
    axes = {"alpha": [0.5, 1.0], "gamma": [0.5, 1.0], "seed": [0, 1, 2]}
    base = RNG.normal(size=(1, 1, 3, 30)) * 50
    returns = np.broadcast_to(base, (2, 2, 3, 30)) + RNG.uniform(0, 0.1, size=(2, 2, 3, 30))
    steps = RNG.integers(5, 400, size=(2, 2, 3, 30))
    fig = plots.parameter_study(returns, steps, axes, "t")
    assert hidden(fig) == []
    plt.close(fig)


def test_the_reports_curves_and_profiles_hide_none():
    y, y2 = _near((6, 30), 1.0)
    fig = report.mean_curves([("world", "return", {"IM": y, "CM": y2, "SARSA": y - 5})], "t")
    assert hidden(fig) == []
    plt.close(fig)
    taus = np.linspace(0, 1, 11)
    prof = np.clip(1 - taus, 0, 1)
    panel = ("p", taus, {"sarsa": (prof, prof - 0.1, prof + 0.1),
                         "cm": (prof + 0.001, prof - 0.1, prof + 0.1),
                         "tde": (prof * 0.3, prof * 0.2, prof * 0.4)})
    fig = report.performance_profiles([panel], "t")
    assert hidden(fig) == []
    for ax in fig.axes:  # the legend is under the panel, not over its curves
        lg = ax.get_legend()
        if lg is not None:
            assert lg.get_bbox_to_anchor().y1 < ax.get_window_extent().y0 + 1
    plt.close(fig)


def test_the_score_map_takes_its_colours_from_the_alpha_above_zero_cells():
    axes = {"alpha": [0.0, 0.5, 1.0], "gamma": [0.5, 1.0], "seed": [0, 1]}
    scores = np.array([[-80.0, -80.0], [0.6, 9.9], [4.0, 5.0]])
    r = RNG.normal(size=(3, 2, 2, 10))
    r[0] -= 80  # alpha = 0: far below
    fig = plots.parameter_study(r, RNG.integers(1, 9, size=(3, 2, 2, 10)), axes, "t",
                                chosen={"alpha": 0.5, "gamma": 1.0}, scores=scores)
    (image,) = [im for ax in fig.axes for im in ax.get_images()]
    assert image.get_clim() == (0.6, 9.9)
    bar_labels = [ax.get_ylabel() for ax in fig.axes]
    assert any("alpha > 0" in t for t in bar_labels)
    ret_alpha = fig.axes[0]
    assert ret_alpha.get_ylim()[0] > -20  # the alpha = 0 curve does not squash the panel
    assert any("below the panel" in ln.get_label() for ln in ret_alpha.get_lines())
    plt.close(fig)


def test_a_policy_map_leaves_unvisited_states_blank():
    env = jaxim.make("gridworld")
    lay = env.layout
    h, w = lay.shape
    q = np.zeros((h * w, env.num_actions))  # all ties at 0: argmax wait, a dot everywhere
    visits = np.zeros(h * w, int)
    visits[[0, 5, 21]] = 3
    q[21, 0] = 0.5  # visited and learned to wait: a dot; the other two visited are ties
    fig = plots.policy(lay, q, "t", visits=visits)
    ax = fig.axes[0]
    dots, rings = [c for c in ax.collections if isinstance(c, PathCollection)]
    (arrows,) = [c for c in ax.collections if isinstance(c, Quiver)]
    cells = [{(int(round(yx[1])), int(round(yx[0]))) for yx in c.get_offsets()}
             for c in (dots, rings)]
    assert cells == [{(1, 1)}, {(0, 0), (0, 5)}] and len(arrows.get_offsets()) == 0
    texts = [t.get_text() for t in ax.get_legend().get_texts()]
    assert texts[0].startswith("blank: never visited")
    plt.close(fig)


def test_interval_estimates_are_drawn_as_given():
    fig, ax = plt.subplots()
    est = {"sarsa": Interval(0.5, 0.4, 0.7, 20), "cm": (0.2, 0.1, 0.25)}
    report.interval_axes(ax, est)
    bars = ax.patches
    assert [(round(b.get_x(), 6), round(b.get_width(), 6)) for b in bars] == [(0.4, 0.3),
                                                                            (0.1, 0.15)]
    assert [t.get_text() for t in ax.get_yticklabels()] == ["SARSA", "CM"]
    assert "n = 20" in ax.texts[0].get_text() and "n =" not in ax.texts[1].get_text()
    plt.close(fig)


def test_the_ppo_figure_has_bands_and_names_curves_that_coincide(monkeypatch):
    pytest.importorskip("flax")
    pytest.importorskip("optax")
    import importlib.util
    from pathlib import Path

    spec = importlib.util.spec_from_file_location(
        "ppo_intrinsic", Path(__file__).resolve().parent.parent / "examples" / "ppo_intrinsic.py")
    ppo = importlib.util.module_from_spec(spec)
    monkeypatch.setitem(__import__("sys").modules, "ppo_intrinsic", ppo)  # for its dataclasses
    spec.loader.exec_module(ppo)
    cfg = ppo.Config()
    n_up, seeds = 20, 4
    shape = (len(ppo.METHODS), seeds, n_up)
    ret = np.broadcast_to(RNG.normal(size=(1, seeds, n_up)) + 10, shape).copy()
    ret[0] += 8  # "none" differs; the others coincide
    metrics = {"ret_sum": ret, "episodes": np.ones(shape), "t0": np.zeros(shape)}
    rows = ppo.summarise(metrics, np.zeros(shape[:2], bool))
    fig = ppo.figure(metrics, rows, cfg)
    assert hidden(fig) == []
    assert len(fig.axes[0].collections) == len(ppo.METHODS)  # one band per method
    plt.close(fig)
