"""Engine ablations, measured side by side in one process (docs/design.md §4: what each engine choice buys).

``python -m benchmarks.ablations methods``: per-agent-step cost of every method on every world,
and its ratio to SARSA's on the same world (the target: every ratio <= 2).
``python -m benchmarks.ablations order``: the useful fraction of each world's appendix grid in
the natural, shuffled and learned queue orders.
``python -m benchmarks.ablations widths``: the useful fraction of each world's appendix grid
under other phase-width rules and orders, from the per-agent lengths of one real run
(:func:`pool_lane_steps` reproduces the engine's ``lane_steps`` exactly).

Sizes are small by default (this is a shared 2-core machine); every row of one table comes from
one run, each timing the best of ``--repeats`` after a compile.
"""

from __future__ import annotations

import argparse
import heapq
import time

import numpy as np

import jaxim
from jaxim import engine, thesis
from jaxim.sweep import agent_seeds, grid_params

WORLDS = ("gridworld", "two-goals", "traps", "relocating", "market")


def _timed(env, cfg, params, repeats):
    engine.learn(env, cfg, params)  # compile
    best, res = float("inf"), None
    for _ in range(repeats):
        t0 = time.perf_counter()
        res = engine.learn(env, cfg, params)
        best = min(best, time.perf_counter() - t0)
    return best, res


def method_costs(worlds, methods, agents, episodes, horizon, repeats):
    """Rows ``(world, method, agent_steps, seconds, ns per agent-step, ratio to SARSA)``."""
    rows = []
    for w in worlds:
        env = jaxim.make(w)
        params = engine.make_params(agents, epsilon=0.1, alpha=0.5, gamma=0.9,
                                    seed=agent_seeds(0, agents))
        base = None
        for m in methods:
            cfg = engine.Config(method=engine.METHODS[m], episodes=episodes, horizon=horizon)
            sec, res = _timed(env, cfg, params, repeats)
            ns = 1e9 * sec / res.agent_steps
            base = ns if m == "sarsa" else base
            rows.append((w, m, res.agent_steps, sec, ns, ns / base if base else float("nan")))
    return rows


def print_method_table(rows):
    print("| world | method | agent-steps | s | ns/agent-step | vs SARSA |")
    print("|---|---|---:|---:|---:|---:|")
    for w, m, steps, sec, ns, ratio in rows:
        print(f"| {w} | {m} | {steps} | {sec:.3f} | {ns:.1f} | {ratio:.2f} |")


