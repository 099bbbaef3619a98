"""The world modules' layout samplers: every layout drawn keeps every sentence the thesis gives
about its world (each checked by BFS in jaxim.envs.worlds.constraints, and again here by the
world's own tables and BFS), varies what the text leaves open, and each check catches a layout
that breaks its sentence (docs/design.md §2.3, §2.5)."""

import numpy as np
import pytest

import jaxim
from jaxim.envs import worlds
from jaxim.envs.worlds import constraints as C
from jaxim.envs.worlds import gridworld, market, traps, two_goals

MODULES = {m.NAME: m for m in worlds.modules()}


@pytest.mark.parametrize("name", list(MODULES))
def test_the_default_layout_and_every_variant_keep_every_sentence(name):
    m = MODULES[name]
    assert [s for s, _ in m.CONSTRAINTS] == list(m.SENTENCES[:len(m.CONSTRAINTS)])
    assert C.failed(m.CONSTRAINTS, m.LAYOUT) == []
    for text, _ in m.VARIANTS.values():
        assert C.failed(m.CONSTRAINTS, text) == []


def _own_optima(name, text):
    """What the world's own tables and BFS (jaxim.envs.grid) say about a layout."""
    m = MODULES[name]
    return jaxim.make_from_layout(text, **m.KWARGS).optimal_steps_by_name()


@pytest.mark.parametrize("name", list(MODULES))
def test_sampled_layouts_keep_every_sentence_and_vary_what_is_open(name):
    m = MODULES[name]
    layouts = m.sample_layouts(7, 12)
    assert len(layouts) == 12 and layouts == m.sample_layouts(7, 12)
    assert layouts != m.sample_layouts(8, 12)
    assert len(set(layouts)) >= 10
    for text in layouts:
        assert C.failed(m.CONSTRAINTS, text) == []
    rows = [C.rows_of(t) for t in layouts]
    starts = {C.one(r, "S") for r in rows}
    assert len(starts) >= 2  # the start varies
    if name != "market":
        assert len({tuple(sorted(C.walls(r))) for r in rows}) >= 3  # where the walls stand
    if name == "traps":
        assert {sum(ch == "^" for ch in r[0]) for r in rows} == {2, 3}  # the band's thickness
    if name == "two-goals":
        assert len({C.one(r, "t") for r in rows}) >= 3  # T1 among the cells allowed
    if name == "market":
        assert len({len(C.walls(r)) for r in rows}) >= 2  # how many inner walls


@pytest.mark.slow
@pytest.mark.parametrize("name", list(MODULES))
def test_the_worlds_own_bfs_agrees_on_sampled_layouts(name):
    """The optima the sentences fix, by the world's own tables and BFS (jaxim.envs.grid), not
    by the checks' code; each layout parses (every terminal reachable)."""
    for text in MODULES[name].sample_layouts(3, 4):
        opt = _own_optima(name, text)
        if name in ("gridworld", "relocating", "traps"):
            assert opt == {"T0": 19}
        elif name == "two-goals":
            assert opt == {"T0": 19, "T1": 4}
        else:
            assert 0 < opt["apple"] < opt["orange"] < opt["banana"]


def test_a_sampler_refuses_a_bad_seed():
    with pytest.raises(ValueError, match="seed must be a non-negative integer, got -1"):
        gridworld.sample_layouts(-1, 2)


def _edit(text, *changes):
    rows = [list(r) for r in C.rows_of(text)]
    for (x, y), ch in changes:
        rows[x][y] = ch
    return C.text_of(rows)


# Each sentence broken on purpose, in the default layout: (world, edit, the sentence it breaks).
BROKEN = [
    ("gridworld", [((0, 0), "."), ((0, 1), "T")], 0),           # T0 one step nearer: 18
    ("gridworld", [((x, 14), ".") for x in range(1, 5)], 1),     # the near wall removed
    ("gridworld", [((0, 0), "S"), ((2, 19), "T")], 2),           # S and T0 swapped
    ("two-goals", [((2, 15), "."), ((0, 15), "t")], None),       # another allowed T1: kept
    ("two-goals", [((2, 15), "."), ((2, 16), "t")], 1),          # T1 3 steps from S
    ("two-goals", [((2, 15), "."), ((1, 15), "t"), ((2, 15), "t")], 0),  # two T1
    ("two-goals", [((x, 14), ".") for x in range(1, 5)], 0),     # no longer the first grid world
    ("traps", [((x, 7), ".") for x in range(5)], 0),             # a band one column thick
    ("traps", [((0, 16), "#")], 1),                              # a second wall
    ("traps", [((2, 19), "."), ((2, 11), "S")], 1),              # S west of the wall
    ("traps", [((2, 0), "."), ((2, 1), "T")], 2),                # T0 one step nearer
    ("market", [((4, 0), "."), ((3, 0), "B")], 0),               # the banana moved
    ("market", [((1, 17), "."), ((1, 8), "A")], 1),              # the apple in the west
    ("market", [((4, 0), "."), ((4, 4), "."), ((0, 0), "B"), ((0, 1), "b")], 0),
    ("market", [((3, 18), "#"), ((3, 19), "#"), ((4, 18), "#"), ((4, 19), "a")], 2),  # walled in
]


@pytest.mark.parametrize("name, changes, which", BROKEN)
def test_each_check_catches_the_sentence_it_keeps(name, changes, which):
    m = MODULES[name]
    broken = C.failed(m.CONSTRAINTS, _edit(m.LAYOUT, *changes))
    if which is None:  # an edit that keeps every sentence stays accepted
        assert broken == []
    else:
        assert m.SENTENCES[which] in broken, broken


def test_the_market_bfs_counts_the_pick():
    # S next to the apple, its merchant one step further: move, pick, move = 3 actions;
    rows = C.rows_of("SAa.O.o.B.b")
    # the orange: 4 moves, the pick, 2 moves (passing a without an apple is an ordinary step)
    assert C.market_steps(rows) == {"A": 3, "O": 4 + 1 + 2, "B": 8 + 1 + 2}


def test_features_name_what_a_sampled_layout_varies():
    """Each world's features, read from its layout text, against values counted here."""
    g = gridworld.features(gridworld.LAYOUT)  # walls at columns 8 and 14, gaps rows 4 and 0
    assert g == {"walls": 2, "wall 1 column": 8, "wall 1 gap rows": "4", "wall 2 column": 14,
                 "wall 2 gap rows": "0", "T0 cell": "(0, 0)", "start": "(2, 19)", "start row": 2}
    assert two_goals.features(two_goals.LAYOUT)["T1 cell"] == "(2, 15)"
    t = traps.features(traps.LAYOUT)
    assert (t["band thickness"], t["band columns"], t["walls"], t["wall 1 gap rows"]) == \
        (2, "6-7", 1, "4")
    m = market.features(market.LAYOUT)
    assert (m["inner walls"], m["apple"], m["apple merchant"]) == (2, "(1, 17)", "(3, 18)")
    for name, mod in MODULES.items():  # the features change with what the sampler varies
        texts = mod.sample_layouts(5, 12)
        feats = [mod.features(x) for x in texts]
        for text, f in zip(texts, feats):
            rows = C.rows_of(text)
            assert f["start"] == C.cell_text(C.one(rows, "S"))
            key = "inner walls" if name == "market" else "walls"
            assert f[key] == len(C.walls(rows))
        if name == "traps":
            assert {f["band thickness"] for f in feats} == {2, 3}
        if name == "two-goals":
            assert len({f["T1 cell"] for f in feats}) >= 3
        if name == "market":
            assert len({f["inner walls"] for f in feats}) >= 2
