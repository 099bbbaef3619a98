"""What a run is: the method, the static configuration and the per-agent parameters, validated
before anything compiles (every error names the field, the bad value and what is allowed)."""

from __future__ import annotations

import contextlib
import dataclasses
import math
from typing import NamedTuple

import jax
import numpy as np

from .. import thesis
from .rules import INTRINSIC_RULES, INTRINSICS, SCHEDULES, TD_RULES

CPM_FIRST = ("zero-reward", "zero-mean")
#: The engine's float precisions (:attr:`Config.precision`).
PRECISIONS = ("float32", "float64")


@dataclasses.dataclass(frozen=True)
class Method:
    """A learner: TD rule, epsilon schedule, intrinsic reward (names in ``TD_RULES``,
    ``SCHEDULES``, ``INTRINSICS``)."""

    td: str = "sarsa"
    schedule: str = "constant"
    intrinsic: str = "none"


#: The named methods: the thesis's five (§3.2-3.4) and the additions beyond them;
#: :func:`register_method` adds more.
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
    mean taken as 0), see ``agents.intrinsic.cpm_reward``; precision: the float type of the
    learning arithmetic, "float32" or "float64" (see :func:`float_dtype`).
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
    precision: str = "float32"


def float_dtype(cfg: Config) -> np.dtype:
    """The float type of ``cfg``'s learning arithmetic: the Q tables and Q(s, a), the returns
    and intrinsic returns, the intrinsic rewards and their state (CPM's window), the per-agent
    epsilon, alpha, gamma, c and beta, and the per-episode statistics the loop writes. The
    random numbers stay float32 (:mod:`jaxim.rng`) and TDE's epsilon is computed in float32,
    so the two precisions draw the same random stream and differ only through that
    arithmetic."""
    return np.dtype(cfg.precision)


def precision_scope(cfg: Config):
    """The JAX mode ``cfg``'s loop is traced and run in: ``jax.enable_x64(True)`` for float64
    (JAX has no float64 without it), scoped to the call so that the caller's own
    ``jax_enable_x64`` setting is never changed; float32 runs in the caller's mode as it is."""
    return jax.enable_x64(True) if cfg.precision == "float64" else contextlib.nullcontext()


class Params(NamedTuple):
    """Per-agent numbers, each an array ``[agents]``: epsilon, alpha, gamma (Alg. 2-3), the
    intrinsic constant c (§3.4), the count bonus beta, and the integer seed."""

    epsilon: np.ndarray
    alpha: np.ndarray
    gamma: np.ndarray
    c: np.ndarray
    beta: np.ndarray
    seed: np.ndarray


def _check_method(m: Method) -> Method:
    for field, allowed in (("td", TD_RULES), ("schedule", SCHEDULES), ("intrinsic", INTRINSICS)):
        if getattr(m, field) not in allowed:
            raise ValueError(f"unknown {field} {getattr(m, field)!r}; valid: {', '.join(allowed)}")
    return m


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
    return _check_method(m)


def register_method(name: str, method: Method) -> None:
    """Add ``name`` to :data:`METHODS`, so that ``run_grid(env, name)`` and the study's
    ``--methods name`` run it. ``method``'s rules must exist (see
    :func:`jaxim.engine.register_intrinsic`); a name already taken is refused."""
    if not isinstance(name, str) or not name or "," in name or name != name.strip():
        raise ValueError(f"method name must be a non-empty string without commas or surrounding "
                         f"spaces, got {name!r}")
    if name in METHODS:
        raise ValueError(f"method {name!r} is already registered; taken: {', '.join(METHODS)}")
    if not isinstance(method, Method):
        raise TypeError(f"method must be a jaxim.engine.Method, got {method!r}")
    METHODS[name] = _check_method(method)


#: The largest count the engine holds (its counters are int32).
INT32_MAX = 2**31 - 1
#: The largest magnitude a float32 holds; a larger finite float64 becomes inf in the engine.
FLOAT32_MAX = float(np.finfo(np.float32).max)


