"""jaxim's worlds as gymnax environments (optional extra ``gymnax``).

``env, params = jaxim.gymnax.make("market")`` gives a
``gymnax.environments.environment.Environment`` whose ``reset(key, params) -> (obs, state)`` and
``step(key, state, action, params) -> (obs, state, reward, terminated, truncated, info)`` are
the gymnax 1.x API, so a gymnax or PureJaxRL training loop runs on it unchanged.

* The transition is :meth:`jaxim.GridWorld.step` itself (the rules exist once); what
  :class:`EnvParams` makes traceable -- terminal, wall and trap rewards, the horizon
  ``max_steps_in_episode`` and the relocation period -- is applied around it, so ``vmap`` runs
  over params as well as keys.
* ``step`` resets automatically when an episode terminates or reaches
  ``max_steps_in_episode``: the next episode starts on S with no fruit in the **same world** (in
  the relocating world the target and its visit count persist, as for the thesis's agents,
  §3.3.3, and as :meth:`GridWorld.restart`); ``info["final_observation"]`` is the observation the
  finished episode ended in. ``reset`` starts a new world.
* Observations are the flat state index of :meth:`GridWorld.state_index`
  (``Discrete(num_states)``; the relocating target is not observed, as in the thesis) or, with
  ``observation="onehot"``, its one-hot vector (a ``Box``, for network agents and
  ``FlattenObservationWrapper``). Actions are ``Discrete(num_actions)``.
* Out-of-range actions: a concrete action (a Python or NumPy int, an eager array) raises
  ``ValueError`` before anything runs. Inside ``jit`` an action is a tracer; then
  ``info["invalid_action"]`` flags it, and ``make(..., check_actions=True)`` adds a
  ``checkify.check``: wrap the call as ``checkify.checkify(env.step)`` and ``err.throw()``
  raises ``action 42 is out of range ...``.
"""

from __future__ import annotations

from functools import partial

import jax
import jax.numpy as jnp
import numpy as np

try:
    from flax import struct
    from gymnax.environments import environment, spaces
except ImportError as err:  # pragma: no cover - exercised only without the extra
    raise ImportError("jaxim.gymnax needs the gymnax package (gymnax>=1.1): "
                      "pip install 'jaxim[gymnax]'") from err
from jax.experimental import checkify

from . import thesis
from .envs import LEGEND, NAMES, GridWorld
from .envs import EnvState as WorldState
from .envs import make as make_world
from .envs import make_from_layout
from .envs.layouts import PICK

OBSERVATIONS = ("index", "onehot")


@struct.dataclass
class EnvState(environment.EnvState):
    """gymnax state: ``time`` (steps this episode) plus :class:`jaxim.envs.EnvState`'s
    ``pos`` (int32 [2]), ``fruit`` bits, relocating ``target`` (int32 [2]) and ``visits``."""

    pos: jax.Array
    fruit: jax.Array
    target: jax.Array
    visits: jax.Array


@struct.dataclass(kw_only=True)
class EnvParams(environment.EnvParams):
    """What a world's dynamics take as traced numbers (``vmap`` over them works):
    ``terminal_rewards`` float32 ``[num_terminals]`` (in ``GridWorld.terminal_names`` order),
    ``wall_reward``, ``trap_reward``, ``max_steps_in_episode`` (the horizon) and
    ``relocate_every`` (the relocating world's period, a positive integer; ignored elsewhere)."""

    terminal_rewards: jax.Array
    wall_reward: float = -1.0
    trap_reward: float = -1.0
    relocate_every: int = 0
    max_steps_in_episode: int = thesis.HORIZON


