"""The grid worlds as pure functions over ``jnp`` arrays (gymnax style, docs/design.md §5).

A :class:`GridWorld` holds only static NumPy data (the parsed layout, rewards, rule numbers);
its :meth:`GridWorld.step` and :meth:`GridWorld.reset` are pure and jit/vmap-able. The rules
(docs/design.md §3):

* actions 0-8 are the king moves of Fig 3.2 (``ACTION_NAMES``); the market adds 9 = pick;
* moving off the grid or into a wall costs ``wall_reward`` (-1) and the agent stays; a diagonal
  looks only at its destination cell;
* every step that ends on a trap costs ``trap_reward`` (-1) (a bump is -1 whatever the cell);
* entering a target ends the episode with its reward; in the relocating world (§3.3.3) the target
  moves after ``relocate_every`` visits to a uniformly drawn free cell other than S and itself;
* in the market (§3.5) pick on a fruit cell sets that fruit's bit (elsewhere a no-op, reward 0);
  entering a merchant while holding its fruit ends the episode with the fruit's reward.

Besides the readable :meth:`step`, the world exposes what a tabular learner needs: a flat state
index, transition tables derived from :meth:`step` itself (so the rules exist once), and the
BFS optimum from S to every goal (:attr:`optimal_steps`), the ``p*_g`` of §3.4.
"""

from __future__ import annotations

import math
from collections import deque
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from .layouts import (ACTION_NAMES, FRUITS, MOVES, PICK, TARGET_CHARS, Layout, parse_layout,
                      reachable_cells)
from .mechanic import Mechanic
from .worlds import relocating

NO_TERMINAL = -1


class EnvState(NamedTuple):
    """One world's state (a pytree of int32 scalars/arrays).

    pos: int32 [2] agent cell (x, y); fruit: int32 fruit bits (apple 1, orange 2, banana 4);
    target: int32 [2] current target cell of the relocating world ((-1, -1) elsewhere);
    visits: int32 visits to the current target since it last moved; t: int32 steps this episode.
    """

    pos: jax.Array
    fruit: jax.Array
    target: jax.Array
    visits: jax.Array
    t: jax.Array


class StepInfo(NamedTuple):
    """What a step reached: ``terminal`` (index into ``GridWorld.terminal_names``, -1 for none),
    ``goal`` (the competence goal id of §3.4: the terminal, or in the relocating world the target
    cell's flat index; -1 for none) and ``relocated`` (the target moved on this step)."""

    terminal: jax.Array
    goal: jax.Array
    relocated: jax.Array


