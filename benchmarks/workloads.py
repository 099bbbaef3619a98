"""What the benchmark measures, each in the worker process :mod:`benchmarks.harness` starts.

``python -m benchmarks.workloads SPEC`` (SPEC a JSON object) pins itself to ``SPEC["cpus"]``
(all usable CPUs when absent), runs ``SPEC["what"]`` on ``SPEC["workloads"]`` at
``SPEC["size"]`` and prints one JSON line. Kinds (``what``):

* ``jaxim``: ``jaxim.sweep.run_grid`` exactly as a user calls it (no keyword beyond the grid),
  in a process whose only device setting is the environment the harness gave it. The first call
  compiles and runs; the second is timed.
* ``numba``: :mod:`benchmarks.baselines.numba_loop` on the same agents (``threads`` ``serial``
  or ``all``: ``prange`` over agents) or :mod:`benchmarks.baselines.numba_procs` (``procs``: one
  process per CPU); compiling, loading the cache and starting processes are done before timing.
* ``numpy``: the plain NumPy loop on a stratified subset of the headline's agents.
* ``methods``: ns per agent-step of every method on every world, small grids (engine.learn).

Rates are **simulated** agent-steps per second: jaxim's ``useful_steps`` (``run_grid`` runs
the ``alpha = 0`` agents once per gamma-free setting and copies them, so its ``agent_steps``
counts more than it simulated), the baselines' summed steps.
"""

from __future__ import annotations

import hashlib
import json
import os
import sys
import time

from benchmarks import harness

# Grid sizes: None means the thesis's appendix grid (jaxim.thesis), resolved in the worker.
SIZES = {
    "full": {
        "headline": dict(world="gridworld", method="sarsa", seeds=None, episodes=None,
                         horizon=None, grid=None),
        "market": dict(world="market", method="im", seeds=5, episodes=None, horizon=None,
                       grid=None),
        "methods": dict(seeds=8, episodes=10, horizon=None,
                        grid=dict(epsilon=(0.01, 0.1), alpha=(0.5, 1.0), gamma=(0.5, 1.0))),
        "numpy_agents": 20,
    },
    "quick": {
        "headline": dict(world="gridworld", method="sarsa", seeds=2, episodes=5, horizon=300,
                         grid=dict(epsilon=(0.01, 0.1), alpha=(0.0, 0.5, 1.0),
                                   gamma=(0.5, 1.0))),
        "market": dict(world="market", method="im", seeds=1, episodes=3, horizon=200,
                       grid=dict(epsilon=(0.1,), alpha=(0.5,), gamma=(0.5, 1.0))),
        "methods": dict(seeds=2, episodes=2, horizon=100,
                        grid=dict(epsilon=(0.1,), alpha=(0.5,), gamma=(0.5,))),
        "numpy_agents": 4,
    },
}
WORKLOADS = ("headline", "market")


def workload(name: str, size: str, market_seeds: int | None = None) -> dict:
    """The workload's full description: world, method, grid, seeds, episodes, horizon (the
    thesis's values where :data:`SIZES` leaves them open)."""
    from jaxim import thesis

    w = dict(SIZES[size][name])
    if name == "market" and market_seeds:
        w["seeds"] = int(market_seeds)
    w["grid"] = {k: list(v) for k, v in (w["grid"] or thesis.study_grid()).items()}
    w["seeds"] = w["seeds"] or thesis.STUDY_SEEDS
    w["episodes"] = w["episodes"] or thesis.scenario(w["world"]).episodes
    w["horizon"] = w["horizon"] or thesis.HORIZON
    return w


def grid_agents(w: dict):
    """The flat per-agent parameters of a workload's grid, as ``run_grid`` builds them."""
    from jaxim.sweep import grid_params

    params, _ = grid_params(w["grid"]["epsilon"], w["grid"]["alpha"], w["grid"]["gamma"],
                            w["seeds"])
    return params


def digest(*arrays) -> str:
    import numpy as np

    return hashlib.sha256(b"".join(np.ascontiguousarray(a).tobytes() for a in arrays)
                          ).hexdigest()[:16]


_COMPILE_S: list = []


