"""Scenario 1, two goals (thesis Fig 3.4): the first grid world plus T1 = +10 four steps west of
S; T0 = +100 (docs/design.md §2.3)."""

from ... import thesis
from . import gridworld
from .constraints import (cell_text, cells, draw, failed, generator, one, rows_of, steps, text_of,
                          walls)

NAME = "two-goals"
LAYOUT = """
T.......#...........
........#.....#.....
........#.....#t...S
........#.....#.....
..............#.....
"""
KWARGS = dict(target_rewards={"T": 100.0, "t": 10.0})
DESCRIPTION = "scenario 1, two goals (Fig 3.4): T0 = +100 far, T1 = +10 near"
#: how the report\'s figures name it (its thesis.Scenario record\'s label)
LABEL = thesis.scenario(NAME).label
SENTENCES = ("the first grid world plus T1 (Fig 3.4)",
             "T1 is 4 steps from S, just east of the first wall (Fig A.4: 'an optimal path "
             "of 4 time-steps ... towards the target T1')",
             "S -> T0 = 19 with T1 absorbing")


def with_t1(text: str) -> str:
    """Scenario 1 from a first-grid-world layout: T1 four cells west of S, on S's row (Fig 3.4,
    Fig A.4)."""
    rows = text.strip("\n").split("\n")
    x = next(i for i, r in enumerate(rows) if "S" in r)
    y = rows[x].index("S") - 4
    rows[x] = rows[x][:y] + "t" + rows[x][y + 1:]
    return "\n" + "\n".join(rows) + "\n"


VARIANTS = {name: (with_t1(text), what + "; T1 four cells west of S")
            for name, (text, what) in gridworld.VARIANTS.items()}


def _first_grid_world_plus_t1(rows) -> bool:
    if len(cells(rows, "t")) != 1:
        return False
    return not failed(gridworld.CONSTRAINTS, text_of(r.replace("t", ".") for r in rows))


def _t1_four_steps_east_of_the_first_wall(rows) -> bool:
    s, t1, w = one(rows, "S"), one(rows, "t"), walls(rows)
    return s is not None and t1 is not None and bool(w) and steps(rows, s, t1) == 4 \
        and t1[1] == max(w) + 1


def _optimum_19_with_t1_absorbing(rows) -> bool:
    s, t0, t1 = one(rows, "S"), one(rows, "T"), one(rows, "t")
    return None not in (s, t0, t1) and steps(rows, s, t0, absorbing={t1}) == 19


CONSTRAINTS = tuple(zip(SENTENCES, (_first_grid_world_plus_t1,
                                    _t1_four_steps_east_of_the_first_wall,
                                    _optimum_19_with_t1_absorbing)))


def propose(rng) -> str:
    """A first grid world the sentences allow, and T1 drawn among the cells they allow (just
    east of the first wall, 4 steps from S)."""
    rows = [list(r) for r in gridworld.propose(rng).strip("\n").split("\n")]
    s, w = one(rows, "S"), walls(rows)
    allowed = [(x, max(w) + 1) for x in range(len(rows)) if rows[x][max(w) + 1] == "."
               and steps(rows, s, (x, max(w) + 1)) == 4]
    if allowed:
        x, y = allowed[int(rng.integers(0, len(allowed)))]
        rows[x][y] = "t"
    return text_of(rows)


def sample_layouts(seed: int, n: int) -> list[str]:
    """``n`` layouts that keep every sentence of :data:`CONSTRAINTS` (checked by BFS)."""
    return draw(generator(seed), n, propose, CONSTRAINTS)


def features(text: str) -> dict:
    """What a layout varies: the first grid world's (:func:`.gridworld.features`, T1 read as a
    free cell) and T1's cell, and its row relative to S's."""
    rows = rows_of(text)
    t1, s = one(rows, "t"), one(rows, "S")
    return {**gridworld.features(text.replace("t", ".")), "T1 cell": cell_text(t1),
            "T1 row - S row": None if None in (t1, s) else t1[0] - s[0]}
