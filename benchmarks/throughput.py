"""Throughput of the engine against the usual ways of writing the same experiment (issue 5).

Run from the repository root::

    python -m benchmarks.throughput                      # the full benchmark (minutes)
    python -m benchmarks.throughput --quick --out q.json  # tiny sizes, seconds
    python benchmarks/throughput.py --devices 2           # 2 XLA host devices in this process

What it measures (``benchmarks/README.md`` has the details):

* headline: the first grid world's full appendix study for SARSA (6 epsilon x 5 alpha x
  5 gamma x 20 seeds = 3000 agents x 100 episodes, horizon 5000) as one ``engine.learn`` call,
  and the market's grid for IM (300 episodes; fewer seeds by default, the size is printed);
* batch scaling: ns per agent-step for 1 ... 30000 identical-setting agents;
* 1 vs 2 XLA host devices on the same batch, each in its own subprocess;
* baselines in the same run: the NumPy loop on a stratified 20-agent subset of the headline
  grid, numba on the full headline workload.

For each jaxim workload the first call compiles and runs, the second (already compiled) is
timed: agent-steps/s = ``results.agent_steps`` / its wall time; compile = first - second.
"""

from __future__ import annotations

import argparse
import datetime
import json
import os
import platform
import resource
import shlex
import subprocess
import sys
import time

_ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
if __package__ in (None, ""):  # run as a script: python benchmarks/throughput.py
    sys.path.insert(0, _ROOT)

# NB: nothing that imports jax may be imported at module level: --devices must set XLA_FLAGS
# before jax is first imported (jaxim imports jax).

DEVICE_FLAG = "--xla_force_host_platform_device_count"

# The appendix study's grid (jaxim.thesis.STUDY_*; repeated here so no jax import is needed
# before the flags are set; checked against jaxim.sweep at run time).
STUDY_EPSILON = (0.0001, 0.001, 0.01, 0.05, 0.1, 0.5)
STUDY_ALPHA = (0.0, 0.25, 0.5, 0.75, 1.0)
STUDY_GAMMA = (0.0, 0.25, 0.5, 0.75, 1.0)

SIZES = {
    "full": dict(
        grid=dict(epsilon=STUDY_EPSILON, alpha=STUDY_ALPHA, gamma=STUDY_GAMMA, seeds=20),
        episodes=100, horizon=5000,
        market=dict(seeds=5, episodes=300, horizon=5000),
        scaling=dict(sizes=(1, 30, 300, 3000, 30000), episodes=5, horizon=5000),
        devices=dict(agents=3000, episodes=5, horizon=5000),
        numpy_agents=20, min_time=3.0,
    ),
    "quick": dict(
        grid=dict(epsilon=(0.01, 0.1), alpha=(0.5, 1.0), gamma=(0.5, 1.0), seeds=2),
        episodes=5, horizon=300,
        market=dict(seeds=1, episodes=3, horizon=200, epsilon=(0.1,), alpha=(0.5,),
                    gamma=(0.5, 1.0)),
        scaling=dict(sizes=(1, 100), episodes=3, horizon=300),
        devices=dict(agents=64, episodes=3, horizon=300),
        numpy_agents=4, min_time=0.0,
    ),
}
#: the scaling / devices batch: every agent the same setting, so episode lengths are similar
SCALING_SETTING = dict(epsilon=0.01, alpha=0.5, gamma=0.5)

TARGETS = {
    "jaxim_over_numba": (">=", 1.0, "headline jaxim >= 1.0x numba"),
    "jaxim_over_numpy": (">=", 100.0, "headline jaxim >= 100x NumPy loop"),
    "useful_fraction": (">=", 0.9, "headline useful fraction >= 0.9"),
    "scaling_flatness": ("<=", 1.5, "ns/agent-step flat within 1.5x from 300 to 30000 agents"),
    "compile_s": ("<=", 5.0, "headline compile <= 5 s"),
}