def _listen_for_compiles() -> None:
    """Record jax's compile-phase durations (tracing, lowering, XLA compile)."""
    import jax.monitoring

    if not getattr(_listen_for_compiles, "done", False):
        jax.monitoring.register_event_duration_secs_listener(
            lambda name, secs, **kw: _COMPILE_S.append(secs)
            if name.startswith("/jax/core/compile/") else None)
        _listen_for_compiles.done = True


def _rate(d: dict) -> dict:
    d["steps_per_s"] = d["simulated_steps"] / d["wall_s"]
    d["ns_per_step"] = d["wall_s"] / max(d["simulated_steps"], 1) * 1e9
    return d


def time_jaxim(w: dict) -> dict:
    """``run_grid`` twice, as a user calls it; the second (compiled) call is timed."""
    import jax
    import numpy as np

    import jaxim
    from jaxim.sweep import run_grid

    _listen_for_compiles()
    env = jaxim.make(w["world"])
    kw = dict(**w["grid"], seeds=w["seeds"], episodes=w["episodes"], horizon=w["horizon"])
    n0 = len(_COMPILE_S)
    t0 = time.perf_counter()
    first = run_grid(env, w["method"], **kw)
    first_s = time.perf_counter() - t0
    compile_s = sum(_COMPILE_S[n0:])
    c0, t0 = time.process_time(), time.perf_counter()
    res = run_grid(env, w["method"], **kw)
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    return _rate(dict(
        agents=int(np.prod(res.shape)), episodes=w["episodes"], horizon=w["horizon"],
        simulated_steps=res.useful_steps, agent_steps=res.agent_steps, wall_s=wall, cpu_s=cpu,
        first_call_s=first_s, compile_s=compile_s, useful_fraction=res.useful_fraction,
        devices=len(jax.devices()), repeatable=bool(np.array_equal(first.steps, res.steps)),
        mean_episode_steps=float(res.steps.mean()), peak_rss_mb=harness.peak_rss_mb()))


def time_numba(w: dict, threads: str) -> dict:
    """The numba loop on the workload's agents: ``serial``, ``all`` (prange) or ``procs``."""
    import numpy as np

    import jaxim
    from benchmarks.baselines import numba_loop, numba_procs

    if w["method"] not in ("sarsa", "im"):
        raise ValueError(f"the numba loops do sarsa and im, not {w['method']!r}")
    env = jaxim.make(w["world"])
    p = grid_agents(w)
    tables, optimal = env.tables(), env.optimal_steps
    intrinsic = "im" if w["method"] == "im" else "none"
    args = (p.epsilon, p.alpha, p.gamma, p.seed, w["episodes"], w["horizon"])
    kw = dict(intrinsic=intrinsic, c=p.c)
    t0 = time.perf_counter()
    pool = None
    n_threads = _numba_threads() if threads == "all" else 1
    if threads == "procs":
        pool = numba_procs.Pool(tables, env.start_index, optimal)
        run = pool.run_agents
    else:
        def run(*a, **k):
            return numba_loop.run_agents(tables, env.start_index, *a, optimal=optimal,
                                         threads=threads, **k)
        run(p.epsilon[:1], p.alpha[:1], p.gamma[:1], p.seed[:1], 1, 10, **kw)  # compile
    setup_s = time.perf_counter() - t0
    try:
        c0, t0 = time.process_time(), time.perf_counter()
        steps, returns = run(*args, **kw)
        wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    finally:
        if pool is not None:
            pool.close()
    return _rate(dict(
        agents=int(steps.shape[0]), episodes=w["episodes"], horizon=w["horizon"],
        simulated_steps=int(steps.sum()), agent_steps=int(steps.sum()), wall_s=wall, cpu_s=cpu,
        setup_s=setup_s, threads=threads, processes=pool.processes if pool else 1,
        numba_threads=n_threads,
        digest=digest(steps, returns), mean_episode_steps=float(steps.mean()),
        peak_rss_mb=harness.peak_rss_mb()))


def _numba_threads() -> int:
    """numba's thread count, set to the usable CPUs (numba defaults to every CPU of the
    machine, more than the process may use under ``taskset``)."""
    import numba

    numba.set_num_threads(min(len(harness.usable_cpus()), numba.config.NUMBA_NUM_THREADS))
    return int(numba.get_num_threads())


