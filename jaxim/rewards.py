"""The thesis's intrinsic rewards for any JAX agent: pure functions and a gymnax wrapper.

The tabular engine adds its intrinsic reward inside its own loop; this module gives the same
rewards to a user's jitted loop (a PureJaxRL PPO, a DQN, a tabular learner):

* :func:`init` builds one agent's :class:`RewardState`: the goals' optima ``p*_g``, the
  constants ``c``, ``band`` and ``beta`` as traced numbers (so ``vmap`` runs over them), CPM's
  window of the last theta misachievements per goal, and the count bonus's visit counts.
* :func:`im`, :func:`cm`, :func:`cpm` and :func:`count` are ``(reward_state, transition) ->
  (reward_state, r_i)``, pure and jittable, one :class:`Transition` at a time (``vmap`` them for
  a batch of agents). The formulas are those of :mod:`jaxim.agents.intrinsic` (Alg. 4-6 and the
  count bonus), reused, not rewritten; misachievement is ``l_g = |p*_g - p_g|`` with ``p_g`` the
  actions taken this episode, the one entering g included (docs/design.md §3.5), and r_i is
  given only on the step that reaches a goal (the count bonus on every step).
* :class:`IntrinsicWrapper` wraps any gymnax environment with discrete goals: the user says how
  to read a :class:`Transition` from a step (which goal was reached, or -1, and the episode's
  step count); ``step`` returns ``r_e + r_i`` (§3.4: "the sum r = r_e + r_i") and puts ``r_e``
  and ``r_i`` in ``info``. The reward state lives in the wrapper's state, so ``vmap`` over
  agents works. For jaxim's own worlds (:func:`jaxim.gymnax.make`) :func:`wrap` reads it all.

Every rule matches the engine's intrinsic rewards (tests/test_rewards.py replays the engine's
episodes through these functions and compares with its ``Results.intrinsic``).
"""

from __future__ import annotations

from typing import Any, Callable, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from . import thesis
from .agents import intrinsic
from .engine.spec import float32_finite


class Transition(NamedTuple):
    """What an intrinsic reward reads from one environment step: ``goal`` the competence goal
    reached (int, -1 for none), ``steps`` ``p_g``, the actions taken this episode including this
    one, and ``state`` the index of the state entered (the count bonus's ``s'``; -1 or None
    where unknown: None is an empty pytree, so a ``Transition`` without it scans and vmaps)."""

    goal: Any
    steps: Any
    state: Any = None


class RewardState(NamedTuple):
    """One agent's intrinsic-reward state (a pytree; stack it to ``vmap`` over agents).

    optimal: ``p*_g`` float32 ``[G]``; c, band, beta: float32 scalars (§3.4's c, the ranged
    band, the count scale); hist: float32 ``[G, theta]`` the last theta misachievements of each
    goal (a ring); hist_n: int32 ``[G]`` visits to each goal so far; visits: int32 ``[S]``
    arrivals at each state so far (``S = 0`` unless :func:`init` was given ``num_states``)."""

    optimal: jax.Array
    c: jax.Array
    band: jax.Array
    beta: jax.Array
    hist: jax.Array
    hist_n: jax.Array
    visits: jax.Array


def init(optimal_steps, *, c=thesis.C, theta: int = thesis.THETA, band=0.0, beta=0.1,
         num_states: int = 0) -> RewardState:
    """A fresh :class:`RewardState`. ``optimal_steps``: ``p*_g`` per goal (for a jaxim world
    ``world.optimal_steps``); ``theta``: CPM's window (thesis §3.4.3); ``num_states``: the
    number of state indices, needed only by :func:`count`. ``c``, ``band`` and ``beta`` may be
    traced (``vmap(lambda c: init(p, c=c))(cs)`` gives one state per agent)."""
    opt = np.asarray(optimal_steps) if not isinstance(optimal_steps, jax.core.Tracer) else None
    if opt is not None and (opt.ndim != 1 or opt.size == 0 or not np.all(np.isfinite(opt))
                            or np.any(opt < -1)):
        raise ValueError(f"optimal_steps must be a non-empty 1-D array of p*_g >= 0 (one per "
                         f"goal; -1 for a goal that cannot be reached), got {optimal_steps!r}")
    if isinstance(theta, bool) or not isinstance(theta, (int, np.integer)) or theta < 1:
        raise ValueError(f"theta must be a positive integer (CPM's window), got {theta!r}")
    if isinstance(num_states, bool) or not isinstance(num_states, (int, np.integer)) \
            or num_states < 0:
        raise ValueError(f"num_states must be an integer >= 0, got {num_states!r}")
    for name, v in (("c", c), ("band", band), ("beta", beta), ("optimal_steps", opt)):
        if v is not None and not isinstance(v, jax.core.Tracer):
            if not np.all(np.isfinite(np.asarray(v, float))):
                raise ValueError(f"{name} must be a finite number, got {v!r}")
            float32_finite(name, v)
    if not isinstance(band, jax.core.Tracer) and np.any(np.asarray(band) < 0):
        raise ValueError(f"band must be >= 0 (0 is the thesis's misachievement), got {band!r}")
    optimal = jnp.asarray(optimal_steps, jnp.float32)
    g = optimal.shape[0]
    f32 = lambda v: jnp.asarray(v, jnp.float32)  # noqa: E731
    return RewardState(optimal=optimal, c=f32(c), band=f32(band), beta=f32(beta),
                       hist=jnp.zeros((g, int(theta)), jnp.float32),
                       hist_n=jnp.zeros((g,), jnp.int32),
                       visits=jnp.zeros((int(num_states),), jnp.int32))


