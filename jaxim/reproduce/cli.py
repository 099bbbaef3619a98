"""``python -m jaxim.reproduce``: options, sizes, and the run from settings to report."""

from __future__ import annotations

import argparse
import os
import sys
import time

from .. import compile_cache, io, plots, thesis
from ..devices import configure_cpu_devices, requested
from ..study.args import INT32_MAX, Parser, keep_ctrl_c
from .findings import run_findings
from .picks import run_evidence
from .runner import Runner, choose_settings, read_study_summary
from .sections import run_future, run_sensitivity
from .sizes import ReportSizes
from .writer import ReportFolder, write_report

#: The full report's sizes: the thesis's in every world (:meth:`ReportSizes.thesis`).
FULL = ReportSizes.thesis()
#: ``--quick``: tiny sizes that only check that every section renders (:meth:`ReportSizes.quick`).
QUICK = ReportSizes.quick()

#: Each size flag's destination and the :meth:`ReportSizes.replace` keyword it sets
#: (``--study-seeds`` sets each world's :attr:`Sizes.seeds <jaxim.study.Sizes.seeds>`, which
#: ``python -m jaxim.study`` calls ``--seeds``).
_SIZE_FLAGS = {"study_seeds": "seeds", "eval_seeds": "eval_seeds",
               "market_eval_seeds": "market_eval_seeds", "horizon": "horizon",
               "study_horizon": "study_horizon", "sens_seeds": "sens_seeds",
               "layouts": "layouts"}


#: Where the report goes unless --out says otherwise (never docs/: a run in a checkout would
#: overwrite the repository's own report; regenerate that with --out docs).
DEFAULT_OUT = os.path.join("results", "reproduction")

EXAMPLES = """examples:
  python -m jaxim.reproduce --quick
      every section rendered at tiny sizes, in a few minutes, into results/reproduction/
  python -m jaxim.reproduce --cache-dir /tmp/repro-cache --out docs --force
      the repository's docs/reproduction.md at the thesis's sizes (resumable through the cache)
  python -m jaxim.reproduce --use-study-results --results-dir results
      settings read from earlier `python -m jaxim.study` runs instead of a parameter study
"""


class _Refused(argparse.Action):
    """A flag refused with the flags to use instead (``now``): ``--seeds`` could mean the
    parameter study's seeds per setting (``python -m jaxim.study --seeds``) or the comparisons'
    seeds, so the report gives it neither meaning and names both flags."""

    def __init__(self, option_strings, dest, now, **kw):
        self.now = now
        super().__init__(option_strings, dest, nargs="?", help=argparse.SUPPRESS, **kw)

    def __call__(self, parser, namespace, values, option_string=None):
        parser.error(f"{option_string} is not an option of the report: {self.now}")


def _pos_int(text: str) -> int:
    """A count on the command line, with the study's bounds and wording (the engine counts in
    int32)."""
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {text!r}") from None
    if not 1 <= v <= INT32_MAX:
        raise argparse.ArgumentTypeError("expected a positive integer" + (
            " up to 2**31 - 1 (the engine counts in int32)" if v > 1 else "") + f", got {v}")
    return v


