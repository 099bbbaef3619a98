"""Time per agent-step against the lane width, per world, measured side by side in one process.

    python -m benchmarks.lane_width --worlds gridworld,market --widths 32,64,128,256,512

One compiled call per (world, width) on the same agents (one setting, many seeds, so that the
pool stays full and the width alone changes), the calls alternating (A B C, C B A, ...) so each
width sees the same load; prints per width the median and best ns per agent-step, the useful
fraction, and the bytes of the Q tables of the agents the lanes hold at once (the working set the
width sets: lanes x states x actions x 4 bytes) against the machine's caches.
"""

from __future__ import annotations

import argparse
import os
import time

import numpy as np

import jaxim
from jaxim import engine
from jaxim.sweep import agent_seeds


def cache_sizes() -> dict:
    """The CPU's data caches from sysfs, ``{"L1d": bytes, "L2": ..., "L3": ...}`` (per cache
    instance; empty where sysfs has none)."""
    out = {}
    base = "/sys/devices/system/cpu/cpu0/cache"
    for idx in sorted(os.listdir(base)) if os.path.isdir(base) else ():
        try:
            with open(os.path.join(base, idx, "type")) as f:
                kind = f.read().strip()
            with open(os.path.join(base, idx, "level")) as f:
                level = f.read().strip()
            with open(os.path.join(base, idx, "size")) as f:
                size = f.read().strip()
        except OSError:
            continue
        if kind == "Instruction":
            continue
        mult = {"K": 1024, "M": 1024 ** 2}.get(size[-1], 1)
        out[f"L{level}" + ("d" if level == "1" else "")] = int(size.rstrip("KM")) * mult
    return out


def make_world(name: str):
    """A world of the registry, or ``open:RxC``: an open R x C grid (S in one corner, T in the
    other), to see what the size of the tables alone costs."""
    if not name.startswith("open:"):
        return jaxim.make(name)
    rows, cols = (int(v) for v in name[5:].split("x"))
    cells = [["."] * cols for _ in range(rows)]
    cells[0][0], cells[-1][-1] = "S", "T"
    return jaxim.make_from_layout("\n".join("".join(r) for r in cells))


def _call(env, method, width, agents, episodes, horizon):
    cfg = engine.Config(method=engine.METHODS[method], episodes=episodes, horizon=horizon,
                        lanes=width, return_q=False)
    params = engine.make_params(agents, epsilon=0.1, alpha=0.5, gamma=0.9,
                                seed=agent_seeds(0, agents))
    devices = engine.default_devices()
    per_dev = -(-agents // len(devices))
    idx = np.arange(agents)

    def call():
        return engine.run_chunk(env, cfg, params, idx, devices, per_dev)

    return call, call()


def main(argv=None):
    p = argparse.ArgumentParser(prog="python -m benchmarks.lane_width", allow_abbrev=False)
    p.add_argument("--worlds", default="gridworld,market")
    p.add_argument("--method", default="sarsa")
    p.add_argument("--widths", default="32,64,128,256,512")
    p.add_argument("--agents", type=int, default=4096)
    p.add_argument("--episodes", type=int, default=4)
    p.add_argument("--horizon", type=int, default=1000)
    p.add_argument("--rounds", type=int, default=4)
    a = p.parse_args(argv)
    widths = [int(w) for w in a.widths.split(",")]
    caches = cache_sizes()
    print("caches", caches, "devices", len(engine.default_devices()),
          "load", os.getloadavg())
    worlds = {w: make_world(w) for w in a.worlds.split(",")}
    runs = [(w, width) for w in worlds for width in widths]
    calls = {r: _call(worlds[r[0]], a.method, r[1], a.agents, a.episodes, a.horizon)
             for r in runs}
    times = {r: [] for r in runs}
    for k in range(a.rounds):  # every world and width alternating, so all see the same load
        for r in (runs if k % 2 == 0 else runs[::-1]):
            t0 = time.perf_counter()
            calls[r][0]()
            times[r].append(time.perf_counter() - t0)
    for world, w in runs:
        env = worlds[world]
        res, t = calls[world, w][1], np.array(times[world, w])
        q_agent = env.num_states * env.num_actions * 4
        print(f"{world} ({env.num_states} x {env.num_actions}) {a.method} lanes {w:4d}: median "
              f"{1e9 * np.median(t) / res.agent_steps:6.2f} ns/agent-step, best "
              f"{1e9 * t.min() / res.agent_steps:6.2f}, useful {res.useful_fraction:.3f}; "
              f"Q of the lanes' agents {w * q_agent / 2**20:.2f} MiB per device")
    print("load", os.getloadavg())


if __name__ == "__main__":
    main()
