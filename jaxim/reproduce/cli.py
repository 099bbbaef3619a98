"""``python -m jaxim.reproduce``: options, sizes, and the run from settings to report."""

from __future__ import annotations

import argparse
import os
import sys
import time

from .. import compile_cache, thesis
from ..study.cli import QUICK as STUDY_QUICK
from .findings import run_findings
from .runner import Runner, choose_settings
from .sections import run_future, run_sensitivity
from .writer import write_report

#: The full report's sizes: the thesis's seeds, episodes and horizon, and its parameter study
#: at the comparisons' horizon with the thesis's 20 seeds per setting (issue 11 item 3).
FULL = dict(seeds=thesis.EVAL_SEEDS["gridworld"], market_seeds=thesis.EVAL_SEEDS["market"],
            sens_seeds=thesis.STUDY_SEEDS, horizon=thesis.HORIZON, study_seeds=thesis.STUDY_SEEDS,
            study_horizon=thesis.HORIZON, episodes=dict(thesis.EPISODES), bands=(0.0, 2.0, 5.0),
            trim=False, grid=None)  # None: the appendix grid (jaxim.thesis.STUDY_*)
#: ``--quick``: tiny sizes that only check that every section renders. Episodes and horizon are
#: the quick study's (one home for the smoke sizes; in one process, such as the test suite, the
#: quick report then reuses the quick study's compiled loops).
QUICK = dict(seeds=3, market_seeds=3, sens_seeds=2, horizon=STUDY_QUICK["horizon"],
             study_seeds=2, study_horizon=STUDY_QUICK["horizon"],
             episodes={s: STUDY_QUICK["episodes"] for s in thesis.SCENARIOS}, bands=(0.0, 5.0),
             trim=True, grid=dict(epsilon=[0.01, 0.1], alpha=[0.5], gamma=[0.5, 1.0]))

_SIZE_OPTIONS = ("study_seeds", "study_horizon", "seeds", "market_seeds", "sens_seeds")


def build_parser():
    p = argparse.ArgumentParser(prog="python -m jaxim.reproduce",
                                description="Run every experiment behind the thesis's findings "
                                            "and write DIR/reproduction.md with figures.")
    p.add_argument("--quick", action="store_true", help="tiny sizes (a few minutes): checks that "
                   "the report renders; its numbers mean nothing")
    p.add_argument("--out", default="docs", help="output folder (default docs/): the report at "
                   "DIR/reproduction.md, figures at DIR/figures/")
    p.add_argument("--study-seeds", type=int, default=None,
                   help=f"seeds per setting of the parameter study (default {FULL['study_seeds']})")
    p.add_argument("--study-horizon", type=int, default=None,
                   help=f"horizon of the parameter study (default {FULL['study_horizon']}, as the "
                        "comparisons)")
    p.add_argument("--seeds", type=int, default=None,
                   help=f"comparison seeds (default {FULL['seeds']})")
    p.add_argument("--market-seeds", type=int, default=None,
                   help=f"comparison seeds on the market (default {FULL['market_seeds']}, as "
                        "Fig 4.5)")
    p.add_argument("--sens-seeds", type=int, default=None,
                   help=f"seeds of the sensitivity runs (default {FULL['sens_seeds']})")
    p.add_argument("--use-study-results", action="store_true",
                   help="take chosen_settings from RESULTS/<scenario>/summary.json of "
                        "`python -m jaxim.study` where present, instead of running the study")
    p.add_argument("--results-dir", default="results", help="where --use-study-results looks")
    p.add_argument("--cache-dir", default=None,
                   help="keep finished chunks here so an interrupted run resumes")
    p.add_argument("--quiet", action="store_true", help="no progress lines")
    compile_cache.add_flag(p)
    return p


def sizes_for(args, parser) -> dict:
    """The sizes of ``args`` (FULL or QUICK, then the size options); errors before anything
    compiles."""
    sizes = dict(QUICK if args.quick else FULL)
    sizes["episodes"] = dict(sizes["episodes"])
    for name in _SIZE_OPTIONS:
        v = getattr(args, name)
        if v is not None:
            if v < 1:
                parser.error(f"--{name.replace('_', '-')} must be a positive integer, got {v}")
            sizes[name] = v
    return sizes


def main(argv=None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    parser = build_parser()
    args = parser.parse_args(argv)
    sizes = sizes_for(args, parser)
    from ..devices import configure_cpu_devices

    configure_cpu_devices()
    compile_cache.enable(args.compile_cache)
    t0 = time.perf_counter()
    figdir = os.path.join(args.out, "figures")
    os.makedirs(figdir, exist_ok=True)

    def fig(name):
        return os.path.join(figdir, name)

    runner = Runner(sizes, cache_dir=args.cache_dir, quiet=args.quiet)
    runner.log(f"reproduce: {'QUICK ' if args.quick else ''}sizes {sizes}")
    settings, traps_study = choose_settings(runner, args, sizes)
    from .. import plots

    with plots.batch():  # the figures are drawn at the block's end, on every core
        findings = run_findings(runner, settings, traps_study, sizes, fig)
        sens = run_sensitivity(runner, settings, sizes, fig)
        future = run_future(runner, settings, sizes, fig)
    seconds = time.perf_counter() - t0
    path = os.path.join(args.out, "reproduction.md")
    write_report(path, args, argv, sizes, settings, findings, sens, future, runner, seconds)
    runner.log(f"wrote {path} in {seconds:.1f} s")
    for f in findings:
        for label, j in f.judgements.items():
            print(f"{f.key:4s} {label:40s} {j.verdict}")
    return 0
