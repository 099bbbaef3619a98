"""The study's command line: arguments, the checks argparse cannot express, ``main``."""

from __future__ import annotations

import argparse
import math
import os
import shutil

from .. import thesis
from ..devices import configure_cpu_devices

SCENARIOS = thesis.SCENARIOS

QUICK = dict(seeds=2, eval_seeds=3, episodes=8, horizon=150,
             grid=dict(epsilon=[0.01, 0.1], alpha=[0.5, 1.0], gamma=[0.5, 1.0]))


class StudyError(Exception):
    """A bad argument found after parsing (reported argparse-style, exit code 2)."""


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
        vals = _unit_list(vals)
        bad = [v for v in vals if not 0 <= v <= 1]
        if bad:
            raise argparse.ArgumentTypeError(f"--grid {name} value {bad[0]!r} is outside [0, 1]")
        out[name] = vals
    return out


def _pos_int(text: str):
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {text!r}")
    if v < 1:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {v}")
    return v


def build_parser():
    from ..engine import METHODS
    from .select import CRITERIA, DEFAULT_CRITERION

    THESIS_METHODS = thesis.THESIS_METHODS

    p = argparse.ArgumentParser(
        prog="python -m jaxim.study",
        description="Parameter study, best settings and method comparison for one of the "
                    "thesis's worlds, with figures and open-format results.")
    p.add_argument("--scenario", required=True, choices=SCENARIOS,
                   help="the world: " + ", ".join(SCENARIOS))
    p.add_argument("--methods", type=lambda s: [m.strip() for m in s.split(",") if m.strip()],
                   default=list(THESIS_METHODS),
                   help="comma-separated methods (default: the thesis's five: "
                        + ",".join(THESIS_METHODS) + "); available: " + ",".join(METHODS))
    p.add_argument("--seeds", type=_pos_int, default=20, help="seeds per setting in the "
                   "parameter study (default 20, as the thesis)")
    p.add_argument("--eval-seeds", type=_pos_int, default=None,
                   help="seeds in the comparison (default 50; 20 for the market, Fig 4.5)")
    p.add_argument("--episodes", type=_pos_int, default=None,
                   help="episodes per run (default the thesis's: 100 first world, 200 "
                        "scenarios 1-3, 300 market)")
    p.add_argument("--horizon", type=_pos_int, default=5000, help="steps before a time-out "
                   "(default 5000, §3.2)")
    p.add_argument("--params", choices=("study", "thesis"), default="study",
                   help="compare with the best settings the study found (default) or with the "
                        "thesis's published ones (then the parameter study is skipped)")
    p.add_argument("--select", choices=tuple(CRITERIA), default=DEFAULT_CRITERION,
                   help="how the parameter study picks each method's setting (default "
                        f"{DEFAULT_CRITERION}: "
                        + CRITERIA[DEFAULT_CRITERION].formula.replace("%", "%%") + ")")
    p.add_argument("--grid", type=_grid, default=None,
                   help="override the study grid, e.g. 'epsilon=0.01,0.1;alpha=0.5,1;gamma=1'")
    p.add_argument("--c", type=float, default=-100.0, help="intrinsic constant c (§3.4, -100)")
    p.add_argument("--theta", type=_pos_int, default=10, help="CPM window theta (§3.4.3, 10)")
    p.add_argument("--tau", type=float, default=0.1, help="TDE decay (docs/design.md §3.7, 0.1)")
    p.add_argument("--band", type=float, default=0.0,
                   help="ranged misachievement: l_g <= band counts as 0 (default 0, the thesis)")
    p.add_argument("--beta", type=float, default=0.1, help="count bonus scale (method count)")
    p.add_argument("--relocate-every", type=_pos_int, default=None,
                   help="relocating world: visits before the target moves (default 10)")
    p.add_argument("--ties", choices=("random", "first"), default="random",
                   help="argmax ties broken uniformly at random (default) or by first index")
    p.add_argument("--out", default=None, help="output folder (default results/<scenario>/)")
    p.add_argument("--quick", action="store_true", help="tiny sizes, for smoke tests")
    p.add_argument("--max-batch", type=_pos_int, default=None,
                   help="most agents in one compiled call (default: by memory, ~1 GB)")
    p.add_argument("--resume", action="store_true",
                   help="continue an interrupted study in --out, reusing finished chunks")
    p.add_argument("--force", action="store_true", help="overwrite existing results in --out")
    p.add_argument("--seed", type=int, default=0, help="base seed (default 0)")
    p.add_argument("--no-figures", action="store_true", help="skip the PNG figures")
    p.add_argument("--coordinator", default=None,
                   help="HOST:PORT of process 0, to run as one of --num-processes processes")
    p.add_argument("--num-processes", type=_pos_int, default=None)
    p.add_argument("--process-id", type=int, default=None)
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
    if args.relocate_every is not None and args.scenario != "relocating":
        raise StudyError("--relocate-every applies only to --scenario relocating")
    if args.coordinator is not None and (args.num_processes is None or args.process_id is None):
        raise StudyError("--coordinator needs --num-processes and --process-id")
    if args.process_id is not None and args.num_processes is not None \
            and not 0 <= args.process_id < args.num_processes:
        raise StudyError(f"--process-id must be in [0, {args.num_processes}), got "
                         f"{args.process_id}")
    if args.resume and args.force:
        raise StudyError("--resume and --force exclude each other")
    out = args.out
    probe = out
    while probe and not os.path.exists(probe):
        probe = os.path.dirname(os.path.abspath(probe))
    if probe and (not os.path.isdir(probe) or not os.access(probe, os.W_OK)):
        raise StudyError(f"--out {out!r} is not writable ({probe!r} is "
                         + ("not a folder" if not os.path.isdir(probe) else "read-only") + ")")
    if args.force:
        check_force_target(out)
    if os.path.isdir(out) and not (args.resume or args.force):
        if any(os.path.exists(os.path.join(out, f)) for f in ("summary.json", "chunks")):
            raise StudyError(f"--out {out!r} already holds results; pass --resume to continue "
                             "them or --force to overwrite them")


