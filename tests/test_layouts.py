"""The layouts and the parser: the textual facts of docs/design.md §2 checked by BFS written here,
located parse errors, the registry's names and GridWorld's argument checks."""

from __future__ import annotations

import re
from collections import deque
from functools import lru_cache

import numpy as np
import pytest

import jaxim
from jaxim.envs import layouts
from jaxim.envs.layouts import parse_layout

from np_reference import KING_MOVES, read_grid

LAYOUTS = {
    "gridworld": layouts.FIRST_GRID_WORLD,
    "two-goals": layouts.TWO_GOALS,
    "traps": layouts.TRAPS,
    "relocating": layouts.FIRST_GRID_WORLD,
    "market": layouts.MARKET,
}
NAMES = tuple(LAYOUTS)


@lru_cache(maxsize=None)
def world(name):
    return jaxim.make(name)


def cells_of(rows, ch):
    return [(x, y) for x, row in enumerate(rows) for y, c in enumerate(row) if c == ch]


def the(rows, ch):
    (cell,) = cells_of(rows, ch)
    return cell


# ----------------------------------------------------------------------------- BFS, written here
def cell_bfs(rows, start, absorbing=()):
    """Fewest king moves from ``start`` to every cell; walls impassable; ``absorbing`` cells are
    entered but never left. -1 where unreachable."""
    h, w = len(rows), len(rows[0])
    dist = -np.ones((h, w), np.int64)
    dist[start] = 0
    queue = deque([start])
    while queue:
        x, y = queue.popleft()
        if (x, y) in absorbing:
            continue
        for dx, dy in KING_MOVES:
            nx, ny = x + dx, y + dy
            if 0 <= nx < h and 0 <= ny < w and rows[nx][ny] != "#" and dist[nx, ny] < 0:
                dist[nx, ny] = dist[x, y] + 1
                queue.append((nx, ny))
    return dist


def min_traps_entered(rows, start, goal):
    """0-1 BFS: the fewest trap cells a path of king moves from ``start`` to ``goal`` ends a step
    on (re-entering counts again)."""
    h, w = len(rows), len(rows[0])
    cost = np.full((h, w), np.iinfo(np.int64).max)
    cost[start] = 0
    dq = deque([start])
    while dq:
        x, y = dq.popleft()
        for dx, dy in KING_MOVES:
            nx, ny = x + dx, y + dy
            if not (0 <= nx < h and 0 <= ny < w) or rows[nx][ny] == "#":
                continue
            c = cost[x, y] + (rows[nx][ny] == "^")
            if c < cost[nx, ny]:
                cost[nx, ny] = c
                (dq.append if rows[nx][ny] == "^" else dq.appendleft)((nx, ny))
    return int(cost[goal])


FRUITS = {"A": (0, "a", "apple"), "O": (1, "o", "orange"), "B": (2, "b", "banana")}


def market_bfs(rows):
    """Fewest actions from S (no fruit) to each delivery, over (x, y, fruit bits) with the 8
    king moves and pick; a delivery (entering a merchant holding its fruit) absorbs."""
    h, w = len(rows), len(rows[0])
    fruit_at = {the(rows, f): bit for f, (bit, _, _) in FRUITS.items() if cells_of(rows, f)}
    merchant_at = {the(rows, m): (bit, name) for _, (bit, m, name) in FRUITS.items()
                   if cells_of(rows, m)}
    start = (*the(rows, "S"), 0)
    depth = {start: 0}
    best = {}
    queue = deque([start])
    while queue:
        x, y, bits = queue.popleft()
        d = depth[(x, y, bits)]
        succ = []
        if (x, y) in fruit_at:
            succ.append((x, y, bits | (1 << fruit_at[(x, y)])))
        for dx, dy in KING_MOVES:
            nx, ny = x + dx, y + dy
            if 0 <= nx < h and 0 <= ny < w and rows[nx][ny] != "#":
                succ.append((nx, ny, bits))
        for s in succ:
            if s[:2] in merchant_at and s[2] >> merchant_at[s[:2]][0] & 1:
                best.setdefault(merchant_at[s[:2]][1], d + 1)
                continue
            if s not in depth:
                depth[s] = d + 1
                queue.append(s)
    return best


