"""The learning loop: every agent's whole learning life in one compiled ``while_loop``.

Design (docs/design.md §4). Episodes last 5 to 5000 steps, so a ``vmap`` over agents of an
episode loop pays, every episode, for the slowest agent. Instead a fixed pool of ``lanes`` runs
one flat ``while_loop`` over steps: each lane holds one agent, steps it, resets it at episode end,
and when its agent has done its E episodes loads the next agent from a queue
(:mod:`jaxim.engine.lanes`). All agents' Q tables live in one ``[agents + 1, S, A]`` array
indexed by agent id (row ``agents`` is a scratch row for idle lanes), so the TD update is one
in-place scatter. Per-episode metrics are scattered into fixed ``[agents, E]`` arrays at the
agent's episode index.

The loop body is the thesis's Algorithm 2 (SARSA; Alg. 1's Q-learning and expected SARSA through
the TD table) with the hooks of :mod:`jaxim.engine.rules`: the epsilon schedule, the intrinsic
reward (§3.4) and the TD target; and the world's own hook, its mechanic
(:mod:`jaxim.envs.mechanic`), whose per-lane state and per-episode statistics the loop carries
without knowing the world (a world without one has no hook, no field and no column).

An agent's random numbers are a pure function of its seed and its own step counter
(:mod:`jaxim.rng`), so its results are bit-identical whatever the batch, the lane count, the queue
order or the number of devices.

SARSA with a time-out (truncation at the horizon) bootstraps from the action chosen at the last
state; the lane then spends one iteration choosing the first action of the next episode at S
(no environment step, not counted as an agent-step).
"""

from __future__ import annotations

import functools
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from jax import lax

from .. import rng
from ..agents import exploration, intrinsic, td
from ..agents.columns import col_select
from ..envs.grid import GridWorld
from ..envs.mechanic import Outcome, Transition, statistics
from . import lanes as ln
from .lanes import mechanic_fields
from .results import NSTAT
from .rules import INTRINSIC_RULES, SCHEDULE_RULES, TD_TARGETS, Step, state_shapes
from .spec import Config, Params, float_dtype


class RunValues(NamedTuple):
    """The numbers of a run that the compiled loop takes as values (``spec.RUN_VALUES``), not
    compiled in, so runs that differ only in them share one compile (docs/design.md §4.8): E,
    H, and TDE's start epsilon0 and its denominator ``tau * E`` (rounded to float32 on the host,
    as a Python constant would be). Each is a float32 or int32 scalar, as the constant it
    replaced was once cast into the computation."""

    episodes: jax.Array   # int32 []
    horizon: jax.Array    # int32 []
    tde_scale: jax.Array  # float32 []
    epsilon0: jax.Array   # float32 []


def run_values(cfg: Config) -> RunValues:
    """The host values of :class:`RunValues` for ``cfg``."""
    return RunValues(np.int32(cfg.episodes), np.int32(cfg.horizon),
                     np.float32(cfg.tau * cfg.episodes), np.float32(cfg.epsilon0))


class Carry(NamedTuple):
    lanes: tuple       # packed lane fields
    agents: tuple      # packed agent fields
    ptr: jax.Array     # next queue position
    q: jax.Array       # ft [(n + 1) * S, A]: every agent's Q table, row agent * S + state (ft:
    #                    the run's float type, spec.float_dtype)
    stats: jax.Array   # ft [n + 1, C + 1, NSTAT + extras]: per-episode statistics, C >= E
    #                    the capacity (spec.episode_capacity); column C: scratch; extras: the
    #                    statistics of the world's mechanic
    visits: jax.Array  # int32 [(n + 1) * S]
    last: jax.Array    # int32 [(n + 1) * S]
    istate: dict       # the intrinsic reward's per-agent state, each [n + 1, ...]
    iters: jax.Array


class WorldValues(NamedTuple):
    """The world's numbers that the compiled loop takes as values, not compiled in, so that
    worlds of one shape (the same states, actions and goals, and no mechanic of their own: the
    sampled layouts of a world, or two of the thesis's worlds) share one compile
    (:attr:`GridWorld.loop_key`, docs/design.md §4.8): the world table, the optimal steps p*_g
    of each goal and the start cell."""

    table: jax.Array  # int32 [S * A, 3]: world_table
    pstar: jax.Array  # float32 [G]: GridWorld.optimal_steps
    start: jax.Array  # int32 []: GridWorld.start_index


