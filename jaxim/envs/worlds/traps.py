"""Scenario 2, traps (thesis Fig 3.6): T0 = +100 behind a two-column band of -1 traps and one
wall (docs/design.md §2.3)."""

from ... import thesis
from .constraints import (cell_text, draw, generator, one, rows_of, steps, text_of, trap_steps,
                          wall_column, wall_features, walls)

NAME = "traps"
LAYOUT = """
......^^....#.......
......^^....#.......
T.....^^....#......S
......^^....#.......
......^^............
"""
KWARGS = dict(target_rewards={"T": 100.0})
DESCRIPTION = "scenario 2, traps (Fig 3.6): T0 = +100 behind a band of -1 traps"
#: how the report\'s figures name it (its thesis.Scenario record\'s label)
LABEL = thesis.scenario(NAME).label
SENTENCES = ("T0 = +100 'reachable only by overcoming multiple smaller negative targets' "
             "(§3.3.2): every path from S to T0 ends at least 2 steps on a trap",
             "one wall, with S east of it (Fig A.6: 'mainly east of the wall')",
             "S -> T0 = 19")
VARIANTS = {
    "wall-open-top": ("""
......^^............
......^^....#.......
T.....^^....#......S
......^^....#.......
......^^....#.......
""", "the wall open at the top"),
    "band-west": ("""
...^^.....#.........
...^^.....#.........
T..^^.....#........S
...^^.....#.........
...^^...............
""", "the trap band at columns 3-4, the wall at column 10"),
}


def _two_trap_steps(rows) -> bool:
    s, t = one(rows, "S"), one(rows, "T")
    return s is not None and t is not None and trap_steps(rows, s, t) >= 2


def _one_wall_s_east(rows) -> bool:
    s, w = one(rows, "S"), walls(rows)
    if s is None or len(w) != 1:
        return False
    (y, xs), = w.items()
    return s[1] > y and len(rows) - 2 <= len(xs) < len(rows)


def _optimum_19(rows) -> bool:
    s, t = one(rows, "S"), one(rows, "T")
    return s is not None and t is not None and steps(rows, s, t) == 19


CONSTRAINTS = tuple(zip(SENTENCES, (_two_trap_steps, _one_wall_s_east, _optimum_19)))


def propose(rng) -> str:
    """A layout the sentences leave open: the band's columns and thickness (2 or 3 columns over
    every row), the wall's column and gap, T0's and S's rows."""
    rows = [["."] * 20 for _ in range(5)]
    k = int(rng.integers(2, 4))
    band = int(rng.integers(2, 10))
    wall = int(rng.integers(band + k + 1, 17))
    wall_column(rng, 5, wall, rows)
    for r in rows:
        r[band:band + k] = ["^"] * k
    rows[int(rng.integers(0, 5))][0] = "T"
    rows[int(rng.integers(0, 5))][19] = "S"
    return text_of(rows)


def sample_layouts(seed: int, n: int) -> list[str]:
    """``n`` layouts that keep every sentence of :data:`CONSTRAINTS` (checked by BFS)."""
    return draw(generator(seed), n, propose, CONSTRAINTS)


def features(text: str) -> dict:
    """What a layout varies: the trap band's thickness and columns, the wall
    (:func:`~.constraints.wall_features`), T0's cell and the start S."""
    rows = rows_of(text)
    band = sorted({y for r in rows for y, ch in enumerate(r) if ch == "^"})
    return {"band thickness": len(band),
            "band columns": f"{band[0]}-{band[-1]}" if band else "none",
            **wall_features(rows), "T0 cell": cell_text(one(rows, "T")),
            "start": cell_text(one(rows, "S")), "start row": one(rows, "S")[0]}
