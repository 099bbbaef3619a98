"""The study's command line: the parser (grouped, every option with its help, examples) and the
argument types that check a value where it is parsed, in the range the engine can hold (its
numbers are float32, its counters int32; the comparison runs on base seed + 1)."""

from __future__ import annotations

import _thread
import argparse
import math
import sys
import threading

from .. import __version__, compile_cache, thesis
from .layouts import argument as sampled_layouts
from .select import CRITERIA, DEFAULT_CRITERION
from .spec import Sizes, engine_methods, quick_text
from .world import FLOAT32_MAX

SCENARIOS = thesis.SCENARIOS
PROG = "python -m jaxim.study"

QUICK = Sizes.quick().as_dict()
#: --quick's sizes in words (its help and its note when run say them).
QUICK_TEXT = quick_text()
INT32_MAX = 2**31 - 1
#: The largest base seed: the comparison runs on base + 1, which must be a uint32 too.
SEED_MAX = 2**32 - 2

EXAMPLES = f"""examples:
  {PROG} --scenario gridworld --quick --out results/try
      a smoke test in seconds ({QUICK_TEXT})
  {PROG} --scenario two-goals --methods sarsa,cm --seeds 5 --eval-seeds 10
      two methods, fewer seeds than the thesis
  {PROG} --layout my_world.txt --rewards T=100,t=10 --out results/mine
      any ASCII world (file format: python -c "import jaxim.study.world as w; help(w)")
  {PROG} --scenario market --resume --out results/market
      continue an interrupted study, reusing its finished chunks
  {PROG} --config results/try/summary.json --out results/again
      run a recorded study again (its --layout only if given again here)
"""


class Parser(argparse.ArgumentParser):
    """An argparse parser whose errors are one line and a pointer to ``--help``, without the
    usage block. Abbreviations are refused (``allow_abbrev=False``): ``--see 5`` must not quietly
    mean ``--seeds 5``, nor change meaning when a later flag shares the prefix."""

    def __init__(self, *args, allow_abbrev=False, **kwargs):
        super().__init__(*args, allow_abbrev=allow_abbrev, **kwargs)

    def error(self, message):
        self.exit(2, f"{self.prog}: error: {message}\n  (see {self.prog} --help for the options "
                     "and examples)\n")


def keep_ctrl_c() -> None:
    """Hand a Ctrl-C that Python cannot raise back to the main thread. One that lands in a
    callback (JAX's garbage-collection callback, a finaliser) goes to ``sys.unraisablehook``,
    which prints "Exception ignored in ..." with a traceback and drops it, so the run went on;
    from here it interrupts the main thread again, which stops in the command's one line."""
    previous = sys.unraisablehook
    if getattr(previous, "keeps_ctrl_c", False):
        return

    def hook(unraisable):
        if unraisable.exc_type is not None and issubclass(unraisable.exc_type, KeyboardInterrupt):
            # a moment later, from another thread, so that it lands after this hook has
            # returned (raised in the hook, it would be "ignored" once more)
            timer = threading.Timer(0.05, _thread.interrupt_main)
            timer.daemon = True
            timer.start()
        else:
            previous(unraisable)

    hook.keeps_ctrl_c = True
    sys.unraisablehook = hook


# ----------------------------------------------------------------------------- value types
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
    v = _int_in(text, 1, None, "a positive integer")
    if v > INT32_MAX:
        raise argparse.ArgumentTypeError(f"expected a positive integer up to 2**31 - 1 (the "
                                         f"engine counts in int32), got {v}")
    return v


def _process_id(text: str):
    return _int_in(text, 0, INT32_MAX, "an integer >= 0")


def _seed(text: str):
    return _int_in(text, 0, SEED_MAX, "an integer in [0, 2**32 - 2] (the comparison runs on "
                                      "seed + 1)")


def _number(text: str):
    """A finite number that float32 holds (a larger float64 would become inf in the engine)."""
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}")
    if not math.isfinite(v):
        raise argparse.ArgumentTypeError(f"expected a finite number, got {text!r}")
    if abs(v) > FLOAT32_MAX:
        raise argparse.ArgumentTypeError(f"expected a number within +-3.4e38 (the engine "
                                         f"computes in float32), got {text!r}")
    return v


def _methods(text: str):
    return [m.strip() for m in text.split(",") if m.strip()]


