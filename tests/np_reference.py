"""An independent plain-Python/NumPy reference of the world rules, for the tests.

Written from the rules of docs/design.md §2-§3 and the documented conventions (legend, action order,
state index), not from ``jaxim.envs.grid``: it reads the layout text itself and imports nothing
from jaxim. One (state, action) at a time, in plain Python, so that it is obviously right rather
than fast.

Rules implemented (docs/design.md §3 and the ``jaxim.envs`` docstrings):

* Text rows are x (0 at the top), columns are y (0 at the left); east is +y, north is -x.
* Actions 0..8: wait, north, south, west, east, north-west, north-east, south-west, south-east;
  the market adds 9 = pick (no move).
* A move whose destination is off the grid or a wall (a diagonal looks only at its destination)
  costs the wall reward (-1) and the agent stays.  Otherwise the agent moves; a step that ends on
  a trap costs the trap reward (-1).  A bump costs -1 whatever the cell it stays on.
* Pick on a fruit cell sets that fruit's bit (apple 1, orange 2, banana 4); elsewhere, or
  already held, it changes nothing and costs nothing.
* A step that ends on a target cell (``T``/``t``; in the relocating world only the *current*
  target) is terminal and adds the target's reward.  A step that ends on a merchant's cell while
  holding that merchant's fruit (after this step's pick) is terminal and adds the fruit's reward;
  otherwise a merchant cell is an ordinary cell.  ("Entering" is read as "ending the step on";
  states that start on a terminal never occur in an episode, so this only fixes the convention
  for exhaustive tables.)
* Relocating world: a step ending on the current target counts a visit; once the count reaches
  ``relocate_every`` the target moves to a uniformly drawn free cell other than S and the old
  target, and the count restarts at 0.  The competence goal of a visit is the target's flat cell
  index ``x * W + y``.
* Flat state index: ``(x * W + y) * 8 + fruit`` in the market, ``x * W + y`` elsewhere.
"""

from __future__ import annotations

import textwrap
import numpy as np

# (dx, dy) for action ids 0..8, from the action names: x grows southwards, y grows eastwards.
_DIRECTION = {
    "wait": (0, 0), "north": (-1, 0), "south": (1, 0), "west": (0, -1), "east": (0, 1),
    "north-west": (-1, -1), "north-east": (-1, 1), "south-west": (1, -1), "south-east": (1, 1),
}
ACTIONS = ("wait", "north", "south", "west", "east", "north-west", "north-east",
           "south-west", "south-east")
REF_MOVES = tuple(_DIRECTION[a] for a in ACTIONS)
PICK = 9
KING_MOVES = REF_MOVES[1:]

FRUIT_NAMES = ("apple", "orange", "banana")
FRUIT_CHAR = {"A": 0, "O": 1, "B": 2}
MERCHANT_CHAR = {"a": 0, "o": 1, "b": 2}
TARGET_NAME = {"T": "T0", "t": "T1"}

# The rewards of docs/design.md §2 for the five named worlds, and their relocation period (§3.3).
REF_WORLD_SPECS = {
    "gridworld": dict(target_rewards={"T": 10.0}),
    "two-goals": dict(target_rewards={"T": 100.0, "t": 10.0}),
    "traps": dict(target_rewards={"T": 100.0}),
    "relocating": dict(target_rewards={"T": 10.0}, relocate_every=10),
    "market": dict(fruit_rewards=(10.0, 50.0, 100.0)),
}


def read_grid(text: str) -> list[str]:
    """The layout's rows (common indentation and surrounding blank lines removed)."""
    rows = [r.rstrip() for r in textwrap.dedent(text).strip("\n").split("\n")]
    while rows and not rows[-1]:
        rows.pop()
    return rows


