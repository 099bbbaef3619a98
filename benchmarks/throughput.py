"""jaxim against numba at equal cores, as a user runs it, in one command.

Run from the repository root::

    python -m benchmarks.throughput --out benchmarks/results-DATE.json   # the full run (~8 min)
    python -m benchmarks.throughput --quick                              # tiny sizes, seconds
    python -m benchmarks.throughput --show FILE.json                     # print a saved run

For the headline (the first grid world's appendix study for SARSA: 6 epsilon x 5 alpha x
5 gamma x 20 seeds x 100 episodes, horizon 5000) and the market's IM grid, side by side, each
in a fresh process (:mod:`benchmarks.harness`, :mod:`benchmarks.workloads`):

* jaxim via ``run_grid`` with no flags on all cores; with ``XLA_FLAGS`` asking for one host
  device per core; and pinned to one core;
* numba on all cores (``prange`` over agents, and one process per core: the faster is kept) and
  the serial numba loop pinned to the same one core;

then the default ``python -m jaxim.study --scenario market`` (``--all-studies``: all five),
optionally the per-method x world cost rows (``--methods-rows``) and the NumPy loop
(``--numpy``); then the table, the ratios and the speed targets (benchmarks/README.md), met or not.
"""

from __future__ import annotations

import argparse
import datetime
import json
import os
import shlex
import subprocess
import sys
import tempfile
import time

_ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
if __package__ in (None, ""):  # run as a script: python benchmarks/throughput.py
    sys.path.insert(0, _ROOT)

from benchmarks import harness, report as rep  # noqa: E402
from benchmarks.workloads import WORKLOADS  # noqa: E402
from jaxim import io, thesis  # noqa: E402  (nothing is measured in this process)
from jaxim.engine import METHODS  # noqa: E402
#: extra study arguments in --quick mode (the default command is run in a full run)
QUICK_STUDY = ("--quick", "--methods", "im", "--no-figures")


def measure_study(scenario: str, quick: bool, warm: bool = False) -> dict:
    """Wall time of ``python -m jaxim.study --scenario S`` in a fresh process with no device
    flags, writing into a temporary folder (``--out``, removed afterwards), with an empty
    compilation cache of its own (a first run, as from a fresh clone: ``wall_s``); with
    ``warm``, run again on that cache (``warm_s``: a second run, its loops loaded, not
    compiled). ``stages`` (and ``warm_stages``): the run's ``summary.json`` stages, where its
    time went (compile apart from run, agent-steps, lane-steps, useful fraction)."""
    extra = list(QUICK_STUDY) if quick else []
    walls, stages = [], []
    with tempfile.TemporaryDirectory(prefix="jaxim-bench-study-") as tmp:
        env = dict(harness.worker_env(), JAXIM_COMPILE_CACHE=os.path.join(tmp, "xla"))
        for k in range(2 if warm else 1):
            out = os.path.join(tmp, f"{scenario}-{k}")
            cmd = [sys.executable, "-m", "jaxim.study", "--scenario", scenario, *extra,
                   "--out", out]
            t0 = time.perf_counter()
            proc = subprocess.run(cmd, cwd=_ROOT, env=env, capture_output=True, text=True)
            walls.append(time.perf_counter() - t0)
            if proc.returncode != 0:
                raise RuntimeError(f"study {scenario} failed:\n{proc.stderr[-3000:]}")
            with open(os.path.join(out, "summary.json")) as f:
                stages.append(json.load(f)["stages"])
    shown = " ".join(["python -m jaxim.study --scenario", scenario, *extra])
    return dict(command=shown, wall_s=walls[0], stages=stages[0],
                **({"warm_s": walls[1], "warm_stages": stages[1]} if warm else {}))


def plan(args, cores: int) -> list[tuple[str, dict]]:
    """The worker runs, in order: per workload, jaxim and numba on all cores, then both on one
    core, so that each comparison is measured minutes apart. ``--quick`` runs every workload
    in one process per configuration (fewer start-ups)."""
    one = [harness.usable_cpus()[0]]
    configs = [("jaxim_default", dict(what="jaxim")),
               ("jaxim_devices", dict(what="jaxim", xla_devices=cores)),
               ("numba_prange", dict(what="numba", threads="all")),
               ("numba_procs", dict(what="numba", threads="procs")),
               ("jaxim_1core", dict(what="jaxim", cpus=one)),
               ("numba_1core", dict(what="numba", threads="serial", cpus=one))]
    if args.numpy:
        configs.append(("numpy", dict(what="numpy", cpus=one)))
    size = "quick" if args.quick else "full"
    groups = [list(WORKLOADS)] if args.quick else [[w] for w in WORKLOADS]
    runs = []
    for g in groups:
        for key, spec in configs:
            wls = [w for w in g if w == "headline"] if key == "numpy" else g  # NumPy: headline
            if wls:
                runs.append((key, dict(spec, workloads=wls, size=size,
                                       market_seeds=args.market_seeds)))
    return runs