def stratified_subset(shape, k: int):
    """``k`` flat indices into a grid of ``shape = (n_eps, n_alpha, n_gamma, n_seeds)`` (C order,
    as :func:`jaxim.sweep.grid_params` flattens it), balanced over every axis: alpha in equal
    blocks (alpha = 0 agents cannot learn and time out, so they dominate the work), gamma,
    epsilon and seed cycling within them."""
    ne, na, ng, ns = shape
    return [((i % ne * na + (i * na) // k) * ng + i % ng) * ns + i % ns for i in range(k)]


def time_numpy(w: dict, agents: int) -> dict:
    """The NumPy loop on a stratified ``agents``-agent subset of the workload's grid."""
    import numpy as np

    import jaxim
    from benchmarks.baselines import numpy_loop

    env = jaxim.make(w["world"])
    p = grid_agents(w)
    g = w["grid"]
    shape = (len(g["epsilon"]), len(g["alpha"]), len(g["gamma"]), w["seeds"])
    idx = stratified_subset(shape, min(agents, int(np.prod(shape))))
    t0 = time.perf_counter()
    steps, _ = numpy_loop.run_agents(env.tables(), env.start_index, p.epsilon[idx],
                                     p.alpha[idx], p.gamma[idx], p.seed[idx], w["episodes"],
                                     w["horizon"])
    wall = time.perf_counter() - t0
    return _rate(dict(agents=len(idx), episodes=w["episodes"], horizon=w["horizon"],
                      simulated_steps=int(steps.sum()), agent_steps=int(steps.sum()),
                      wall_s=wall, subset=[int(i) for i in idx],
                      peak_rss_mb=harness.peak_rss_mb()))


def time_methods(size: str, worlds=None, methods=None) -> list[dict]:
    """ns per simulated agent-step of each method on each world (a small grid, ``engine.learn``
    on one compiled call after a first), and its ratio to SARSA's on the same world."""
    from jaxim import engine, thesis
    import jaxim

    spec = SIZES[size]["methods"]
    out = []
    for world in worlds or thesis.SCENARIOS:
        env = jaxim.make(world)
        w = dict(spec, world=world, grid={k: list(v) for k, v in spec["grid"].items()})
        p = grid_agents(w)
        for name in methods or engine.METHODS:
            cfg = engine.Config(method=engine.METHODS[name], episodes=w["episodes"],
                                horizon=w["horizon"] or thesis.HORIZON)
            engine.learn(env, cfg, p)
            t0 = time.perf_counter()
            res = engine.learn(env, cfg, p)
            wall = time.perf_counter() - t0
            out.append(_rate(dict(world=world, method=name, agents=res.num_agents,
                                  episodes=cfg.episodes, horizon=cfg.horizon,
                                  simulated_steps=res.useful_steps, wall_s=wall,
                                  useful_fraction=res.useful_fraction,
                                  ns_per_lane_step=wall / max(res.lane_steps, 1) * 1e9)))
    base = {d["world"]: d["ns_per_step"] for d in out if d["method"] == "sarsa"}
    for d in out:
        d["over_sarsa"] = d["ns_per_step"] / base[d["world"]] if d["world"] in base else None
    return out


def run_spec(spec: dict):
    """One worker's measurements, by ``spec["what"]`` (see the module docstring)."""
    size = spec["size"]
    ws = {n: workload(n, size, spec.get("market_seeds")) for n in spec.get("workloads", ())}
    what = spec["what"]
    if what == "jaxim":
        return {n: time_jaxim(w) for n, w in ws.items()}
    if what == "numba":
        return {n: time_numba(w, spec["threads"]) for n, w in ws.items()}
    if what == "numpy":
        return {n: time_numpy(w, SIZES[size]["numpy_agents"]) for n, w in ws.items()}
    if what == "methods":
        return time_methods(size, spec.get("worlds"), spec.get("methods"))
    raise ValueError(f"unknown worker kind {what!r}; allowed: jaxim, numba, numpy, methods")


def main(argv=None) -> int:
    spec = json.loads((argv or sys.argv[1:])[0])
    cpus = harness.pin(spec["cpus"]) if spec.get("cpus") else harness.usable_cpus()
    out = dict(result=run_spec(spec), cpus=cpus, loadavg_end=list(os.getloadavg()),
               xla_flags=os.environ.get("XLA_FLAGS"))
    print(json.dumps(out, default=float))
    return 0


if __name__ == "__main__":
    sys.exit(main())
