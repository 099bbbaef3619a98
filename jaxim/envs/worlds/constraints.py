"""The checks behind the thesis's sentences about its worlds, on layout text, by breadth-first
search (NumPy and the standard library only), and the pieces the world modules' layout
samplers share (docs/design.md §2.3, §2.5).

Moves are the king moves of Fig 3.2; a wall (``#``) is never entered; a terminal ends a path
(it is not expanded). Rows are x, columns y, east is +y (docs/design.md §2.1).
"""

from __future__ import annotations

from collections import deque

import numpy as np

KING = tuple((dx, dy) for dx in (-1, 0, 1) for dy in (-1, 0, 1) if (dx, dy) != (0, 0))
FRUIT_BITS = {"A": 1, "O": 2, "B": 4}
MERCHANT_OF = {"a": "A", "o": "O", "b": "B"}


def rows_of(text: str) -> list[str]:
    """A layout text as its rows (the blank first and last lines dropped)."""
    return text.strip("\n").split("\n")


def text_of(rows) -> str:
    """Rows (strings or lists of characters) as layout text."""
    return "\n" + "\n".join("".join(r) for r in rows) + "\n"


def cells(rows, ch: str) -> list[tuple[int, int]]:
    """Every cell holding ``ch``, row by row."""
    return [(x, y) for x, r in enumerate(rows) for y, c in enumerate(r) if c == ch]


def one(rows, ch: str):
    """The one cell holding ``ch``, or None when there is not exactly one."""
    found = cells(rows, ch)
    return found[0] if len(found) == 1 else None


def _neighbours(rows, cell):
    h, w = len(rows), len(rows[0])
    for dx, dy in KING:
        x, y = cell[0] + dx, cell[1] + dy
        if 0 <= x < h and 0 <= y < w and rows[x][y] != "#":
            yield x, y


def steps(rows, start, goal, absorbing=()) -> int:
    """Fewest king moves from ``start`` to ``goal`` without entering a wall, the cells in
    ``absorbing`` entered but never left (a terminal on the way ends the path); -1 when
    unreachable."""
    depth = {start: 0}
    queue = deque([start])
    while queue:
        c = queue.popleft()
        if c == goal:
            return depth[c]
        if c in absorbing and c != start:
            continue
        for n in _neighbours(rows, c):
            if n not in depth:
                depth[n] = depth[c] + 1
                queue.append(n)
    return -1


def trap_steps(rows, start, goal) -> int:
    """The fewest steps ending on a trap (``^``) over every path from ``start`` to ``goal``
    (a 0-1 BFS: a step onto a trap costs 1, any other step 0); -1 when unreachable."""
    best = {start: 0}
    queue = deque([(0, start)])
    while queue:
        d, c = queue.popleft()
        if d > best[c]:
            continue
        if c == goal:
            return d
        for n in _neighbours(rows, c):
            cost = d + (rows[n[0]][n[1]] == "^")
            if cost < best.get(n, 1 << 30):
                best[n] = cost
                (queue.appendleft if cost == d else queue.append)((cost, n))
    return -1


def walls(rows) -> dict:
    """The walls as ``{column: [rows holding a wall]}`` (the thesis's walls are vertical)."""
    out: dict = {}
    for x, y in cells(rows, "#"):
        out.setdefault(y, []).append(x)
    return out


def market_steps(rows) -> dict:
    """Fewest actions from S to delivering each fruit (``{"A": n, "O": n, "B": n}``, -1 when
    impossible), over the real state (cell, fruit bits) of §3.5: the pick action on a fruit
    cell sets its bit and counts as an action; entering a merchant while holding its fruit
    delivers it and ends the path (another delivery on the way ends it too)."""
    start = (one(rows, "S"), 0)
    best = {f: -1 for f in FRUIT_BITS}
    depth = {start: 0}
    queue = deque([start])
    while queue:
        node = queue.popleft()
        cell, bits = node
        ch = rows[cell[0]][cell[1]]
        moves = [(n, bits) for n in _neighbours(rows, cell)]
        if ch in FRUIT_BITS:
            moves.append((cell, bits | FRUIT_BITS[ch]))
        for n, b in moves:
            m = rows[n[0]][n[1]]
            if m in MERCHANT_OF and b & FRUIT_BITS[MERCHANT_OF[m]]:
                f = MERCHANT_OF[m]
                if best[f] < 0:
                    best[f] = depth[node] + 1
                continue
            if (n, b) not in depth:
                depth[(n, b)] = depth[node] + 1
                queue.append((n, b))
    return best


def failed(constraints, text: str) -> list[str]:
    """The sentences of ``constraints`` (``((sentence, check), ...)``, ``check(rows) ->
    bool``) that the layout ``text`` breaks, in order."""
    rows = rows_of(text)
    return [sentence for sentence, check in constraints if not check(rows)]


def wall_column(rng, height: int, column: int, row_of) -> None:
    """Draw a vertical wall into ``column`` of ``row_of`` (rows as lists of characters): every
    row but a gap of 1 or 2 rows, at the top, the bottom or between."""
    size = int(rng.integers(1, 3))
    top = int(rng.integers(0, height - size + 1))
    for x in range(height):
        if not top <= x < top + size:
            row_of[x][column] = "#"


def draw(rng, n: int, propose, constraints, tries: int = 20000) -> list[str]:
    """``n`` layouts ``propose(rng)`` that keep every constraint (rejection sampling); the
    same seed gives the same layouts. RuntimeError after ``tries`` proposals per layout."""
    out = []
    while len(out) < n:
        for _ in range(tries):
            text = propose(rng)
            if not failed(constraints, text):
                out.append(text)
                break
        else:
            raise RuntimeError(f"no layout keeping every sentence in {tries} proposals")
    return out


def generator(seed) -> np.random.Generator:
    """The sampler's NumPy generator for ``seed`` (an int)."""
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ValueError(f"seed must be a non-negative integer, got {seed!r}")
    return np.random.default_rng(int(seed))


def _span(xs) -> str:
    """Rows as the report names them: ``3`` or ``3-4``; ``none`` for no row."""
    xs = sorted(xs)
    if not xs:
        return "none"
    return f"{xs[0]}" if xs[0] == xs[-1] else f"{xs[0]}-{xs[-1]}"


def cell_text(cell) -> str:
    return "none" if cell is None else f"({cell[0]}, {cell[1]})"


def wall_features(rows) -> dict:
    """What a layout's walls vary: how many, and per wall (west to east) its column and the
    rows of its gap."""
    w = walls(rows)
    out = {"walls": len(w)}
    for k, y in enumerate(sorted(w), 1):
        out[f"wall {k} column"] = y
        out[f"wall {k} gap rows"] = _span(set(range(len(rows))) - set(w[y]))
    return out
