"""jaxim.envs.variants: every reconstruction keeps the sentences the thesis gives about its world,
checked by BFS as the default layouts are (tests/test_layouts.py), and differs from the default."""

import numpy as np
import pytest

import jaxim
from jaxim.envs import layouts, variants
from np_reference import read_grid
from test_layouts import cell_bfs, cells_of, market_bfs, min_traps_entered, the

ALL = [(w, n) for w in ("gridworld", "two-goals", "traps", "relocating", "market")
       for n in variants.names(w)]


def _rows(world, name):
    return read_grid(variants.VARIANTS[world][name][0])


def test_every_world_has_two_or_more_variants_and_each_differs_from_the_default():
    for w in ("gridworld", "two-goals", "traps", "relocating", "market"):
        assert 2 <= len(variants.names(w)) <= 4
        default = read_grid(jaxim.envs.registry.WORLDS[w][0])
        for n in variants.names(w):
            assert _rows(w, n) != default, (w, n)
            assert w in variants.SENTENCES


@pytest.mark.parametrize("world, name", [a for a in ALL if a[0] in ("gridworld", "relocating")])
def test_first_grid_world_variants(world, name):
    rows = _rows(world, name)
    s, t = the(rows, "S"), the(rows, "T")
    assert cell_bfs(rows, s)[t] == 19
    walls = {y for _, y in cells_of(rows, "#")}
    assert len(walls) == 2 and all(t[1] < y < s[1] for y in walls)  # two walls between T and S
    env = variants.make_variant(world, name)
    assert env.optimal_steps_by_name() == {"T0": 19}
    assert bool(env.relocate_every) == (world == "relocating")


@pytest.mark.parametrize("name", variants.names("two-goals"))
def test_two_goals_variants(name):
    rows = _rows("two-goals", name)
    s, t0, t1 = the(rows, "S"), the(rows, "T"), the(rows, "t")
    dist = cell_bfs(rows, s, absorbing={t0, t1})
    assert dist[t1] == 4 and dist[t0] == 19
    first_wall = max(y for _, y in cells_of(rows, "#"))
    assert t1[1] == first_wall + 1  # just east of the first wall from S
    # the first grid world plus T1: the same walls as the gridworld variant of that name
    grid = read_grid(variants.VARIANTS["gridworld"][name][0])
    assert [r.replace("t", ".").replace("S", ".") for r in rows] == [
        r.replace("S", ".") for r in grid]
    assert variants.make_variant("two-goals", name).optimal_steps_by_name() == {"T0": 19,
                                                                                 "T1": 4}


@pytest.mark.parametrize("name", variants.names("traps"))
def test_traps_variants(name):
    rows = _rows("traps", name)
    s, t0 = the(rows, "S"), the(rows, "T")
    wall_cols = {y for _, y in cells_of(rows, "#")}
    assert len(wall_cols) == 1 and s[1] > next(iter(wall_cols))
    assert min_traps_entered(rows, s, t0) >= 2
    assert min_traps_entered([r.replace("^", ".") for r in rows], s, t0) == 0
    assert cell_bfs(rows, s, absorbing={t0})[t0] == 19
    assert variants.make_variant("traps", name).optimal_steps_by_name() == {"T0": 19}


@pytest.mark.parametrize("name", variants.names("market"))
def test_market_variants(name):
    rows = _rows("market", name)
    assert (the(rows, "B"), the(rows, "b"), the(rows, "O"), the(rows, "o")) == (
        (4, 0), (4, 4), (4, 6), (0, 7))
    for ch in "SAa":
        assert the(rows, ch)[1] >= 15
    best = market_bfs(rows)
    assert best["apple"] < best["orange"] < best["banana"]
    assert variants.make_variant("market", name).optimal_steps_by_name() == best


def test_make_variant_keeps_the_worlds_options_and_names_bad_variants():
    env = variants.make_variant("relocating", "start-low", relocate_every=5)
    assert env.relocate_every == 5 and env.terminal_rewards.tolist() == [10.0]
    d = variants.make_variant("market", "default")
    assert d.layout.text == jaxim.make("market").layout.text
    np.testing.assert_array_equal(d.terminal_rewards, jaxim.make("market").terminal_rewards)
    with pytest.raises(ValueError, match="unknown variant 'nope'.*gaps-swapped"):
        variants.make_variant("gridworld", "nope")
    assert layouts.FIRST_GRID_WORLD  # the default stays in layouts