# ----------------------------------------------------------------------------- environment
def set_device_count(n: int | None, environ=os.environ) -> bool:
    """Ask XLA for ``n`` host (CPU) devices unless the user has set ``XLA_FLAGS``; must run
    before jax is imported. Returns whether the flag was set."""
    if not n or "XLA_FLAGS" in environ:
        return False
    environ["XLA_FLAGS"] = f"{DEVICE_FLAG}={int(n)}"
    return True


def _env_with_devices(n: int) -> dict:
    """This process's environment with exactly ``n`` host devices (other XLA flags kept)."""
    env = dict(os.environ)
    flags = [f for f in env.get("XLA_FLAGS", "").split() if not f.startswith(DEVICE_FLAG)]
    env["XLA_FLAGS"] = " ".join(flags + [f"{DEVICE_FLAG}={n}"])
    env["PYTHONPATH"] = os.pathsep.join([_ROOT] + [p for p in
                                                   env.get("PYTHONPATH", "").split(os.pathsep) if p])
    return env


def ru_maxrss_mb() -> float:
    """``resource.getrusage(RUSAGE_SELF).ru_maxrss`` in MB (kB on Linux, bytes on macOS): the
    process's peak so far. On Linux it survives ``fork`` + ``exec``, so a subprocess starts with
    its parent's figure; :func:`peak_rss_mb` does not."""
    r = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    return r / (1024.0 * 1024.0) if sys.platform == "darwin" else r / 1024.0


def reset_peak_rss() -> bool:
    """Start a new peak: Linux resets ``VmHWM`` to the current RSS on ``5 > clear_refs``."""
    try:
        with open("/proc/self/clear_refs", "w") as f:
            f.write("5")
        return True
    except OSError:
        return False


def peak_rss_mb() -> float:
    """Peak resident memory (``VmHWM`` of ``/proc/self/status``: since the last
    :func:`reset_peak_rss`, else since the process started); ``ru_maxrss`` where there is none."""
    try:
        with open("/proc/self/status") as f:
            for line in f:
                if line.startswith("VmHWM:"):
                    return int(line.split()[1]) / 1024.0
    except (OSError, ValueError, IndexError):
        pass
    return ru_maxrss_mb()


def machine_info() -> dict:
    model = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name"):
                    model = line.split(":", 1)[1].strip()
                    break
    except OSError:
        pass
    try:
        usable = len(os.sched_getaffinity(0))
    except AttributeError:
        usable = os.cpu_count()
    mem_gb = None
    try:
        with open("/proc/meminfo") as f:
            for line in f:
                if line.startswith("MemTotal"):
                    mem_gb = round(int(line.split()[1]) / 1024 ** 2, 1)
    except OSError:
        pass
    return dict(cpu_model=model, cores=os.cpu_count(), usable_cores=usable, memory_gb=mem_gb,
                platform=platform.platform(), hostname=platform.node(),
                loadavg_start=list(os.getloadavg()))


def versions() -> dict:
    import jax
    import numpy as np

    from benchmarks.baselines import numba_loop
    try:
        import jaxlib
        jaxlib_version = jaxlib.__version__
    except Exception:
        jaxlib_version = None
    return dict(python=platform.python_version(), jax=jax.__version__, jaxlib=jaxlib_version,
                numpy=np.__version__, numba=numba_loop.version())


def git_info() -> dict:
    def git(*args):
        try:
            return subprocess.run(["git", *args], cwd=_ROOT, capture_output=True, text=True,
                                  timeout=10).stdout.strip()
        except Exception:
            return ""
    return dict(commit=git("rev-parse", "HEAD") or None,
                engine_last_commit=git("log", "-1", "--format=%h %s", "--", "jaxim/engine.py"),
                engine_dirty=bool(git("status", "--porcelain", "--", "jaxim/engine.py")))


