"""The study's command line: the checks argparse cannot express, ``--config``'s replay, ``main``
(the parser and its value types: :mod:`jaxim.study.args`)."""

from __future__ import annotations

import argparse
import os
import sys
import time

from .. import budget, compile_cache, io, thesis
from ..devices import configure_cpu_devices, requested
from ..distributed import (abandon, check_same_arguments, detected_cluster, initialize,
                           lost_peer, parse_address, startup_timeout)
from ..engine import METHODS
from ..engine.spec import FLOAT32_MAX, float32_finite
from ..sweep import ChunkRejected
from . import child, layouts, pipeline
from .args import (QUICK, QUICK_TEXT, SCENARIOS, SEED_MAX, Parser, build_parser,  # noqa: F401
                   keep_ctrl_c)
from .folder import StudyError, check_force_target, own_name
from .replay import check_resume, config_argv
from .select import CRITERIA
from .spec import Sizes, StudySpec
from .spec import resolve_sizes  # noqa: F401 (the sizes of parsed arguments live in spec)
from .world import WorldFileError, load_layout_world, parse_rewards, read_layout_file


def check_args(args) -> None:
    """Checks argparse cannot express; raises StudyError naming the value."""
    check_values(args)
    for m in args.methods:
        if m not in METHODS:
            raise StudyError(f"unknown method {m!r}; valid methods: {', '.join(METHODS)}")
    if not args.methods:
        raise StudyError("--methods is empty")
    if len(set(args.methods)) != len(args.methods):
        raise StudyError(f"--methods repeats a method: {','.join(args.methods)}")
    if args.layout:
        if args.params == "thesis":
            raise StudyError("--params thesis needs one of the thesis's --scenario worlds; the "
                             "thesis publishes no settings for a --layout world")
        if args.relocate_every is not None:
            raise StudyError("--relocate-every applies only to --scenario relocating; a "
                             "--layout world sets it in its file ('relocate-every: 10')")
        try:
            load_layout_world(args.layout, args.rewards)
            check_reward_range(args)
        except WorldFileError as e:
            raise StudyError(str(e))
    elif args.rewards is not None:
        raise StudyError("--rewards applies only to a --layout world")
    if args.relocate_every is not None and args.scenario != "relocating":
        raise StudyError("--relocate-every applies only to --scenario relocating")
    if args.params == "thesis" and args.grid is not None:
        raise StudyError("--grid sets the parameter study's grid, which --params thesis does not "
                         "run (it compares the thesis's published settings): drop one of them")
    try:
        requested()
    except ValueError as e:
        raise StudyError(str(e)) from None
    check_processes(args)
    if args.resume and args.force:
        raise StudyError("--resume and --force exclude each other")
    check_evaluation(args)
    check_out(args)


def check_evaluation(args) -> None:
    """The comparison's statistics must fit in memory (:func:`jaxim.budget.check_evaluation`),
    checked before any agent runs."""
    spec = StudySpec.from_args(args)[0]
    kept = sum(budget.need(spec.world, cfg, n, None)[0] for cfg, n in pipeline._stages(spec))
    try:  # the results are all held while the statistics are computed
        budget.check_evaluation(spec.sizes.eval_seeds, held=kept)
    except MemoryError as e:
        raise StudyError(str(e)) from None


def check_reward_range(args) -> None:
    """A ``--layout`` world's rewards (its header's, then ``--rewards``) in the range float32
    holds over a whole episode: none that would flush to zero, and none whose sum over the
    horizon's steps would overflow (returns and Q values are float32 sums of rewards)."""
    header, _ = read_layout_file(args.layout)
    given = {**parse_rewards(header.get("rewards", ""), "the layout's rewards"),
             **parse_rewards(args.rewards or "", "--rewards")}
    horizon = args.horizon or (Sizes.quick().horizon if args.quick else thesis.HORIZON)
    for key, v in given.items():
        try:
            float32_finite(f"reward {key}", v)
        except ValueError as e:
            raise StudyError(str(e)) from None
        if abs(v) * (horizon + 1) > FLOAT32_MAX:
            raise StudyError(f"reward {key}={v:g} over an episode of {horizon} steps could sum "
                             f"past float32's 3.4e38 (returns and Q values are float32 sums): "
                             f"give |{key}| <= {FLOAT32_MAX / (horizon + 1):.3g}")


#: Integer arguments and their least value; all are held in int32 by the engine.
_INTS = {"seeds": 1, "eval_seeds": 1, "episodes": 1, "horizon": 1, "theta": 1, "max_batch": 1,
         "relocate_every": 1, "num_processes": 1, "process_id": 0}
#: Arguments with a fixed set of values (argparse's choices, checked again for other sources).
_CHOICES = {"params": ("study", "thesis"), "ties": ("random", "first")}


def _flag(name: str) -> str:
    return "--" + name.replace("_", "-")


