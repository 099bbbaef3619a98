"""Engine ablations, measured side by side in one process (issue 12 items 4 and 6).

``python -m benchmarks.ablations methods``: per-agent-step cost of every method on every world,
and its ratio to SARSA's on the same world (the target: every ratio <= 2).
``python -m benchmarks.ablations order``: the useful fraction of each world's appendix grid in
the natural, shuffled and learned queue orders.

Sizes are small by default (this is a shared 2-core machine); every row of one table comes from
one run, each timing the best of ``--repeats`` after a compile.
"""

from __future__ import annotations

import argparse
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
        cfg = engine.Config(episodes=thesis.EPISODES[w], horizon=horizon, lanes=lanes,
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


def main(argv=None):
    p = argparse.ArgumentParser(prog="python -m benchmarks.ablations")
    p.add_argument("what", choices=("methods", "order"))
    p.add_argument("--worlds", default=",".join(WORLDS))
    p.add_argument("--methods", default="sarsa,tde,im,cm,cpm,qlearning,expected-sarsa,count")
    p.add_argument("--agents", type=int, default=256)
    p.add_argument("--episodes", type=int, default=20)
    p.add_argument("--horizon", type=int, default=None,
                   help="methods: default 1000; order: default the thesis's 5000")
    p.add_argument("--repeats", type=int, default=2)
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
    else:
        print("| world | agents | order | useful fraction | s |")
        print("|---|---:|---|---:|---:|", flush=True)
        order_fractions(a.worlds.split(","), a.seeds, a.lanes, a.horizon or thesis.HORIZON,
                        show=print_order_row)


if __name__ == "__main__":
    main()