def positive_int(name, value, high: int = INT32_MAX) -> int:
    """``value`` as an int, or a ``ValueError`` naming ``name`` unless it is an integer in
    ``[1, high]`` (default: what an int32 holds, the engine's counters)."""
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
        raise ValueError(f"{name} must be a positive integer, got {value!r}")
    if value > high:
        raise ValueError(f"{name} must be at most {high:,} (the engine counts in int32), got "
                         f"{value!r}")
    return int(value)


def float32_finite(name: str, values) -> np.ndarray:
    """``values`` as float32, or a ``ValueError`` naming ``name`` and the first value that is
    not a finite float32 (NaN, inf, or a float64 beyond +-3.4e38 that would overflow)."""
    v = np.asarray(values, dtype=np.float64)
    if not np.isfinite(v).all():
        raise ValueError(f"{name} must be finite, got {v[~np.isfinite(v)].ravel()[0].item()!r}")
    big = np.abs(v) > FLOAT32_MAX
    if big.any():
        raise ValueError(f"{name} must be within +-3.4e38 (the engine computes in float32), "
                         f"got {v[big].ravel()[0].item()!r}")
    tiny = (v != 0) & (np.abs(v) < np.finfo(np.float32).tiny)
    if tiny.any():
        raise ValueError(f"{name} {v[tiny].ravel()[0].item()!r} would flush to zero in float32 "
                         "(the engine computes in float32): give 0 or a value of at least "
                         "1.2e-38 in magnitude")
    return v.astype(np.float32)


def episode_capacity(episodes: int) -> int:
    """The episode columns a compiled loop holds: at least 16, else E rounded up to a multiple
    of a quarter of its highest power of two (under 25% spare), so that runs of nearby episode
    counts share one compile (docs/design.md §4): 1-16 -> 16, 20 -> 20, 100 -> 112,
    300 -> 320, 5000 -> 5120."""
    shift = max(0, int(episodes).bit_length() - 3)
    return max(16, -(-int(episodes) >> shift) << shift)


#: The :class:`Config` fields that the compiled loop takes as values of the run
#: (:class:`jaxim.engine.loop.RunValues`), not compiled in: runs that differ only in them share
#: one compile (docs/design.md §4.8).
RUN_VALUES = ("episodes", "horizon", "tau", "epsilon0")


def compile_key(cfg: Config) -> tuple[Config, int]:
    """What a compiled loop depends on: ``cfg`` with its :data:`RUN_VALUES` set to None (the
    loop reads them from :class:`~jaxim.engine.loop.RunValues`; a rule that read them from the
    config would fail when traced, not run with a stale number) and ``return_q`` True (the loop
    always computes Q; :func:`~jaxim.engine.schedule.run_chunk` leaves it on the device when it
    is not asked for), and the episode capacity."""
    return (dataclasses.replace(cfg, return_q=True, **dict.fromkeys(RUN_VALUES)),
            episode_capacity(cfg.episodes))


def validate_config(cfg: Config) -> Config:
    """Raise ``ValueError`` naming the field, its value and what is allowed."""
    resolve_method(cfg.method)
    for name in ("episodes", "horizon", "theta", "lanes"):
        positive_int(name, getattr(cfg, name))
    if cfg.episodes * (cfg.horizon + 1) > INT32_MAX:
        raise ValueError(f"episodes x (horizon + 1) = {cfg.episodes * (cfg.horizon + 1):,} "
                         f"visits of one state could pass the int32 counters ({INT32_MAX:,}): "
                         "run fewer episodes or a shorter horizon")
    if not (cfg.tau > 0 and math.isfinite(cfg.tau)):
        raise ValueError(f"tau must be a positive number, got {cfg.tau!r}")
    with np.errstate(over="ignore", under="ignore"):  # an overflow is the error below
        scale = np.float32(cfg.tau) * np.float32(cfg.episodes)
    if not (np.isfinite(scale) and scale >= np.finfo(np.float32).tiny):
        raise ValueError(f"tau x episodes = {cfg.tau * cfg.episodes!r} is not a normal float32 "
                         "(TDE's epsilon would be NaN or stuck): tau must be within about "
                         f"[{float(np.finfo(np.float32).tiny) / cfg.episodes:.3g}, "
                         f"{FLOAT32_MAX / cfg.episodes:.3g}] for {cfg.episodes} episodes, "
                         f"got {cfg.tau!r}")
    if not 0 <= cfg.epsilon0 <= 1:
        raise ValueError(f"epsilon0 must be in [0, 1], got {cfg.epsilon0!r}")
    if not (cfg.band >= 0 and math.isfinite(cfg.band)):
        raise ValueError(f"band must be a non-negative number, got {cfg.band!r}")
    for name in ("random_ties", "return_q"):
        if not isinstance(getattr(cfg, name), (bool, np.bool_)):
            raise ValueError(f"{name} must be True or False, got {getattr(cfg, name)!r}")
    if cfg.cpm_first not in CPM_FIRST:
        raise ValueError(f"cpm_first must be one of {', '.join(CPM_FIRST)}, got {cfg.cpm_first!r}")
    check_precision(cfg.precision)
    return cfg


