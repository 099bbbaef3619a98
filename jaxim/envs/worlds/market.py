"""Scenario 4, the market (thesis Fig 3.20, §3.5): pick a fruit, sell it to its merchant; apple
+10, orange +50, banana +100 (docs/design.md §2.3, §3.4). The pick action and the fruit bits
are compiled into the world's tables (``GridWorld.tables``): the market has no mechanic."""

from ... import thesis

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
