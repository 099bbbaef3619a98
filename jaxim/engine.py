"""The learning engine: every agent's whole learning life in one compiled loop.

Design (docs/design.md §4, issue 3). Episodes last 5 to 5000 steps, so a ``vmap`` over agents of an
episode loop pays, every episode, for the slowest agent. Instead a fixed pool of ``lanes`` runs
one flat ``while_loop`` over steps: each lane holds one agent, steps it, resets it at episode end,
and when its agent has done its E episodes loads the next agent from a queue. All agents' Q
tables live in one ``[agents + 1, S, A]`` array indexed by agent id (row ``agents`` is a scratch
row for idle lanes), so the TD update is one in-place scatter. Per-episode metrics are scattered
into fixed ``[agents, E]`` arrays at the agent's episode index.

An agent's random numbers are a pure function of its seed and its own step counter
(:mod:`jaxim.rng`), so its results are bit-identical whatever the batch, the lane count, the queue
order or the number of devices.

SARSA with a time-out (truncation at the horizon) bootstraps from the action chosen at the last
state; the lane then spends one iteration choosing the first action of the next episode at S
(no environment step, not counted as an agent-step).
"""

from __future__ import annotations

import dataclasses
import functools
import math
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from jax import lax
from jax.sharding import Mesh, NamedSharding, PartitionSpec as P

from . import rng, thesis
from .agents import exploration, intrinsic, td
from .agents.columns import col_select, col_sum
from .envs.grid import GridWorld

TD_RULES = ("sarsa", "qlearning", "expected_sarsa")
SCHEDULES = ("constant", "tde")
INTRINSICS = ("none", "im", "cm", "cpm", "count")
CPM_FIRST = ("zero-reward", "zero-mean")


@dataclasses.dataclass(frozen=True)
class Method:
    """A learner: TD rule, epsilon schedule, intrinsic reward."""

    td: str = "sarsa"
    schedule: str = "constant"
    intrinsic: str = "none"


#: The named methods: the thesis's five (§3.2-3.4) and the additions the issues ask for.
METHODS = {
    "sarsa": Method("sarsa", "constant", "none"),
    "tde": Method("sarsa", "tde", "none"),
    "im": Method("sarsa", "constant", "im"),
    "cm": Method("sarsa", "constant", "cm"),
    "cpm": Method("sarsa", "constant", "cpm"),
    "qlearning": Method("qlearning", "constant", "none"),
    "expected-sarsa": Method("expected_sarsa", "constant", "none"),
    "count": Method("sarsa", "constant", "count"),
}
THESIS_METHODS = thesis.THESIS_METHODS


@dataclasses.dataclass(frozen=True)
class Config:
    """Static settings of one compiled learning loop (everything that is not per agent).

    episodes: E episodes per agent; horizon: H steps before a time-out (§3.2: 5000);
    theta: CPM's window (§3.4.3: 10); tau: TDE's decay (docs/design.md §3.7); epsilon0: TDE's start
    (§3.3.5: 0.5); band: ranged misachievement (0 = the thesis); random_ties: break argmax ties
    uniformly (else first index); lanes: size of the lane pool; return_q: bring Q tables back;
    cpm_first: CPM's first visit to a goal, "zero-reward" (r_i = 0) or "zero-mean" (the empty
    mean taken as 0), see ``agents.intrinsic.cpm_reward``.
    """

    method: Method = Method()
    episodes: int = 100
    horizon: int = 5000
    theta: int = thesis.THETA
    tau: float = thesis.TDE_TAU
    epsilon0: float = thesis.TDE_EPSILON0
    band: float = 0.0
    random_ties: bool = True
    lanes: int = 512
    return_q: bool = True
    cpm_first: str = "zero-reward"


class Params(NamedTuple):
    """Per-agent numbers, each an array ``[agents]``: epsilon, alpha, gamma (Alg. 2-3), the
    intrinsic constant c (§3.4), the count bonus beta, and the integer seed."""

    epsilon: np.ndarray
    alpha: np.ndarray
    gamma: np.ndarray
    c: np.ndarray
    beta: np.ndarray
    seed: np.ndarray


# Column layout of the per-episode statistics array.
_RET, _IRET, _STEPS, _TERM, _EPS, _RELOC = range(6)
_NSTAT = 6