class RefWorld:
    """The rules of one world, step by step in plain Python."""

    def __init__(self, text: str, target_rewards=None, fruit_rewards=(10.0, 50.0, 100.0),
                 relocate_every: int = 0, wall_reward: float = -1.0, trap_reward: float = -1.0):
        self.rows = read_grid(text)
        self.h, self.w = len(self.rows), len(self.rows[0])
        assert all(len(r) == self.w for r in self.rows)
        self.target_rewards = {"T": 10.0, "t": 10.0, **(target_rewards or {})}
        self.fruit_rewards = tuple(float(r) for r in fruit_rewards)
        self.relocate_every = int(relocate_every or 0)
        self.wall_reward, self.trap_reward = float(wall_reward), float(trap_reward)
        self.cells = {}  # char -> list of (x, y)
        for x, row in enumerate(self.rows):
            for y, c in enumerate(row):
                self.cells.setdefault(c, []).append((x, y))
        (self.start,) = self.cells["S"]
        self.is_market = any(c in self.cells for c in FRUIT_CHAR)
        self.num_actions = 10 if self.is_market else 9
        self.num_fruit_states = 8 if self.is_market else 1
        self.num_states = self.h * self.w * self.num_fruit_states
        self.initial_target = self.cells["T"][0] if self.relocate_every else None

    # --------------------------------------------------------------------------- cells
    def char(self, x: int, y: int) -> str:
        return self.rows[x][y]

    def is_wall(self, x: int, y: int) -> bool:
        return not (0 <= x < self.h and 0 <= y < self.w) or self.rows[x][y] == "#"

    def free_cells(self) -> list[tuple[int, int]]:
        return [(x, y) for x in range(self.h) for y in range(self.w) if self.rows[x][y] != "#"]

    def relocation_candidates(self, old_target) -> list[tuple[int, int]]:
        """Where the target may go from ``old_target``: free, not S, not the old target."""
        old = tuple(int(v) for v in old_target)
        return [c for c in self.free_cells() if c != self.start and c != old]

    def fruit_cell(self, i: int):
        ch = "AOB"[i]
        return self.cells[ch][0] if ch in self.cells else None

    def merchant_cell(self, i: int):
        ch = "aob"[i]
        return self.cells[ch][0] if ch in self.cells else None

    def terminal_names(self) -> set:
        names = {TARGET_NAME[c] for c in "Tt" if c in self.cells}
        names |= {FRUIT_NAMES[i] for i in range(3) if self.fruit_cell(i) is not None}
        return names

    # --------------------------------------------------------------------------- the rules
    def step(self, pos, fruit: int, action: int, target=None, visits: int = 0):
        """One step from agent cell ``pos`` with fruit bits ``fruit``.

        Returns a dict: pos, fruit, reward, terminal (name or None), goal (terminal name, the
        target's flat cell in the relocating world, or None), visits, relocated, target (the old
        target when not relocated, None when it relocated: the draw is random) and candidates
        (the valid new target cells when relocated).
        """
        x, y = int(pos[0]), int(pos[1])
        fruit, action = int(fruit), int(action)
        reward = 0.0
        if action == PICK:
            assert self.is_market, "pick exists only in the market"
            nx, ny = x, y
            for i in range(3):
                if self.fruit_cell(i) == (x, y):
                    fruit |= 1 << i
        else:
            dx, dy = REF_MOVES[action]
            nx, ny = x + dx, y + dy
            if self.is_wall(nx, ny):
                nx, ny = x, y
                reward += self.wall_reward
            elif self.rows[nx][ny] == "^":
                reward += self.trap_reward
        if action == PICK and self.rows[nx][ny] == "^":
            reward += self.trap_reward  # a pick is not a bump; it ends on the trap
        out = dict(pos=(nx, ny), fruit=fruit, terminal=None, goal=None, visits=visits,
                   relocated=False, target=None if target is None else tuple(target),
                   candidates=None)
        c = self.rows[nx][ny]
        if self.relocate_every:
            if (nx, ny) == tuple(int(v) for v in target):
                out["terminal"] = "T0"
                out["goal"] = int(target[0]) * self.w + int(target[1])
                reward += self.target_rewards["T"]
                out["visits"] = visits + 1
                if out["visits"] >= self.relocate_every:
                    out["visits"] = 0
                    out["relocated"] = True
                    out["target"] = None
                    out["candidates"] = self.relocation_candidates(target)
        elif c in TARGET_NAME:
            out["terminal"] = out["goal"] = TARGET_NAME[c]
            reward += self.target_rewards[c]
        elif c in MERCHANT_CHAR and fruit & (1 << MERCHANT_CHAR[c]):
            i = MERCHANT_CHAR[c]
            out["terminal"] = out["goal"] = FRUIT_NAMES[i]
            reward += self.fruit_rewards[i]
        out["reward"] = reward
        return out

    # --------------------------------------------------------------------------- tables
    def index(self, pos, fruit: int = 0) -> int:
        cell = int(pos[0]) * self.w + int(pos[1])
        return cell * 8 + int(fruit) if self.is_market else cell

    def unindex(self, s: int):
        fruit = s % 8 if self.is_market else 0
        cell = s // self.num_fruit_states
        return (cell // self.w, cell % self.w), fruit

    def tables(self):
        """``(next_state, reward, terminal name or None)`` over every (state, action); in the
        relocating world the moves only (no target, so nothing terminal)."""
        shape = (self.num_states, self.num_actions)
        nxt = np.zeros(shape, np.int64)
        rew = np.zeros(shape, np.float64)
        term = np.empty(shape, object)
        for s in range(self.num_states):
            pos, fruit = self.unindex(s)
            for a in range(self.num_actions):
                if self.relocate_every:
                    out = self.step(pos, fruit, a, target=(-1, -1), visits=0)
                else:
                    out = self.step(pos, fruit, a)
                nxt[s, a] = self.index(out["pos"], out["fruit"])
                rew[s, a] = out["reward"]
                term[s, a] = out["terminal"]
        return nxt, rew, term

