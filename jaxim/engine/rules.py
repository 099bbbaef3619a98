"""The per-step learning rules as dispatch tables built from :mod:`jaxim.agents`.

A method (:class:`jaxim.engine.Method`) names one entry of each table: a TD target, an epsilon
schedule, an intrinsic reward. The loop (:mod:`jaxim.engine.loop`) looks its entries up once, at
trace time; adding a rule is one pure function plus one entry here (or a call to
:func:`register_intrinsic` from user code), with any per-agent state it needs declared beside it.
"""

from __future__ import annotations

import dataclasses
from typing import Callable, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from ..agents import exploration, intrinsic, td
from ..agents.columns import col_sum


# --------------------------------------------------------------------------- TD targets
# ``target(r, discount, q_next, a_next, epsilon, random_ties)``: r the reward of the step
# (external + intrinsic), discount 0 at a terminal else gamma, q_next the [W, A] action values at
# the next state, a_next the action the policy takes there, epsilon its exploration rate.
TD_TARGETS: dict[str, Callable] = {
    "sarsa": lambda r, d, q, a, eps, ties: td.sarsa_target(r, d, q, a),
    "qlearning": lambda r, d, q, a, eps, ties: td.q_learning_target(r, d, q),
    "expected_sarsa": lambda r, d, q, a, eps, ties: td.expected_sarsa_greedy_target(r, d, q, eps),
}

# --------------------------------------------------------------------------- epsilon schedules
# ``schedule(epsilon_param, episode, config, values) -> epsilon`` of that episode; ``values``:
# the run's :class:`jaxim.engine.loop.RunValues` (E, tau and epsilon0 are values of the run, not
# of the compile).
SCHEDULE_RULES: dict[str, Callable] = {
    "constant": lambda eps, episode, cfg, values: eps,
    "tde": lambda eps, episode, cfg, values: exploration.tde_epsilon(
        episode, values.episodes, epsilon0=values.epsilon0, scale=values.tde_scale),
}


# --------------------------------------------------------------------------- intrinsic rewards
class Step(NamedTuple):
    """One transition of the W lanes as an intrinsic reward sees it (each ``[W]``).

    agent: the agent's row in per-agent state (the scratch row for idle lanes); write: the row
    to write per-agent state to (the agent's row where this step's reward counts, the scratch
    row elsewhere, so a scatter needs no mask); goal: the competence goal g reached (§3.4), -1
    for none; terminated: the step entered a terminal; real: the lane took an environment step;
    steps: p_g, the actions taken this episode; misachievement: l_g = |p*_g - p_g| (§3.4, with
    the ranged band; only meaningful where ``goal >= 0``); optimal: p*_g; c, beta: the agent's
    intrinsic constant and count-bonus scale; visits: the agent's earlier visits to s'.
    """

    agent: jax.Array
    write: jax.Array
    goal: jax.Array
    terminated: jax.Array
    real: jax.Array
    steps: jax.Array
    misachievement: jax.Array
    optimal: jax.Array
    c: jax.Array
    beta: jax.Array
    visits: jax.Array


@dataclasses.dataclass(frozen=True)
class Intrinsic:
    """An intrinsic reward: ``reward(step, state, config) -> (r_i, state)`` a pure function of
    one :class:`Step` and the per-agent ``state`` (a dict of ``[agents + 1, ...]`` arrays, row
    ``agents`` a scratch row); ``state(world, config) -> {name: (shape, dtype)}`` declares that
    state's per-agent shapes (zeros at the start); ``every_step``: the reward is given on every
    real step (else only on a step into a terminal, as §3.4's three are). ``reward=None``: no
    intrinsic reward (and no intrinsic return carried). ``config`` is the compiled loop's
    :class:`~jaxim.engine.Config`: its ``spec.RUN_VALUES`` (episodes, horizon, tau, epsilon0)
    are None there, values of the run."""

    reward: Callable | None
    state: Callable | None = None
    every_step: bool = False


def _im(step, state, cfg):  # Alg. 4
    return intrinsic.im_reward(step.misachievement, step.c), state


def _cm(step, state, cfg):  # Alg. 5
    return intrinsic.cm_reward(step.misachievement, step.c), state