#: What a study writes into --out: --force removes these and nothing else.
OWN_FILES = ("summary.json", "curves.csv", "arrays.npz")
OWN_DIRS = ("chunks",)


OWN_FIGURES = ("layout.png", "comparison.png", "relocations.png")
OWN_FIGURE_PREFIXES = ("study_", "heatmap_", "policy_")


def _own_entry(name: str) -> bool:
    if name in OWN_FILES or name in OWN_DIRS or name in OWN_FIGURES or name.startswith(".tmp-"):
        return True
    return name.endswith(".png") and name.startswith(OWN_FIGURE_PREFIXES)


def check_force_target(out: str) -> None:
    """Refuse ``--force`` on a folder jaxim would not have written: the current directory or an
    ancestor of it, or a non-empty folder holding none of a study's own files."""
    real = os.path.realpath(out)
    cwd = os.path.realpath(os.getcwd())
    if cwd == real or cwd.startswith(real.rstrip(os.sep) + os.sep):
        raise StudyError(f"--out {out!r} is the current directory or one of its parents; "
                         "--force never clears it: name a results folder of its own")
    if not os.path.isdir(out):
        return
    names = os.listdir(out)
    if names and not any(n in OWN_FILES or n in OWN_DIRS for n in names):
        raise StudyError(f"--out {out!r} is not empty and holds no study results "
                         f"(found e.g. {sorted(names)[0]!r}); --force only replaces a study's "
                         "own files: choose another --out")


def remove_own_outputs(out: str) -> None:
    """Delete what a study writes (its result files, figures and ``chunks/``), nothing else."""
    for name in os.listdir(out):
        if not _own_entry(name):
            continue
        path = os.path.join(out, name)
        if os.path.isdir(path) and not os.path.islink(path):
            if name in OWN_DIRS:
                shutil.rmtree(path)
        else:
            os.remove(path)


def main(argv=None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.out is None:
        args.out = os.path.join("results", args.scenario)
    try:
        check_args(args)
    except StudyError as e:
        parser.error(str(e))  # exit code 2
    if args.coordinator or args.num_processes or os.environ.get("JAXIM_DISTRIBUTED"):
        from ..distributed import initialize

        initialize(args.coordinator, args.num_processes, args.process_id)
    else:
        configure_cpu_devices()
    from .pipeline import run

    run(args)
    return 0


if __name__ == "__main__":
    sys.exit(main())

