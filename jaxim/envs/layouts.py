"""ASCII layouts of the thesis's grid worlds and the parser that turns any layout into arrays.

Text rows are x (0 at the top), columns are y (0 at the left); east is +y (docs/design.md §2, the only
reading under which the market's coordinates of §4.2 fit).

Legend (one character a cell):

=====  ==========================================================================================
``.``  free cell
``#``  wall: moving into it (or off the grid) costs -1 and the agent stays (§3.1)
``S``  start (exactly one)
``T``  target T0 (terminal)
``t``  target T1 (terminal)
``^``  trap: passable, -1 for every step that ends on it (§3.3.2)
``A``  apple, ``O`` orange, ``B`` banana: fruit cells where the pick action sets the fruit's bit
``a``  apple merchant, ``o`` orange merchant, ``b`` banana merchant: entering one while holding
       its fruit ends the episode with that fruit's reward (§3.5)
=====  ==========================================================================================
"""

from __future__ import annotations

import textwrap
from collections import deque
from dataclasses import dataclass

import numpy as np

from .worlds import gridworld as _gridworld
from .worlds import market as _market
from .worlds import traps as _traps
from .worlds import two_goals as _two_goals

LEGEND = {
    ".": "free",
    "#": "wall",
    "S": "start",
    "T": "target T0",
    "t": "target T1",
    "^": "trap",
    "A": "apple",
    "O": "orange",
    "B": "banana",
    "a": "apple merchant",
    "o": "orange merchant",
    "b": "banana merchant",
}

#: Fruit letters and their merchants, in the order of the fruit bits (apple = bit 0).
FRUITS = ("apple", "orange", "banana")
FRUIT_CHARS = ("A", "O", "B")
MERCHANT_CHARS = ("a", "o", "b")
TARGET_CHARS = ("T", "t")

# The layouts of the thesis's worlds live in their modules (jaxim.envs.worlds); the names below
# stay for readers of this module (NumPy only: the world modules import nothing).
FIRST_GRID_WORLD = _gridworld.LAYOUT
TWO_GOALS = _two_goals.LAYOUT
TRAPS = _traps.LAYOUT
MARKET = _market.LAYOUT

# King moves (Fig 3.2) as (dx, dy) with x down and y east; index = action id.
MOVES = np.array(
    [(0, 0), (-1, 0), (1, 0), (0, -1), (0, 1), (-1, -1), (-1, 1), (1, -1), (1, 1)], dtype=np.int32
)
ACTION_NAMES = ("wait", "north", "south", "west", "east", "north-west", "north-east",
                "south-west", "south-east", "pick")
PICK = 9


@dataclass(frozen=True, eq=False)
class Layout:
    """A parsed layout: plain NumPy arrays, no JAX.

    Attributes:
      text: the normalised layout text (rows joined by newlines).
      walls, traps: bool [H, W].
      start: (x, y) of ``S``.
      targets: dict character -> (x, y) for ``T`` / ``t`` present.
      fruits: int [3, 2] cell of apple, orange, banana (-1 where absent).
      merchants: int [3, 2] cell of each fruit's merchant (-1 where absent).
    """

    text: str
    walls: np.ndarray
    traps: np.ndarray
    start: tuple[int, int]
    targets: dict
    fruits: np.ndarray
    merchants: np.ndarray

    @property
    def shape(self) -> tuple[int, int]:
        """``(H, W)``: rows (x) and columns (y)."""
        return self.walls.shape

    @property
    def is_market(self) -> bool:
        """Whether the layout has fruits (and so the pick action and fruit bits, §3.5)."""
        return bool((self.fruits[:, 0] >= 0).any())

    @property
    def rows(self) -> list[str]:
        """The layout text as a list of rows."""
        return self.text.split("\n")


def _neighbours(x: int, y: int, h: int, w: int):
    for dx, dy in MOVES[1:]:
        nx, ny = x + int(dx), y + int(dy)
        if 0 <= nx < h and 0 <= ny < w:
            yield nx, ny


def reachable_cells(walls: np.ndarray, start: tuple[int, int], blocked: np.ndarray | None = None):
    """Cells reachable from ``start`` by king moves; ``blocked`` cells are entered but not left.

    Returns the BFS distance in moves as an int array [H, W] (-1 where unreachable).
    """
    h, w = walls.shape
    dist = -np.ones((h, w), dtype=np.int64)
    dist[start] = 0
    queue = deque([start])
    while queue:
        x, y = queue.popleft()
        if blocked is not None and blocked[x, y] and (x, y) != tuple(start):
            continue
        for nx, ny in _neighbours(x, y, h, w):
            if not walls[nx, ny] and dist[nx, ny] < 0:
                dist[nx, ny] = dist[x, y] + 1
                queue.append((nx, ny))
    return dist