def resolve_method(method: str | Method, td_rule: str | None = None) -> Method:
    """A :class:`Method` from a name in :data:`METHODS` (optionally with another TD rule, e.g.
    IM with Q-learning)."""
    if isinstance(method, Method):
        m = method
    elif method in METHODS:
        m = METHODS[method]
    else:
        raise ValueError(f"unknown method {method!r}; valid methods: {', '.join(METHODS)}")
    if td_rule is not None:
        if td_rule not in TD_RULES:
            raise ValueError(f"unknown TD rule {td_rule!r}; valid: {', '.join(TD_RULES)}")
        m = dataclasses.replace(m, td=td_rule)
    for field, allowed in (("td", TD_RULES), ("schedule", SCHEDULES), ("intrinsic", INTRINSICS)):
        if getattr(m, field) not in allowed:
            raise ValueError(f"unknown {field} {getattr(m, field)!r}; valid: {', '.join(allowed)}")
    return m


def _positive_int(name, value):
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
        raise ValueError(f"{name} must be a positive integer, got {value!r}")
    return int(value)


def validate_config(cfg: Config) -> Config:
    """Raise ``ValueError`` naming the field, its value and what is allowed."""
    resolve_method(cfg.method)
    for name in ("episodes", "horizon", "theta", "lanes"):
        _positive_int(name, getattr(cfg, name))
    if not (cfg.tau > 0 and math.isfinite(cfg.tau)):
        raise ValueError(f"tau must be a positive number, got {cfg.tau!r}")
    if not 0 <= cfg.epsilon0 <= 1:
        raise ValueError(f"epsilon0 must be in [0, 1], got {cfg.epsilon0!r}")
    if not (cfg.band >= 0 and math.isfinite(cfg.band)):
        raise ValueError(f"band must be a non-negative number, got {cfg.band!r}")
    if cfg.cpm_first not in CPM_FIRST:
        raise ValueError(f"cpm_first must be one of {', '.join(CPM_FIRST)}, got {cfg.cpm_first!r}")
    return cfg


def make_params(n: int | None = None, *, epsilon=0.1, alpha=0.5, gamma=0.5, c=-100.0, beta=0.1,
                seed=0) -> Params:
    """Per-agent parameters, broadcast to ``[n]`` (n inferred from the longest argument), with
    range checks that name the parameter, the bad value and the allowed range."""
    raw = dict(epsilon=epsilon, alpha=alpha, gamma=gamma, c=c, beta=beta, seed=seed)
    arrays = {k: np.atleast_1d(np.asarray(v)) for k, v in raw.items()}
    if n is None:
        n = max(a.shape[0] for a in arrays.values())
    out = {}
    for k, a in arrays.items():
        if a.ndim != 1 or a.shape[0] not in (1, n):
            raise ValueError(f"{k} must be a scalar or have {n} values, got shape {a.shape}")
        out[k] = np.broadcast_to(a, (n,))
    for k in ("epsilon", "alpha", "gamma"):
        v = out[k].astype(np.float64)
        bad = ~((v >= 0) & (v <= 1))
        if bad.any():
            raise ValueError(f"{k} must be in [0, 1], got {v[bad][0]!r}")
    for k in ("c", "beta"):
        v = out[k].astype(np.float64)
        if not np.isfinite(v).all():
            raise ValueError(f"{k} must be finite, got {v[~np.isfinite(v)][0]!r}")
    seeds = out["seed"]
    if not np.issubdtype(seeds.dtype, np.integer) or (seeds < 0).any() or (seeds >= 2**32).any():
        raise ValueError(f"seed must be integers in [0, 2**32), got {seeds[:3]!r}...")
    return Params(epsilon=out["epsilon"].astype(np.float32), alpha=out["alpha"].astype(np.float32),
                  gamma=out["gamma"].astype(np.float32), c=out["c"].astype(np.float32),
                  beta=out["beta"].astype(np.float32), seed=out["seed"].astype(np.uint32))


