"""The study's command line: arguments, the checks argparse cannot express, ``main``."""

from __future__ import annotations

import argparse
import math
import os
import sys

from .. import __version__, compile_cache, io, thesis
from ..devices import configure_cpu_devices
from .folder import StudyError, check_force_target

SCENARIOS = thesis.SCENARIOS

QUICK = dict(seeds=2, eval_seeds=3, episodes=8, horizon=150,
             grid=dict(epsilon=[0.01, 0.1], alpha=[0.5, 1.0], gamma=[0.5, 1.0]))


# ----------------------------------------------------------------------------- arguments
def _unit_list(text: str):
    try:
        vals = [float(v) for v in text.split(",") if v.strip()]
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected comma-separated numbers, got {text!r}")
    if not vals:
        raise argparse.ArgumentTypeError("expected at least one value")
    return vals


def _grid(text: str):
    """``epsilon=0.01,0.1;alpha=0.5;gamma=1``"""
    out = {}
    for part in text.split(";"):
        if not part.strip():
            continue
        if "=" not in part:
            raise argparse.ArgumentTypeError(
                f"--grid part {part!r} is not NAME=V1,V2 (NAME one of epsilon, alpha, gamma)")
        name, vals = part.split("=", 1)
        name = name.strip()
        if name not in ("epsilon", "alpha", "gamma"):
            raise argparse.ArgumentTypeError(
                f"--grid parameter {name!r} is unknown; allowed: epsilon, alpha, gamma")
        if name in out:
            raise argparse.ArgumentTypeError(f"--grid gives {name!r} twice; give each "
                                             "parameter once, e.g. 'alpha=0.5,1'")
        vals = _unit_list(vals)
        bad = [v for v in vals if not 0 <= v <= 1]
        if bad:
            raise argparse.ArgumentTypeError(f"--grid {name} value {bad[0]!r} is outside [0, 1]")
        out[name] = vals
    return out


def _int_in(text: str, low: int, high: int | None, allowed: str) -> int:
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected {allowed}, got {text!r}")
    if v < low or (high is not None and v > high):
        raise argparse.ArgumentTypeError(f"expected {allowed}, got {v}")
    return v


def _pos_int(text: str):
    return _int_in(text, 1, None, "a positive integer")


def _seed(text: str):
    return _int_in(text, 0, 2**32 - 1, "an integer in [0, 2**32 - 1]")


def _number(text: str):
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}")
    if not math.isfinite(v):
        raise argparse.ArgumentTypeError(f"expected a finite number, got {text!r}")
    return v