# ----------------------------------------------------------------------------- the layouts' facts
@pytest.mark.parametrize("name", NAMES)
def test_parse_layout_matches_the_text(name):
    rows = read_grid(LAYOUTS[name])
    lay = parse_layout(LAYOUTS[name])
    assert lay.shape == (5, 20) == (len(rows), len(rows[0]))
    assert lay.rows == rows
    np.testing.assert_array_equal(lay.walls, np.array([[c == "#" for c in r] for r in rows]))
    np.testing.assert_array_equal(lay.traps, np.array([[c == "^" for c in r] for r in rows]))
    assert tuple(lay.start) == the(rows, "S")
    assert {k: tuple(v) for k, v in lay.targets.items()} == {
        c: the(rows, c) for c in "Tt" if cells_of(rows, c)}
    for i, (f, m) in enumerate(zip("AOB", "aob")):
        assert tuple(lay.fruits[i]) == (the(rows, f) if cells_of(rows, f) else (-1, -1))
        assert tuple(lay.merchants[i]) == (the(rows, m) if cells_of(rows, m) else (-1, -1))
    assert lay.is_market == (name == "market")


def test_first_grid_world_walls():
    rows = read_grid(layouts.FIRST_GRID_WORLD)
    walls = cells_of(rows, "#")
    assert {y for _, y in walls} == {8, 14}
    # From S (east) the first wall met is y = 14, open at the top; the second y = 8, open below.
    assert sorted(x for x, y in walls if y == 14) == [1, 2, 3, 4]
    assert sorted(x for x, y in walls if y == 8) == [0, 1, 2, 3]
    assert the(rows, "S")[1] > 14 and the(rows, "T")[1] < 8


def test_market_coordinates():
    rows = read_grid(layouts.MARKET)
    assert the(rows, "B") == (4, 0)
    assert the(rows, "b") == (4, 4)
    assert the(rows, "O") == (4, 6)
    assert the(rows, "o") == (0, 7)
    lay = parse_layout(layouts.MARKET)
    assert lay.fruits[2].tolist() == [4, 0] and lay.merchants[2].tolist() == [4, 4]
    assert lay.fruits[1].tolist() == [4, 6] and lay.merchants[1].tolist() == [0, 7]
    # "S, the apple and its merchant in the east" (Fig A.36): east = +y, the right-hand side.
    for ch in "SAa":
        assert the(rows, ch)[1] >= 15


# ----------------------------------------------------------------------------- BFS optima
def test_first_grid_world_optimum_is_19():
    rows = read_grid(layouts.FIRST_GRID_WORLD)
    dist = cell_bfs(rows, the(rows, "S"))
    assert dist[the(rows, "T")] == 19
    env = world("gridworld")
    assert env.optimal_steps_by_name() == {"T0": 19}
    assert env.optimal_steps.tolist() == [19]


def test_two_goals_optima():
    rows = read_grid(layouts.TWO_GOALS)
    s, t0, t1 = the(rows, "S"), the(rows, "T"), the(rows, "t")
    dist = cell_bfs(rows, s, absorbing={t0, t1})
    assert dist[t1] == 4
    assert dist[t0] == 19
    assert world("two-goals").optimal_steps_by_name() == {"T0": 19, "T1": 4}


def test_targets_absorb():
    # Ending on a target ends the episode: with the only way to T through t, T is unreachable
    # for the BFS here and for the parser (the BFS without absorbing targets would reach it).
    rows = read_grid("S.t.T")
    assert cell_bfs(rows, (0, 0), absorbing={(0, 2), (0, 4)})[0, 4] == -1
    assert cell_bfs(rows, (0, 0))[0, 4] == 4
    with pytest.raises(ValueError, match=r"\brow 0, column 4\b"):
        parse_layout("S.t.T")