def world_values(env: GridWorld) -> WorldValues:
    """The host values of :class:`WorldValues` for ``env``."""
    return WorldValues(world_table(env), np.asarray(env.optimal_steps, np.float32),
                       np.int32(env.start_index))


def world_table(env: GridWorld) -> np.ndarray:
    """One ``[S * A, 3]`` int32 table (next state, reward bits, terminal) from
    :meth:`GridWorld.tables`: one gather per step instead of three."""
    nxt, rew, term = env.tables()
    n_states, n_actions = nxt.shape
    return np.stack([nxt, rew.astype(np.float32).view(np.int32), term],
                    axis=-1).reshape(n_states * n_actions, 3).astype(np.int32)


def world_step(env: GridWorld, envtab, L, real, key):
    """Alg. 2's "take action a, observe r, s'" from the world table, then the world's mechanic
    (:mod:`jaxim.envs.mechanic`) where it has one, on its per-lane state in ``L``. ``key``: the
    lanes' stream keys (the mechanic's k-th draw is the stream's uniform 2 + k). Returns
    ``(s2, r, terminal, goal, state, events)``: the mechanic's new state and its step's events
    (empty without one)."""
    step = envtab[L["s"] * env.num_actions + L["a"]]
    s2, r, tid = step[:, 0], ln.as_float32(step[:, 1]), step[:, 2]
    mech = env.mechanic
    if mech is None:
        return s2, r, tid, tid, {}, {}
    tr = Transition(s=L["s"], a=L["a"], s_next=s2, reward=r, terminal=tid, real=real,
                    uniform=lambda k: rng.uniform(key, L["ctr"], 2 + k))
    out = mech.step({k: L[k] for k in mech.state}, tr)
    if not isinstance(out, Outcome) or set(out.events) != set(mech.tallies) \
            or set(out.state) != set(mech.state):
        raise ValueError(f"a mechanic's step must return an Outcome with events for its tallies "
                         f"{list(mech.tallies)} and its state {list(mech.state)}, got {out!r}")
    return out.s_next, r + out.extra_reward, out.terminal, out.goal, out.state, out.events


def _initial_lanes(env, w0: int, start) -> dict:
    """The lane fields of a lane about to choose its agent's first action at S (``start``):
    the engine's, then the mechanic's tallies (zero) and state (its initial values)."""
    zi = jnp.zeros((w0,), jnp.int32)
    lanes = dict(s=zi + start, a=zi, qsa=zi, e=zi, t=zi - 1, ret=zi, ctr=zi, iret=zi)
    mech = env.mechanic
    if mech is not None:
        lanes.update({k: zi for k in mech.tallies})
        lanes.update({k: zi + int(v) for k, (_, v) in mech.state.items()})
    return lanes


def _initial_carry(env, capacity: int, n: int, w0: int, lane_types, ishapes, ptab, queue, ft,
                   start):
    """Every lane holds the next agent of the queue, about to choose its first action at S."""
    n_states, n_actions = env.num_states, env.num_actions
    return Carry(
        lanes=ln.pack(_initial_lanes(env, w0, start), lane_types),
        agents=ln.load(ptab, queue[:w0].astype(jnp.int32)),
        ptr=jnp.int32(w0), q=jnp.zeros(((n + 1) * n_states, n_actions), ft),
        stats=jnp.zeros((n + 1, capacity + 1, NSTAT + len(statistics(env.mechanic))), ft),
        visits=jnp.zeros(((n + 1) * n_states,), jnp.int32),
        last=jnp.full(((n + 1) * n_states,), -1, jnp.int32),
        istate={k: jnp.zeros((n + 1,) + shape, dtype) for k, (shape, dtype) in ishapes.items()},
        iters=jnp.zeros((), jnp.int32))


