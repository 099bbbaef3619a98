"""The first grid world (thesis Fig 3.1): T0 = +10 beyond two walls, S in the east
(docs/design.md §2.3)."""

from ... import thesis
from .constraints import (cell_text, draw, generator, one, rows_of, steps, text_of, wall_column,
                          wall_features, walls)

NAME = "gridworld"
LAYOUT = """
T.......#...........
........#.....#.....
........#.....#....S
........#.....#.....
..............#.....
"""
KWARGS = dict(target_rewards={"T": 10.0})
DESCRIPTION = "the first grid world (Fig 3.1): T0 = +10"
#: how the report\'s figures name it (its thesis.Scenario record\'s label)
LABEL = thesis.scenario(NAME).label
#: the sentences of the thesis a reconstruction must keep (checked by BFS in tests)
SENTENCES = ("S -> T0 = 19 actions (Fig 4.1: 'the optimum of 19 actions')",
             "two walls, counted from S (Fig A.8: 'east to the first wall or between the "
             "first and second wall (from the agent's starting position S)')",
             "S in the east, T0 in the west (§3.2)")
#: other reconstructions: {name: (layout text, what it changes)} (docs/design.md §2.5)
VARIANTS = {
    "gaps-swapped": ("""
T.............#.....
........#.....#.....
........#.....#....S
........#.....#.....
........#...........
""", "the near wall open at the bottom, the far one at the top"),
    "start-low": ("""
T.......#...........
........#.....#.....
........#.....#.....
........#.....#....S
..............#.....
""", "S one row lower, (3, 19)"),
}


def _optimum_19(rows) -> bool:
    s, t = one(rows, "S"), one(rows, "T")
    return s is not None and t is not None and steps(rows, s, t) == 19


def _two_walls(rows) -> bool:
    """Two walls between T0 and S, each a barrier (at least 3 of the 5 rows) with a gap, with
    room between them for the captions' "between the first and second wall"."""
    s, t, w = one(rows, "S"), one(rows, "T"), walls(rows)
    if s is None or t is None or len(w) != 2 or max(w) - min(w) < 2:
        return False
    return all(t[1] < y < s[1] and len(rows) - 2 <= len(xs) < len(rows) for y, xs in w.items())


def _east_west(rows) -> bool:
    s, t = one(rows, "S"), one(rows, "T")
    return s is not None and t is not None and s[1] >= len(rows[0]) / 2 > t[1]


#: each sentence of SENTENCES with the check (on the layout's rows) that keeps it
CONSTRAINTS = tuple(zip(SENTENCES, (_optimum_19, _two_walls, _east_west)))


def propose(rng) -> str:
    """A layout the sentences leave open: where the two walls stand and where their gaps are
    (1 or 2 rows, anywhere), T0's cell in the west, S's in the east."""
    rows = [["."] * 20 for _ in range(5)]
    far = int(rng.integers(3, 11))
    near = int(rng.integers(far + 3, 17))
    wall_column(rng, 5, far, rows)
    wall_column(rng, 5, near, rows)
    rows[int(rng.integers(0, 5))][int(rng.integers(0, 3))] = "T"
    rows[int(rng.integers(0, 5))][int(rng.integers(17, 20))] = "S"
    return text_of(rows)


def sample_layouts(seed: int, n: int) -> list[str]:
    """``n`` layouts that keep every sentence of :data:`CONSTRAINTS` (checked by BFS), drawn
    by ``seed`` (the same seed, the same layouts)."""
    return draw(generator(seed), n, propose, CONSTRAINTS)


def features(text: str) -> dict:
    """What a layout varies among those the sentences allow (docs/design.md §2.5): the walls
    (:func:`~.constraints.wall_features`), T0's cell and the start S."""
    rows = rows_of(text)
    return {**wall_features(rows), "T0 cell": cell_text(one(rows, "T")),
            "start": cell_text(one(rows, "S")), "start row": one(rows, "S")[0]}
