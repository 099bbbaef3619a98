"""What a run returns, and how the results of several calls are merged back into one."""

from __future__ import annotations

import dataclasses

import numpy as np

# Column layout of the loop's per-episode statistics array [agents, E, NSTAT].
RET, IRET, STEPS, TERM, EPS, RELOC, TCELL = range(7)
NSTAT = 7


@dataclasses.dataclass
class Results:
    """What the engine returns, as NumPy arrays over ``[agents, ...]``.

    Per episode ``[agents, E]``: ``returns`` (external), ``intrinsic``, ``steps``, ``terminal``
    (index into the world's ``terminal_names``; -1 for a time-out), ``epsilon`` (used in that
    episode), ``relocations`` (target moves in that episode, scenario 3), ``target_cell`` (the
    flat cell ``row * width + col`` the relocating target stood on during that episode, so its
    optimum ``env.optimal_steps[target_cell]`` is the episode's own; -1 in other worlds). Per state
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
    target_cell: np.ndarray | None = None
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


def from_outputs(out: dict, sel: np.ndarray, return_q: bool, episodes: int) -> Results:
    """:class:`Results` of the agents at rows ``sel`` of one compiled call's host outputs (their
    first ``episodes`` columns of statistics: the loop holds a few spare ones)."""
    stats = out["stats"][sel, :episodes]
    return Results(
        returns=stats[..., RET], intrinsic=stats[..., IRET],
        steps=stats[..., STEPS].astype(np.int32), terminal=stats[..., TERM].astype(np.int32),
        epsilon=stats[..., EPS], relocations=stats[..., RELOC].astype(np.int32),
        visits=out["visits"][sel], last_visit=out["last"][sel],
        q=out["q"][sel] if return_q else None,
        target_cell=stats[..., TCELL].astype(np.int32),
        # Every real step belongs to a finished episode: the useful steps are the steps column
        # (summed here in int64; a device-side int32 sum overflows on big studies).
        useful_steps=int(stats[..., STEPS].astype(np.int64).sum()),
        lane_steps=int(round(float(out["lane_steps"].astype(np.float64).sum()))))


def merge(outs, total: int) -> Results:
    """One :class:`Results` over ``total`` agents from ``[(agent indices, Results), ...]``; the
    loop counters are summed."""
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
    res = Results(**merged)
    res.useful_steps = sum(o.useful_steps for _, o in outs)
    res.lane_steps = sum(o.lane_steps for _, o in outs)
    return res