def test_traps_every_path_crosses_two_traps():
    rows = read_grid(layouts.TRAPS)
    s, t0 = the(rows, "S"), the(rows, "T")
    assert len({y for _, y in cells_of(rows, "#")}) == 1  # one wall
    assert min_traps_entered(rows, s, t0) >= 2
    # ... and removing the traps would let a path through with none (the test can fail).
    assert min_traps_entered([r.replace("^", ".") for r in rows], s, t0) == 0
    dist = cell_bfs(rows, s, absorbing={t0})
    env = world("traps")
    assert env.optimal_steps_by_name() == {"T0": int(dist[t0])}
    assert dist[t0] == 19


def test_relocating_optimal_steps_are_cell_distances():
    rows = read_grid(layouts.FIRST_GRID_WORLD)
    env = world("relocating")
    dist = cell_bfs(rows, the(rows, "S"))
    assert env.optimal_steps.shape == (env.height * env.width,)
    np.testing.assert_array_equal(env.optimal_steps.reshape(dist.shape), np.maximum(dist, 0))
    assert env.optimal_steps_by_name() == {"T0": 19}
    assert env.num_goals == env.height * env.width


def test_market_optima():
    rows = read_grid(layouts.MARKET)
    best = market_bfs(rows)
    assert best == {"apple": 5, "orange": 18, "banana": 24}
    assert best["apple"] < best["orange"] < best["banana"]
    assert world("market").optimal_steps_by_name() == best


@pytest.mark.slow
def test_market_bfs_on_a_small_market():
    # S(0,0) -> (0,1) -> A(0,2), pick, -> a(0,3): 4 actions, the pick counted.
    rows = read_grid("S.Aa")
    assert market_bfs(rows) == {"apple": 4}
    assert jaxim.make_from_layout("S.Aa").optimal_steps_by_name() == {"apple": 4}
    # Two fruits: apple = 3 moves + pick + 1 move; banana = 1 move + pick + 4 moves, through
    # the apple merchant, an ordinary cell when no apple is held.
    rows = read_grid("SB.Aab")
    best = market_bfs(rows)
    assert best == {"apple": 5, "banana": 6}
    assert jaxim.make_from_layout("SB.Aab").optimal_steps_by_name() == best


# ----------------------------------------------------------------------------- bad layouts
def _names_place(msg, x, y):
    return re.search(rf"\brow {x}\b", msg) and re.search(rf"\bcolumn {y}\b", msg)


LOCATED = [
    # (what, layout, [(row, column), ...] that the message must name)
    ("unknown character", "S.x\n..T", [(0, 2)]),
    ("unknown character row 1", "S..\n.?T", [(1, 1)]),
    ("space inside a row", "S. T", [(0, 2)]),
    ("two S", "S.S\n..T", [(0, 0), (0, 2)]),
    ("two T", "S.T\nT..", [(0, 2), (1, 0)]),
    ("two apples", "SAA\n.a.", [(0, 1), (0, 2)]),
    ("walled-in T", "S.....\n...###\n...#T#\n...###", [(2, 4)]),
    ("T behind a wall", "S.#..\n..#.T\n..#..", [(1, 4)]),
    ("t only through T", "S.T.t", [(0, 4)]),
    ("unreachable fruit", "S.#A\n..#.\n.a#.", [(0, 3)]),
    ("unreachable merchant", "S.#a\n..#.\nA.#.", [(0, 3)]),
    ("merchant without fruit", "S.b\n..T", [(0, 2)]),
    ("fruit without merchant", "S.A\n..T", [(0, 2)]),
    ("orange without merchant", "S.O\n..a\nA..", [(0, 2)]),
]