def _index(name: str, value, n: int):
    """``value`` (-1 for none) as int32 indices into ``n`` entries: a concrete index outside
    [-1, n) is a ValueError, never clamped to the last entry."""
    if not isinstance(value, jax.core.Tracer):
        v = np.asarray(value)
        if v.size and (np.any(v < -1) or np.any(v >= n)):
            raise ValueError(f"{name} must be in [-1, {n}) (-1: none), got "
                             f"{v[(v < -1) | (v >= n)].ravel()[0].item()!r}")
    return jnp.asarray(value, jnp.int32)


def misachievement(rs: RewardState, tr: Transition):
    """``(reached, g, l_g)``: whether a goal was reached, its index (0 where none) and
    ``l_g = |p*_g - p_g|`` (docs/design.md §3.5, ranged by ``band``). A traced goal index out
    of range reads p*_g as NaN (so r_i is NaN, not another goal's reward)."""
    goal = _index("goal", tr.goal, rs.optimal.shape[-1])
    reached = goal >= 0
    g = jnp.maximum(goal, 0)
    optimal = rs.optimal.at[g].get(mode="fill", fill_value=jnp.nan)
    return reached, g, intrinsic.misachievement(optimal, tr.steps, rs.band)


def im(rs: RewardState, tr: Transition):
    """Incompetence motivation (Alg. 4) on a step that reaches a goal, else 0."""
    reached, _, l = misachievement(rs, tr)
    return rs, jnp.where(reached, intrinsic.im_reward(l, rs.c), 0.0)


def cm(rs: RewardState, tr: Transition):
    """Competence motivation (Alg. 5) on a step that reaches a goal, else 0."""
    reached, _, l = misachievement(rs, tr)
    return rs, jnp.where(reached, intrinsic.cm_reward(l, rs.c), 0.0)


def cpm(rs: RewardState, tr: Transition, first_visit: str = "zero-reward"):
    """Competence progress motivation (Alg. 6) on a step that reaches goal g: against the mean
    of g's previous (at most theta) misachievements, then this one enters g's window
    (docs/design.md §3.6; ``first_visit`` as there)."""
    reached, g, l = misachievement(rs, tr)
    theta = rs.hist.shape[-1]
    n_prev = rs.hist_n[g]
    mean, k = intrinsic.window_mean(rs.hist[g], n_prev, theta)
    r = intrinsic.cpm_reward(l, mean, k, rs.c, first_visit)
    slot = intrinsic.window_slot(n_prev, theta)
    hist = rs.hist.at[g, slot].set(jnp.where(reached, l, rs.hist[g, slot]))
    hist_n = rs.hist_n.at[g].add(reached.astype(jnp.int32))
    return rs._replace(hist=hist, hist_n=hist_n), jnp.where(reached, r, 0.0)


def count(rs: RewardState, tr: Transition):
    """The count bonus (end of thesis §4.2) on every step: ``-beta log(1 + n(s'))`` with
    ``n(s')`` the earlier arrivals at the state entered, then this arrival is counted. A
    ``state`` of -1 gives 0 and counts nothing."""
    if rs.visits.shape[-1] == 0:
        raise ValueError("count needs the visit table: build the state with "
                         "rewards.init(..., num_states=N)")
    if tr.state is None:
        raise ValueError("count needs the state entered: Transition(goal, steps, state=s')")
    s = _index("state", tr.state, rs.visits.shape[-1])
    known = s >= 0
    idx = jnp.maximum(s, 0)
    r = intrinsic.count_reward(rs.visits[idx], rs.beta)
    visits = rs.visits.at[idx].add(known.astype(jnp.int32))
    return rs._replace(visits=visits), jnp.where(known, r, 0.0)


def none(rs: RewardState, tr: Transition):
    """No intrinsic reward (the plain learner's baseline): 0 on every step."""
    return rs, jnp.zeros((), jnp.float32)