class GridEnv(environment.Environment):
    """A :class:`jaxim.GridWorld` as a gymnax environment. Build with :func:`make`."""

    def __init__(self, world: GridWorld, max_steps_in_episode: int = thesis.HORIZON,
                 observation: str = "index", check_actions: bool = False):
        if not isinstance(world, GridWorld):
            raise TypeError(f"world must be a jaxim GridWorld, got {type(world).__name__}")
        if world.own_mechanic:
            raise ValueError(f"world {world.name!r} has a mechanic of its own, which only the "
                             "engine runs (GridWorld.step does not); the gymnax view takes the "
                             "thesis's worlds and layouts without one")
        if observation not in OBSERVATIONS:
            raise ValueError(f"observation must be one of {OBSERVATIONS}, got {observation!r}")
        if isinstance(max_steps_in_episode, bool) or not isinstance(
                max_steps_in_episode, (int, np.integer)) or max_steps_in_episode < 1:
            raise ValueError("max_steps_in_episode must be a positive integer, got "
                             f"{max_steps_in_episode!r}")
        self.world = world
        self.horizon = int(max_steps_in_episode)
        self.observation = observation
        self.check_actions = bool(check_actions)

    # ------------------------------------------------------------------ description
    def __repr__(self) -> str:
        return (f"GridEnv({self.world.name!r}, {self.world.num_states} states, "
                f"{self.num_actions} actions, horizon {self.horizon}, "
                f"observation={self.observation!r})")

    @property
    def name(self) -> str:
        return f"jaxim/{self.world.name}"

    @property
    def num_actions(self) -> int:
        return self.world.num_actions

    @property
    def default_params(self) -> EnvParams:
        w = self.world
        return EnvParams(terminal_rewards=jnp.asarray(w.terminal_rewards, jnp.float32),
                         wall_reward=w.wall_reward, trap_reward=w.trap_reward,
                         relocate_every=w.relocate_every, max_steps_in_episode=self.horizon)

    def action_space(self, params: EnvParams | None = None) -> spaces.Discrete:
        return spaces.Discrete(self.world.num_actions)

    def observation_space(self, params: EnvParams | None = None):
        n = self.world.num_states
        if self.observation == "onehot":
            return spaces.Box(0.0, 1.0, (n,), jnp.float32)
        return spaces.Discrete(n)

    # ------------------------------------------------------------------ the pure functions
    def observe(self, key, state: EnvState, action=None, params=None) -> jax.Array:
        index = self.world.state_index(self._world_state(state))
        if self.observation == "onehot":
            return jax.nn.one_hot(index, self.world.num_states, dtype=jnp.float32)
        return index

    def reset_env(self, key: jax.Array, params: EnvParams):
        s = self.world.reset()
        state = EnvState(time=jnp.zeros((), jnp.int32), pos=s.pos, fruit=s.fruit,
                         target=s.target, visits=s.visits)
        return self.observe(key, state, None, params), state

    def step_env(self, key: jax.Array, state: EnvState, action, params: EnvParams):
        """One transition of :meth:`GridWorld.step`, rewards and relocation period from
        ``params``; no reset, no time limit."""
        w = self.world
        action = jnp.asarray(action, jnp.int32)
        invalid = (action < 0) | (action >= w.num_actions)
        if self.check_actions:
            checkify.check(~invalid, f"action {{a}} is out of range for {w.name!r}; allowed: "
                           f"0..{w.num_actions - 1} ({', '.join(w.action_names)})", a=action)
        # Relocation period as a traced number: GridWorld.visit_target moves the target once
        # visits reach its static relocate_every, so shifting the count by the difference moves
        # it after params.relocate_every visits instead (the rule of §3.3.3 stays in one place).
        shift = jnp.asarray(w.relocate_every - params.relocate_every, jnp.int32) \
            if w.relocate_every else jnp.zeros((), jnp.int32)
        before = self._world_state(state)._replace(visits=state.visits + shift)
        after, _, terminated, info = w.step(before, action, key)
        visits = jnp.where(info.relocated, 0, after.visits - shift)
        # The rewards of GridWorld.step (§3.1, §3.3.2), with params' values: a bump costs
        # wall_reward, else ending on a trap trap_reward, plus the reached terminal's reward.
        # A bump is a move that left the agent where it was (or, on an unreachable wall cell,
        # staying there: GridWorld.step blocks a destination that is a wall).
        walls = jnp.asarray(w.layout.walls)
        moved = (jnp.clip(action, 0, 8) != 0) & (action != PICK)
        blocked = jnp.all(after.pos == state.pos) & (moved | walls[state.pos[0], state.pos[1]])
        on_trap = jnp.asarray(w.layout.traps)[after.pos[0], after.pos[1]]
        reward = jnp.where(blocked, params.wall_reward,
                           jnp.where(on_trap, params.trap_reward, 0.0))
        if w.num_terminals:
            reward = reward + jnp.where(
                terminated, params.terminal_rewards[jnp.maximum(info.terminal, 0)], 0.0)
        new = EnvState(time=state.time + 1, pos=after.pos, fruit=after.fruit,
                       target=after.target, visits=visits)
        out = {"terminal": info.terminal, "goal": info.goal, "relocated": info.relocated,
               "invalid_action": invalid}
        return (self.observe(key, new, action, params), new, reward.astype(jnp.float32),
                terminated, out)

    def is_terminated(self, state: EnvState, params: EnvParams | None = None) -> jax.Array:
        """Whether ``state`` is one an episode ends in (gymnax's legacy ``is_terminal`` and
        ``discount`` read it): on a terminal cell; in the market on a merchant's cell holding
        that merchant's fruit; in the relocating world on the target's current cell (so the
        state a relocating visit leaves, whose target has already moved, reads as not terminal:
        ``step``'s ``terminated`` is the flag to use there). The time limit is
        :meth:`is_truncated`'s. ``step`` returns the next episode's start after a terminal, so
        this is for states of :meth:`step_env`."""
        w = self.world
        pos = state.pos
        if w.relocate_every:
            return jnp.all(pos == state.target)
        terminal = jnp.asarray(w.terminal_map)[pos[0], pos[1]] >= 0
        if w.is_market:
            at_merchant = jnp.all(jnp.asarray(w.layout.merchants) == pos, axis=1)
            held = (state.fruit & jnp.array([1, 2, 4], jnp.int32)) > 0
            terminal = terminal | jnp.any(at_merchant & held)
        return terminal

    def step(self, key: jax.Array, state: EnvState, action, params: EnvParams | None = None):
        """gymnax's ``step``: a transition, then a new episode in the same world when it
        terminated or reached ``max_steps_in_episode``. A concrete out-of-range action raises
        ``ValueError`` here."""
        self.check_params(params)
        if not isinstance(action, jax.core.Tracer):
            a = np.asarray(action)
            if a.dtype.kind not in "biuf":
                raise ValueError(
                    f"action {action!r} is not a number; {self.world.name!r} takes integers "
                    f"0..{self.world.num_actions - 1}, in this order: "
                    f"{', '.join(self.world.action_names)} (so the index of a name in "
                    "env.world.action_names)")
            bad = (a < 0) | (a >= self.world.num_actions) | (a != np.round(a))
            if np.any(bad):
                raise ValueError(
                    f"action {a[bad].ravel()[0].item()!r} is out of range for {self.world.name!r}; "
                    f"allowed: integers 0..{self.world.num_actions - 1} "
                    f"({', '.join(self.world.action_names)})")
        return self._step(key, state, action, params)

    def reset(self, key: jax.Array, params: EnvParams | None = None):
        """gymnax's ``reset``, after :meth:`check_params`."""
        self.check_params(params)
        return super().reset(key, params)

    def check_params(self, params: EnvParams | None) -> None:
        """Raise ``ValueError`` for concrete :class:`EnvParams` this world cannot run (traced
        ones, as under ``vmap`` over params, are the caller's to get right): terminal rewards
        one finite float32 per terminal, finite wall and trap rewards, a horizon and a
        relocation period that are positive int32s."""
        if params is None or any(isinstance(leaf, jax.core.Tracer)
                                 for leaf in jax.tree.leaves(params)):
            return
        w = self.world
        rewards = np.asarray(params.terminal_rewards)
        if rewards.shape != (w.num_terminals,):
            raise ValueError(f"terminal_rewards has shape {rewards.shape}; {w.name!r} has "
                             f"{w.num_terminals} terminals ({', '.join(w.terminal_names)}): "
                             f"give shape ({w.num_terminals},)")
        for name in ("terminal_rewards", "wall_reward", "trap_reward"):
            v = np.asarray(getattr(params, name), np.float64)
            if not (np.isfinite(v) & (np.abs(v) <= np.finfo(np.float32).max)).all():
                raise ValueError(f"{name} must be finite numbers within +-3.4e38 (float32), "
                                 f"got {getattr(params, name)!r}")
        for name, used in (("max_steps_in_episode", True), ("relocate_every",
                                                            bool(w.relocate_every))):
            v = np.asarray(getattr(params, name))
            if used and (v.shape != () or v.dtype.kind not in "iu" or not 1 <= int(v) < 2**31):
                raise ValueError(f"{name} must be a positive integer (int32), got "
                                 f"{getattr(params, name)!r}")

    @partial(jax.jit, static_argnames=("self",))
    def _step(self, key, state, action, params=None):
        if params is None:
            params = self.default_params
        key_step, key_reset = jax.random.split(key)
        obs_st, state_st, reward, terminated, info = self.step_env(key_step, state, action,
                                                                   params)
        truncated = self.is_truncated(state_st, params)
        done = terminated | truncated
        w = self.world
        restarted = state_st.replace(time=jnp.zeros_like(state_st.time),
                                     pos=jnp.asarray(w.start, jnp.int32),
                                     fruit=jnp.zeros_like(state_st.fruit))
        state = jax.tree.map(lambda r, s: jax.lax.select(done, r, s), restarted, state_st)
        obs = jax.lax.select(done, self.observe(key_reset, restarted, None, params), obs_st)
        info = {**info, "terminated": terminated, "truncated": truncated,
                "final_observation": obs_st}
        return obs, state, reward, terminated, truncated, info

    def _world_state(self, state: EnvState) -> WorldState:
        return WorldState(pos=state.pos, fruit=state.fruit, target=state.target,
                          visits=state.visits, t=state.time)