def run_benchmark(args) -> dict:
    say = (lambda *a: None) if args.quiet else (lambda *a: print(*a, flush=True))
    machine = harness.machine_info()
    cores = machine["usable_cores"]
    report = dict(
        benchmark="jaxim vs numba at equal cores", mode="quick" if args.quick
        else "full", date=datetime.datetime.now().astimezone().isoformat(timespec="seconds"),
        command=" ".join(["python -m benchmarks.throughput", *map(shlex.quote, args.argv)]),
        machine=machine, versions=harness.versions(), git=harness.git_info(),
        workloads=list(WORKLOADS), runs={}, studies={}, methods=[],
        scenarios=list(thesis.SCENARIOS) if args.all_studies else ["market"])
    say(f"{report['benchmark']}: {machine['cpu_model']}, {cores} usable cores, "
        f"load {machine['loadavg_start'][0]:.1f}, commit {report['git']['commit']}")
    for key, spec in plan(args, cores):
        say(f"{key}: {', '.join(spec['workloads'])} ...")
        got = harness.run_worker(spec)
        for wl, d in got["result"].items():
            d["cpus"] = got["cpus"]
            report["runs"].setdefault(key, {})[wl] = d
            say(f"  {wl}: {d['steps_per_s'] / 1e6:.4g} M/s, wall {d['wall_s']:.2f} s")
    if not args.skip_studies:
        for sc in report["scenarios"]:
            say(f"study {sc} ...")
            st = report["studies"][sc] = measure_study(sc, args.quick,
                                                       args.quick or args.warm_studies)
            say(f"  {st['wall_s']:.1f} s" + (f", second run {st['warm_s']:.1f} s"
                                             if "warm_s" in st else ""))
    if args.methods_rows:
        say("per-method x world rows ...")
        spec = dict(what="methods", size="quick" if args.quick else "full",
                    worlds=args.worlds, methods=args.methods)
        report["methods"] = harness.run_worker(spec)["result"]
    rep.finish(report)
    report["machine"]["loadavg_end"] = list(os.getloadavg())
    return report


def _names(text: str) -> list[str]:
    return [t.strip() for t in text.split(",") if t.strip()]


def parse_args(argv=None):
    p = argparse.ArgumentParser(prog="python -m benchmarks.throughput", description=__doc__,
                                allow_abbrev=False,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--quick", action="store_true", help="tiny sizes (seconds), for the tests")
    p.add_argument("--out", metavar="FILE.json", help="write the report as JSON here")
    p.add_argument("--show", metavar="FILE.json", help="print a saved report and exit")
    p.add_argument("--market-seeds", type=int, metavar="K", default=None,
                   help="seeds per market setting (full run: 5, i.e. 750 agents; 20 = the "
                        "whole appendix grid)")
    p.add_argument("--all-studies", action="store_true",
                   help="time all five default studies, not only the market's")
    p.add_argument("--skip-studies", action="store_true", help="time no study")
    p.add_argument("--warm-studies", action="store_true",
                   help="time each study a second time on the compilation cache its first run "
                        "filled (always with --quick)")
    p.add_argument("--methods-rows", action="store_true",
                   help="add the per-method x world cost rows")
    p.add_argument("--worlds", type=_names, default=None, help="worlds of the method rows")
    p.add_argument("--methods", type=_names, default=None, help="methods of the method rows")
    p.add_argument("--numpy", action="store_true",
                   help="add the plain NumPy loop on a stratified subset of the headline")
    p.add_argument("--quiet", action="store_true", help="no progress lines (the table prints)")
    args = p.parse_args(argv)
    if args.market_seeds is not None and args.market_seeds < 1:
        p.error(f"--market-seeds must be a positive integer, got {args.market_seeds}")
    for name, allowed in (("worlds", thesis.SCENARIOS), ("methods", tuple(METHODS))):
        bad = [v for v in getattr(args, name) or () if v not in allowed]
        if bad:
            p.error(f"--{name}: unknown {bad[0]!r}; allowed: {', '.join(allowed)}")
    args.argv = list(sys.argv[1:] if argv is None else argv)
    return args


def main(argv=None) -> int:
    args = parse_args(argv)
    if args.show:
        with open(args.show) as f:
            print(rep.format_report(json.load(f)))
        return 0
    report = run_benchmark(args)
    print()
    print(rep.format_report(report))
    if args.out:
        io.atomic_text(args.out, json.dumps(report, indent=2, default=float) + "\n")
        print(f"\nwrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