# ----------------------------------------------------------------------------- workloads
def grid(epsilon, alpha, gamma, seeds):
    """The flat per-agent parameters of a grid (jaxim.sweep.grid_params, base seed 0)."""
    from jaxim.sweep import grid_params
    params, _ = grid_params(epsilon, alpha, gamma, seeds)
    return params


def same_setting(n: int):
    from jaxim import engine
    from jaxim.sweep import agent_seeds
    return engine.make_params(n, seed=agent_seeds(0, n), **SCALING_SETTING)


def stratified_subset(shape, k: int):
    """``k`` flat indices into a grid of ``shape = (n_eps, n_alpha, n_gamma, n_seeds)`` (C order,
    as :func:`jaxim.sweep.grid_params` flattens it), balanced over every axis: alpha in equal
    blocks (alpha = 0 agents cannot learn and time out, so they dominate the work), gamma,
    epsilon and seed cycling within them."""
    ne, na, ng, ns = shape
    out = []
    for i in range(k):
        e, a, g, s = i % ne, (i * na) // k, i % ng, i % ns
        out.append(((e * na + a) * ng + g) * ns + s)
    return out


_COMPILE_EVENTS: list = []


def _listen_for_compiles() -> bool:
    """Record jax's compile-phase durations (trace, lowering, backend compile) as they happen."""
    if getattr(_listen_for_compiles, "done", False):
        return True
    try:
        import jax.monitoring
        jax.monitoring.register_event_duration_secs_listener(
            lambda name, secs, **kw: _COMPILE_EVENTS.append(secs)
            if name.startswith("/jax/core/compile/") else None)
    except Exception:
        return False
    _listen_for_compiles.done = True
    return True


def time_jaxim(env, cfg, params, devices=None, min_time=0.0, max_repeats=5) -> dict:
    """Compile + run, then run again (already compiled) and time that.

    A short workload is timed again until ``min_time`` seconds have been spent on the timed
    calls (at most ``max_repeats`` calls); the fastest counts (``wall_s``; every call's time is
    in ``timed_calls_s``): on a shared machine the other processes only ever slow a call down.

    ``compile_s`` is jax's own compile time during the first call (its ``jax.monitoring``
    events: tracing, lowering, XLA compile), which a busy machine does not distort;
    ``first_minus_second_s`` is the first call's wall time minus the second's (negative when
    the machine was busier during the second). ``cpu_s``: this process's CPU time (all threads)
    during the second call."""
    import jax
    import numpy as np

    from jaxim import engine

    listening = _listen_for_compiles()
    env.tables(), env.optimal_steps  # the world's own one-time setup is not the engine's
    reset = reset_peak_rss()
    load0 = os.getloadavg()[0]
    n_events = len(_COMPILE_EVENTS)
    t0 = time.perf_counter()
    first = engine.learn(env, cfg, params, devices=devices)
    t1 = time.perf_counter()
    compile_events = sum(_COMPILE_EVENTS[n_events:])
    walls, cpus = [], []
    while True:  # timed, compiled calls: at least one, more while they are short
        c1, w1 = time.process_time(), time.perf_counter()
        res = engine.learn(env, cfg, params, devices=devices)
        walls.append(time.perf_counter() - w1)
        cpus.append(time.process_time() - c1)
        if sum(walls) >= min_time or len(walls) >= max_repeats:
            break
    best = int(np.argmin(walls))
    first_s, wall, cpu = t1 - t0, walls[best], cpus[best]
    n = int(params.seed.shape[0])
    return dict(
        agents=n, episodes=cfg.episodes, horizon=cfg.horizon, method=_method_name(cfg.method),
        devices=len(devices) if devices else len(jax.devices()),
        agent_steps=res.agent_steps, wall_s=wall, cpu_s=cpu, first_call_s=first_s,
        compile_s=compile_events if listening else max(first_s - wall, 0.0),
        compile_measured_by="jax.monitoring" if listening else "first - second",
        first_minus_second_s=first_s - walls[0], timed_calls_s=walls,
        steps_per_s=res.agent_steps / wall,
        steps_per_cpu_s=res.agent_steps / max(cpu, 1e-9),
        ns_per_step=wall / max(res.agent_steps, 1) * 1e9,
        useful_fraction=res.useful_fraction,
        mean_episode_steps=float(res.steps.mean()),
        timeouts=float((res.terminal < 0).mean()),
        repeatable=bool(np.array_equal(first.steps, res.steps)),
        peak_rss_mb=peak_rss_mb(), peak_rss_since="measurement" if reset else "process start",
        ru_maxrss_mb=ru_maxrss_mb(), loadavg=[load0, os.getloadavg()[0]],
        _results=res)