def build_parser():
    from ..engine import METHODS
    from .select import CRITERIA, DEFAULT_CRITERION

    THESIS_METHODS = thesis.THESIS_METHODS

    p = argparse.ArgumentParser(
        prog="python -m jaxim.study",
        description="Parameter study, best settings and method comparison for one of the "
                    "thesis's worlds, with figures and open-format results.")
    world = p.add_mutually_exclusive_group(required=True)
    world.add_argument("--scenario", choices=SCENARIOS,
                       help="one of the thesis's worlds: " + ", ".join(SCENARIOS))
    world.add_argument("--layout", metavar="FILE",
                       help="any ASCII world from a layout file (format: jaxim.study.world)")
    p.add_argument("--rewards", default=None, metavar="K=V,...",
                   help="terminal rewards of a --layout world, e.g. 'T=100,t=10' (overrides the "
                        "file's; keys T, t, apple, orange, banana)")
    p.add_argument("--config", metavar="SUMMARY_JSON", default=None,
                   help="replay the arguments recorded in a summary.json (flags given here win)")
    p.add_argument("--quiet", action="store_true", help="print nothing but errors")
    p.add_argument("--version", action="version", version=f"jaxim {__version__}")
    p.add_argument("--methods", type=lambda s: [m.strip() for m in s.split(",") if m.strip()],
                   default=list(THESIS_METHODS),
                   help="comma-separated methods (default: the thesis's five: "
                        + ",".join(THESIS_METHODS) + "); available: " + ",".join(METHODS))
    p.add_argument("--seeds", type=_pos_int, default=None, help="seeds per setting in the "
                   f"parameter study (default {thesis.STUDY_SEEDS}, as the thesis)")
    p.add_argument("--eval-seeds", type=_pos_int, default=None,
                   help="seeds in the comparison (default 50; 20 for the market, Fig 4.5)")
    p.add_argument("--episodes", type=_pos_int, default=None,
                   help="episodes per run (default the thesis's: 100 first world, 200 "
                        "scenarios 1-3, 300 market)")
    p.add_argument("--horizon", type=_pos_int, default=None, help="steps before a time-out "
                   f"(default {thesis.HORIZON}, §3.2)")
    p.add_argument("--params", choices=("study", "thesis"), default="study",
                   help="compare with the best settings the study found (default) or with the "
                        "thesis's published ones (then the parameter study is skipped)")
    p.add_argument("--select", choices=tuple(CRITERIA), default=DEFAULT_CRITERION,
                   help="how the parameter study picks each method's setting (default "
                        f"{DEFAULT_CRITERION}: "
                        + CRITERIA[DEFAULT_CRITERION].formula.replace("%", "%%") + ")")
    p.add_argument("--grid", type=_grid, default=None,
                   help="override the study grid, e.g. 'epsilon=0.01,0.1;alpha=0.5,1;gamma=1'")
    p.add_argument("--c", type=_number, default=thesis.C,
                   help=f"intrinsic constant c (§3.4, {thesis.C:g})")
    p.add_argument("--theta", type=_pos_int, default=thesis.THETA,
                   help=f"CPM window theta (§3.4.3, {thesis.THETA})")
    p.add_argument("--tau", type=_number, default=thesis.TDE_TAU,
                   help=f"TDE decay (docs/design.md §3.7, {thesis.TDE_TAU:g})")
    p.add_argument("--band", type=_number, default=0.0,
                   help="ranged misachievement: l_g <= band counts as 0 (default 0, the thesis)")
    p.add_argument("--beta", type=_number, default=0.1, help="count bonus scale (method count)")
    p.add_argument("--relocate-every", type=_pos_int, default=None,
                   help="relocating world: visits before the target moves (default "
                        f"{thesis.RELOCATE_EVERY})")
    p.add_argument("--ties", choices=("random", "first"), default="random",
                   help="argmax ties broken uniformly at random (default) or by first index")
    p.add_argument("--out", default=None, help="output folder (default results/<scenario>/)")
    p.add_argument("--quick", action="store_true", help="tiny sizes, for smoke tests; "
                   "--seeds, --eval-seeds, --episodes, --horizon and --grid given with it win")
    p.add_argument("--max-batch", type=_pos_int, default=None,
                   help="most agents in one compiled call (default: by memory, ~1 GB)")
    p.add_argument("--resume", action="store_true",
                   help="continue an interrupted study in --out, reusing finished chunks")
    p.add_argument("--force", action="store_true", help="overwrite existing results in --out")
    p.add_argument("--strict", action="store_true", help="with --resume: stop at a chunk file "
                   "that does not verify instead of setting it aside and recomputing it")
    p.add_argument("--seed", type=_seed, default=0, help="base seed in [0, 2**32 - 1] "
                   "(default 0)")
    p.add_argument("--no-figures", action="store_true", help="skip the PNG figures")
    p.add_argument("--coordinator", default=None,
                   help="HOST:PORT of process 0, to run as one of --num-processes processes")
    p.add_argument("--num-processes", type=_pos_int, default=None)
    p.add_argument("--process-id", type=int, default=None)
    compile_cache.add_flag(p)
    return p


def check_args(args) -> None:
    """Checks argparse cannot express; raises StudyError naming the value."""
    from ..engine import METHODS

    for m in args.methods:
        if m not in METHODS:
            raise StudyError(f"unknown method {m!r}; valid methods: {', '.join(METHODS)}")
    if not args.methods:
        raise StudyError("--methods is empty")
    if len(set(args.methods)) != len(args.methods):
        raise StudyError(f"--methods repeats a method: {','.join(args.methods)}")
    if not (args.tau > 0 and math.isfinite(args.tau)):
        raise StudyError(f"--tau must be a positive number, got {args.tau}")
    if not (args.band >= 0 and math.isfinite(args.band)):
        raise StudyError(f"--band must be >= 0, got {args.band}")
    if not math.isfinite(args.c):
        raise StudyError(f"--c must be finite, got {args.c}")
    if args.layout:
        if args.params == "thesis":
            raise StudyError("--params thesis needs one of the thesis's --scenario worlds; the "
                             "thesis publishes no settings for a --layout world")
        if args.relocate_every is not None:
            raise StudyError("--relocate-every applies only to --scenario relocating; a "
                             "--layout world sets it in its file ('relocate-every: 10')")
        from .world import WorldFileError, load_layout_world

        try:
            load_layout_world(args.layout, args.rewards)
        except WorldFileError as e:
            raise StudyError(str(e))
    elif args.rewards is not None:
        raise StudyError("--rewards applies only to a --layout world")
    # argparse's types check typed values; these also hold for values set another way
    if not math.isfinite(args.beta):
        raise StudyError(f"--beta must be finite, got {args.beta}")
    if isinstance(args.seed, bool) or not isinstance(args.seed, int) \
            or not 0 <= args.seed < 2**32:
        raise StudyError(f"--seed must be an integer in [0, 2**32 - 1], got {args.seed!r}")
    if args.relocate_every is not None and args.scenario != "relocating":
        raise StudyError("--relocate-every applies only to --scenario relocating")
    check_processes(args)
    if args.resume and args.force:
        raise StudyError("--resume and --force exclude each other")
    check_out(args)


