"""Scenario 1, two goals (thesis Fig 3.4): the first grid world plus T1 = +10 four steps west of
S; T0 = +100 (docs/design.md §2.3)."""

from ... import thesis
from . import gridworld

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
