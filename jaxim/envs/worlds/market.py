"""Scenario 4, the market (thesis Fig 3.20, §3.5): pick a fruit, sell it to its merchant; apple
+10, orange +50, banana +100 (docs/design.md §2.3, §3.4). The pick action and the fruit bits
are compiled into the world's tables (``GridWorld.tables``): the market has no mechanic."""

import numpy as np

from ... import thesis
from .constraints import (cell_text, draw, generator, market_steps, one, rows_of, text_of,
                          wall_column, wall_features)

NAME = "market"
LAYOUT = """
.......o.#..........
.........#.....#.A..
.........#.....#...S
.........#.....#..a.
B...b.O........#....
"""
KWARGS = dict(fruit_rewards=(10.0, 50.0, 100.0))
DESCRIPTION = "scenario 4, the market (Fig 3.20): pick a fruit, sell it to its merchant"
#: how the report\'s figures name it (its thesis.Scenario record\'s label)
LABEL = thesis.scenario(NAME).label
SENTENCES = ("B (4,0), b (4,4), O (4,6), o (0,7) (§4.2's coordinates)",
             "S, the apple and its merchant in the east (Fig A.36)",
             "apple < orange < banana in optimal steps, the pick counted (§3.5)")
VARIANTS = {
    "apple-low": ("""
.......o.#..........
.........#.....#..a.
.........#.....#...S
.........#.....#.A..
B...b.O........#....
""", "the apple and its merchant swap rows: A (3,17), a (1,18)"),
    "gaps-swapped": ("""
.......o.#.....#....
.........#.....#.A..
.........#.....#...S
.........#.....#..a.
B...b.O.............
""", "the eastern wall open at the bottom instead of the top"),
}

#: §4.2's coordinates (x, y) of the banana, its merchant, the orange and its merchant
FIXED = {"B": (4, 0), "b": (4, 4), "O": (4, 6), "o": (0, 7)}


def _coordinates(rows) -> bool:
    return all(one(rows, ch) == cell for ch, cell in FIXED.items())


def _east(rows) -> bool:
    found = [one(rows, ch) for ch in "SAa"]
    return None not in found and all(c[1] >= len(rows[0]) / 2 for c in found)


def _order(rows) -> bool:
    if one(rows, "S") is None:
        return False
    m = market_steps(rows)
    return 0 < m["A"] < m["O"] < m["B"]


CONSTRAINTS = tuple(zip(SENTENCES, (_coordinates, _east, _order)))


def propose(rng) -> str:
    """A layout the sentences leave open: the inner walls (1 to 3, their columns and gaps), S,
    the apple and its merchant anywhere in the east."""
    rows = [["."] * 20 for _ in range(5)]
    columns = rng.choice(np.arange(8, 19), size=int(rng.integers(1, 4)), replace=False)
    for y in columns:
        wall_column(rng, 5, int(y), rows)
    for ch, (x, y) in FIXED.items():
        rows[x][y] = ch
    free = [(x, y) for x in range(5) for y in range(10, 20) if rows[x][y] == "."]
    for ch, i in zip("SAa", rng.choice(len(free), size=3, replace=False)):
        rows[free[i][0]][free[i][1]] = ch
    return text_of(rows)


def sample_layouts(seed: int, n: int) -> list[str]:
    """``n`` layouts that keep every sentence of :data:`CONSTRAINTS` (checked by BFS)."""
    return draw(generator(seed), n, propose, CONSTRAINTS)


def features(text: str) -> dict:
    """What a layout varies: the inner walls (how many, their columns and gaps:
    :func:`~.constraints.wall_features`, as ``inner walls`` ...), the start S, the apple and its
    merchant."""
    rows = rows_of(text)
    walls = {k.replace("wall", "inner wall", 1): v for k, v in wall_features(rows).items()}
    return {**walls, "start": cell_text(one(rows, "S")), "apple": cell_text(one(rows, "A")),
            "apple merchant": cell_text(one(rows, "a"))}
