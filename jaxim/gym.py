"""A Gymnasium adapter for any jaxim world (optional: ``pip install "jaxim[gym]"``).

:class:`JaximEnv` wraps a :class:`~jaxim.envs.grid.GridWorld` as a ``gymnasium.Env`` so that
off-the-shelf agents, wrappers and vector environments can run on the thesis's worlds. It steps
the world's own pure :meth:`~jaxim.envs.grid.GridWorld.step` (jitted once per world), so the
dynamics are exactly the ones the batched engine learns on.

* ``observation_space = Discrete(world.num_states)``: the flat state index
  (:meth:`~jaxim.envs.grid.GridWorld.state_index`; in the market it includes the fruit bits).
* ``action_space = Discrete(world.num_actions)``: the king moves (+ pick in the market).
* ``step`` returns ``(obs, reward, terminated, truncated, info)``; ``truncated`` is True when the
  episode reaches ``horizon`` steps without a terminal (the thesis's time-out, §3.2).
* ``info``: ``terminal`` (the terminal's name from ``world.terminal_names``, e.g. ``"T0"`` or
  ``"banana"``, or None), ``goal`` (the competence goal id, -1 for none), ``relocated`` (the
  target moved on this step), ``steps`` (steps so far this episode), ``target`` (the relocating
  target's cell ``(x, y)``, None in other worlds) and ``fruit`` (the held fruit bits).

Randomness and episodes:

* ``reset(seed=s)`` sets the env's JAX key to :func:`key_for_seed` ``(s)`` and starts a **new
  world** (the layout's target, no visits). Every step splits the key once,
  ``key, sub = jax.random.split(key)``, and hands ``sub`` to ``world.step``, so a seed fixes the
  whole trajectory, relocations included, for a given sequence of actions.
* ``reset()`` without a seed starts a new **episode in the same world**: in the relocating world
  (§3.3.3) the current target and its visit count persist across episodes, as they do for the
  thesis's agents (``world.restart``); the key stream continues. Pass
  ``options={"new_world": True}`` to start a fresh world without reseeding. In the other worlds
  nothing persists, so the two are the same.

``register_envs()`` registers ``"jaxim/<name>-v0"`` for every world of :func:`jaxim.make` with
``gymnasium.register`` (it is never called on import).

>>> from jaxim.gym import JaximEnv
>>> env = JaximEnv("gridworld", horizon=200)
>>> obs, info = env.reset(seed=0)
>>> obs == env.world.start_index, info["terminal"]
(True, None)
"""

from __future__ import annotations

try:
    import gymnasium
    from gymnasium import spaces
except ImportError as err:  # pragma: no cover - exercised by tests/test_gym.py with a fake import
    raise ImportError(
        'jaxim.gym needs gymnasium, which is optional: pip install "jaxim[gym]" '
        '(or pip install gymnasium)') from err

from typing import Any

import jax
import numpy as np

from .envs.grid import NO_TERMINAL, GridWorld
from .envs.registry import NAMES, make

__all__ = ["JaximEnv", "ENV_IDS", "env_id", "key_for_seed", "register_envs"]


def env_id(name: str) -> str:
    """The Gymnasium id of a world name, e.g. ``"two-goals"`` -> ``"jaxim/two-goals-v0"``."""
    return f"jaxim/{name}-v0"


#: The Gymnasium ids :func:`register_envs` registers, one per world of :func:`jaxim.make`.
ENV_IDS = tuple(env_id(name) for name in NAMES)


def key_for_seed(seed: int) -> jax.Array:
    """The JAX key ``reset(seed=seed)`` gives the env: ``jax.random.key`` of a 32-bit word drawn
    from ``numpy.random.SeedSequence(seed)``, so any non-negative int seed (Gymnasium allows
    big ones) gives a well-mixed key."""
    word = np.random.SeedSequence(int(seed)).generate_state(1, np.uint32)[0]
    return jax.random.key(int(word))