def check_values(args) -> None:
    """Every value in the range the engine holds, however it was set (argparse's types check
    the command line; a namespace built in Python or replayed is checked here too): numbers
    finite in float32, counts positive int32, the base seed with room for seed + 1."""
    for name, low in _INTS.items():
        v = getattr(args, name, None)
        if v is None:
            continue
        if isinstance(v, bool) or not isinstance(v, int) or not low <= v <= 2**31 - 1:
            raise StudyError(f"{_flag(name)} must be an integer in [{low}, 2**31 - 1], got {v!r}")
    for name in ("c", "beta", "tau", "band"):
        v = getattr(args, name)
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            raise StudyError(f"{_flag(name)} must be a number, got {v!r}")
        try:
            float32_finite(_flag(name), v)
        except ValueError as e:
            raise StudyError(str(e)) from None
    if not args.tau > 0:
        raise StudyError(f"--tau must be a positive number, got {args.tau}")
    if not args.band >= 0:
        raise StudyError(f"--band must be >= 0, got {args.band}")
    if isinstance(args.seed, bool) or not isinstance(args.seed, int) \
            or not 0 <= args.seed <= SEED_MAX:
        raise StudyError(f"--seed must be an integer in [0, 2**32 - 2] (the comparison runs on "
                         f"seed + 1), got {args.seed!r}")
    for name, allowed in {**_CHOICES, "select": tuple(CRITERIA)}.items():
        if getattr(args, name) not in allowed:
            raise StudyError(f"{_flag(name)} must be one of {', '.join(allowed)}, got "
                             f"{getattr(args, name)!r}")
    if args.scenario is not None and args.scenario not in SCENARIOS:
        raise StudyError(f"--scenario must be one of {', '.join(SCENARIOS)}, got "
                         f"{args.scenario!r}")
    if not isinstance(args.methods, list) or not all(isinstance(m, str) for m in args.methods):
        raise StudyError(f"--methods must be method names, got {args.methods!r}")
    if args.grid is not None:
        _check_grid(args.grid)


def _check_grid(grid) -> None:
    if not isinstance(grid, dict):
        raise StudyError(f"--grid must map epsilon/alpha/gamma to values, got {grid!r}")
    for k, vals in grid.items():
        if k not in ("epsilon", "alpha", "gamma"):
            raise StudyError(f"--grid parameter {k!r} is unknown; allowed: epsilon, alpha, gamma")
        if not isinstance(vals, list) or not vals or not all(
                isinstance(v, (int, float)) and not isinstance(v, bool) and 0 <= v <= 1
                for v in vals):
            raise StudyError(f"--grid {k} must be a non-empty list of numbers in [0, 1], got "
                             f"{vals!r}")


def check_processes(args) -> None:
    """The multi-process arguments: all three, or ``--num-processes`` alone on a cluster JAX
    detects by itself."""
    if child.distributed(args):
        try:
            startup_timeout()
        except ValueError as e:
            raise StudyError(str(e)) from None

    if args.coordinator is not None and (args.num_processes is None or args.process_id is None):
        raise StudyError("--coordinator needs --num-processes and --process-id")
    if args.coordinator is not None:
        try:
            parse_address(args.coordinator)
        except ValueError as e:
            raise StudyError(str(e)) from None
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
    why = io.unwritable(out)
    if why:
        raise StudyError(f"--out {out!r} is not writable {why}")
    _check_path_length(out)
    chunks = os.path.join(out, "chunks")
    if os.path.islink(chunks):
        raise StudyError(f"{chunks!r} is a symlink; a study never follows a link with its "
                         "chunks (it would write and remove files elsewhere): remove the link "
                         "or choose another --out")
    if os.path.lexists(chunks) and not (os.path.isdir(chunks) and os.access(chunks, os.W_OK)):
        raise StudyError(f"{chunks!r} is not a writable folder; a study keeps its finished "
                         "chunks there: fix its permissions or choose another --out")
    try:
        holder = io.lock_holder(out) if os.path.isdir(out) else None
    except io.FolderLocked as e:
        raise StudyError(str(e)) from None
    if holder is not None:
        raise StudyError(f"--out {out!r} is in use by another study: "
                         f"{io.describe_holder(holder)}; wait for it, or choose another --out")
    if args.force:
        check_force_target(out)
    if args.resume and os.path.isdir(out):
        check_resume(args)
    if os.path.isdir(out) and not (args.resume or args.force) and has_results(out):
        raise StudyError(f"--out {out!r} already holds results; pass --resume to continue "
                         "them or --force to overwrite them")
    if os.path.isdir(out) and not (args.resume or args.force):
        taken = sorted(n for n in os.listdir(out) if own_name(n) and n != "chunks")
        if taken:
            raise StudyError(f"--out {out!r} holds files under names a study writes "
                             f"({', '.join(map(repr, taken[:5]))}) but no finished study; a "
                             "study would overwrite them: move them away or choose another "
                             "--out")


