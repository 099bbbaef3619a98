"""Two or more versions of the engine timed against each other in one process (the ablations of
benchmarks/RESULTS.md, 2026-12-17).

On a shared machine, separate processes run one after another gave spreads of 2x for the same
code; alternating the versions' calls in one process (A B C, C B A, A B C, ...) exposes them to
the same load. Each version is a checkout of the repository (e.g. ``git worktree add /tmp/base
b6f2f05``) whose ``jaxim/`` is imported as a package of its own::

    python -m benchmarks.ab base=/tmp/base,new=. --world relocating --method sarsa \\
        --agents 512 --episodes 20 --horizon 2000 --lanes 512 --rounds 8 --single

prints, per version, the best and median ns per agent-step over the rounds, the useful fraction
and the speed-up against the first version (which must give the same agent-steps when the
change keeps the numbers).
"""

from __future__ import annotations

import argparse
import importlib
import os
import shutil
import sys
import tempfile
import time

import numpy as np


def _load(label: str, tree: str, into: str):
    """``tree``'s jaxim as the package ``jx_<label>`` (copied under ``into``)."""
    name = f"jx_{label}"
    shutil.copytree(os.path.join(tree, "jaxim"), os.path.join(into, name))
    pkg = importlib.import_module(name)
    for sub in ("engine", "thesis", "sweep"):
        importlib.import_module(f"{name}.{sub}")
    return pkg


def _call(J, a):
    """A compiled call of version ``J`` on the workload ``a``, and its first Results."""
    eng = J.engine
    env = J.make(a.world)
    if a.single:
        params = eng.make_params(a.agents, epsilon=0.1, alpha=0.5, gamma=0.9,
                                 seed=J.sweep.agent_seeds(0, a.agents))
    else:
        g = J.thesis.study_grid()
        params, _ = J.sweep.grid_params(g["epsilon"], g["alpha"], g["gamma"], a.seeds)
    cfg = eng.Config(method=eng.METHODS[a.method], episodes=a.episodes, horizon=a.horizon,
                     lanes=a.lanes, return_q=False)
    devices = eng.default_devices()
    order = eng.pilot_order(env, cfg, params, devices, min_agents=0)
    per_dev = -(-len(params.seed) // len(devices))

    def call():
        return eng.run_chunk(env, cfg, params, order, devices, per_dev)

    return call, call()


def main(argv=None):
    p = argparse.ArgumentParser(prog="python -m benchmarks.ab", allow_abbrev=False)
    p.add_argument("versions", help="label=checkout[,label=checkout...]; the first is the base")
    p.add_argument("--world", default="gridworld")
    p.add_argument("--method", default="sarsa")
    p.add_argument("--seeds", type=int, default=4, help="appendix grid: seeds per cell")
    p.add_argument("--single", action="store_true",
                   help="--agents agents of one setting (epsilon 0.1, alpha 0.5, gamma 0.9)")
    p.add_argument("--agents", type=int, default=512)
    p.add_argument("--episodes", type=int, default=100)
    p.add_argument("--horizon", type=int, default=5000)
    p.add_argument("--lanes", type=int, default=512)
    p.add_argument("--rounds", type=int, default=6)
    a = p.parse_args(argv)
    versions = [v.split("=", 1) for v in a.versions.split(",")]
    with tempfile.TemporaryDirectory(prefix="jaxim-ab-") as into:
        sys.path.insert(0, into)
        calls = {label: _call(_load(label, tree, into), a) for label, tree in versions}
        import jax

        print("devices", jax.devices(), "load", open("/proc/loadavg").read().split()[:3])
        times = {label: [] for label, _ in versions}
        for r in range(a.rounds):
            for label, _ in (versions if r % 2 == 0 else versions[::-1]):
                t0 = time.perf_counter()
                calls[label][0]()
                times[label].append(time.perf_counter() - t0)
    base = versions[0][0]
    for label, _ in versions:
        res, t = calls[label][1], np.array(times[label])
        print(f"{label}: best {1e9 * t.min() / res.agent_steps:.2f} ns/agent-step, median "
              f"{1e9 * np.median(t) / res.agent_steps:.2f}; {res.agent_steps} agent-steps, "
              f"useful {res.useful_fraction:.3f}; speed-up vs {base}: best "
              f"{min(times[base]) / t.min():.3f}, median "
              f"{np.median(times[base]) / np.median(t):.3f}")
    print("load", open("/proc/loadavg").read().split()[:3])


if __name__ == "__main__":
    main()