def _size_flags(p):
    g = p.add_argument_group("sizes (the thesis's by default; --eval-seeds and --horizon as in "
                             "python -m jaxim.study, for every world)")
    g.add_argument("--quick", action="store_true", help="tiny sizes (a few minutes): checks that "
                   f"the report renders, its numbers mean nothing: {QUICK.text()}; size flags "
                   "given with it win")
    g.add_argument("--study-seeds", type=_pos_int, default=None, metavar="N",
                   help="seeds per setting of the parameter study (default "
                        f"{FULL.common('seeds')}, as the thesis; python -m jaxim.study --seeds)")
    g.add_argument("--study-horizon", type=_pos_int, default=None, metavar="H",
                   help="horizon of the parameter study (default --horizon's)")
    g.add_argument("--eval-seeds", type=_pos_int, default=None, metavar="N",
                   help="seeds per method in the comparisons of every world (default "
                        f"{FULL.of('gridworld').eval_seeds}; {FULL.of('market').eval_seeds} for "
                        "the market, as Fig 4.5), as python -m jaxim.study --eval-seeds")
    g.add_argument("--market-eval-seeds", type=_pos_int, default=None, metavar="N",
                   help="seeds per method in the market's comparisons alone (default "
                        f"--eval-seeds if given, else {FULL.of('market').eval_seeds})")
    g.add_argument("--horizon", type=_pos_int, default=None, metavar="H",
                   help="steps before a time-out in every run (default "
                        f"{FULL.common('horizon')}, §3.2), as python -m jaxim.study --horizon")
    g.add_argument("--sens-seeds", type=_pos_int, default=None, metavar="N",
                   help="seeds of the sensitivity, count-bonus and two-goals c-sweep runs "
                        f"(default {FULL.sens_seeds})")
    g.add_argument("--layouts", type=_pos_int, default=None, metavar="N",
                   help="layouts per world, sampled from the thesis's sentences about it, on "
                        "which the robustness column judges every finding (default "
                        f"{FULL.layouts}; --quick {QUICK.layouts})")
    g.add_argument("--seeds", action=_Refused,
                   now="the comparisons' seeds per method are --eval-seeds (as python -m "
                       "jaxim.study --eval-seeds), the parameter study's seeds per setting "
                       "--study-seeds (python -m jaxim.study --seeds)")
    g.add_argument("--market-seeds", action=_Refused,
                   now="the market's comparison seeds are --market-eval-seeds")


def build_parser():
    p = Parser(prog="python -m jaxim.reproduce", epilog=EXAMPLES,
               formatter_class=argparse.RawDescriptionHelpFormatter,
               description="Run every experiment behind the thesis's findings and write\n"
                           "DIR/reproduction.md with figures.")
    _size_flags(p)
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
    g.add_argument("--force", action="store_true",
                   help="replace the report already in --out (only its own files: "
                        "reproduction.md and the figures it lists, unchanged)")
    g.add_argument("--resume", action="store_true",
                   help="replace the report already in --out only if it ran at the same sizes "
                        "(finished work is reused through --cache-dir)")
    g.add_argument("--quiet", action="store_true", help="no progress lines")
    compile_cache.add_flag(p)
    return p


def sizes_from_args(args) -> tuple[ReportSizes, list[str]]:
    """The sizes of parsed ``args`` (each value already checked by its flag's type):
    :data:`FULL` or :data:`QUICK`, then the size flags; and the notes to print (the explicit
    flags that win over ``--quick``'s sizes)."""
    given = {dest: getattr(args, dest) for dest in _SIZE_FLAGS if getattr(args, dest) is not None}
    sizes = (QUICK if args.quick else FULL).replace(**{_SIZE_FLAGS[d]: v for d, v in given.items()})
    notes = []
    if args.quick and given:
        notes.append("--quick with explicit " + ", ".join("--" + d.replace("_", "-")
                                                          for d in given)
                     + ": the explicit values win")
    return sizes, notes


def _folder_arg(path, flag: str) -> None:
    """``path`` must be a folder this user can write, or one that can be made there."""
    if not path or not path.strip():
        raise ValueError(f"{flag} is empty; name a folder")
    if os.path.lexists(path) and not os.path.isdir(path):
        raise ValueError(f"{flag} {path!r} is not a folder")
    why = io.unwritable(path)
    if why:
        raise ValueError(f"{flag} {path!r} is not writable {why}")


def identity(args, sizes) -> dict:
    """What ``--resume`` compares: the sizes the report runs at and where its settings come
    from."""
    return {"sizes": sizes.text(), "quick": bool(args.quick),
            "use_study_results": bool(args.use_study_results)}