#: The rules by name, as the engine's methods name their intrinsic reward.
REWARDS: dict[str, Callable] = {"none": none, "im": im, "cm": cm, "cpm": cpm, "count": count}


def get(name: str) -> Callable:
    """The rule called ``name`` (one of :data:`REWARDS`)."""
    if name not in REWARDS:
        raise ValueError(f"unknown intrinsic reward {name!r}; allowed: {', '.join(REWARDS)}")
    return REWARDS[name]


# ------------------------------------------------------------------------ the gymnax wrapper
class WrapperState(NamedTuple):
    """The wrapped environment's state and the agent's :class:`RewardState`."""

    env_state: Any
    reward_state: RewardState


class IntrinsicWrapper:
    """A gymnax environment whose ``step`` returns ``r = r_e + r_i`` (§3.4).

    ``read(state, action, next_state, reward, terminated, truncated, info) -> Transition`` says
    which goal the step reached (-1 for none), the episode's step count ``p_g`` and (for the count
    bonus) the index of the state entered; ``state`` is the wrapped environment's state before
    the step. ``reward_state`` is the :class:`RewardState` every ``reset`` starts from (it may be
    a traced value: build it inside the vmapped function to give agents different ``c``).
    ``reset(key, params, reward_state)`` starts from a given reward state instead (to keep what
    an agent has learnt about its competence, or to give agents different ``c`` under ``vmap``);
    gymnax's auto-reset inside ``step`` never clears it, so competence builds over a whole
    training run as for the thesis's agents. ``info["r_e"]`` and ``info["r_i"]`` are
    the two parts. Other attributes are the wrapped environment's."""

    def __init__(self, env, reward: str | Callable, read: Callable, reward_state: RewardState):
        if isinstance(reward, str):
            reward = get(reward)
        if not callable(reward) or not callable(read):
            raise TypeError("reward must be a rule name or a callable (reward_state, "
                            "transition) -> (reward_state, r_i), and read a callable")
        if not isinstance(reward_state, RewardState):
            raise TypeError(f"reward_state must be a jaxim.rewards.RewardState (see init), "
                            f"got {type(reward_state).__name__}")
        self._env = env
        self.reward = reward
        self.read = read
        self.reward_state = reward_state

    def __getattr__(self, name):
        return getattr(self._env, name)

    def reset(self, key, params=None, reward_state: RewardState | None = None):
        obs, env_state = self._env.reset(key, params)
        rs = self.reward_state if reward_state is None else reward_state
        return obs, WrapperState(env_state, rs)

    def step(self, key, state: WrapperState, action, params=None):
        obs, env_state, r_e, terminated, truncated, info = self._env.step(
            key, state.env_state, action, params)
        tr = self.read(state.env_state, action, env_state, r_e, terminated, truncated, info)
        rs, r_i = self.reward(state.reward_state, tr)
        info = {**info, "r_e": r_e, "r_i": r_i}
        return (obs, WrapperState(env_state, rs), r_e + r_i, terminated, truncated, info)


def read_jaxim(env) -> Callable:
    """The :class:`Transition` reader of a :func:`jaxim.gymnax.make` environment: ``goal`` from
    ``info["goal"]`` (in the relocating world the target's cell), ``p_g`` the state's step count
    before the step plus one, ``s'`` the state index the step ended in (before any auto-reset)."""
    onehot = getattr(env, "observation", "index") == "onehot"

    def read(state, action, next_state, reward, terminated, truncated, info):
        last = info["final_observation"]
        entered = jnp.argmax(last, axis=-1) if onehot else last
        return Transition(goal=info["goal"], steps=state.time + 1, state=entered)

    return read


def wrap(env, reward: str | Callable, *, c=thesis.C, theta: int = thesis.THETA, band=0.0,
         beta=0.1) -> IntrinsicWrapper:
    """A jaxim gymnax environment (:func:`jaxim.gymnax.make`) with an intrinsic reward: the
    world's BFS optima ``p*_g`` and state count are filled in (docs/design.md §3.5)."""
    world = getattr(env, "world", None)
    if world is None or not hasattr(world, "optimal_steps"):
        raise TypeError("wrap() takes an environment from jaxim.gymnax.make; for another "
                        "gymnax environment build IntrinsicWrapper(env, reward, read, init(...))")
    rs = init(world.optimal_steps, c=c, theta=theta, band=band, beta=beta,
              num_states=world.num_states)
    return IntrinsicWrapper(env, reward, read_jaxim(env), rs)


__all__ = ["IntrinsicWrapper", "REWARDS", "RewardState", "Transition", "WrapperState", "cm",
           "count", "cpm", "get", "im", "init", "misachievement", "none", "read_jaxim", "wrap"]