def _outputs(env, n: int, E, capacity: int, out, start) -> dict:
    """The host-bound arrays of the finished loop (the scratch rows dropped; the statistics
    keep their ``capacity`` columns, of which the host keeps the first E)."""
    n_states = env.num_states
    # Every episode starts on S: count those occupations too.
    visits = out.visits.reshape(n + 1, n_states)[:n].at[:, start].add(E)
    last = out.last.reshape(n + 1, n_states)[:n].at[:, start].set(E - 1)
    return dict(stats=out.stats[:n, :capacity], visits=visits, last=last,
                lane_steps=out.lane_steps[None],
                q=out.q.reshape(n + 1, n_states, env.num_actions)[:n])


def _next_lanes(v: dict, finished, ended, truncated, real, start, mech) -> dict:
    """The lane fields after a step (``v``: the step's new values): an ended episode resets
    its sums (the mechanic's tallies and episode state among them); a lane whose agent
    ``finished`` starts the next agent at S (the mechanic's state at its initial values).
    ``t = -1``: a time-out or a new agent spends the next iteration choosing the first action
    at S."""
    reset_ep = ended | finished
    out = dict(
        s=jnp.where(finished, start, v["s"]),
        a=jnp.where(finished, 0, v["a"]),
        qsa=jnp.where(finished, 0.0, v["qsa"]),
        e=jnp.where(finished, 0, v["e"]),
        t=jnp.where(truncated | finished, -1, jnp.where(reset_ep | ~real, 0, v["t"])),
        ret=jnp.where(reset_ep, 0.0, v["ret"]),
        ctr=jnp.where(finished, jnp.uint32(0), v["ctr"]),
        iret=jnp.where(reset_ep, 0.0, v["iret"]))
    if mech is not None:
        out.update({k: jnp.where(reset_ep, 0, v[k]) for k in mech.tallies})
        out.update({k: jnp.where(reset_ep if k in mech.episode_state else finished, init, v[k])
                    for k, (_, init) in mech.state.items()})
    return out


def _intrinsic_reward(rule, cfg: Config, n: int, pstar, istate, agent_params, goal, terminated,
                      real, steps, earlier_visits):
    """``(r_i, state)`` of one iteration: the registered rule on the lanes it counts (every real
    step, or a step into a terminal, §3.4), zero elsewhere and when the method has none."""
    if rule.reward is None:
        return jnp.zeros(real.shape, agent_params["c"].dtype), istate
    aid = agent_params["agent"]
    counts = real if rule.every_step else terminated
    g = jnp.maximum(goal, 0)
    step = Step(agent=aid, write=jnp.where(counts, aid, n), goal=goal, terminated=terminated,
                real=real, steps=steps,
                misachievement=intrinsic.misachievement(pstar[g], steps, cfg.band),
                optimal=pstar[g], c=agent_params["c"], beta=agent_params["beta"],
                visits=earlier_visits)
    ri, istate = rule.reward(step, istate, cfg)
    return jnp.where(counts, ri, 0.0), istate


def _stat_row(mech, L, ret, iret, t1, terminal, eps, tallies, ft):
    """An episode's statistics row ``[W, NSTAT + extras]`` as the lanes stand at its last step:
    return, intrinsic return, steps, terminal (-1: time-out), epsilon, then the mechanic's
    statistics (its tallies over the episode, then its marks of the state as it stood during
    that step)."""
    W = t1.shape[0]
    cols = [ret, iret, t1.astype(jnp.float32), terminal.astype(jnp.float32),
            eps * jnp.ones((W,), jnp.float32)]
    if mech is not None:
        cols += [tallies[k].astype(jnp.float32) for k in mech.tallies]
        cols += [fn({k: L[k] for k in mech.state}).astype(jnp.float32)
                 for fn in mech.marks.values()]
    return jnp.stack(cols, axis=-1).astype(ft)


#: Who hears a loop's progress reports ``(device, agents finished, agents)``: the callables
#: here, at the time of each report (a loop compiled with ``report_every``).
LISTENERS: list = []


def _report(device, finished, agents):
    for listen in list(LISTENERS):
        listen(int(device), int(finished), int(agents))