def _cpm_state(env, cfg):
    # the last theta misachievements of every goal (a ring buffer per goal), and how many
    # visits each goal has had
    # (in the run's float type: the window's mean is where CPM's rounding happens)
    return {"hist": ((env.num_goals, cfg.theta), np.dtype(cfg.precision)),
            "hist_n": ((env.num_goals,), jnp.int32)}


def _cpm(step, state, cfg):
    """Alg. 6: the mean over the previous (at most theta) visits to g, then this visit enters
    g's window.

    Written so that every read of the state is ordered before its in-place write by a data
    dependence: otherwise XLA cannot prove the order and copies the whole loop-carried state
    every iteration (the HLO's ``copy`` ops; measured: on a world of 100 goals, CPM ran at
    3.8x SARSA's per-step cost with the copies). The visit count is read back after its
    increment (each agent is in one lane, so its cell is its own); the window must be read
    before the write, so the value written depends on it (``isnan`` of a finite mean is false:
    the value is l_g itself)."""
    theta = cfg.theta
    g = jnp.maximum(step.goal, 0)
    counts = (step.write == step.agent).astype(jnp.int32)
    hist_n = state["hist_n"].at[step.write, g].add(1)
    n_prev = hist_n[step.agent, g] - counts
    mean, k = intrinsic.window_mean(state["hist"][step.agent, g], n_prev, theta, col_sum)
    ri = intrinsic.cpm_reward(step.misachievement, mean, k, step.c, cfg.cpm_first)
    written = jnp.where(jnp.isnan(mean), mean, step.misachievement)
    hist = state["hist"].at[step.write, g, intrinsic.window_slot(n_prev, theta)].set(written)
    return ri, {"hist": hist, "hist_n": hist_n}


def _count(step, state, cfg):  # the count bonus of the end of §4.2
    return intrinsic.count_reward(step.visits, step.beta), state


INTRINSIC_RULES: dict[str, Intrinsic] = {
    "none": Intrinsic(None),
    "im": Intrinsic(_im),
    "cm": Intrinsic(_cm),
    "cpm": Intrinsic(_cpm, state=_cpm_state),
    "count": Intrinsic(_count, every_step=True),
}

#: The names each table accepts (live views: a registered rule appears at once).
TD_RULES = TD_TARGETS.keys()
SCHEDULES = SCHEDULE_RULES.keys()
INTRINSICS = INTRINSIC_RULES.keys()


def register_intrinsic(name: str, reward: Callable, *, state: Callable | None = None,
                       every_step: bool = False) -> None:
    """Add an intrinsic reward under ``name`` (see :class:`Intrinsic` for the signatures);
    then ``Method(intrinsic=name)`` (or :func:`jaxim.engine.register_method`) uses it. Refuses
    a name already taken, and arguments that are not callables, before anything compiles."""
    if not isinstance(name, str) or not name.isidentifier():
        raise ValueError(f"intrinsic name must be an identifier string, got {name!r}")
    if name in INTRINSIC_RULES:
        raise ValueError(f"intrinsic {name!r} is already registered; taken: "
                         f"{', '.join(INTRINSIC_RULES)}")
    if not callable(reward):
        raise TypeError(f"reward must be a callable (step, state, config) -> (r_i, state), "
                        f"got {reward!r}")
    if state is not None and not callable(state):
        raise TypeError(f"state must be None or a callable (world, config) -> "
                        f"{{name: (shape, dtype)}}, got {state!r}")
    if not isinstance(every_step, bool):
        raise TypeError(f"every_step must be a bool, got {every_step!r}")
    INTRINSIC_RULES[name] = Intrinsic(reward, state, every_step)


def state_shapes(rule: Intrinsic, env, cfg) -> dict:
    """The rule's declared per-agent state as ``{name: (shape, dtype)}``, checked."""
    if rule.state is None:
        return {}
    spec = rule.state(env, cfg)
    if not isinstance(spec, dict):
        raise TypeError(f"an intrinsic's state() must return a dict {{name: (shape, dtype)}}, "
                        f"got {spec!r}")
    out = {}
    for k, v in spec.items():
        try:
            shape, dtype = v
            out[k] = (tuple(int(d) for d in shape), np.dtype(dtype))
        except (TypeError, ValueError):
            raise TypeError(f"state {k!r} must be given as (shape, dtype), got {v!r}") from None
    return out