def _method_name(method) -> str:
    from jaxim import engine
    for name, m in engine.METHODS.items():
        if m == method:
            return name
    return str(method)


def time_baseline(fn, env, params, episodes, horizon) -> dict:
    tables = env.tables()
    reset = reset_peak_rss()
    load0 = os.getloadavg()[0]
    t0, c0 = time.perf_counter(), time.process_time()
    steps, returns = fn(tables, env.start_index, params.epsilon, params.alpha,
                        params.gamma, params.seed, episodes, horizon)
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    total = int(steps.sum())
    return dict(agents=int(steps.shape[0]), episodes=episodes, horizon=horizon, agent_steps=total,
                wall_s=wall, cpu_s=cpu, steps_per_s=total / wall,
                steps_per_cpu_s=total / max(cpu, 1e-9), ns_per_step=wall / max(total, 1) * 1e9,
                mean_episode_steps=float(steps.mean()), peak_rss_mb=peak_rss_mb(),
                peak_rss_since="measurement" if reset else "process start",
                ru_maxrss_mb=ru_maxrss_mb(), loadavg=[load0, os.getloadavg()[0]], _steps=steps)


def run_device_worker(sizes: dict, n_devices: int) -> dict:
    """In a subprocess with ``n_devices`` XLA host devices: the devices batch, timed."""
    import jax

    import jaxim
    from jaxim import engine
    got = len(jax.devices())
    if got != n_devices:
        raise SystemExit(f"asked for {n_devices} devices, jax has {got}")
    d = sizes["devices"]
    cfg = engine.Config(episodes=d["episodes"], horizon=d["horizon"])
    out = time_jaxim(jaxim.make("gridworld"), cfg, same_setting(d["agents"]),
                     min_time=sizes["min_time"])
    out.pop("_results")
    return out


def pin_to_one_core() -> int | None:
    """Restrict this process to one CPU (the first it may use), before jax starts its threads.
    Returns the CPU, or None where affinity cannot be set."""
    try:
        cpu = min(os.sched_getaffinity(0))
        os.sched_setaffinity(0, {cpu})
        return cpu
    except (AttributeError, OSError):
        return None


def run_pinned_worker(sizes: dict) -> dict:
    """In a subprocess pinned to one core: the headline workload, timed (a per-core figure to
    set beside the single-threaded numba loop)."""
    cpu = pin_to_one_core()
    import jaxim
    from jaxim import engine
    g = sizes["grid"]
    cfg = engine.Config(method=engine.METHODS["sarsa"], episodes=sizes["episodes"],
                        horizon=sizes["horizon"])
    out = time_jaxim(jaxim.make("gridworld"), cfg,
                     grid(g["epsilon"], g["alpha"], g["gamma"], g["seeds"]))
    out.pop("_results")
    out["pinned_cpu"] = cpu
    return out


def worker_subprocess(flags: list, quick: bool, env: dict, what: str) -> dict:
    cmd = [sys.executable, "-m", "benchmarks.throughput", *flags] + (["--quick"] if quick else [])
    proc = subprocess.run(cmd, cwd=_ROOT, env=env, capture_output=True, text=True)
    if proc.returncode != 0:
        raise RuntimeError(f"{what} worker failed:\n{proc.stderr[-3000:]}")
    return json.loads(proc.stdout.strip().splitlines()[-1])