def local_loop(env: GridWorld, cfg: Config, n: int, capacity: int, cpu: bool = True,
               report_every: int = 0):
    """The per-device learning loop over ``n`` agent slots: ``(params, queue, values, world)
    -> outputs``, for any episode count up to ``capacity`` (``cfg``'s ``spec.RUN_VALUES`` are
    not read: they come as :class:`RunValues`) and any world of ``env``'s shape (its table,
    goals' optimal steps and start come as :class:`WorldValues`; ``env`` gives only its shape
    and mechanic). ``cpu``: apply the XLA:CPU workarounds of
    :mod:`jaxim.engine.lanes`. ``report_every``: every that many iterations a host callback
    tells :data:`LISTENERS` how many of this device's agents finished (0: none, the default;
    the numbers are the same either way)."""
    n_states, n_actions = env.num_states, env.num_actions
    C = capacity
    W0 = min(cfg.lanes, n)
    mech = env.mechanic
    rule = INTRINSIC_RULES[cfg.method.intrinsic]
    td_target = TD_TARGETS[cfg.method.td]
    schedule = SCHEDULE_RULES[cfg.method.schedule]
    ishapes = state_shapes(rule, env, cfg)
    ft = float_dtype(cfg)
    lane_types = ln.lane_types(rule.reward is not None, mechanic_fields(mech), ft)
    all_lane_types, agent_types = ln.lane_fields(ft), ln.agent_fields(ft)
    lane_consts = dict(iret=0.0)

    def run(params: Params, queue, values: RunValues, world: WorldValues):
        E, H = values.episodes, values.horizon
        envtab, pstar, start = world.table, world.pstar, world.start
        ptab = ln.agent_table(params, n, ft)
        n_real = jnp.sum(queue < n, dtype=jnp.int32)
        one = ln.runtime_one(queue, n) if cpu else None
        carry = _initial_carry(env, C, n, W0, lane_types, ishapes, ptab, queue, ft, start)

        def body(cs: Carry, W):
            L = ln.unpack(cs.lanes, lane_types)
            for k, v in lane_consts.items():
                L.setdefault(k, jnp.full((W,), v, all_lane_types[k]))
            P_ = ln.unpack(cs.agents, agent_types)
            aid = P_["agent"]
            live = aid < n
            if report_every:  # agents finished = agents taken from the queue - lanes busy
                lax.cond(cs.iters % report_every == 0, lambda: jax.debug.callback(
                    _report, lax.axis_index("agents"),
                    jnp.minimum(cs.ptr, n_real) - jnp.sum(live, dtype=jnp.int32), n_real),
                    lambda: None)
            real = live & (L["t"] >= 0)  # lanes that take an environment step
            # u[:, 0]: explore?; u[:, 1]: which random action or which tied maximiser (only one
            # is used in a step); a mechanic's draws (the third on) are made by world_step.
            u = rng.uniforms(P_["key"], L["ctr"], 2)

            # --- take action a, observe r, s' (Alg. 2)
            s, a, qsa_old = L["s"], L["a"], L["qsa"]
            s2, r, tid, goal, wstate, events = world_step(env, envtab, L, real, P_["key"])
            s2 = jnp.where(real, s2, start)
            r = jnp.where(real, r, 0.0)
            terminated = real & (tid >= 0)
            t1 = L["t"] + 1
            truncated = real & ~terminated & (t1 >= H)
            ended = terminated | truncated
            srow = aid * n_states  # the agent's first row in the flat tables

            # --- count the arrival at s'; its earlier visits n(s') are read back after the
            # write (each real lane is a different agent, so the cell is its own): a read before
            # the write, not ordered by a data dependence, makes XLA copy the whole visit array
            # every iteration (see rules.ordered_after)
            vidx = srow + s2
            visits = cs.visits.at[vidx].add(real.astype(jnp.int32))
            earlier = visits[vidx] - real.astype(jnp.int32)

            # --- the intrinsic reward r_i (§3.4), added to r
            ri, istate = _intrinsic_reward(rule, cfg, n, pstar, cs.istate, P_, goal,
                                           terminated, real, t1, earlier)

            # --- choose a' from s' by the epsilon-greedy policy (Alg. 3); at S after a terminal
            s_sel = jnp.where(terminated, start, s2)
            eps_sel = schedule(P_["eps"], L["e"] + terminated, cfg, values)
            row = cs.q[srow + s_sel]  # [W, A]
            a2 = exploration.epsilon_greedy(row, eps_sel, u[:, 0], u[:, 1], u[:, 1],
                                            cfg.random_ties)
            a2 = ln.materialise(a2, one)
            q_next = ln.materialise(col_select(row, a2), one)

            # --- Q(s, a) += alpha [r + gamma Q(s', a') - Q(s, a)]: a terminal does not
            # bootstrap, a time-out does
            discount = jnp.where(terminated, 0.0, P_["gamma"])
            r_total = r + ri
            target_v = td_target(r_total, discount, row, a2, eps_sel, cfg.random_ties)
            delta = jnp.where(real, td.td_update(qsa_old, target_v, P_["alpha"]) - qsa_old, 0.0)
            q = cs.q.at[srow + s, a].add(delta)
            # Q(s_sel, a2) for the next update: the row was read before this update, so where
            # the next pair is the one just updated, take the updated value.
            same = real & (s_sel == s) & (a2 == a)
            qsa = jnp.where(same, qsa_old + delta, q_next)

            # episodes only increase, so the last write is the last visit
            last = cs.last.at[jnp.where(real, vidx, n * n_states)].set(L["e"])

            # --- per-episode statistics, written at the agent's episode index
            ret = L["ret"] + r
            iret = L["iret"] + ri
            tallies = {k: L[k] + events[k].astype(jnp.int32)
                       for k in (mech.tallies if mech is not None else ())}
            stat_row = _stat_row(mech, L, ret, iret, t1, jnp.where(terminated, tid, -1),
                                 schedule(P_["eps"], L["e"], cfg, values), tallies, ft)
            stats = cs.stats.at[aid, jnp.where(ended, L["e"], C)].set(stat_row)

            # --- advance the lanes; a lane whose agent is done loads the next from the queue
            e = L["e"] + ended.astype(jnp.int32)
            finished = live & (e >= E)
            agents, ptr = ln.refill(ptab, queue, cs.ptr, cs.agents, aid, finished, n)
            lanes = _next_lanes(
                dict(s=s_sel, a=a2, qsa=qsa, e=e, t=t1, ret=ret, ctr=L["ctr"] + jnp.uint32(1),
                     iret=iret, **tallies, **wstate),
                finished, ended, truncated, real, start, mech)
            return Carry(lanes=ln.pack(lanes, lane_types), agents=agents, ptr=ptr, q=q,
                         stats=stats, visits=visits, last=last, istate=istate,
                         iters=cs.iters + 1)

        return _outputs(env, n, E, C, _run_phases(carry, body, n_real, W0, n), start)

    return run


class _Finished(NamedTuple):
    q: jax.Array
    stats: jax.Array
    visits: jax.Array
    last: jax.Array
    lane_steps: jax.Array


def _run_phases(carry: Carry, body, n_real, w0: int, n: int) -> _Finished:
    """The phases of a shrinking lane pool (:func:`lanes.phase_widths`), each a while_loop."""
    widths = ln.phase_widths(w0)
    # float32: iterations x lanes can pass 2**31 on big batches (7 significant digits are
    # plenty for a fraction)
    lane_steps = jnp.zeros((), jnp.float32)
    for k, W in enumerate(widths):
        w_next = widths[k + 1] if k + 1 < len(widths) else None
        if k:
            lanes, agents = ln.compact(carry.lanes, carry.agents, n, W)
            carry = carry._replace(lanes=lanes, agents=agents, iters=jnp.zeros((), jnp.int32))
        carry = lax.while_loop(lambda cs, w_next=w_next: ln.phase_cond(cs.ptr, n_real, w0, w_next),
                               functools.partial(body, W=W), carry)
        lane_steps = lane_steps + carry.iters.astype(jnp.float32) * W
    return _Finished(carry.q, carry.stats, carry.visits, carry.last, lane_steps)