@dataclasses.dataclass
class Results:
    """What the engine returns, as NumPy arrays over ``[agents, ...]``.

    Per episode ``[agents, E]``: ``returns`` (external), ``intrinsic``, ``steps``, ``terminal``
    (index into the world's ``terminal_names``; -1 for a time-out), ``epsilon`` (used in that
    episode), ``relocations`` (target moves in that episode, scenario 3). Per state
    ``[agents, S]``: ``visits`` (count, each episode's start included) and ``last_visit`` (the
    last episode the state was occupied; -1 never). ``q``: final Q tables ``[agents, S, A]`` (None
    if not asked for). ``useful_steps`` / ``lane_steps``: real agent-steps and lanes x loop
    iterations, summed over devices and chunks.
    """

    returns: np.ndarray
    intrinsic: np.ndarray
    steps: np.ndarray
    terminal: np.ndarray
    epsilon: np.ndarray
    relocations: np.ndarray
    visits: np.ndarray
    last_visit: np.ndarray
    q: np.ndarray | None
    useful_steps: int = 0
    lane_steps: int = 0

    @property
    def useful_fraction(self) -> float:
        """Real agent-steps / (lanes x loop iterations): how much of the loop did work."""
        return self.useful_steps / max(self.lane_steps, 1)

    @property
    def agent_steps(self) -> int:
        return int(self.steps.astype(np.int64).sum())

    @property
    def num_agents(self) -> int:
        return self.returns.shape[0]

    def take(self, index) -> "Results":
        """The results of a subset of agents (NumPy fancy index on the agent axis)."""
        fields = {f.name: getattr(self, f.name) for f in dataclasses.fields(self)}
        return Results(**{k: (v[index] if isinstance(v, np.ndarray) else v)
                          for k, v in fields.items()})


# Loop-carried per-lane state. XLA:CPU gives every loop-carried array its own copy and update
# kernel each iteration (~1 ns a lane each); the fields are therefore packed, as int32 bits, into
# [W, <= 8] arrays (XLA:CPU fuses a concatenate of at most 8 operands into one kernel, measured:
# 9 operands -> one kernel per operand plus the concatenate). Fields a configuration does not
# use (the moving target outside the relocating world, the intrinsic return without an
# intrinsic reward) are constants, not carried.
_LANE_FIELDS = {
    "s": jnp.int32,        # current state
    "a": jnp.int32,        # action chosen at s
    "qsa": jnp.float32,    # Q(s, a) now (saves a gather from the Q tables)
    "e": jnp.int32,        # episode index
    "t": jnp.int32,        # steps taken this episode; -1: the next iteration only chooses the
                           # first action at S (after a time-out or a new agent)
    "ret": jnp.float32,    # external return so far
    "ctr": jnp.uint32,     # the agent's own iteration counter (its RNG position)
    "iret": jnp.float32,   # intrinsic return so far
    "nreloc": jnp.int32,   # relocations this episode
    "target_r": jnp.int32,  # relocating target, row
    "target_c": jnp.int32,  # relocating target, column
    "tvisits": jnp.int32,  # visits to the target since it moved
}
# The lane's agent and its parameters: loaded with the agent (one gather per refill instead of
# a gather per parameter per iteration); row n of the table (idle lanes) is zeros, so alpha = 0.
_AGENT_FIELDS = {"agent": jnp.int32, "key": jnp.uint32, "eps": jnp.float32,
                 "alpha": jnp.float32, "gamma": jnp.float32, "c": jnp.float32,
                 "beta": jnp.float32}
_MAX_CONCAT = 8


def _to_bits(x, dtype):
    x = jnp.asarray(x).astype(dtype)
    return x if dtype == jnp.int32 else lax.bitcast_convert_type(x, jnp.int32)


def _from_bits(x, dtype):
    return x if dtype == jnp.int32 else lax.bitcast_convert_type(x, dtype)


def _pack(values: dict, types: dict) -> tuple:
    """Fields (``[W]`` arrays) as a tuple of int32 ``[W, <= 8]`` arrays, in ``types`` order."""
    names = list(types)
    rows = [_to_bits(values[k], types[k]) for k in names]
    return tuple(jnp.stack(rows[i:i + _MAX_CONCAT], axis=-1)
                 for i in range(0, len(rows), _MAX_CONCAT))


def _unpack(packed: tuple, types: dict) -> dict:
    names = list(types)
    cols = [p[:, j] for p in packed for j in range(p.shape[1])]
    return {k: _from_bits(c, types[k]) for k, c in zip(names, cols)}


class _Carry(NamedTuple):
    lanes: tuple       # packed lane fields
    agents: tuple      # packed agent fields
    ptr: jax.Array     # next queue position
    q: jax.Array       # f32 [(n + 1) * S, A]: every agent's Q table, row agent * S + state
    stats: jax.Array   # f32 [n + 1, E + 1, _NSTAT]: per-episode statistics (column E: scratch)
    visits: jax.Array  # int32 [(n + 1) * S]
    last: jax.Array    # int32 [(n + 1) * S]
    hist: jax.Array
    hist_n: jax.Array
    iters: jax.Array