def check_processes(args) -> None:
    """The multi-process arguments: all three, or ``--num-processes`` alone on a cluster JAX
    detects by itself."""
    from ..distributed import detected_cluster

    if args.coordinator is not None and (args.num_processes is None or args.process_id is None):
        raise StudyError("--coordinator needs --num-processes and --process-id")
    if args.coordinator is None and (args.num_processes or args.process_id is not None) \
            and detected_cluster() is None:
        raise StudyError("--num-processes and --process-id need --coordinator HOST:PORT (the "
                         "address of process 0), unless the job runs under a scheduler JAX "
                         "detects (SLURM, Open MPI)")
    if os.environ.get("JAXIM_DISTRIBUTED") and args.coordinator is None \
            and detected_cluster() is None:
        raise StudyError("JAXIM_DISTRIBUTED is set but no scheduler JAX detects (SLURM, Open "
                         "MPI) is running this job: pass --coordinator, --num-processes and "
                         "--process-id, or unset JAXIM_DISTRIBUTED")
    if args.process_id is not None and args.num_processes is not None \
            and not 0 <= args.process_id < args.num_processes:
        raise StudyError(f"--process-id must be in [0, {args.num_processes}), got "
                         f"{args.process_id}")


def check_out(args) -> None:
    """``--out`` must be a folder this user can write, with room for a study's file names,
    not in use by another study, and not holding results unless ``--resume``/``--force``."""
    out = args.out
    if not out or not out.strip():
        raise StudyError("--out is empty; name a results folder, e.g. --out results/mine")
    probe = out
    while probe and not os.path.exists(probe):
        probe = os.path.dirname(os.path.abspath(probe))
    if probe and (not os.path.isdir(probe) or not os.access(probe, os.W_OK)):
        raise StudyError(f"--out {out!r} is not writable ({probe!r} is "
                         + ("not a folder" if not os.path.isdir(probe) else "read-only") + ")")
    _check_path_length(out, probe)
    chunks = os.path.join(out, "chunks")
    if os.path.lexists(chunks) and not (os.path.isdir(chunks) and os.access(chunks, os.W_OK)):
        raise StudyError(f"{chunks!r} is not a writable folder; a study keeps its finished "
                         "chunks there: fix its permissions or choose another --out")
    holder = io.lock_holder(out) if os.path.isdir(out) else None
    if holder is not None:
        raise StudyError(f"--out {out!r} is in use by another study: "
                         f"{io.describe_holder(holder)}; wait for it, or choose another --out")
    if args.force:
        check_force_target(out)
    if os.path.isdir(out) and not (args.resume or args.force) and has_results(out):
        raise StudyError(f"--out {out!r} already holds results; pass --resume to continue "
                         "them or --force to overwrite them")


#: The longest name a study writes inside --out (chunks/chunk-<20 hex>.npz.rejected), rounded up.
LONGEST_INNER = len(os.path.join("chunks", ".tmp-chunk-" + "0" * 20 + ".npz.rejected")) + 16


def _check_path_length(out: str, probe: str) -> None:
    try:
        name_max = os.pathconf(probe or ".", "PC_NAME_MAX")
        path_max = os.pathconf(probe or ".", "PC_PATH_MAX")
    except (OSError, ValueError, AttributeError):
        name_max, path_max = 255, 4096
    full = os.path.abspath(out)
    for part in full.split(os.sep):
        if len(part.encode()) > name_max:
            raise StudyError(f"--out has a folder name of {len(part.encode())} bytes "
                             f"({part[:20]}...); this filesystem allows at most {name_max}")
    if len(full.encode()) + LONGEST_INNER >= path_max:
        raise StudyError(f"--out is {len(full.encode())} bytes long as an absolute path; with "
                         f"the study's file names inside it would pass this system's limit of "
                         f"{path_max}: choose a shorter --out")


def has_results(out: str) -> bool:
    """Whether ``out`` holds a finished study or finished chunks (an empty ``chunks/`` left by
    a run that failed before its first chunk does not count)."""
    chunks = os.path.join(out, "chunks")
    return os.path.exists(os.path.join(out, "summary.json")) or (
        os.path.isdir(chunks) and any(n.startswith("chunk-") for n in os.listdir(chunks)))