# ---------------------------------------------------------------- jitted functions, per world
_FNS: dict = {}


def _functions(world: GridWorld):
    """``(reset, restart, step)`` jitted for this world's content (equal worlds share them)."""
    key = world.content_key
    fns = _FNS.get(key)
    if fns is None:
        def view(state, terminal, goal, relocated):  # what the host needs after a call
            return (world.state_index(state), terminal, goal, relocated, state.t, state.target,
                    state.fruit)

        def reset():
            state = world.reset()
            return state, view(state, NO_TERMINAL, NO_TERMINAL, False)

        def restart(state):
            state = world.restart(state)
            return state, view(state, NO_TERMINAL, NO_TERMINAL, False)

        def step(state, action, rng):
            rng, sub = jax.random.split(rng)
            state, reward, terminated, info = world.step(state, action, sub)
            return rng, state, reward, terminated, view(state, info.terminal, info.goal,
                                                        info.relocated)

        fns = (jax.jit(reset), jax.jit(restart), jax.jit(step))
        _FNS[key] = fns
    return fns


class JaximEnv(gymnasium.Env):
    """A jaxim world as a ``gymnasium.Env`` (see the module docstring for the episode rules).

    Args:
      world: a :class:`~jaxim.envs.grid.GridWorld` or a name for :func:`jaxim.make`
        (``gridworld``, ``two-goals``, ``traps``, ``relocating``, ``market``).
      horizon: steps before a time-out (``truncated``); the thesis uses 5000.
      render_mode: None or ``"ansi"`` (``render()`` returns the layout as text, the agent ``@``).
      **world_kwargs: with a name, keyword overrides for :func:`jaxim.make`, e.g.
        ``relocate_every=1``.
    """

    metadata = {"render_modes": ["ansi"], "render_fps": 4}

    def __init__(self, world: GridWorld | str = "gridworld", horizon: int = 5000,
                 render_mode: str | None = None, **world_kwargs):
        if isinstance(world, str):
            world = make(world, **world_kwargs)
        elif world_kwargs:
            raise TypeError("keyword overrides only apply to a world given by name; got a "
                            f"GridWorld and {sorted(world_kwargs)}")
        if not isinstance(world, GridWorld):
            raise TypeError(f"world must be a GridWorld or a world name, got {type(world).__name__}")
        if isinstance(horizon, bool) or not isinstance(horizon, (int, np.integer)) or horizon < 1:
            raise ValueError(f"horizon must be a positive integer, got {horizon!r}")
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be None or one of {self.metadata['render_modes']},"
                             f" got {render_mode!r}")
        self.world = world
        self.horizon = int(horizon)
        self.render_mode = render_mode
        self.observation_space = spaces.Discrete(world.num_states)
        self.action_space = spaces.Discrete(world.num_actions)
        self._reset_fn, self._restart_fn, self._step_fn = _functions(world)
        self._key = None
        self._state = None
        self._done = False

    # ------------------------------------------------------------ Gymnasium API
    def reset(self, *, seed: int | None = None, options: dict | None = None):
        """Start an episode; returns ``(obs, info)``.

        With ``seed`` (or ``options={"new_world": True}``, or on the first call) the world starts
        afresh; otherwise a new episode in the same world (the relocating target persists).
        """
        super().reset(seed=seed)
        options = options or {}
        unknown = set(options) - {"new_world"}
        if unknown:
            raise ValueError(f"unknown reset options {sorted(unknown)}; allowed: 'new_world'")
        if seed is not None:
            self._key = key_for_seed(seed)
        elif self._key is None:  # unseeded first reset: draw from Gymnasium's generator
            self._key = key_for_seed(int(self.np_random.integers(2**63)))
        if seed is not None or options.get("new_world", False) or self._state is None:
            self._state, view = self._reset_fn()
        else:
            self._state, view = self._restart_fn(self._state)
        self._done = False
        return self._unpack(view)

    def step(self, action):
        """One step of the world; returns ``(obs, reward, terminated, truncated, info)``."""
        if self._state is None:
            raise RuntimeError("call reset() before step()")
        if self._done:
            raise RuntimeError("the episode has ended (terminated or truncated); call reset()")
        if not self.action_space.contains(action):
            raise ValueError(f"action {action!r} is not in {self.action_space} "
                             f"(actions: {', '.join(self.world.action_names)})")
        self._key, self._state, reward, terminated, view = self._step_fn(
            self._state, np.int32(action), self._key)
        reward, terminated = jax.device_get((reward, terminated))
        obs, info = self._unpack(view)
        terminated = bool(terminated)
        truncated = (not terminated) and info["steps"] >= self.horizon
        self._done = terminated or truncated
        return obs, float(reward), terminated, truncated, info

    def render(self):
        """``"ansi"``: the layout as text with the agent as ``@`` (the relocating target drawn
        where it is now) and a status line; None without a render mode."""
        if self.render_mode is None:
            gymnasium.logger.warn("render() called without a render_mode; "
                                  "pass render_mode='ansi' to JaximEnv")
            return None
        return self.ansi()

    def ansi(self) -> str:
        """The current state as text (see :meth:`render`)."""
        if self._state is None:
            raise RuntimeError("call reset() before rendering")
        w = self.world
        pos, target, fruit, t = (np.asarray(v) for v in jax.device_get(
            (self._state.pos, self._state.target, self._state.fruit, self._state.t)))
        grid = [list(row) for row in w.layout.rows]
        if w.relocate_every:
            for row in grid:
                for y, c in enumerate(row):
                    if c == "T":
                        row[y] = "."
            grid[int(target[0])][int(target[1])] = "T"
        grid[int(pos[0])][int(pos[1])] = "@"
        status = f"step {int(t)}/{self.horizon}"
        if w.is_market:
            held = [n for i, n in enumerate(("apple", "orange", "banana")) if int(fruit) >> i & 1]
            status += f", holding: {', '.join(held) or 'nothing'}"
        if w.relocate_every:
            status += f", target at {tuple(int(v) for v in target)}"
        return "\n".join("".join(row) for row in grid) + "\n" + status + "\n"

    # ------------------------------------------------------------ helpers
    @property
    def key(self) -> jax.Array | None:
        """The JAX key the next step splits (None before the first reset)."""
        return self._key

    @property
    def state(self):
        """The world's current :class:`~jaxim.envs.grid.EnvState` (None before reset)."""
        return self._state

    def _unpack(self, view) -> tuple[int, dict[str, Any]]:
        obs, terminal, goal, relocated, t, target, fruit = jax.device_get(view)
        terminal = int(terminal)
        return int(obs), {
            "terminal": self.world.terminal_names[terminal] if terminal >= 0 else None,
            "goal": int(goal),
            "relocated": bool(relocated),
            "steps": int(t),
            "target": tuple(int(v) for v in target) if self.world.relocate_every else None,
            "fruit": int(fruit),
        }

    def __repr__(self):
        return f"JaximEnv({self.world!r}, horizon={self.horizon})"


def register_envs() -> tuple:
    """Register ``"jaxim/<name>-v0"`` (``gridworld``, ``two-goals``, ``traps``, ``relocating``,
    ``market``) with ``gymnasium.register``; ``gymnasium.make(id)`` then builds a
    :class:`JaximEnv` (keywords such as ``horizon=200``, ``render_mode="ansi"`` or
    ``relocate_every=1`` go through ``gymnasium.make``). Safe to call twice (ids already
    registered are left alone). Returns the ids."""
    for name in NAMES:
        gid = env_id(name)
        if gid in gymnasium.registry:
            continue
        gymnasium.register(id=gid, entry_point="jaxim.gym:JaximEnv",
                           kwargs={"world": name})
    return ENV_IDS