#: The longest name a study writes inside --out (chunks/chunk-<20 hex>.npz.rejected), rounded up.
LONGEST_INNER = len(os.path.join("chunks", ".tmp-chunk-" + "0" * 20 + ".npz.rejected")) + 16


def _check_path_length(out: str) -> None:
    probe = out  # the nearest folder that exists: its filesystem's limits
    while probe and not os.path.exists(probe):
        probe = os.path.dirname(os.path.abspath(probe))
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


def _layout_name(path: str) -> str:
    return os.path.splitext(os.path.basename(path))[0] or "custom"


def main(argv=None) -> int:
    """Parse, check, join the other processes (if any), run; exit code 2 for a bad argument,
    1 for a run that had to stop (its folder in use, a chunk that fails --strict, ...), 130 for
    Ctrl-C. Every error is one line, never a traceback (``JAXIM_TRACEBACK=1`` shows one for an
    error jaxim did not foresee)."""
    parser = build_parser()
    argv = list(sys.argv[1:] if argv is None else argv)
    args = None
    keep_ctrl_c()
    try:
        args = parser.parse_args(config_argv(parser, argv))
        args.argv = argv
        if args.out is None:
            args.out = os.path.join("results", args.scenario or _layout_name(args.layout))
        try:
            check_args(args)
        except StudyError as e:
            parser.error(str(e))  # exit code 2
        if child.wanted(args):  # the runtime may abort a process: the work runs in a child
            return child.supervise(parser.prog, args, argv)
        child.watch_parent()
        _start(parser, args)
        _run(parser, args)
    except KeyboardInterrupt:
        line = f"{parser.prog}: stopped; --resume continues\n"
        if args is not None and child.distributed(args):  # JAX's shutdown would wait for
            abandon(line, 130)  # the other processes, then abort
        parser.exit(130, line)
    return 0


def _start(parser, args) -> None:
    """Choose this machine's CPU device layout, then join the other processes, if any (a
    failure to is one line naming the process and the fix)."""
    configure_cpu_devices(announce=not args.quiet)  # before JAX starts, and before distributed
    compile_cache.enable(args.compile_cache)
    if not (args.coordinator or args.num_processes or os.environ.get("JAXIM_DISTRIBUTED")):
        return
    try:
        initialize(args.coordinator, args.num_processes, args.process_id)
        check_same_arguments({k: v for k, v in vars(args).items()
                              if k not in ("process_id", "argv")})
    except ValueError as e:
        parser.exit(2, f"{parser.prog}: error: {e}\n")
    except RuntimeError as e:  # a peer missing, doubled or unreachable; JAX's own start-up
        parser.exit(1, f"{parser.prog}: error: {e}\n")
    child.announce_joined()


def _finished_since(out: str, started: float) -> bool:
    """Whether ``out`` holds a summary.json written after ``started`` (this run finished)."""
    try:
        return os.lstat(os.path.join(out, "summary.json")).st_mtime >= started - 1
    except OSError:
        return False


def _run(parser, args) -> None:
    started = time.time()
    try:
        (layouts.run_from_args if getattr(args, "layouts", None) else pipeline.run)(args)
    except StudyError as e:
        parser.error(str(e))
    except ChunkRejected as e:
        parser.exit(1, f"{parser.prog}: error: chunk {e.path} does not verify ({e.reason}); "
                       "--strict stops here and leaves the file as it is: remove it to have it "
                       "recomputed, or resume without --strict\n")
    except (io.FolderLocked, io.FileCheckError, FloatingPointError, MemoryError) as e:
        parser.exit(1, f"{parser.prog}: error: {e}\n")
    except OSError as e:  # a disk that filled up, a folder made read-only during the run
        if e.filename is None and _finished_since(args.out, started):  # stdout, not --out
            parser.exit(1, f"{parser.prog}: error: cannot print the results table "
                           f"({e.strerror or e}); the study's results in {args.out!r} are "
                           "complete\n")
        where = getattr(e, "filename2", None) or e.filename or args.out
        parser.exit(1, f"{parser.prog}: error: cannot write {where!r}: "
                       f"{e.strerror or e}; finished chunks are kept: fix it and run again "
                       "with --resume\n")
    except Exception as e:  # not foreseen: still one line, the traceback on request
        joined = args.coordinator or args.num_processes or os.environ.get("JAXIM_DISTRIBUTED")
        line = lost_peer(e) if joined else None
        if line is not None:  # the runtime's shutdown would abort this process (exit 134)
            abandon(f"{parser.prog}: error: {line}\n")
        if os.environ.get("JAXIM_TRACEBACK"):
            raise
        parser.exit(1, f"{parser.prog}: error: {type(e).__name__}: {e} (unexpected; "
                       "JAXIM_TRACEBACK=1 shows where; finished chunks are kept for "
                       "--resume)\n")


if __name__ == "__main__":
    sys.exit(main())
