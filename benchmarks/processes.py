"""Headline workload as 1 process vs N cooperating processes (jax.distributed, gloo), side by side.

    python -m benchmarks.processes [--processes 2] [--quick] [--out FILE.json]

Each configuration runs in fresh subprocesses with one XLA host device per process, timing one
compiled call after a warm-up call (same batch), and checks that every configuration returns
bit-identical results. Also runs 1 process with N host devices, the single-machine alternative.
"""

from __future__ import annotations

import argparse
import json
import os
import socket
import subprocess
import sys
import textwrap
import time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))

WORKER = textwrap.dedent("""
    import hashlib, json, sys, time
    import numpy as np
    coord, nproc, pid, quick = sys.argv[1], int(sys.argv[2]), int(sys.argv[3]), sys.argv[4] == "1"
    if nproc > 1:
        from jaxim import distributed
        distributed.initialize(coord, nproc, pid, timeout_s=120)
    import jax, jaxim
    from jaxim import sweep, thesis
    grid = dict(epsilon=thesis.STUDY_EPSILON, alpha=thesis.STUDY_ALPHA, gamma=thesis.STUDY_GAMMA,
                seeds=2 if quick else 20, episodes=10 if quick else 100,
                horizon=500 if quick else 5000)
    env = jaxim.make("gridworld")
    kw = dict(return_q=False)
    sweep.run_grid(env, "sarsa", **grid, **kw)  # compile + warm-up
    t = time.perf_counter()
    r = sweep.run_grid(env, "sarsa", **grid, **kw)
    wall = time.perf_counter() - t
    h = hashlib.sha256(r.returns.tobytes() + r.steps.tobytes()).hexdigest()[:16]
    if pid == 0:
        print(json.dumps(dict(wall_s=wall, agent_steps=r.agent_steps, digest=h,
                              devices=len(jax.devices()), processes=jax.process_count())))
""")


def _port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def run_config(nproc: int, devices_per_proc: int, quick: bool) -> dict:
    env = {k: v for k, v in os.environ.items() if k not in ("XLA_FLAGS", "JAX_NUM_CPU_DEVICES")}
    env["XLA_FLAGS"] = f"--xla_force_host_platform_device_count={devices_per_proc}"
    env["PYTHONPATH"] = ROOT + os.pathsep + env.get("PYTHONPATH", "")
    coord = f"127.0.0.1:{_port()}"
    procs = [subprocess.Popen([sys.executable, "-c", WORKER, coord, str(nproc), str(i),
                               "1" if quick else "0"], env=env, cwd=ROOT,
                              stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
             for i in range(nproc)]
    outs = [p.communicate(timeout=1800) for p in procs]
    for p, (_, err) in zip(procs, outs):
        if p.returncode != 0:
            raise RuntimeError(err[-2000:])
    return json.loads(outs[0][0].strip().splitlines()[-1])


def main(argv=None):
    ap = argparse.ArgumentParser(prog="python -m benchmarks.processes", description=__doc__,
                                 allow_abbrev=False,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--processes", type=int, default=2)
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--out", default=None)
    a = ap.parse_args(argv)
    n = a.processes
    rows = {}
    for label, (nproc, dev) in {"1 process, 1 device": (1, 1),
                                f"{n} processes, 1 device each": (n, 1),
                                f"1 process, {n} devices": (1, n)}.items():
        t = time.perf_counter()
        rows[label] = run_config(nproc, dev, a.quick)
        rows[label]["total_s"] = time.perf_counter() - t
    base = rows["1 process, 1 device"]
    print(f"{'configuration':<30} {'wall s':>8} {'Msteps/s':>9} {'speed-up':>9}  digest")
    for label, r in rows.items():
        print(f"{label:<30} {r['wall_s']:8.2f} {r['agent_steps'] / r['wall_s'] / 1e6:9.2f} "
              f"{base['wall_s'] / r['wall_s']:9.2f}  {r['digest']}")
    same = len({r["digest"] for r in rows.values()}) == 1
    print("results bit-identical across configurations:", same)
    if a.out:
        from jaxim import io

        io.atomic_text(a.out, json.dumps(dict(rows=rows, identical=same, quick=a.quick,
                                              date=time.strftime("%Y-%m-%dT%H:%M:%S%z")),
                                         indent=2) + "\n")
    return 0 if same else 1


if __name__ == "__main__":
    sys.exit(main())