def device_subprocess(n: int, quick: bool) -> dict:
    return worker_subprocess(["--worker-devices", str(n)], quick, _env_with_devices(n),
                             f"{n}-device")


def pinned_subprocess(quick: bool) -> dict:
    return worker_subprocess(["--worker-pinned"], quick, _env_with_devices(1), "pinned")


# ----------------------------------------------------------------------------- report
def _public(d: dict) -> dict:
    return {k: v for k, v in d.items() if not k.startswith("_")}


def _ratio(a, b):
    return None if a is None or b is None or b == 0 else a / b


def judge(value, op, bound):
    if value is None:
        return None
    return value >= bound if op == ">=" else value <= bound


def format_table(report: dict) -> str:
    rows = [("workload", "agents", "episodes", "agent-steps", "wall s", "compile s", "Msteps/s",
             "Msteps/cpu-s", "ns/step", "useful", "peak MB")]

    def add(name, d):
        if not d or d.get("skipped"):
            rows.append((name, "skipped: " + str(d.get("skipped") if d else ""), "", "", "", "",
                         "", "", "", "", ""))
            return
        rows.append((name, str(d["agents"]), str(d["episodes"]), f"{d['agent_steps']:.3g}",
                     f"{d['wall_s']:.2f}",
                     f"{d['compile_s']:.2f}" if "compile_s" in d else "-",
                     f"{d['steps_per_s'] / 1e6:.3g}", f"{d['steps_per_cpu_s'] / 1e6:.3g}",
                     f"{d['ns_per_step']:.4g}",
                     f"{d['useful_fraction']:.3f}" if "useful_fraction" in d else "-",
                     f"{d['peak_rss_mb']:.0f}"))

    add("jaxim headline (gridworld sarsa)", report["headline"].get("gridworld_sarsa"))
    add("jaxim headline, pinned to 1 core", report["headline"].get("gridworld_sarsa_1core"))
    add("numba loop, same workload", report["baselines"].get("numba"))
    add("NumPy loop, stratified subset", report["baselines"].get("numpy"))
    add("jaxim market im", report["headline"].get("market_im"))
    for d in report.get("scaling", []):
        add(f"jaxim scaling {d['agents']}", d)
    for n, d in sorted(report.get("devices", {}).items()):
        if n.isdigit():
            add(f"jaxim {n} device(s), subprocess", d)
    widths = [max(len(r[i]) for r in rows) for i in range(len(rows[0]))]
    lines = ["  ".join(c.ljust(w) if i == 0 else c.rjust(w) for i, (c, w) in
                       enumerate(zip(r, widths))) for r in rows]
    lines.insert(1, "-" * len(lines[0]))
    out = ["\n".join(lines), "", "ratios (side by side, same run):"]
    for k, v in report["ratios"].items():
        out.append(f"  {k:28s} {'n/a' if v is None else f'{v:.3g}'}")
    out += ["", "targets:"]
    for k, t in report["targets"].items():
        state = {True: "met", False: "NOT met", None: "not measured"}[t["met"]]
        val = "n/a" if t["value"] is None else f"{t['value']:.3g}"
        out.append(f"  {t['description']:58s} {val:>8s}  {state}")
    return "\n".join(out)