# ----------------------------------------------------------------------------- the parser
def build_parser() -> Parser:
    p = Parser(prog=PROG, formatter_class=argparse.RawDescriptionHelpFormatter,
               epilog=EXAMPLES,
               description="Parameter study, best settings and method comparison for one of the\n"
                           "thesis's worlds, with figures and open-format results.")
    g = p.add_argument_group("the world (one of --scenario, --layout)")
    world = g.add_mutually_exclusive_group(required=True)
    world.add_argument("--scenario", choices=SCENARIOS,
                       help="one of the thesis's worlds: " + ", ".join(SCENARIOS))
    world.add_argument("--layout", metavar="FILE",
                       help="any ASCII world from a layout file (format: jaxim.study.world)")
    g.add_argument("--rewards", default=None, metavar="K=V,...",
                   help="terminal rewards of a --layout world, e.g. 'T=100,t=10' (overrides the "
                        "file's; keys T, t, apple, orange, banana)")
    g.add_argument("--relocate-every", type=_pos_int, default=None, metavar="N",
                   help="relocating world: visits before the target moves (default "
                        f"{thesis.RELOCATE_EVERY})")

    g = p.add_argument_group("what runs")
    g.add_argument("--methods", type=_methods, default=list(thesis.THESIS_METHODS),
                   help="comma-separated methods (default: the thesis's five: "
                        + ",".join(thesis.THESIS_METHODS) + "); available: " + ",".join(engine_methods()))
    g.add_argument("--params", choices=("study", "thesis"), default="study",
                   help="compare with the best settings the study found (default) or with the "
                        "thesis's published ones (then the parameter study is skipped)")
    g.add_argument("--select", choices=tuple(CRITERIA), default=DEFAULT_CRITERION,
                   help="how the parameter study picks each method's setting (default "
                        f"{DEFAULT_CRITERION}: "
                        + CRITERIA[DEFAULT_CRITERION].formula.replace("%", "%%") + ")")
    g.add_argument("--grid", type=_grid, default=None, metavar="SPEC",
                   help="override the study grid, e.g. 'epsilon=0.01,0.1;alpha=0.5,1;gamma=1'")
    g.add_argument("--layouts", type=sampled_layouts, default=None, metavar="sampled:N",
                   help="run the study on N layouts of --scenario sampled from the thesis's "
                        "sentences (each into --out/layout-<i>/; jaxim.study.layouts)")

    g = p.add_argument_group("sizes (the thesis's by default)")
    g.add_argument("--quick", action="store_true",
                   help=f"tiny sizes for a smoke test: {QUICK_TEXT}; --seeds, --eval-seeds, "
                        "--episodes, --horizon and --grid given with it win")
    g.add_argument("--seeds", type=_pos_int, default=None, metavar="N", help="seeds per setting "
                   f"in the parameter study (default {thesis.STUDY_SEEDS}, as the thesis)")
    g.add_argument("--eval-seeds", type=_pos_int, default=None, metavar="N",
                   help="seeds in the comparison (default 50; 20 for the market, Fig 4.5)")
    g.add_argument("--episodes", type=_pos_int, default=None, metavar="N",
                   help="episodes per run (default the thesis's: 100 first world, 200 "
                        "scenarios 1-3, 300 market)")
    g.add_argument("--horizon", type=_pos_int, default=None, metavar="H",
                   help=f"steps before a time-out (default {thesis.HORIZON}, §3.2)")
    g.add_argument("--max-batch", type=_pos_int, default=None, metavar="N",
                   help="most agents in one compiled call (default: by memory, ~1 GB)")
    g.add_argument("--seed", type=_seed, default=0, help="base seed in [0, 2**32 - 2] of the "
                   "parameter study; the comparison runs on seed + 1 (default 0)")

    g = p.add_argument_group("method constants")
    g.add_argument("--c", type=_number, default=thesis.C,
                   help=f"intrinsic constant c (§3.4, {thesis.C:g})")
    g.add_argument("--theta", type=_pos_int, default=thesis.THETA,
                   help=f"CPM window theta (§3.4.3, {thesis.THETA}); each step of CPM reads its "
                        "whole window, so a long one is slow (the estimate counts it)")
    g.add_argument("--tau", type=_number, default=thesis.TDE_TAU,
                   help=f"TDE decay (docs/design.md §3.7, {thesis.TDE_TAU:g})")
    g.add_argument("--band", type=_number, default=0.0,
                   help="ranged misachievement: l_g <= band counts as 0 (default 0, the thesis)")
    g.add_argument("--beta", type=_number, default=0.1,
                   help="count bonus scale (method count; default 0.1)")
    g.add_argument("--ties", choices=("random", "first"), default="random",
                   help="argmax ties broken uniformly at random (default) or by first index")

    g = p.add_argument_group("output and resuming")
    g.add_argument("--out", default=None, metavar="DIR",
                   help="output folder (default results/<scenario>/)")
    g.add_argument("--resume", action="store_true",
                   help="continue an interrupted study in --out, reusing finished chunks")
    g.add_argument("--force", action="store_true",
                   help="replace the results a study wrote in --out (only the files its "
                        "manifest lists unchanged, and verified chunks; anything else is "
                        "refused by name)")
    g.add_argument("--strict", action="store_true", help="with --resume: stop at a chunk file "
                   "that does not verify instead of setting it aside and recomputing it")
    g.add_argument("--no-figures", action="store_true", help="skip the PNG figures")
    g.add_argument("--config", metavar="SUMMARY_JSON", default=None,
                   help="replay the arguments recorded in a summary.json, checked like these "
                        "(flags given here win; never its processes or coordinator; its "
                        "--layout only if given here too)")
    g.add_argument("--quiet", action="store_true", help="print nothing but errors")
    g.add_argument("--version", action="version", version=f"jaxim {__version__}")
    compile_cache.add_flag(g)

    g = p.add_argument_group("several processes (one per machine; all three, or "
                             "--num-processes alone under SLURM / Open MPI)")
    g.add_argument("--coordinator", default=None, metavar="HOST:PORT",
                   help="address of process 0, to run as one of --num-processes processes")
    g.add_argument("--num-processes", type=_pos_int, default=None, metavar="N",
                   help="how many processes run the study together (each with the same "
                        "arguments but its own --process-id)")
    g.add_argument("--process-id", type=_process_id, default=None, metavar="I",
                   help="this process's index in [0, --num-processes); process 0 writes the "
                        "files")
    return p