@pytest.mark.parametrize("what,text,places", LOCATED, ids=[c[0] for c in LOCATED])
def test_bad_layout_names_row_and_column(what, text, places):
    with pytest.raises(ValueError) as err:
        parse_layout(text)
    msg = str(err.value)
    for x, y in places:
        assert _names_place(msg, x, y), f"{what}: {msg!r} does not name row {x}, column {y}"
    with pytest.raises(ValueError):  # the user-facing constructor raises the same way
        jaxim.make_from_layout(text)


def test_missing_partner_names_what_is_missing():
    with pytest.raises(ValueError, match="'a'"):
        parse_layout("S.A\n..T")
    with pytest.raises(ValueError, match="'B'"):
        parse_layout("S.b\n..T")


def test_non_rectangular_names_the_row():
    with pytest.raises(ValueError, match="rectangular") as err:
        parse_layout("S...\n...\n...T")
    assert re.search(r"\brow 1\b", str(err.value))
    assert "3" in str(err.value) and "4" in str(err.value)
    with pytest.raises(ValueError, match=r"rectangular.*\brow 2\b"):
        parse_layout("S..\n...\n..T.")
    with pytest.raises(ValueError, match=r"\brow 1\b"):  # a blank line inside the layout
        parse_layout("S.T\n\n...")


@pytest.mark.parametrize("text", ["", "\n\n", "   \n  \n", "\n"])
def test_empty_layout(text):
    with pytest.raises(ValueError, match="empty"):
        parse_layout(text)


@pytest.mark.parametrize("text", ["...\n..T", "T..\n..."])
def test_no_start(text):
    with pytest.raises(ValueError, match="'S'"):
        parse_layout(text)


@pytest.mark.parametrize("text", ["S..\n...", "S^.\n.#.", "S"])
def test_no_terminal(text):
    with pytest.raises(ValueError, match="terminal"):
        parse_layout(text)


def test_layout_must_be_text():
    with pytest.raises(TypeError):
        parse_layout(123)


def test_good_layouts_parse_with_surrounding_blank_lines():
    a = parse_layout("\n\nS.#\n..T\n\n")
    b = parse_layout("S.#\n..T")
    assert a.text == b.text == "S.#\n..T"
    assert a.targets == {"T": (1, 2)}


# ----------------------------------------------------------------------------- registry, kwargs
def test_unknown_world_lists_names():
    with pytest.raises(ValueError) as err:
        jaxim.make("nope")
    msg = str(err.value)
    assert "nope" in msg
    for name in ("gridworld", "two-goals", "traps", "relocating", "market"):
        assert name in msg


def test_registry_names():
    assert set(jaxim.envs.NAMES) == set(NAMES)
    for name in NAMES:
        env = world(name)
        assert env.name == name
        assert env.layout.text == "\n".join(read_grid(LAYOUTS[name]))


@pytest.mark.parametrize("bad", [0, -1, True, 2.5, "3"])
def test_relocate_every_must_be_positive_int(bad):
    with pytest.raises(ValueError, match="relocate_every"):
        jaxim.make("relocating", relocate_every=bad)
    with pytest.raises(ValueError, match="relocate_every"):
        jaxim.GridWorld(layouts.FIRST_GRID_WORLD, relocate_every=bad)


@pytest.mark.parametrize("name", ["two-goals", "market"])
def test_relocation_needs_a_single_target(name):
    with pytest.raises(ValueError):
        jaxim.make(name, relocate_every=3)


def test_bad_reward_arguments():
    with pytest.raises(ValueError, match="target_rewards"):
        jaxim.make("gridworld", target_rewards={"X": 1.0})
    with pytest.raises(ValueError, match="fruit_rewards"):
        jaxim.make("market", fruit_rewards=(1.0, 2.0))


def test_relocate_every_override():
    env = jaxim.make("relocating", relocate_every=3)
    assert env.relocate_every == 3
    assert world("relocating").relocate_every == 10
    assert world("gridworld").relocate_every == 0