# ----------------------------------------------------------------------------- main
def run_benchmark(args) -> dict:
    import jax
    import numpy as np

    import jaxim
    from jaxim import engine, sweep, thesis
    from benchmarks.baselines import numba_loop, numpy_loop

    assert (thesis.STUDY_EPSILON, thesis.STUDY_ALPHA, thesis.STUDY_GAMMA) == \
        (STUDY_EPSILON, STUDY_ALPHA, STUDY_GAMMA), "the appendix grid changed in jaxim.thesis"
    mode = "quick" if args.quick else "full"
    sz = SIZES[mode]
    if args.market_seeds is not None:
        sz["market"] = dict(sz["market"], seeds=args.market_seeds)
    if args.numpy_agents is not None:
        sz["numpy_agents"] = args.numpy_agents
    say = (lambda *a: None) if args.quiet else (lambda *a: print(*a, flush=True))

    report = dict(
        benchmark="jaxim throughput (issue 5)", mode=mode,
        date=datetime.datetime.now().astimezone().isoformat(timespec="seconds"),
        command=" ".join([os.path.basename(sys.executable)] +
                         (["-m", "benchmarks.throughput"] if __package__ else [sys.argv[0]]) +
                         [shlex.quote(a) for a in (args.argv or [])]),
        machine=machine_info(), versions=versions(), git=git_info(),
        xla_flags=os.environ.get("XLA_FLAGS"), jax_devices=len(jax.devices()),
        sizes={k: v for k, v in sz.items()}, headline={}, baselines={}, scaling=[], devices={})
    say(f"jaxim throughput benchmark ({mode}); {report['machine']['cpu_model']}, "
        f"{report['machine']['cores']} cores, jax {report['versions']['jax']}, "
        f"{len(jax.devices())} jax device(s); engine commit {report['git']['commit']}")
    env = jaxim.make("gridworld")
    g = sz["grid"]
    params = grid(g["epsilon"], g["alpha"], g["gamma"], g["seeds"])
    shape = (len(g["epsilon"]), len(g["alpha"]), len(g["gamma"]), g["seeds"])
    cfg = engine.Config(method=engine.METHODS["sarsa"], episodes=sz["episodes"],
                        horizon=sz["horizon"])

    # 1. headline: the appendix study as one call
    say(f"headline: gridworld sarsa, {params.seed.shape[0]} agents x {sz['episodes']} episodes, "
        f"horizon {sz['horizon']} ...")
    head = time_jaxim(env, cfg, params)
    jres = head.pop("_results")
    report["headline"]["gridworld_sarsa"] = head
    say(f"  {head['steps_per_s'] / 1e6:.3g} Msteps/s, compile {head['compile_s']:.2f} s, "
        f"useful {head['useful_fraction']:.3f}")

    # 2. baselines on the same workload, right after (side by side)
    if args.skip_numba:
        report["baselines"]["numba"] = dict(skipped="--skip-numba")
    elif not numba_loop.available():
        report["baselines"]["numba"] = dict(skipped="numba not installed")
    else:
        say("numba loop: full headline workload ...")
        t0 = time.perf_counter()
        numba_loop.run_agents(env.tables(), env.start_index, [0.1], [0.5], [0.5], [0], 1, 10)
        warm = time.perf_counter() - t0
        nb = time_baseline(numba_loop.run_agents, env, params, sz["episodes"], sz["horizon"])
        nb.pop("_steps")
        nb["first_call_s"] = warm  # numba import + compile (or cache load) on a tiny call
        report["baselines"]["numba"] = nb
        say(f"  {nb['steps_per_s'] / 1e6:.3g} Msteps/s")
    if args.skip_pinned:
        report["headline"]["gridworld_sarsa_1core"] = dict(skipped="--skip-pinned")
    else:
        say("headline again, in a subprocess pinned to one core ...")
        pin = pinned_subprocess(args.quick)
        report["headline"]["gridworld_sarsa_1core"] = pin
        say(f"  {pin['steps_per_s'] / 1e6:.3g} Msteps/s on CPU {pin['pinned_cpu']}")
    if args.skip_numpy:
        report["baselines"]["numpy"] = dict(skipped="--skip-numpy")
    else:
        idx = stratified_subset(shape, min(sz["numpy_agents"], int(np.prod(shape))))
        sub = engine.Params(*(np.asarray(p)[idx] for p in params))
        say(f"NumPy loop: {len(idx)}-agent stratified subset of the headline grid ...")
        npl = time_baseline(numpy_loop.run_agents, env, sub, sz["episodes"], sz["horizon"])
        npl.pop("_steps")
        npl["subset"] = [dict(epsilon=float(sub.epsilon[i]), alpha=float(sub.alpha[i]),
                              gamma=float(sub.gamma[i]), seed=int(sub.seed[i]))
                         for i in range(len(idx))]
        # representativeness: the same agents' work in the jaxim run, and the whole grid's
        npl["jaxim_same_agents_steps"] = int(jres.steps[idx].astype(np.int64).sum())
        npl["jaxim_mean_steps_per_agent_all"] = float(jres.steps.astype(np.int64).sum(1).mean())
        npl["mean_steps_per_agent"] = npl["agent_steps"] / len(idx)
        npl["estimated_full_s"] = head["agent_steps"] / npl["steps_per_s"]
        report["baselines"]["numpy"] = npl
        say(f"  {npl['steps_per_s'] / 1e3:.3g} ksteps/s "
            f"(full workload would take ~{npl['estimated_full_s'] / 3600:.2g} h)")

    # 3. the market
    if args.skip_market:
        report["headline"]["market_im"] = dict(skipped="--skip-market")
    else:
        m = sz["market"]
        mparams = grid(m.get("epsilon", STUDY_EPSILON), m.get("alpha", STUDY_ALPHA),
                       m.get("gamma", STUDY_GAMMA), m["seeds"])
        mcfg = engine.Config(method=engine.METHODS["im"], episodes=m["episodes"],
                             horizon=m["horizon"])
        say(f"market im: {mparams.seed.shape[0]} agents ({m['seeds']} seeds) x {m['episodes']} "
            f"episodes, horizon {m['horizon']} ...")
        mk = time_jaxim(jaxim.make("market"), mcfg, mparams)
        mk.pop("_results")
        mk["seeds"] = m["seeds"]
        report["headline"]["market_im"] = mk
        say(f"  {mk['steps_per_s'] / 1e6:.3g} Msteps/s, compile {mk['compile_s']:.2f} s, "
            f"useful {mk['useful_fraction']:.3f}")

    # 4. batch scaling
    if not args.skip_scaling:
        s = sz["scaling"]
        scfg = engine.Config(episodes=s["episodes"], horizon=s["horizon"])
        for n in s["sizes"]:
            say(f"scaling: {n} agents x {s['episodes']} episodes ...")
            d = time_jaxim(env, scfg, same_setting(n), min_time=sz["min_time"])
            d.pop("_results")
            report["scaling"].append(d)
            say(f"  {d['ns_per_step']:.4g} ns/agent-step, useful {d['useful_fraction']:.3f}")

    # 5. 1 vs 2 devices, both in subprocesses
    if not args.skip_devices:
        for n in (1, 2):
            say(f"devices: {n} XLA host device(s), subprocess ...")
            d = device_subprocess(n, args.quick)
            report["devices"][str(n)] = d
            say(f"  {d['steps_per_s'] / 1e6:.3g} Msteps/s")

    finish(report)
    report["machine"]["loadavg_end"] = list(os.getloadavg())
    return report