def make(name_or_layout: str | GridWorld = "gridworld", *,
         max_steps_in_episode: int = thesis.HORIZON, observation: str = "index",
         check_actions: bool = False, **world_kwargs):
    """``(env, params)`` for one of jaxim's worlds: a name (``gridworld``, ``two-goals``,
    ``traps``, ``relocating``, ``market``), a layout text (legend in
    :mod:`jaxim.envs.layouts`) or a :class:`GridWorld`. ``world_kwargs`` go to the world
    (``target_rewards``, ``relocate_every``, ...); ``params`` is ``env.default_params``.
    """
    if isinstance(name_or_layout, GridWorld):
        if world_kwargs:
            raise ValueError(f"world keywords {sorted(world_kwargs)} need a name or a layout, "
                             "not a built GridWorld")
        world = name_or_layout
    elif not isinstance(name_or_layout, str):
        raise TypeError(f"make() takes a world name, a layout text or a GridWorld, got "
                        f"{type(name_or_layout).__name__}")
    elif name_or_layout in NAMES:
        world = make_world(name_or_layout, **world_kwargs)
    elif set(name_or_layout) <= set(LEGEND) | set(" \n\t") and "S" in name_or_layout:
        world = make_from_layout(name_or_layout, **world_kwargs)
    else:
        raise ValueError(f"unknown world {name_or_layout!r}; valid names: {', '.join(NAMES)}, "
                         "or a layout text with one 'S' (characters: "
                         f"{''.join(LEGEND)})")
    env = GridEnv(world, max_steps_in_episode, observation, check_actions)
    return env, env.default_params


__all__ = ["EnvParams", "EnvState", "GridEnv", "OBSERVATIONS", "make"]
