"""``python -m jaxim.reproduce``: options, sizes, and the run from settings to report."""

from __future__ import annotations

import argparse
import os
import sys
import time

from .. import compile_cache, thesis
from ..study.spec import Sizes
from .findings import run_findings
from .picks import run_evidence
from .runner import Runner, choose_settings
from .sections import run_future, run_sensitivity
from .writer import write_report

#: The full report's sizes: the thesis's seeds, episodes and horizon, and its parameter study
#: at the comparisons' horizon with the thesis's 20 seeds per setting (from :class:`Sizes`).
_THESIS = Sizes.thesis("gridworld")
FULL = dict(seeds=_THESIS.eval_seeds, market_seeds=Sizes.thesis("market").eval_seeds,
            sens_seeds=_THESIS.seeds, horizon=_THESIS.horizon, study_seeds=_THESIS.seeds,
            study_horizon=_THESIS.horizon,
            episodes={s: Sizes.thesis(s).episodes for s in thesis.SCENARIOS},
            bands=(0.0, 2.0, 5.0), trim=False, grid=None)  # None: the appendix grid
#: ``--quick``: tiny sizes that only check that every section renders. Episodes and horizon are
#: the quick study's (:meth:`Sizes.quick`; in one process, such as the test suite, the quick
#: report then reuses the quick study's compiled loops).
_QUICK = Sizes.quick()
QUICK = dict(seeds=3, market_seeds=3, sens_seeds=2, horizon=_QUICK.horizon,
             study_seeds=_QUICK.seeds, study_horizon=_QUICK.horizon,
             episodes={s: _QUICK.episodes for s in thesis.SCENARIOS}, bands=(0.0, 5.0),
             trim=True, grid=dict(epsilon=[0.01, 0.1], alpha=[0.5], gamma=[0.5, 1.0]))

_SIZE_OPTIONS = ("study_seeds", "study_horizon", "seeds", "market_seeds", "sens_seeds")


#: Where the report goes unless --out says otherwise (never docs/: a run in a checkout would
#: overwrite the repository's own report; regenerate that with --out docs).
DEFAULT_OUT = os.path.join("results", "reproduction")

EXAMPLES = """examples:
  python -m jaxim.reproduce --quick
      every section rendered at tiny sizes, in a few minutes, into results/reproduction/
  python -m jaxim.reproduce --cache-dir /tmp/repro-cache --out docs
      the repository's docs/reproduction.md at the thesis's sizes (resumable through the cache)
  python -m jaxim.reproduce --use-study-results --results-dir results
      settings read from earlier `python -m jaxim.study` runs instead of a parameter study
"""


def build_parser():
    from ..study.args import Parser

    p = Parser(prog="python -m jaxim.reproduce", epilog=EXAMPLES,
               formatter_class=argparse.RawDescriptionHelpFormatter,
               description="Run every experiment behind the thesis's findings and write\n"
                           "DIR/reproduction.md with figures.")
    g = p.add_argument_group("sizes (the thesis's by default)")
    g.add_argument("--quick", action="store_true", help="tiny sizes (a few minutes): checks that "
                   f"the report renders, its numbers mean nothing: {QUICK['seeds']} seeds "
                   f"({QUICK['market_seeds']} on the market, {QUICK['sens_seeds']} for the "
                   f"sensitivity runs), {_QUICK.episodes} episodes, horizon "
                   f"{QUICK['horizon']}, a parameter study of {QUICK['study_seeds']} seeds over "
                   + "; ".join(f"{k}=" + ",".join(f"{v:g}" for v in vals)
                               for k, vals in QUICK["grid"].items()))
    g.add_argument("--study-seeds", type=int, default=None, metavar="N",
                   help=f"seeds per setting of the parameter study (default {FULL['study_seeds']})")
    g.add_argument("--study-horizon", type=int, default=None, metavar="H",
                   help=f"horizon of the parameter study (default {FULL['study_horizon']}, as the "
                        "comparisons)")
    g.add_argument("--seeds", type=int, default=None, metavar="N",
                   help=f"comparison seeds (default {FULL['seeds']})")
    g.add_argument("--market-seeds", type=int, default=None, metavar="N",
                   help=f"comparison seeds on the market (default {FULL['market_seeds']}, as "
                        "Fig 4.5)")
    g.add_argument("--sens-seeds", type=int, default=None, metavar="N",
                   help=f"seeds of the sensitivity runs (default {FULL['sens_seeds']})")
    g = p.add_argument_group("settings, output and resuming")
    g.add_argument("--out", default=DEFAULT_OUT, metavar="DIR",
                   help=f"output folder (default {DEFAULT_OUT}/): the report at "
                        "DIR/reproduction.md, figures at DIR/figures/; --out docs regenerates "
                        "the repository's own report")
    g.add_argument("--use-study-results", action="store_true",
                   help="take chosen_settings from RESULTS/<scenario>/summary.json of "
                        "`python -m jaxim.study` where present, instead of running the study")
    g.add_argument("--results-dir", default="results", metavar="RESULTS",
                   help="where --use-study-results looks (default results/)")
    g.add_argument("--cache-dir", default=None, metavar="DIR",
                   help="keep finished chunks here so an interrupted run resumes")
    g.add_argument("--quiet", action="store_true", help="no progress lines")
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
            if not 1 <= v <= 2**31 - 1:
                parser.error(f"--{name.replace('_', '-')} must be a positive integer, got {v}"
                             + (" (at most 2**31 - 1: the engine counts in int32)" if v > 1
                                else ""))
            sizes[name] = v
    return sizes


def main(argv=None) -> int:
    """Parse, run, write; Ctrl-C ends in one line (exit 130), a --cache-dir keeps what was done."""
    argv = list(sys.argv[1:] if argv is None else argv)
    parser = build_parser()
    args = parser.parse_args(argv)
    sizes = sizes_for(args, parser)
    try:
        return _run(args, argv, sizes)
    except KeyboardInterrupt:
        parser.exit(130, f"{parser.prog}: stopped"
                         + ("; the same command continues from --cache-dir\n" if args.cache_dir
                            else " (--cache-dir DIR would let a rerun continue)\n"))


def _run(args, argv, sizes) -> int:
    from ..devices import configure_cpu_devices

    configure_cpu_devices(announce=not args.quiet)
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
        extra = run_evidence(runner, settings, traps_study, sizes, findings, fig)
        sens = run_sensitivity(runner, settings, sizes, fig)
        future = run_future(runner, settings, sizes, fig)
    seconds = time.perf_counter() - t0
    path = os.path.join(args.out, "reproduction.md")
    write_report(path, args, argv, sizes, settings, findings, sens, future, runner, seconds,
                 extra)
    runner.log(f"wrote {path} in {seconds:.1f} s")
    for f in findings:
        for label, j in f.judgements.items():
            print(f"{f.key:4s} {label:40s} {j.verdict}")
    return 0