def resolve_sizes(args, episodes: int, eval_seeds: int) -> tuple[dict, list[str]]:
    """The run's sizes (seeds, eval_seeds, episodes, horizon, grid) from the thesis's defaults
    (``episodes`` and ``eval_seeds``: the world's), ``--quick``'s, and the explicit flags, which
    win over both; and notes naming the explicit flags that override ``--quick``."""
    explicit = {"seeds": args.seeds, "eval_seeds": args.eval_seeds, "episodes": args.episodes,
                "horizon": args.horizon}
    sizes = {"seeds": thesis.STUDY_SEEDS, "eval_seeds": eval_seeds, "episodes": episodes,
             "horizon": thesis.HORIZON, "grid": thesis.study_grid()}
    notes = []
    if args.quick:
        sizes.update({k: v for k, v in QUICK.items() if k != "grid"}, grid=dict(QUICK["grid"]))
        given = [k for k, v in explicit.items() if v is not None] + (["grid"] if args.grid else [])
        if given:
            notes.append("--quick with explicit " + ", ".join("--" + k.replace("_", "-")
                                                              for k in given)
                         + ": the explicit values win")
    sizes.update({k: v for k, v in explicit.items() if v is not None})
    if args.grid:
        sizes["grid"].update(args.grid)
    return sizes, notes


def _layout_name(path: str) -> str:
    return os.path.splitext(os.path.basename(path))[0] or "custom"


def replay_defaults(parser, argv) -> None:
    """With ``--config SUMMARY_JSON`` in ``argv``, make that study's recorded arguments the
    parser's defaults, so flags given on the command line still win."""
    import json

    pre = argparse.ArgumentParser(add_help=False, allow_abbrev=False)
    pre.add_argument("--config")
    known, _ = pre.parse_known_args(argv)
    if not known.config:
        return
    try:
        with open(known.config) as f:
            recorded = json.load(f)["arguments"]
    except (OSError, ValueError, KeyError, TypeError) as e:
        parser.error(f"--config {known.config!r} is not a summary.json with recorded "
                     f"arguments ({type(e).__name__}: {e})")
    allowed = {a.dest for a in parser._actions}
    unknown = sorted(set(recorded) - allowed)
    if unknown:
        parser.error(f"--config {known.config!r} records unknown arguments {unknown}")
    recorded = {k: v for k, v in recorded.items() if k not in ("config", "out", "resume", "force")}
    parser.set_defaults(**recorded)
    for action in parser._actions:  # the world group is satisfied by the recorded world
        if action.dest in ("scenario", "layout") and recorded.get(action.dest):
            action.required = False
    for group in parser._mutually_exclusive_groups:
        if any(recorded.get(a.dest) for a in group._group_actions):
            group.required = False


def main(argv=None) -> int:
    """Parse, check, join the other processes (if any), run; exit code 2 for a bad argument,
    1 for a run that had to stop (its folder in use, a chunk that fails --strict, ...)."""
    parser = build_parser()
    argv = list(sys.argv[1:] if argv is None else argv)
    replay_defaults(parser, argv)
    args = parser.parse_args(argv)
    args.argv = argv
    if args.out is None:
        args.out = os.path.join("results", args.scenario or _layout_name(args.layout))
    try:
        check_args(args)
    except StudyError as e:
        parser.error(str(e))  # exit code 2
    if args.coordinator or args.num_processes or os.environ.get("JAXIM_DISTRIBUTED"):
        from ..distributed import check_same_arguments, initialize

        initialize(args.coordinator, args.num_processes, args.process_id)
        try:
            check_same_arguments({k: v for k, v in vars(args).items()
                                  if k not in ("process_id", "argv")})
        except ValueError as e:
            parser.exit(2, f"{parser.prog}: error: {e}\n")
    else:
        configure_cpu_devices()
    compile_cache.enable(args.compile_cache)
    from ..sweep import ChunkRejected
    from .pipeline import run

    try:
        run(args)
    except StudyError as e:
        parser.error(str(e))
    except ChunkRejected as e:
        parser.exit(1, f"{parser.prog}: error: chunk {e.path} does not verify ({e.reason}); "
                       "--strict stops here and leaves the file as it is: remove it to have it "
                       "recomputed, or resume without --strict\n")
    except io.FolderLocked as e:
        parser.exit(1, f"{parser.prog}: error: {e}\n")
    except OSError as e:  # a disk that filled up, a folder made read-only during the run
        where = getattr(e, "filename2", None) or e.filename or args.out
        parser.exit(1, f"{parser.prog}: error: cannot write {where!r}: "
                       f"{e.strerror or e}; finished chunks are kept: fix it and run again "
                       "with --resume\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