def _where(rows: list[str], ch: str) -> list[tuple[int, int]]:
    return [(x, y) for x, row in enumerate(rows) for y, c in enumerate(row) if c == ch]


def _at_most_once(rows: list[str], ch: str):
    """The one cell holding ``ch`` (None if absent); ValueError naming every cell if several."""
    cells = _where(rows, ch)
    if len(cells) > 1:
        raise ValueError(f"layout has {len(cells)} {ch!r} ({LEGEND[ch]}) cells (at "
                         + ", ".join(f"row {x}, column {y}" for x, y in cells)
                         + "); each may appear once")
    return cells[0] if cells else None


def parse_layout(text: str) -> Layout:
    """Parse layout text into a :class:`Layout`, or raise ``ValueError`` naming row and column.

    Checks: non-empty and rectangular; only legend characters; exactly one ``S``; at least one
    terminal (``T``, ``t`` or a fruit with its merchant); every fruit has its merchant and vice
    versa; every terminal, fruit and merchant reachable from ``S`` (targets are absorbing).
    """
    if not isinstance(text, str):
        raise TypeError(f"layout must be a str, got {type(text).__name__}")
    rows = [r.rstrip() for r in textwrap.dedent(text).strip("\n").split("\n")]
    while rows and not rows[-1]:
        rows.pop()
    if not rows or not any(rows):
        raise ValueError("layout is empty: give at least one row of cells, e.g. 'S.T'")
    width = len(rows[0])
    for x, row in enumerate(rows):
        if len(row) != width:
            raise ValueError(
                f"layout is not rectangular: row {x} has {len(row)} cells, row 0 has {width} "
                f"(row {x} differs from column {min(len(row), width)} on)")
        for y, c in enumerate(row):
            if c not in LEGEND:
                raise ValueError(
                    f"unknown character {c!r} at row {x}, column {y}; allowed: "
                    + ", ".join(f"{k!r} ({v})" for k, v in LEGEND.items()))
    starts = _where(rows, "S")
    if len(starts) != 1:
        where = ", ".join(f"row {x}, column {y}" for x, y in starts)
        raise ValueError(f"layout needs exactly one 'S', found {len(starts)}"
                         + (f" (at {where})" if starts else ""))
    h = len(rows)
    grid = np.array([list(r) for r in rows])
    walls = grid == "#"
    traps = grid == "^"
    targets = {}
    for ch in TARGET_CHARS:
        cell = _at_most_once(rows, ch)
        if cell is not None:
            targets[ch] = cell
    fruits = -np.ones((3, 2), dtype=np.int32)
    merchants = -np.ones((3, 2), dtype=np.int32)
    for i, (fc, mc) in enumerate(zip(FRUIT_CHARS, MERCHANT_CHARS)):
        for ch, arr in ((fc, fruits), (mc, merchants)):
            cell = _at_most_once(rows, ch)
            if cell is not None:
                arr[i] = cell
        has_f, has_m = fruits[i, 0] >= 0, merchants[i, 0] >= 0
        if has_f != has_m:
            present, missing = (fc, mc) if has_f else (mc, fc)
            x, y = (fruits if has_f else merchants)[i]
            raise ValueError(
                f"market is missing {missing!r} ({LEGEND[missing]}): {present!r} "
                f"({LEGEND[present]}) at row {x}, column {y} has no partner")
    if not targets and not (fruits[:, 0] >= 0).any():
        raise ValueError("layout has no terminal: add a target 'T' or 't', or a fruit "
                         "('A', 'O', 'B') with its merchant ('a', 'o', 'b')")
    absorbing = np.isin(grid, TARGET_CHARS)
    dist = reachable_cells(walls, starts[0], blocked=absorbing)
    for x in range(h):
        for y in range(width):
            c = rows[x][y]
            if c in TARGET_CHARS + FRUIT_CHARS + MERCHANT_CHARS and dist[x, y] < 0:
                raise ValueError(f"{LEGEND[c]} {c!r} at row {x}, column {y} cannot be reached "
                                 f"from 'S' at row {starts[0][0]}, column {starts[0][1]}")
    return Layout(text="\n".join(rows), walls=walls, traps=traps, start=starts[0],
                  targets=targets, fruits=fruits, merchants=merchants)