class GridWorld:
    """A grid world built from a layout. Construct with :func:`jaxim.make` or
    :func:`jaxim.make_from_layout`.

    Args:
      layout: layout text (see :mod:`jaxim.envs.layouts`) or a parsed :class:`Layout`.
      name: a label.
      target_rewards: reward of each target character, e.g. ``{"T": 10.0, "t": 10.0}``.
      fruit_rewards: rewards for delivering apple, orange, banana (§3.5: 10, 50, 100).
      relocate_every: if set, the ``T`` target relocates after this many visits (§3.3.3).
      wall_reward, trap_reward: the -1 penalties of §3.1 and §3.3.2.
      mechanic: a callable ``world -> Mechanic`` (:mod:`jaxim.envs.mechanic`) for a rule the
        tables cannot hold; the engine runs it (this readable :meth:`step` does not). The
        relocating world's own comes from ``relocate_every``.
    """

    def __init__(self, layout, name: str = "custom", target_rewards=None,
                 fruit_rewards=(10.0, 50.0, 100.0), relocate_every: int | None = None,
                 wall_reward: float = -1.0, trap_reward: float = -1.0, mechanic=None):
        if not isinstance(layout, Layout):
            layout = parse_layout(layout)
        self.layout = layout
        if not isinstance(name, str) or not name.isprintable():  # printed in every progress line
            raise ValueError(f"name must be printable text, got {name!r}")
        self.name = name
        self.height, self.width = layout.shape
        target_rewards = {"T": 10.0, "t": 10.0, **(target_rewards or {})}
        for k in target_rewards:
            if k not in TARGET_CHARS:
                raise ValueError(f"target_rewards key {k!r} is not a target; allowed: 'T', 't'")
        fruit_rewards = tuple(float(r) for r in fruit_rewards)
        if len(fruit_rewards) != 3:
            raise ValueError(f"fruit_rewards must give 3 rewards (apple, orange, banana), "
                             f"got {len(fruit_rewards)}")
        rewards = {**{f"target_rewards[{k!r}]": v for k, v in target_rewards.items()},
                   **{f"fruit_rewards[{i}]": v for i, v in enumerate(fruit_rewards)},
                   "wall_reward": wall_reward, "trap_reward": trap_reward}
        for what, v in rewards.items():
            try:
                ok = math.isfinite(float(v)) and abs(float(v)) <= float(np.finfo(np.float32).max)
            except (TypeError, ValueError):
                ok = False
            if not ok:  # the engine computes in float32: a larger number would become inf
                raise ValueError(f"{what} must be a finite number, got {v!r} (at most 3.4e38 "
                                 "in size: the engine computes in float32)")
            if float(v) != 0 and abs(float(v)) < float(np.finfo(np.float32).tiny):
                raise ValueError(f"{what} {v!r} would flush to zero in float32: give 0 or at "
                                 "least 1.2e-38 in size")
        if relocate_every is not None:
            if isinstance(relocate_every, bool) or not isinstance(relocate_every, (int, np.integer)) \
                    or not 1 <= relocate_every <= 2**31 - 1:  # an int32 counter
                raise ValueError(f"relocate_every must be a positive integer up to 2**31 - 1, "
                                 f"got {relocate_every!r}")
            if list(layout.targets) != ["T"] or layout.is_market:
                raise ValueError("a relocating world needs exactly one target 'T' and no other "
                                 "terminal (no 't', no fruits or merchants)")
        self.relocate_every = int(relocate_every) if relocate_every else 0
        self.wall_reward = float(wall_reward)
        self.trap_reward = float(trap_reward)
        self.is_market = layout.is_market
        self.num_actions = 10 if self.is_market else 9
        self.num_cells = self.height * self.width
        self.num_fruit_states = 8 if self.is_market else 1
        self.num_states = self.num_cells * self.num_fruit_states

        # Terminals: the targets present (T before t), then the fruit deliveries present.
        names, rewards = [], []
        tmap = np.full((self.height, self.width), NO_TERMINAL, dtype=np.int32)
        for ch in TARGET_CHARS:
            if ch in layout.targets:
                if not self.relocate_every:
                    tmap[layout.targets[ch]] = len(names)
                names.append("T0" if ch == "T" else "T1")
                rewards.append(float(target_rewards[ch]))
        self.merchant_terminal = np.full(3, NO_TERMINAL, dtype=np.int32)
        for i, fruit in enumerate(FRUITS):
            if layout.fruits[i, 0] >= 0:
                self.merchant_terminal[i] = len(names)
                names.append(fruit)
                rewards.append(fruit_rewards[i])
        self.terminal_names = tuple(names)
        self.terminal_rewards = np.array(rewards, dtype=np.float32)
        self.num_terminals = len(names)
        self.terminal_map = tmap
        self.start = tuple(int(v) for v in layout.start)
        self.initial_target = (np.array(layout.targets["T"], dtype=np.int32)
                               if self.relocate_every else np.array([-1, -1], dtype=np.int32))
        # Relocation candidates (§3.3.3) and each cell's index among them
        self.relocation_cells, self.relocation_index = relocating.candidates(layout.walls,
                                                                             self.start)
        if self.relocate_every and len(self.relocation_cells) < 2:
            raise ValueError("a relocating world needs at least two free cells besides S for the "
                             f"target to move between; this layout has {len(self.relocation_cells)}")
        #: number of competence goals g (§3.4): terminals, or every cell in the relocating world.
        self.num_goals = self.num_cells if self.relocate_every else self.num_terminals
        self._tables = None
        self._optimal = None
        if mechanic is not None and self.relocate_every:
            raise ValueError("give relocate_every or a mechanic, not both")
        if mechanic is not None and not callable(mechanic):
            raise TypeError(f"mechanic must be a callable world -> Mechanic, got {mechanic!r}")
        #: the world's :class:`~jaxim.envs.mechanic.Mechanic` (None: the tables are the world)
        self.mechanic = (relocating.mechanic(self) if self.relocate_every
                         else None if mechanic is None else mechanic(self))
        if self.mechanic is not None and not isinstance(self.mechanic, Mechanic):
            raise TypeError(f"mechanic(world) must return a jaxim.envs.mechanic.Mechanic, got "
                            f"{self.mechanic!r}")
        #: a mechanic given by the caller (not the relocating world's): the engine runs it, the
        #: readable :meth:`step` (and the gym and gymnax views built on it) does not
        self.own_mechanic = mechanic is not None
        if self.own_mechanic and self.mechanic.num_goals is not None:
            self.num_goals = int(self.mechanic.num_goals)

    # ------------------------------------------------------------------ pure functions
    def reset(self, key: jax.Array | None = None) -> EnvState:
        """The world's initial state (agent on S, no fruit, the layout's target). ``key`` is
        accepted for a uniform API; the initial state is deterministic."""
        del key
        return EnvState(pos=jnp.array(self.start, dtype=jnp.int32),
                        fruit=jnp.zeros((), jnp.int32),
                        target=jnp.asarray(self.initial_target),
                        visits=jnp.zeros((), jnp.int32),
                        t=jnp.zeros((), jnp.int32))

    def restart(self, state: EnvState) -> EnvState:
        """A new episode in the same world: the agent back on S with no fruit and ``t = 0``,
        while what persists across episodes (the relocating target and its visit count) stays."""
        return state._replace(pos=jnp.array(self.start, dtype=jnp.int32),
                              fruit=jnp.zeros((), jnp.int32), t=jnp.zeros((), jnp.int32))

    def step(self, state: EnvState, action, key: jax.Array):
        """One step: returns ``(state, reward, terminated, info)``; pure and jit/vmap-able.

        ``key`` (a ``jax.random`` key) is used only for the relocation draw.
        """
        if not isinstance(action, jax.core.Tracer) and np.any(
                (np.asarray(action) < 0) | (np.asarray(action) >= self.num_actions)):
            raise ValueError(f"action must be in [0, {self.num_actions}) in {self.name!r}, got "
                             f"{action!r}")
        action = jnp.asarray(action, jnp.int32)
        moves = jnp.asarray(MOVES)
        move = moves[jnp.clip(action, 0, 8)] * (action != PICK)
        dest = state.pos + move
        inside = jnp.all((dest >= 0) & (dest < jnp.array([self.height, self.width], jnp.int32)))
        dest_c = jnp.clip(dest, 0, jnp.array([self.height - 1, self.width - 1], jnp.int32))
        blocked = ~inside | jnp.asarray(self.layout.walls)[dest_c[0], dest_c[1]]
        pos = jnp.where(blocked, state.pos, dest_c)
        on_trap = jnp.asarray(self.layout.traps)[pos[0], pos[1]]
        reward = jnp.where(blocked, self.wall_reward, jnp.where(on_trap, self.trap_reward, 0.0))

        fruit = state.fruit
        terminal = jnp.asarray(self.terminal_map)[pos[0], pos[1]]
        if self.is_market:
            fruits = jnp.asarray(self.layout.fruits)
            on_fruit = jnp.all(fruits == pos, axis=1)  # [3]
            bits = jnp.array([1, 2, 4], jnp.int32)
            picked = jnp.sum(jnp.where(on_fruit, bits, 0), dtype=jnp.int32)
            fruit = jnp.where(action == PICK, fruit | picked, fruit)
            at_merchant = jnp.all(jnp.asarray(self.layout.merchants) == pos, axis=1)
            delivers = at_merchant & ((fruit & bits) > 0)
            m_term = jnp.max(jnp.where(delivers, jnp.asarray(self.merchant_terminal), -1))
            terminal = jnp.maximum(terminal, m_term)
        goal = terminal
        visits, target, relocated = state.visits, state.target, jnp.zeros((), bool)
        if self.relocate_every:
            hit = jnp.all(pos == state.target)
            terminal = jnp.where(hit, jnp.int32(0), jnp.int32(NO_TERMINAL))
            goal = jnp.where(hit, state.target[0] * self.width + state.target[1], NO_TERMINAL)
            u = jax.random.uniform(key, dtype=jnp.float32)
            visits, target, relocated = self.visit_target(state.visits, state.target, hit, u)
        terminated = terminal >= 0
        reward = reward + jnp.where(
            terminated, jnp.asarray(self.terminal_rewards)[jnp.maximum(terminal, 0)], 0.0)
        new_state = EnvState(pos=pos, fruit=fruit, target=target, visits=visits, t=state.t + 1)
        return new_state, reward, terminated, StepInfo(terminal, goal, relocated)

    def visit_target(self, visits, target, hit, u):
        """Relocation rule of §3.3.3, shared by :meth:`step` and the engine's table step.

        Counts a visit when ``hit``; after ``relocate_every`` visits moves ``target`` (int [2]) to
        a cell drawn uniformly, by the uniform number ``u`` in [0, 1), among the free cells other
        than S and the current target. Returns ``(visits, target, relocated)``.
        """
        return relocating.visit_target(self.relocation_cells, self.relocation_index, self.width,
                                       self.relocate_every, visits, target, hit, u)

    # ------------------------------------------------------------------ tabular view
    def state_index(self, state: EnvState) -> jax.Array:
        """Flat state index: ``(x * W + y) * 8 + fruit`` in the market (the 5-D state
        (x, y, apple, orange, banana) of §3.5), ``x * W + y`` elsewhere."""
        cell = state.pos[..., 0] * self.width + state.pos[..., 1]
        if self.is_market:
            return cell * 8 + state.fruit
        return cell

    def state_from_index(self, index) -> EnvState:
        """The inverse of :meth:`state_index` (the persistent world part at its reset value)."""
        index = jnp.asarray(index, jnp.int32)
        fruit = index % 8 if self.is_market else jnp.zeros_like(index)
        cell = index // self.num_fruit_states
        pos = jnp.stack([cell // self.width, cell % self.width], axis=-1)
        shape = index.shape
        return EnvState(pos=pos, fruit=fruit,
                        target=jnp.broadcast_to(jnp.asarray(self.initial_target), shape + (2,)),
                        visits=jnp.zeros(shape, jnp.int32), t=jnp.zeros(shape, jnp.int32))

    @property
    def start_index(self) -> int:
        """Flat index of the start state."""
        return (self.start[0] * self.width + self.start[1]) * self.num_fruit_states

    def tables(self):
        """Transition tables ``(next_state, reward, terminal)``, each ``[num_states, num_actions]``,
        evaluated once from :meth:`step` over every (state, action). In the relocating world they
        hold the moves only (no target); the engine adds the moving target through
        :meth:`visit_target`."""
        if self._tables is None:
            s = np.repeat(np.arange(self.num_states), self.num_actions)
            a = np.tile(np.arange(self.num_actions), self.num_states)
            no_target = self.state_from_index(jnp.asarray(s))._replace(
                target=jnp.full((s.size, 2), -1, jnp.int32))
            keys = jnp.zeros((s.size, 2), jnp.uint32)  # relocation is never drawn without target
            out_state, r, _, info = jax.jit(jax.vmap(self.step))(no_target, jnp.asarray(a), keys)
            shape = (self.num_states, self.num_actions)
            nxt = np.asarray(self.state_index(out_state)).reshape(shape).astype(np.int32)
            rew = np.asarray(r).reshape(shape).astype(np.float32)
            term = np.asarray(info.terminal).reshape(shape).astype(np.int32)
            self._tables = (nxt, rew, term)
        return self._tables

    @property
    def optimal_steps(self) -> np.ndarray:
        """BFS optimum ``p*_g`` (§3.4): fewest actions from S that end in goal g, over the real
        state space (pick included; other terminals absorbing). Shape ``[num_goals]``; in the
        relocating world the goal is the target's cell, so this is the distance from S to every
        cell (0 for S and walls, which are never targets)."""
        if self._optimal is None:
            nxt, _, term = self.tables()
            if self.own_mechanic and self.mechanic.optimal_steps is not None:
                self._optimal = np.asarray(self.mechanic.optimal_steps, np.int32)
            elif self.relocate_every:
                d = reachable_cells(self.layout.walls, self.start)
                self._optimal = np.maximum(d, 0).reshape(-1).astype(np.int32)
            else:
                self._optimal = _bfs_goal_steps(nxt, term, self.start_index, self.num_terminals)
        return self._optimal

    def optimal_steps_by_name(self) -> dict:
        """``{terminal name: optimal steps}``; in the relocating world for the initial target."""
        opt = self.optimal_steps
        if self.relocate_every:
            t = self.initial_target
            return {"T0": int(opt[t[0] * self.width + t[1]])}
        return {n: int(opt[i]) for i, n in enumerate(self.terminal_names)}

    def __repr__(self):
        return (f"GridWorld({self.name!r}, {self.height}x{self.width}, states={self.num_states}, "
                f"actions={self.num_actions}, terminals={dict(zip(self.terminal_names, self.terminal_rewards.tolist()))}"
                + (f", relocate_every={self.relocate_every}" if self.relocate_every else "") + ")")

    @property
    def content_key(self) -> tuple:
        """Everything that defines the world's dynamics, as a hashable tuple: equal worlds (two
        ``make("market")`` calls, say) share compiled functions and cached results through it."""
        key = (self.layout.text, tuple(self.terminal_rewards.tolist()), self.relocate_every,
               self.wall_reward, self.trap_reward, tuple(self.layout.fruits.ravel().tolist()))
        return key + (tuple(self.mechanic.key),) if self.own_mechanic else key

    @property
    def loop_key(self) -> tuple:
        """What the engine's compiled loop depends on: for a world with no mechanic, only its
        shape (states, actions, goals), since its table, optimal steps and start reach the
        loop as values (jaxim.engine.loop.WorldValues), so that the sampled layouts of a
        world share one compile; for a world with a mechanic, its whole content (a mechanic's
        step may read the layout)."""
        if self.mechanic is not None:
            return ("content",) + self.content_key
        return ("shape", self.num_states, self.num_actions, len(self.optimal_steps))

    @property
    def action_names(self) -> tuple:
        """Names of the actions, by action id (Fig 3.2's king moves, then pick)."""
        return ACTION_NAMES[: self.num_actions]


def _bfs_goal_steps(nxt: np.ndarray, term: np.ndarray, start: int, num_goals: int) -> np.ndarray:
    """Fewest actions from ``start`` to a transition into each goal; terminal transitions are not
    expanded (terminals absorb). -1 where a goal cannot be reached."""
    n_states, _ = nxt.shape
    depth = -np.ones(n_states, dtype=np.int64)
    best = -np.ones(num_goals, dtype=np.int64)
    depth[start] = 0
    queue = deque([start])
    while queue:
        s = queue.popleft()
        for a in range(nxt.shape[1]):
            g = term[s, a]
            if g >= 0:
                if best[g] < 0:
                    best[g] = depth[s] + 1
                continue
            n = nxt[s, a]
            if depth[n] < 0:
                depth[n] = depth[s] + 1
                queue.append(n)
    return best.astype(np.int32)