def _epsilon(cfg: Config, eps_param, episode):
    if cfg.method.schedule == "tde":
        return exploration.tde_epsilon(episode, cfg.episodes, cfg.tau, cfg.epsilon0)
    return eps_param


def _materialise(x, one):
    """``x`` unchanged (``x / 1.0`` is exact; small ints survive the float round trip), computed
    once. XLA:CPU fuses cheap element-wise producers into every consumer, so the
    epsilon-greedy choice (a ~60-op chain over the A columns) was recomputed in each of the
    three fusions that use it; a division is "expensive" to XLA's fusion pass, which then
    materialises it once instead. ``one`` must be a runtime 1.0 (a constant would be folded).
    Measured: 22 -> 10 ns a lane for the choice and its three consumers."""
    if jnp.issubdtype(x.dtype, jnp.integer):
        return (x.astype(jnp.float32) / one).astype(x.dtype)
    return x / one


def _phase_widths(w0: int, min_width: int = 16, phases: int = 5) -> tuple:
    """Lane-pool widths of the successive phases: halving from ``w0``, at most ``phases``, none
    below ``min_width`` (a narrower pool costs more per lane than its idle lanes save)."""
    widths = [w0]
    while len(widths) < phases and widths[-1] // 2 >= min_width:
        widths.append(widths[-1] // 2)
    return tuple(widths)


def _local_loop(env: GridWorld, cfg: Config, n: int):
    """The per-device learning loop over ``n`` agent slots: ``(params, queue) -> outputs``."""
    nxt_np, rew_np, term_np = env.tables()
    n_states, n_actions = nxt_np.shape
    E, H = cfg.episodes, cfg.horizon
    W0 = min(cfg.lanes, n)
    widths = _phase_widths(W0)
    start = env.start_index
    reloc = env.relocate_every > 0
    kind = cfg.method.intrinsic
    n_goals = env.num_goals if kind == "cpm" else 1
    theta = cfg.theta if kind == "cpm" else 1
    width = env.width
    # One [S * A, 3] int32 table (next state, reward bits, terminal): one gather per step
    # instead of three.
    env_np = np.stack([nxt_np, rew_np.astype(np.float32).view(np.int32), term_np],
                      axis=-1).reshape(n_states * n_actions, 3).astype(np.int32)
    init_target = tuple(int(v) for v in env.initial_target)
    lane_types = {k: v for k, v in _LANE_FIELDS.items()
                  if (k != "iret" or kind != "none")
                  and (k not in ("nreloc", "target_r", "target_c", "tvisits") or reloc)}
    lane_consts = dict(iret=0.0, nreloc=0, target_r=init_target[0], target_c=init_target[1],
                       tvisits=0)

    def run(params: Params, queue):
        envtab = jnp.asarray(env_np)
        pstar = jnp.asarray(env.optimal_steps, jnp.float32)
        ptab = _pack(dict(agent=jnp.arange(n, dtype=jnp.int32), key=rng.seed_key(params.seed),
                          eps=params.epsilon, alpha=params.alpha, gamma=params.gamma,
                          c=params.c, beta=params.beta), _AGENT_FIELDS)
        ptab = tuple(jnp.concatenate([p, jnp.zeros((1,) + p.shape[1:], p.dtype)]) for p in ptab)
        ptab = (ptab[0].at[n, 0].set(n),) + ptab[1:]  # the idle row's agent id is n

        def load(agent):
            return tuple(p[agent] for p in ptab)

        n_real = jnp.sum(queue < n, dtype=jnp.int32)
        one = jnp.where(n_real >= 0, 1.0, 2.0).astype(jnp.float32)  # 1.0, unknown to XLA
        agent0 = queue[:W0].astype(jnp.int32)
        zi = jnp.zeros((W0,), jnp.int32)
        lanes = dict(s=zi + start, a=zi, qsa=zi, e=zi, t=zi - 1, ret=zi, ctr=zi, iret=zi,
                     nreloc=zi, target_r=zi + init_target[0], target_c=zi + init_target[1],
                     tvisits=zi)
        carry = _Carry(
            lanes=_pack(lanes, lane_types), agents=load(agent0), ptr=jnp.int32(W0),
            q=jnp.zeros(((n + 1) * n_states, n_actions), jnp.float32),
            stats=jnp.zeros((n + 1, E + 1, _NSTAT), jnp.float32),
            visits=jnp.zeros(((n + 1) * n_states,), jnp.int32),
            last=jnp.full(((n + 1) * n_states,), -1, jnp.int32),
            hist=jnp.zeros((n + 1, n_goals, theta), jnp.float32),
            hist_n=jnp.zeros((n + 1, n_goals), jnp.int32),
            iters=jnp.zeros((), jnp.int32))

        def cond(cs: _Carry, w_next):
            # Every agent finishes exactly once and takes one queue slot, so ptr - W0 agents are
            # done: scalar tests instead of a reduction over the lanes.
            running = cs.ptr - W0 < n_real
            if w_next is None:
                return running
            # the queue is empty and the live agents fit the next, smaller pool
            return running & ~((cs.ptr >= n_real) & (n_real - (cs.ptr - W0) <= w_next))

        def body(cs: _Carry, W):
            L = _unpack(cs.lanes, lane_types)
            for k, v in lane_consts.items():
                L.setdefault(k, jnp.full((W,), v, _LANE_FIELDS[k]))
            P_ = _unpack(cs.agents, _AGENT_FIELDS)
            aid = P_["agent"]
            live = aid < n
            real = live & (L["t"] >= 0)  # lanes that take an environment step
            # u[:, 0]: explore?; u[:, 1]: which random action or which tied maximiser (only one
            # is used in a step); u[:, 2]: the relocation draw.
            u = rng.uniforms(P_["key"], L["ctr"], 3 if reloc else 2)

            # --- the environment step, from the tables derived from GridWorld.step
            s, a, qsa_old = L["s"], L["a"], L["qsa"]
            step = envtab[s * n_actions + a]
            s2, r, tid = step[:, 0], _from_bits(step[:, 1], jnp.float32), step[:, 2]
            goal = tid
            target = jnp.stack([L["target_r"], L["target_c"]], axis=-1)
            tvisits, relocated = L["tvisits"], jnp.zeros((W,), bool)
            if reloc:
                tcell = L["target_r"] * width + L["target_c"]
                hit = (s2 == tcell) & real
                tid = jnp.where(hit, 0, -1)
                goal = jnp.where(hit, tcell, -1)
                r = r + jnp.where(hit, float(env.terminal_rewards[0]), 0.0)
                tvisits, target, relocated = jax.vmap(env.visit_target)(
                    tvisits, target, hit, u[:, 2])
            s2 = jnp.where(real, s2, start)
            r = jnp.where(real, r, 0.0)
            terminated = real & (tid >= 0)
            t1 = L["t"] + 1
            truncated = real & ~terminated & (t1 >= H)
            ended = terminated | truncated
            srow = aid * n_states  # the agent's first row in the flat tables

            # --- intrinsic reward (§3.4), on reaching a terminal (count bonus: every step)
            ri = jnp.zeros((W,), jnp.float32)
            hist, hist_n = cs.hist, cs.hist_n
            if kind in ("im", "cm", "cpm"):
                g = jnp.maximum(goal, 0)
                lg = intrinsic.misachievement(pstar[g], t1, cfg.band)
                if kind == "im":
                    ri = intrinsic.im_reward(lg, P_["c"])
                elif kind == "cm":
                    ri = intrinsic.cm_reward(lg, P_["c"])
                else:
                    n_prev = hist_n[aid, g]
                    k = jnp.minimum(n_prev, theta)
                    window = hist[aid, g]  # [W, theta]
                    valid = jnp.arange(theta) < k[:, None]
                    mean = col_sum(jnp.where(valid, window, 0.0)) / jnp.maximum(k, 1)
                    ri = intrinsic.cpm_reward(lg, mean, k, P_["c"], cfg.cpm_first)
                    widx = jnp.where(terminated, aid, n)
                    hist = hist.at[widx, g, n_prev % theta].set(lg)
                    hist_n = hist_n.at[widx, g].add(1)
                ri = jnp.where(terminated, ri, 0.0)
            elif kind == "count":
                ri = jnp.where(real, intrinsic.count_reward(cs.visits[srow + s2], P_["beta"]),
                               0.0)

            # --- the next action (Alg. 3): at S after a terminal, else at s2
            s_sel = jnp.where(terminated, start, s2)
            eps_sel = _epsilon(cfg, P_["eps"], L["e"] + terminated)
            row = cs.q[srow + s_sel]  # [W, A]
            a2 = exploration.epsilon_greedy(row, eps_sel, u[:, 0], u[:, 1], u[:, 1],
                                            cfg.random_ties)
            a2 = _materialise(a2, one)
            q_next = _materialise(col_select(row, a2), one)

            # --- the TD update (Alg. 1/2): a terminal does not bootstrap, a time-out does
            discount = jnp.where(terminated, 0.0, P_["gamma"])
            r_total = r + ri
            if cfg.method.td == "sarsa":
                target_v = r_total + discount * q_next  # td.sarsa_target, its gather reused
            elif cfg.method.td == "qlearning":
                target_v = td.q_learning_target(r_total, discount, row)
            else:
                probs = exploration.policy_probs(row, eps_sel, cfg.random_ties)
                target_v = td.expected_sarsa_target(r_total, discount, row, probs)
            delta = jnp.where(real, td.td_update(qsa_old, target_v, P_["alpha"]) - qsa_old, 0.0)
            q = cs.q.at[srow + s, a].add(delta)
            # Q(s_sel, a2) for the next update: the row was read before this update, so where
            # the next pair is the one just updated, take the updated value.
            same = real & (s_sel == s) & (a2 == a)
            qsa = jnp.where(same, qsa_old + delta, q_next)

            vidx = srow + s2
            visits = cs.visits.at[vidx].add(real.astype(jnp.int32))
            # episodes only increase, so the last write is the last visit
            last = cs.last.at[jnp.where(real, vidx, n * n_states)].set(L["e"])

            # --- per-episode statistics, written at the agent's episode index
            ret = L["ret"] + r
            iret = L["iret"] + ri
            nreloc = L["nreloc"] + relocated.astype(jnp.int32)
            stat_row = jnp.stack([ret, iret, t1.astype(jnp.float32),
                                  jnp.where(terminated, tid, -1).astype(jnp.float32),
                                  _epsilon(cfg, P_["eps"], L["e"]) * jnp.ones((W,), jnp.float32),
                                  nreloc.astype(jnp.float32)], axis=-1)
            stats = cs.stats.at[aid, jnp.where(ended, L["e"], E)].set(stat_row)

            # --- advance the lanes; a lane whose agent is done loads the next from the queue
            e = L["e"] + ended.astype(jnp.int32)
            finished = live & (e >= E)

            def refill(_):
                slot = cs.ptr + jnp.cumsum(finished.astype(jnp.int32)) - 1
                new_agent = jnp.where(slot < n, queue[jnp.clip(slot, 0, n - 1)], n)
                loaded = load(jnp.where(finished, new_agent, aid).astype(jnp.int32))
                return loaded, cs.ptr + jnp.sum(finished, dtype=jnp.int32)  # int32 under x64 too

            # Agents finish rarely (once per E episodes), so the queue's cumsum (a slow
            # reduce-window on XLA:CPU, ~8 ns a lane) and the parameter gather run only then.
            agents, ptr = lax.cond(jnp.any(finished), refill, lambda _: (cs.agents, cs.ptr),
                                   None)
            reset_ep = ended | finished
            lanes = dict(
                s=jnp.where(finished, start, s_sel),
                a=jnp.where(finished, 0, a2),
                qsa=jnp.where(finished, 0.0, qsa),
                e=jnp.where(finished, 0, e),
                # -1: a time-out or a new agent spends the next iteration choosing at S
                t=jnp.where(truncated | finished, -1, jnp.where(reset_ep | ~real, 0, t1)),
                ret=jnp.where(reset_ep, 0.0, ret),
                ctr=jnp.where(finished, jnp.uint32(0), L["ctr"] + jnp.uint32(1)),
                iret=jnp.where(reset_ep, 0.0, iret),
                nreloc=jnp.where(reset_ep, 0, nreloc),
                target_r=jnp.where(finished, init_target[0], target[:, 0]),
                target_c=jnp.where(finished, init_target[1], target[:, 1]),
                tvisits=jnp.where(finished, 0, tvisits))
            return _Carry(lanes=_pack(lanes, lane_types), agents=agents, ptr=ptr, q=q,
                          stats=stats, visits=visits, last=last, hist=hist, hist_n=hist_n,
                          iters=cs.iters + 1)

        # The pool shrinks as the queue drains: a phase ends when its live agents fit the next
        # width, and they are compacted into its first lanes. Measured on the headline study
        # (3000 agents, 2 devices): one 512-lane pool spends 39% of its lane-iterations idle
        # while the last long agents finish; the per-lane cost stays that of a wide pool for
        # the bulk of the work.
        # float32: iterations x lanes can pass 2**31 on big batches (7 significant digits are
        # plenty for a fraction)
        lane_steps = jnp.zeros((), jnp.float32)
        for k, W in enumerate(widths):
            w_next = widths[k + 1] if k + 1 < len(widths) else None
            if k:
                live = (carry.agents[0][:, 0] < n).astype(jnp.int32)
                keep = jnp.argsort(1 - live, stable=True)[:W]
                carry = carry._replace(lanes=tuple(p[keep] for p in carry.lanes),
                                       agents=tuple(p[keep] for p in carry.agents),
                                       iters=jnp.zeros((), jnp.int32))
            carry = lax.while_loop(functools.partial(cond, w_next=w_next),
                                   functools.partial(body, W=W), carry)
            lane_steps = lane_steps + carry.iters.astype(jnp.float32) * W
        out = carry
        # Every episode starts on S: count those occupations too.
        visits = out.visits.reshape(n + 1, n_states)[:n].at[:, start].add(E)
        last = out.last.reshape(n + 1, n_states)[:n].at[:, start].set(E - 1)
        stats = out.stats[:n, :E]
        result = dict(stats=stats, visits=visits, last=last, lane_steps=lane_steps[None])
        if cfg.return_q:
            result["q"] = out.q.reshape(n + 1, n_states, n_actions)[:n]
        return result

    return run


_ENVS: dict = {}


@functools.lru_cache(maxsize=32)
def _compiled_for(env_key, cfg: Config, n: int, devices: tuple):
    env = _ENVS[env_key]
    mesh = Mesh(np.array(devices), ("agents",))
    run = jax.shard_map(_local_loop(env, cfg, n), mesh=mesh, in_specs=(P("agents"), P("agents")),
                        out_specs=P("agents"), check_vma=False)
    return jax.jit(run), mesh


def compiled(env: GridWorld, cfg: Config, n: int, devices: tuple):
    """The jitted, sharded loop for ``n`` agent slots per device, cached by the world's content
    (two equal worlds share one compile)."""
    key = env.content_key
    _ENVS.setdefault(key, env)
    return _compiled_for(key, cfg, n, tuple(devices))


def default_devices() -> tuple:
    return tuple(jax.devices())


def cost_order(params: Params) -> np.ndarray:
    """Queue order, longest predicted agents first (docs/design.md §4: starting the long agents first
    keeps the lanes busy to the end). A heuristic fitted to the first grid world's appendix
    study (mean steps over 100 episodes, horizon 5000, per alpha x gamma x epsilon cell): agents
    that learn slowly (small alpha) with 0 < gamma < 1 and some exploration are the longest
    (~460k steps at alpha 0.25, epsilon 0.1), non-learners (alpha = 0: ~170k) and myopic ones
    (gamma = 0: ~110k) come next, gamma = 1 and tiny epsilon are short (~20-70k). It changes
    speed only, never results."""
    eps = np.asarray(params.epsilon, np.float64)
    alpha = np.asarray(params.alpha, np.float64)
    gamma = np.asarray(params.gamma, np.float64)
    learner = 22 + 440 * np.minimum(np.sqrt(eps / 0.05), 1.0)
    learner = learner * (1 - 0.6 * alpha ** 2) * np.where(gamma >= 1, 0.2, 1.0)
    cost = np.where(alpha == 0, 167.0, np.where(gamma == 0, 110.0, learner))
    return np.argsort(-cost, kind="stable")


def learn(env: GridWorld, config: Config, params: Params, devices=None,
          max_batch: int | None = None, progress=None) -> Results:
    """Run every agent's learning life; returns :class:`Results` in the order of ``params``.

    The batch is ordered by :func:`cost_order`, dealt round-robin over ``devices`` (default all
    of ``jax.devices()``), and split into calls of at most ``max_batch`` agents (one compile:
    every call has the same shape). ``progress(done, total)`` is called after each call.
    """
    validate_config(config)
    if not isinstance(params, Params):
        raise TypeError("params must be a jaxim.engine.Params (see make_params)")
    devices = tuple(devices or default_devices())

    def run_one(idx, per_dev):
        return run_chunk(env, config, params, idx, devices, per_dev)

    def report(done, total, seconds, steps):
        if progress is not None:
            progress(done, total)

    return run_chunks(params, len(devices), run_one, max_batch=max_batch, progress=report)


def run_chunks(params: Params, n_devices: int, run_one, *, max_batch: int | None = None,
               slots=None, progress=None) -> Results:
    """The chunk loop shared by :func:`learn` and :func:`jaxim.sweep.run_agents`: order the
    agents by :func:`cost_order`, split them into calls of at most ``max_batch``, get each
    call's :class:`Results` from ``run_one(idx, slots_per_device)`` (which may run it or load it
    from a file), and merge them back into the order of ``params``. ``slots(n)`` may round the
    slots per device up (so calls of nearby sizes share a compile). ``progress(done, total,
    seconds, agent_steps)`` is called after each call."""
    import time

    total = int(params.seed.shape[0])
    if total == 0:
        raise ValueError("no agents to run")
    order = cost_order(params)
    chunk = total if max_batch is None else min(_positive_int("max_batch", max_batch), total)
    per_dev = -(-chunk // n_devices)
    if slots is not None:
        per_dev = slots(per_dev)
    outs = []
    for lo in range(0, total, chunk):
        idx = order[lo:lo + chunk]
        t0 = time.perf_counter()
        out = run_one(idx, per_dev)
        outs.append((idx, out))
        if progress is not None:
            progress(min(lo + chunk, total), total, time.perf_counter() - t0, out.agent_steps)
    res = _merge(outs, total)
    res.useful_steps = sum(o.useful_steps for _, o in outs)
    res.lane_steps = sum(o.lane_steps for _, o in outs)
    return res


def run_chunk(env: GridWorld, config: Config, params: Params, idx: np.ndarray, devices: tuple,
              per_dev: int) -> Results:
    """One compiled call on the agents ``idx`` (already in queue order): agent ``idx[r]`` goes to
    device ``r % D`` at local slot ``r // D``; slots past the end stay empty."""
    n_dev = len(devices)
    slots = per_dev * n_dev
    m = len(idx)
    if m > slots:
        raise ValueError(f"{m} agents do not fit {n_dev} devices x {per_dev} slots")
    r = np.arange(m)
    flat_pos = (r % n_dev) * per_dev + r // n_dev  # position in the device-major global array
    gathered = np.zeros(slots, dtype=np.int64)
    gathered[flat_pos] = idx
    filled = np.zeros(slots, dtype=bool)
    filled[flat_pos] = True
    local_params = Params(*(np.where(filled, np.asarray(p)[gathered], 0).astype(np.asarray(p).dtype)
                            for p in params))
    local_slot = np.tile(np.arange(per_dev, dtype=np.int32), n_dev)
    queue = np.where(filled, local_slot, per_dev).astype(np.int32)
    # Filled slots come first on each device (r // D increases), so the queue is in cost order.
    fn, mesh = compiled(env, config, per_dev, devices)
    sharding = NamedSharding(mesh, P("agents"))
    # make_array_from_callback builds the global arrays from each process's own shards, so the
    # same code serves one process and N cooperating ones (jax.distributed); every process
    # passes the same host arrays, and gets the whole result back.
    args = jax.tree.map(lambda x: jax.make_array_from_callback(x.shape, sharding,
                                                               lambda i, x=x: x[i]),
                        (local_params, queue))
    out = fn(*args)
    if jax.process_count() > 1:
        from jax.experimental import multihost_utils

        out = multihost_utils.process_allgather(out, tiled=True)
    out = jax.device_get(out)
    sel = flat_pos
    stats = out["stats"][sel]
    res = Results(
        returns=stats[..., _RET], intrinsic=stats[..., _IRET],
        steps=stats[..., _STEPS].astype(np.int32), terminal=stats[..., _TERM].astype(np.int32),
        epsilon=stats[..., _EPS], relocations=stats[..., _RELOC].astype(np.int32),
        visits=out["visits"][sel], last_visit=out["last"][sel],
        q=out["q"][sel] if config.return_q else None,
        # Every real step belongs to a finished episode: the useful steps are the steps column
        # (summed here in int64; a device-side int32 sum overflows on big studies).
        useful_steps=int(stats[..., _STEPS].astype(np.int64).sum()),
        lane_steps=int(round(float(out["lane_steps"].astype(np.float64).sum()))))
    return res


def _merge(outs, total: int) -> Results:
    first = outs[0][1]
    merged = {}
    for f in dataclasses.fields(Results):
        v = getattr(first, f.name)
        if isinstance(v, np.ndarray):
            arr = np.empty((total,) + v.shape[1:], dtype=v.dtype)
            for idx, o in outs:
                arr[idx] = getattr(o, f.name)
            merged[f.name] = arr
        else:
            merged[f.name] = v
    return Results(**merged)