def order_fractions(worlds, seeds, lanes, horizon, show=None):
    """Rows ``(world, agents, order, useful fraction, seconds)`` for the appendix grid with
    ``seeds`` seeds (the thesis's episodes) in four queue orders: natural,
    shuffled, the fitted ``cost_order`` and the learned ``pilot_order`` (its pilot timed apart;
    the natural order's seconds include the compile)."""
    rows = []
    devices = engine.default_devices()
    for w in worlds:
        env = jaxim.make(w)
        g = thesis.study_grid()
        params, _ = grid_params(g["epsilon"], g["alpha"], g["gamma"], seeds)
        cfg = engine.Config(episodes=thesis.scenario(w).episodes, horizon=horizon, lanes=lanes,
                            return_q=False)
        n = len(params.seed)
        per_dev = -(-n // len(devices))
        t0 = time.perf_counter()
        learned = engine.pilot_order(env, cfg, params, devices, min_agents=0)
        pilot_s = time.perf_counter() - t0
        orders = {"natural": np.arange(n),
                  "shuffled": np.random.default_rng(0).permutation(n),
                  "fitted cost_order": engine.cost_order(params), "learned (pilot)": learned}
        for name, idx in orders.items():
            t0 = time.perf_counter()
            res = engine.run_chunk(env, cfg, params, idx, devices, per_dev)
            sec = time.perf_counter() - t0
            rows.append((w, n, name, res.useful_fraction, sec))
            if show:
                show(rows[-1])
        rows.append((w, n, "(the pilot itself, compile included)", float("nan"), pilot_s))
        if show:
            show(rows[-1])
    return rows


def print_order_row(row):
    w, n, name, frac, sec = row
    print(f"| {w} | {n} | {name} | {frac:.3f} | {sec:.1f} |", flush=True)


def agent_iterations(steps, terminal):
    """Loop iterations an agent holds a lane (docs/design.md §4): its first choice at S, its
    steps, and one choice after each time-out but the last episode's."""
    return 1 + steps.astype(np.int64).sum(1) + (terminal[:, :-1] < 0).sum(1)


def pool_lane_steps(iters, widths) -> int:
    """lane_steps of one device's pool (``lanes.phase_widths``, ``phase_cond``) over agents of
    ``iters`` iterations in queue order: the first phase runs until the queue is empty and the
    live agents fit the next width, and so on; the last until every agent is done."""
    n = len(iters)
    heap = [(int(iters[i]), i) for i in range(min(widths[0], n))]
    heapq.heapify(heap)
    t_load = 0
    for ptr in range(len(heap), n):  # every finish loads the next agent
        t_load, _ = heapq.heappop(heap)
        heapq.heappush(heap, (t_load + int(iters[ptr]), ptr))
    rest = sorted(t for t, _ in heap)  # finish times of the agents running once it is empty
    total, t_prev = 0, 0
    for k, w in enumerate(widths):
        if k + 1 < len(widths):
            w_next = widths[k + 1]
            t_end = max(rest[len(rest) - w_next - 1] if len(rest) > w_next else 0, t_load, t_prev)
        else:
            t_end = rest[-1] if rest else t_prev
        total += w * (t_end - t_prev)
        t_prev = t_end
    return total


def simulated_fraction(steps, terminal, order, devices: int, widths) -> float:
    """The useful fraction of a run dealt round-robin over ``devices`` (schedule.run_chunk)."""
    it = agent_iterations(steps, terminal)[np.asarray(order)]
    lane_steps = sum(pool_lane_steps(it[d::devices], widths) for d in range(devices))
    return float(steps.astype(np.int64).sum() / lane_steps)


def ratio_widths(w0: int, ratio: float, phases: int, min_width: int = 16) -> tuple:
    widths = [w0]
    while len(widths) < phases and int(widths[-1] * ratio) >= min_width:
        widths.append(int(widths[-1] * ratio))
    return tuple(widths)


WIDTH_RULES = {"halving x5 (engine)": lambda w: ratio_widths(w, 0.5, 5),
               "halving x8, min 8": lambda w: ratio_widths(w, 0.5, 8, 8),
               "x0.7 x8": lambda w: ratio_widths(w, 0.7, 8),
               "x0.8 x12": lambda w: ratio_widths(w, 0.8, 12)}


def width_fractions(worlds, methods, seeds, lanes, horizon):
    """Rows ``(world, method, agents, order, {rule: simulated useful fraction}, engine's)``:
    one real run per world in the natural order gives every agent's length."""
    rows = []
    devices = engine.default_devices()
    for w, m in zip(worlds, methods):
        env = jaxim.make(w)
        g = thesis.study_grid()
        params, _ = grid_params(g["epsilon"], g["alpha"], g["gamma"], seeds)
        cfg = engine.Config(method=engine.METHODS[m], episodes=thesis.scenario(w).episodes,
                            horizon=horizon, lanes=lanes, return_q=False)
        n = len(params.seed)
        res = engine.run_chunk(env, cfg, params, np.arange(n), devices, -(-n // len(devices)))
        it = agent_iterations(res.steps, res.terminal)
        orders = {"natural": np.arange(n), "shuffled": np.random.default_rng(0).permutation(n),
                  "learned (pilot)": engine.pilot_order(env, cfg, params, devices, min_agents=0),
                  "true lengths, longest first": np.argsort(-it, kind="stable")}
        for name, idx in orders.items():
            fr = {r: simulated_fraction(res.steps, res.terminal, idx, len(devices), f(lanes))
                  for r, f in WIDTH_RULES.items()}
            rows.append((w, m, n, name, fr, res.useful_fraction if name == "natural" else None))
    return rows


def print_width_rows(rows):
    print("| world | method | agents | order | " + " | ".join(WIDTH_RULES) + " |")
    print("|---|---|---:|---|" + "---:|" * len(WIDTH_RULES))
    for w, m, n, name, fr, real in rows:
        print(f"| {w} | {m} | {n} | {name} | " + " | ".join(f"{v:.3f}" for v in fr.values())
              + " |" + (f" (engine: {real:.3f})" if real is not None else ""))


def main(argv=None):
    p = argparse.ArgumentParser(prog="python -m benchmarks.ablations", allow_abbrev=False)
    p.add_argument("what", choices=("methods", "order", "widths"))
    p.add_argument("--worlds", default=",".join(WORLDS))
    p.add_argument("--methods", default="sarsa,tde,im,cm,cpm,qlearning,expected-sarsa,count")
    p.add_argument("--agents", type=int, default=256)
    p.add_argument("--episodes", type=int, default=20)
    p.add_argument("--horizon", type=int, default=None,
                   help="methods: default 1000; order: default the thesis's 5000")
    p.add_argument("--repeats", type=int, default=2)
    p.add_argument("--width-methods", default="sarsa,sarsa,sarsa,sarsa,im",
                   help="widths: one method per world (the market's workload is IM)")
    p.add_argument("--seeds", type=int, default=3, help="order: seeds per grid cell")
    p.add_argument("--lanes", type=int, default=77, help="order: lanes (512 x seeds / 20 keeps "
                   "the full grid's agents per lane)")
    a = p.parse_args(argv)
    if a.what == "methods":
        methods = a.methods.split(",")
        if methods[0] != "sarsa":
            p.error("--methods must start with sarsa (the baseline of each world)")
        print_method_table(method_costs(a.worlds.split(","), methods, a.agents, a.episodes,
                                        a.horizon or 1000, a.repeats))
    elif a.what == "widths":
        print_width_rows(width_fractions(a.worlds.split(","), a.width_methods.split(","),
                                         a.seeds, a.lanes, a.horizon or thesis.HORIZON))
    else:
        print("| world | agents | order | useful fraction | s |")
        print("|---|---:|---|---:|---:|", flush=True)
        order_fractions(a.worlds.split(","), a.seeds, a.lanes, a.horizon or thesis.HORIZON,
                        show=print_order_row)


if __name__ == "__main__":
    main()