def finish(report: dict) -> None:
    """Ratios and targets from the measurements."""
    head = report["headline"].get("gridworld_sarsa") or {}
    rate = head.get("steps_per_s")
    nb = report["baselines"].get("numba") or {}
    npl = report["baselines"].get("numpy") or {}
    dev = report.get("devices") or {}
    pin = report["headline"].get("gridworld_sarsa_1core") or {}
    ratios = dict(
        jaxim_over_numba=_ratio(rate, nb.get("steps_per_s")),
        jaxim_over_numpy=_ratio(rate, npl.get("steps_per_s")),
        numba_over_numpy=_ratio(nb.get("steps_per_s"), npl.get("steps_per_s")),
        # per core: jaxim restricted to one core (numba and the NumPy loop use one)
        jaxim_1core_over_numba=_ratio(pin.get("steps_per_s"), nb.get("steps_per_s")),
        jaxim_1core_over_numpy=_ratio(pin.get("steps_per_s"), npl.get("steps_per_s")),
        dev2_over_dev1=_ratio((dev.get("2") or {}).get("steps_per_s"),
                              (dev.get("1") or {}).get("steps_per_s")),
        # the same on CPU time (all threads of the process). Caution: jaxim's CPU time counts
        # its runtime's other busy thread too (cpu_s / wall_s reaches ~1.8 on 2 cores), so this
        # is CPU spent, not work done
        jaxim_over_numba_cpu=_ratio(head.get("steps_per_cpu_s"), nb.get("steps_per_cpu_s")),
        jaxim_over_numpy_cpu=_ratio(head.get("steps_per_cpu_s"), npl.get("steps_per_cpu_s")))
    scal = [d for d in report.get("scaling", []) if 300 <= d["agents"] <= 30000]
    flat = None
    if len(scal) >= 2:
        ns = [d["ns_per_step"] for d in scal]
        flat = max(ns) / min(ns)
    ratios["scaling_flatness"] = flat
    report["ratios"] = ratios
    values = dict(jaxim_over_numba=ratios["jaxim_over_numba"],
                  jaxim_over_numpy=ratios["jaxim_over_numpy"],
                  useful_fraction=head.get("useful_fraction"), scaling_flatness=flat,
                  compile_s=head.get("compile_s"))
    report["targets"] = {k: dict(description=desc, op=op, bound=bound, value=values[k],
                                 met=judge(values[k], op, bound))
                         for k, (op, bound, desc) in TARGETS.items()}


