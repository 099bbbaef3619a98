"""Other reconstructions of the thesis's worlds: layouts that satisfy every sentence the thesis
gives about a world as well as the default one does (docs/design.md §2.5).

The thesis's layout figures are images its text lost; :mod:`jaxim.envs.layouts` holds one
reconstruction per world from the sentences. Where the sentences leave a choice open (which end
of a wall is open, which columns the walls and the trap band take, which row S is on, where
exactly the apple and its merchant stand in the east), a variant here makes it differently, so
a verdict can be checked on more than one reading. Each variant lists the sentences it keeps;
``tests/test_variants.py`` checks each by BFS.
"""

from __future__ import annotations

from .grid import GridWorld
from .registry import WORLDS

#: The sentences a reconstruction of each world must keep (docs/design.md §2.3).
SENTENCES = {
    "gridworld": ("S -> T0 = 19 actions (Fig 4.1: 'the optimum of 19 actions')",
                  "two walls, counted from S (Fig A.8: 'east to the first wall or between the "
                  "first and second wall (from the agent's starting position S)')",
                  "S in the east, T0 in the west (§3.2)"),
    "two-goals": ("the first grid world plus T1 (Fig 3.4)",
                  "T1 is 4 steps from S, just east of the first wall (Fig A.4: 'an optimal path "
                  "of 4 time-steps ... towards the target T1')",
                  "S -> T0 = 19 with T1 absorbing"),
    "traps": ("T0 = +100 'reachable only by overcoming multiple smaller negative targets' "
              "(§3.3.2): every path from S to T0 ends at least 2 steps on a trap",
              "one wall, with S east of it (Fig A.6: 'mainly east of the wall')",
              "S -> T0 = 19"),
    "market": ("B (4,0), b (4,4), O (4,6), o (0,7) (§4.2's coordinates)",
               "S, the apple and its merchant in the east (Fig A.36)",
               "apple < orange < banana in optimal steps, the pick counted (§3.5)"),
}
SENTENCES["relocating"] = SENTENCES["gridworld"] + (
    "the target moves every 10 visits (§3.3.3, §4.2)",)

#: world -> {variant name: (layout text, what it changes)}; "default" is the registry's own.
VARIANTS = {
    "gridworld": {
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
    },
    "traps": {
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
    },
    "market": {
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
    },
}
VARIANTS["relocating"] = VARIANTS["gridworld"]


def _with_t1(text: str) -> str:
    """Scenario 1 from a first-grid-world layout: T1 four cells west of S, on S's row (Fig 3.4,
    Fig A.4)."""
    rows = text.strip("\n").split("\n")
    x = next(i for i, r in enumerate(rows) if "S" in r)
    y = rows[x].index("S") - 4
    rows[x] = rows[x][:y] + "t" + rows[x][y + 1:]
    return "\n" + "\n".join(rows) + "\n"


VARIANTS["two-goals"] = {name: (_with_t1(text), what + "; T1 four cells west of S")
                         for name, (text, what) in VARIANTS["gridworld"].items()}


def names(world: str) -> tuple:
    """The variant names of ``world`` (not counting the default layout)."""
    return tuple(VARIANTS.get(world, {}))


def make_variant(world: str, variant: str, **overrides) -> GridWorld:
    """``jaxim.make(world)`` with the layout of ``variant`` (same rewards and options; keyword
    overrides as :func:`jaxim.make`). ``variant = "default"``: the registry's layout."""
    if world not in WORLDS:
        raise ValueError(f"unknown world {world!r}; valid names: {', '.join(WORLDS)}")
    text, kwargs, _ = WORLDS[world]
    if variant != "default":
        if variant not in VARIANTS.get(world, {}):
            raise ValueError(f"unknown variant {variant!r} of {world!r}; variants: "
                             f"{', '.join(names(world)) or 'none'}")
        text = VARIANTS[world][variant][0]
    return GridWorld(text, name=f"{world}[{variant}]", **{**kwargs, **overrides})