def check_args(args, sizes, argv=()):
    """Every input of the report checked before anything compiles (ValueError, one line);
    returns its :class:`~jaxim.reproduce.writer.ReportFolder`."""
    requested()  # JAXIM_CPU_DEVICES readable, before anything starts
    if args.force and args.resume:
        raise ValueError("--resume and --force exclude each other")
    _folder_arg(args.out, "--out")
    if args.cache_dir is not None:
        _folder_arg(args.cache_dir, "--cache-dir")
    if args.use_study_results and os.path.lexists(args.results_dir) \
            and not os.path.isdir(args.results_dir):
        raise ValueError(f"--results-dir {args.results_dir!r} is not a folder")
    if args.use_study_results:
        for scen in thesis.SCENARIOS:
            read_study_summary(args, scen)
    folder = ReportFolder(args.out, identity(args, sizes), force=args.force,
                          resume=args.resume,
                          command=" ".join(["python -m jaxim.reproduce", *argv]))
    folder.check()
    return folder


def main(argv=None) -> int:
    """Parse, check, run, write; a bad input is one line (exit 2) before anything runs, a run
    that had to stop one line (exit 1); Ctrl-C ends in one line (exit 130), a --cache-dir keeps
    what was done."""
    argv = list(sys.argv[1:] if argv is None else argv)
    parser = build_parser()
    args = parser.parse_args(argv)
    sizes, notes = sizes_from_args(args)
    try:
        folder = check_args(args, sizes, argv)
    except ValueError as e:
        parser.error(str(e))
    if not args.quiet:
        for note in notes:
            print(f"== {note}", file=sys.stderr)
    keep_ctrl_c()
    try:
        return _run(args, argv, sizes, folder)
    except KeyboardInterrupt:
        parser.exit(130, f"{parser.prog}: stopped"
                         + ("; the same command continues from --cache-dir\n" if args.cache_dir
                            else " (--cache-dir DIR would let a rerun continue)\n"))
    except (io.FolderLocked, io.FileCheckError, ValueError, MemoryError) as e:
        parser.exit(1, f"{parser.prog}: error: {e}\n")
    except OSError as e:
        where = getattr(e, "filename2", None) or e.filename or args.out
        parser.exit(1, f"{parser.prog}: error: cannot write {where!r}: {e.strerror or e}"
                       + ("; --cache-dir keeps finished work for a rerun\n" if args.cache_dir
                          else "\n"))


def _experiments(args, sizes, fig, runner):
    """Every experiment of the report, its figures drawn through ``fig(name)``: ``(settings,
    findings, sens, future, extra)``."""
    settings, traps_study = choose_settings(runner, args, sizes)
    with plots.batch():  # the figures are drawn at the block's end, on every core
        findings = run_findings(runner, settings, traps_study, sizes, fig)
        extra = run_evidence(runner, settings, traps_study, sizes, findings, fig)
        sens = run_sensitivity(runner, settings, sizes, fig)
        future = run_future(runner, settings, sizes, fig)
    return settings, findings, sens, future, extra


def _run(args, argv, sizes, folder) -> int:
    configure_cpu_devices(announce=not args.quiet)
    compile_cache.enable(args.compile_cache)
    t0 = time.perf_counter()
    drawn = []

    def fig(name):
        drawn.append(name)
        return os.path.join(folder.figures, name)

    with folder:
        runner = Runner(sizes, cache_dir=args.cache_dir, quiet=args.quiet)
        runner.log(f"reproduce: {'QUICK ' if args.quick else ''}sizes: {sizes.text()}")
        settings, findings, sens, future, extra = _experiments(args, sizes, fig, runner)
        seconds = time.perf_counter() - t0
        write_report(folder.report, args, argv, sizes, settings, findings, sens, future, runner,
                     seconds, extra)
        folder.finish(drawn)
        runner.clock.finish(reused=runner.reused)
    runner.log(f"wrote {folder.report} in {seconds:.1f} s")
    for f in findings:
        for label, j in f.judgements.items():
            print(f"{f.key:4s} {label:40s} {j.verdict}")
    return 0