def parse_args(argv=None):
    p = argparse.ArgumentParser(prog="python -m benchmarks.throughput", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--quick", action="store_true", help="tiny sizes (seconds), for the tests")
    p.add_argument("--out", metavar="FILE.json", help="write the report as JSON here")
    p.add_argument("--devices", type=int, metavar="N",
                   help=f"XLA host devices for this process ({DEVICE_FLAG}=N; only when "
                        "XLA_FLAGS is not set)")
    p.add_argument("--skip-market", action="store_true", help="leave out the market (big)")
    p.add_argument("--market-seeds", type=int, metavar="K",
                   help="seeds per market setting (full default 5: 750 agents; 20 = full grid)")
    p.add_argument("--numpy-agents", type=int, metavar="K",
                   help="agents in the NumPy loop's stratified subset (default 20)")
    p.add_argument("--skip-numpy", action="store_true")
    p.add_argument("--skip-numba", action="store_true")
    p.add_argument("--skip-scaling", action="store_true")
    p.add_argument("--skip-devices", action="store_true")
    p.add_argument("--skip-pinned", action="store_true",
                   help="leave out the headline pinned to one core")
    p.add_argument("--quiet", action="store_true", help="no progress lines (the table still prints)")
    p.add_argument("--worker-devices", type=int, help=argparse.SUPPRESS)
    p.add_argument("--worker-pinned", action="store_true", help=argparse.SUPPRESS)
    args = p.parse_args(argv)
    args.argv = list(sys.argv[1:] if argv is None else argv)
    return args


def main(argv=None) -> int:
    args = parse_args(argv)
    if args.worker_devices:  # internal: one device-count measurement, JSON on stdout
        out = run_device_worker(SIZES["quick" if args.quick else "full"], args.worker_devices)
        print(json.dumps(out))
        return 0
    if args.worker_pinned:  # internal: the headline pinned to one core, JSON on stdout
        print(json.dumps(run_pinned_worker(SIZES["quick" if args.quick else "full"])))
        return 0
    set_device_count(args.devices)  # before the first jax import (in run_benchmark)
    report = run_benchmark(args)
    print()
    print(format_table(report))
    if args.out:
        with open(args.out, "w") as f:
            json.dump(report, f, indent=2, default=float)
            f.write("\n")
        print(f"\nwrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
