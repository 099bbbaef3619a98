"""What one queue for every method would buy: the tails of a finished study, simulated.

``python -m benchmarks.queues DIR`` reads a finished study's folder (``summary.json`` and
``arrays.npz``: every method's per-agent steps and terminals) and simulates the engine's lane
pool (:func:`benchmarks.ablations.pool_lane_steps`, which reproduces the engine's
``lane_steps``) in two ways:

- **separate** (what the study does): each method's parameter study is its own loop call, whose
  pool drains to its last agent before the next method starts;
- **one queue**: every method's agents in one loop call, back to back (the study's method
  order) or longest first, so one method's tail runs beside the next one's agents.

Both in the natural order and with the true lengths longest first (the best any order could
do). The lane-steps are turned into seconds with each method's own measured cost per
lane-step (its stage's ``run_seconds / lane_steps`` in ``summary.json``), the idle ones at
their mean: the least one loop call could take. One call for every method needs one loop body
that runs every method's rule on every lane (a per-lane choice of rule is a select over all of
them), so each lane-step costs more than its own method's; the last column is how much more it
may cost before one queue is no faster than the study's separate calls (compare it with
``python -m benchmarks.ablations methods``: each rule's cost over SARSA's).

The comparisons: a method's comparison depends on its own parameter study's ranking, so it can
join no call of its own study; the five comparisons could run as one call after the studies.
What that saves at most is the sum of their run seconds less the longest one's.
"""

from __future__ import annotations

import argparse
import json
import os

import numpy as np

from .ablations import agent_iterations, pool_lane_steps

def _widths(per_device: int) -> tuple:
    """The phase widths of a study's loop holding ``per_device`` agents per device: the pool
    starts at the smaller of the default lanes and the loop's slots, which ``sweep`` rounds up
    so that calls of nearby sizes share one compiled loop."""
    from jaxim.engine.lanes import phase_widths
    from jaxim.engine.spec import Config
    from jaxim.sweep import _slots

    return phase_widths(min(Config.lanes, _slots(per_device)))


def study_agents(folder: str) -> dict:
    """Per studied method: the iterations of each agent the engine ran (an ``alpha = 0`` agent
    once per epsilon and seed, as ``sweep`` runs it), in queue order, its steps, and the stage's
    measured ``run_seconds`` and ``lane_steps``."""
    with open(os.path.join(folder, "summary.json")) as f:
        summary = json.load(f)
    stages = {t["method"]: t for t in summary["stages"] if t["stage"] == "study"}
    out = {}
    with np.load(os.path.join(folder, "arrays.npz")) as z:
        for m, study in summary["parameter_study"].items():
            axes = study["grid"]
            steps, term = z[f"study_{m}_steps"], z[f"study_{m}_terminal"]
            shape = steps.shape
            mesh = np.meshgrid(*[np.asarray(axes[k]) for k in axes], indexing="ij")
            alpha = np.broadcast_to(mesh[list(axes).index("alpha")][..., None], shape[:-1])
            g_index = np.broadcast_to(np.indices(shape[:-2])[list(axes).index("gamma")][..., None],
                                      shape[:-1])
            run = ~((alpha == 0) & (g_index > 0))  # the copies sweep does not run
            st, te = steps.reshape(-1, shape[-1]), term.reshape(-1, shape[-1])
            keep = run.reshape(-1)
            out[m] = {"iters": agent_iterations(st[keep], te[keep]),
                      "steps": int(st[keep].astype(np.int64).sum()),
                      "run_seconds": stages[m]["run_seconds"],
                      "lane_steps": stages[m]["lane_steps"]}
    return out


def lane_steps(iters: np.ndarray, devices: int) -> int:
    """The pool's lane-steps over ``iters`` in queue order, dealt round-robin over devices."""
    per = -(-len(iters) // devices)
    return sum(pool_lane_steps(iters[d::devices], _widths(per)) for d in range(devices))


def simulate(agents: dict, devices: int) -> list:
    """Rows ``(layout, order, lane_steps, useful fraction, seconds at each method's cost, the
    break-even cost ratio of one loop body for all methods)``."""
    cost = {m: a["run_seconds"] / a["lane_steps"] for m, a in agents.items()}
    useful = sum(a["steps"] for a in agents.values())
    measured = sum(a["lane_steps"] for a in agents.values())
    now = sum(a["run_seconds"] for a in agents.values())
    rows = [("separate", "the engine's (measured)", measured, useful / measured, now, None)]
    for order in ("natural", "longest first"):
        def ordered(it):
            return it if order == "natural" else np.sort(it)[::-1]

        sep = {m: lane_steps(ordered(a["iters"]), devices) for m, a in agents.items()}
        total = sum(sep.values())
        rows.append(("separate", order, total, useful / total,
                     sum(cost[m] * sep[m] for m in agents), None))
        if order == "natural":
            queue = np.concatenate([a["iters"] for a in agents.values()])
        else:
            queue = np.sort(np.concatenate([a["iters"] for a in agents.values()]))[::-1]
        one = lane_steps(queue, devices)
        # idle lane-steps at the useful-weighted mean cost: the least a fused loop could take
        own = sum(cost[m] * a["steps"] for m, a in agents.items()) / (useful / one)
        rows.append(("one queue", "back to back" if order == "natural" else order, one,
                     useful / one, own, now / own))
    return rows


def main(argv=None):
    p = argparse.ArgumentParser(prog="python -m benchmarks.queues", allow_abbrev=False,
                                description=__doc__.splitlines()[0])
    p.add_argument("folder", help="a finished study's output folder")
    a = p.parse_args(argv)
    with open(os.path.join(a.folder, "summary.json")) as f:
        summary = json.load(f)
    agents = study_agents(a.folder)
    print(f"{summary['scenario']}: the parameter studies' lane pools, {summary['devices']} "
          "devices")
    print("| methods' loops | order | lane-steps | useful fraction | s at each method's cost "
          "| break-even cost of one body |")
    print("|---|---|---:|---:|---:|---:|")
    for layout, order, ls, frac, own, even in simulate(agents, summary["devices"]):
        print(f"| {layout} | {order} | {ls:,} | {frac:.3f} | {own:.1f} | "
              + (f"{even:.2f}x |" if even is not None else "- |"))
    cmp = [t["run_seconds"] for t in summary["stages"] if t["stage"] == "compare"]
    if cmp:
        print(f"comparisons: {sum(cmp):.2f} s run in {len(cmp)} calls; as one call at least "
              f"{max(cmp):.2f} s (the longest), so at most {sum(cmp) - max(cmp):.2f} s saved")


if __name__ == "__main__":
    main()
