"""What a run returns, and how the results of several calls are merged back into one."""

from __future__ import annotations

import dataclasses

import numpy as np

# Column layout of the loop's per-episode statistics array [agents, E, NSTAT + extras]: the
# engine's own columns, then the statistics of the world's mechanic, in its order.
RET, IRET, STEPS, TERM, EPS = range(5)
NSTAT = 5

#: The per-episode arrays every run has (a world's mechanic adds ``extras``).
EPISODE_FIELDS = ("returns", "intrinsic", "steps", "terminal", "epsilon")
#: The per-state arrays.
STATE_FIELDS = ("visits", "last_visit")


@dataclasses.dataclass(init=False)
class Results:
    """What the engine returns, as NumPy arrays over ``[agents, ...]``.

    Per episode ``[agents, E]``: ``returns`` (external), ``intrinsic``, ``steps``, ``terminal``
    (index into the world's ``terminal_names``; -1 for a time-out), ``epsilon`` (used in that
    episode). Per state ``[agents, S]``: ``visits`` (count, each episode's start included) and
    ``last_visit`` (the last episode the state was occupied; -1 never). ``q``: final Q tables
    ``[agents, S, A]`` (None if not asked for). ``extras``: the per-episode statistics the
    world's mechanic adds (:mod:`jaxim.envs.mechanic`), int32 ``[agents, E]`` by name, also
    read as attributes (``res.extras["x"]`` is ``res.x``); empty for a world without one.
    ``useful_steps`` / ``lane_steps``: real agent-steps and lanes x loop iterations, summed over
    devices and chunks. Extras may also be given by keyword (``Results(..., x=array)``).
    """

    returns: np.ndarray
    intrinsic: np.ndarray
    steps: np.ndarray
    terminal: np.ndarray
    epsilon: np.ndarray
    visits: np.ndarray
    last_visit: np.ndarray
    q: np.ndarray | None
    extras: dict
    useful_steps: int
    lane_steps: int

    def __init__(self, returns, intrinsic, steps, terminal, epsilon, visits, last_visit,
                 q=None, extras=None, useful_steps: int = 0, lane_steps: int = 0, **named):
        self.returns, self.intrinsic, self.steps = returns, intrinsic, steps
        self.terminal, self.epsilon = terminal, epsilon
        self.visits, self.last_visit, self.q = visits, last_visit, q
        clash = [k for k in named if k in (extras or {})]
        if clash:
            raise ValueError(f"extras {clash} given twice")
        self.extras = {**(extras or {}), **{k: v for k, v in named.items() if v is not None}}
        self.useful_steps, self.lane_steps = useful_steps, lane_steps

    def __getattr__(self, name):
        extras = self.__dict__.get("extras", {})
        if name in extras:
            return extras[name]
        raise AttributeError(f"Results has no attribute {name!r}; this world's extras: "
                             f"{', '.join(extras) or 'none'}")

    def __dir__(self):
        return sorted(set(super().__dir__()) | set(self.__dict__.get("extras", {})))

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

    def arrays(self) -> dict:
        """Every array by name (``q`` left out when None), the extras among them."""
        out = {k: getattr(self, k) for k in EPISODE_FIELDS + STATE_FIELDS + ("q",)}
        return {**{k: v for k, v in out.items() if v is not None}, **self.extras}

    def take(self, index) -> "Results":
        """The results of a subset of agents (NumPy fancy index on the agent axis)."""
        def cut(v):
            return v[index] if isinstance(v, np.ndarray) else v

        return Results(**{k: cut(getattr(self, k))
                          for k in EPISODE_FIELDS + STATE_FIELDS + ("q",)},
                       extras={k: cut(v) for k, v in self.extras.items()},
                       useful_steps=self.useful_steps, lane_steps=self.lane_steps)


def from_outputs(out: dict, sel: np.ndarray, return_q: bool, episodes: int,
                 extras: tuple = ()) -> Results:
    """:class:`Results` of the agents at rows ``sel`` of one compiled call's host outputs (their
    first ``episodes`` columns of statistics: the loop holds a few spare ones); ``extras``: the
    names of the statistics columns after the engine's (the world's mechanic's)."""
    stats = out["stats"][sel, :episodes]
    return Results(
        returns=stats[..., RET], intrinsic=stats[..., IRET],
        steps=stats[..., STEPS].astype(np.int32), terminal=stats[..., TERM].astype(np.int32),
        epsilon=stats[..., EPS],
        visits=out["visits"][sel], last_visit=out["last"][sel],
        q=out["q"][sel] if return_q else None,
        extras={k: stats[..., NSTAT + i].astype(np.int32) for i, k in enumerate(extras)},
        # Every real step belongs to a finished episode: the useful steps are the steps column
        # (summed here in int64; a device-side int32 sum overflows on big studies).
        useful_steps=int(stats[..., STEPS].astype(np.int64).sum()),
        lane_steps=int(round(float(out["lane_steps"].astype(np.float64).sum()))))


def merge(outs, total: int) -> Results:
    """One :class:`Results` over ``total`` agents from ``[(agent indices, Results), ...]``; the
    loop counters are summed."""
    first = outs[0][1]

    def gather(get):
        v = get(first)
        if not isinstance(v, np.ndarray):
            return v
        arr = np.empty((total,) + v.shape[1:], dtype=v.dtype)
        for idx, o in outs:
            arr[idx] = get(o)
        return arr

    res = Results(**{k: gather(lambda o, k=k: getattr(o, k))
                     for k in EPISODE_FIELDS + STATE_FIELDS + ("q",)},
                  extras={k: gather(lambda o, k=k: o.extras[k]) for k in first.extras})
    res.useful_steps = sum(o.useful_steps for _, o in outs)
    res.lane_steps = sum(o.lane_steps for _, o in outs)
    return res