def check_precision(precision) -> str:
    """``precision``, or a ``ValueError`` naming it and :data:`PRECISIONS`."""
    if not isinstance(precision, str) or precision not in PRECISIONS:
        raise ValueError(f"precision must be one of {', '.join(PRECISIONS)}, got {precision!r}")
    return precision


#: Window entries that cost about one plain step's work (measured: CPM with theta = 1000 ran
#: at a sixth of its theta = 10 speed on the gridworld).
WINDOW_PER_STEP = 200


def _state_shapes(env, cfg: Config) -> dict:
    rule = INTRINSIC_RULES.get(cfg.method.intrinsic)
    return rule.state(env, cfg) if rule is not None and rule.state is not None else {}


def state_bytes(env, cfg: Config) -> int:
    """Bytes of one agent's intrinsic-reward state in the loop (CPM: a window of ``theta``
    misachievements per goal), which a call's working set holds besides the results."""
    return sum(int(np.prod(shape, dtype=np.int64)) * np.dtype(dtype).itemsize
               for shape, dtype in _state_shapes(env, cfg).values())


def step_cost(env, cfg: Config) -> float:
    """A step's work under ``cfg`` in plain steps: CPM reads its goal's whole window of
    ``theta`` entries on every step, so its steps cost about ``1 + theta / WINDOW_PER_STEP``."""
    longest = max((shape[-1] for shape, _ in _state_shapes(env, cfg).values() if shape),
                  default=0)
    return 1.0 + longest / WINDOW_PER_STEP


def make_params(n: int | None = None, *, epsilon=0.1, alpha=0.5, gamma=0.5, c=-100.0, beta=0.1,
                seed=0, precision: str = "float32") -> Params:
    """Per-agent parameters, broadcast to ``[n]`` (n inferred from the longest argument), with
    range checks that name the parameter, the bad value and the allowed range. The numbers are
    held as ``precision`` floats: a float64 run (``Config(precision="float64")``) given float32
    parameters learns with their float32 values."""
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
            raise ValueError(f"{k} must be in [0, 1], got {v[bad][0].item()!r}")
    for k in ("c", "beta"):
        float32_finite(k, out[k])
    seeds = out["seed"]
    if not np.issubdtype(seeds.dtype, np.integer) or (seeds < 0).any() or (seeds >= 2**32).any():
        bad = seeds if not np.issubdtype(seeds.dtype, np.integer) else seeds[(seeds < 0)
                                                                             | (seeds >= 2**32)]
        raise ValueError(f"seed must be integers in [0, 2**32), got {bad.ravel()[0].item()!r}")
    ft = np.dtype(check_precision(precision))
    return Params(epsilon=out["epsilon"].astype(ft), alpha=out["alpha"].astype(ft),
                  gamma=out["gamma"].astype(ft), c=out["c"].astype(ft),
                  beta=out["beta"].astype(ft), seed=out["seed"].astype(np.uint32))
