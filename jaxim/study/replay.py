"""``--config SUMMARY_JSON``: a recorded study's arguments replayed as a command line; and
``--resume``'s check that a finished study in ``--out`` is the one asked for.

The recorded arguments are turned back into flags and parsed by the study's own parser, before
the flags given on the command line (which win), so a replayed value passes exactly the checks
a typed one does. Never replayed: where the results go (``out``, ``resume``, ``force``), the
process and network settings (``coordinator``, ``num_processes``, ``process_id``: a tampered
file must not make a study connect anywhere), and a ``layout`` path, which is read only when
the command line names it (a tampered file must not make a study read any file), and the
compilation cache's folder (a setting of the machine, not of the study).
"""

from __future__ import annotations

import argparse
import json
import os
import sys

from .. import io
from .folder import StudyError
from .spec import StudySpec

#: Recorded arguments never replayed (see the module docstring).
NOT_REPLAYED = ("config", "out", "resume", "force", "coordinator", "num_processes", "process_id",
                "layout", "compile_cache")
#: Recorded arguments of the recorded world, left behind when the command line names another
#: world (``--rewards`` belongs to a ``--layout`` world, ``--relocate-every`` to the relocating
#: one).
WORLD_ONLY = ("scenario", "rewards", "relocate_every")
#: Options that are no argument of a study (they print and exit): never in a recorded study.
NOT_ARGUMENTS = ("help", "version")
#: The largest summary.json read for its arguments.
MAX_CONFIG_BYTES = 64 << 20


def _given(argv, flag: str) -> bool:
    return any(a == flag or a.startswith(flag + "=") for a in argv)


def read_recorded(path: str) -> dict:
    """The ``arguments`` a summary.json recorded; ValueError naming what is wrong."""
    try:
        recorded = io.load_json(path, MAX_CONFIG_BYTES, "--config")["arguments"]
    except io.FileCheckError as e:
        raise ValueError(f"is not a summary.json with recorded arguments: {e.reason}") from None
    except KeyError as e:
        raise ValueError(f"is not a summary.json with recorded arguments (KeyError: "
                         f"{e})") from None
    if not isinstance(recorded, dict):
        raise ValueError("records its arguments as something other than an object")
    return recorded


def _grid_text(value) -> str:
    if not isinstance(value, dict) or not all(
            isinstance(v, list) and all(isinstance(x, (int, float)) and not isinstance(x, bool)
                                        for x in v) for v in value.values()):
        raise ValueError(f"grid {value!r} is not {{name: [numbers]}}")
    return ";".join(f"{k}=" + ",".join(repr(float(x)) for x in v) for k, v in value.items())


def _tokens(action, name, value) -> list[str]:
    flag = action.option_strings[-1]
    if action.nargs == 0:  # a switch: true adds it, false leaves it out
        if not isinstance(value, bool):
            raise ValueError(f"{name} {value!r} is not true or false")
        return [flag] if value else []
    if value is None:
        return []
    if name == "grid":
        return [f"{flag}={_grid_text(value)}"]
    if name == "methods":
        if not isinstance(value, list) or not all(isinstance(m, str) and "," not in m
                                                  for m in value):
            raise ValueError(f"methods {value!r} is not a list of method names")
        return [f"{flag}={','.join(value)}"]
    if isinstance(value, bool) or not isinstance(value, (str, int, float)):
        raise ValueError(f"{name} {value!r} is not a string or a number")
    return [f"{flag}={value!r}" if isinstance(value, float) else f"{flag}={value}"]


def config_argv(parser, argv: list) -> list:
    """``argv`` with the arguments recorded in its ``--config`` file (if any) in front, as
    flags; ``parser.error`` (exit 2, one line) for a file or value that cannot be replayed."""
    pre = type(parser)(add_help=False, allow_abbrev=False, prog=parser.prog)
    pre.add_argument("--config")
    known, _ = pre.parse_known_args(argv)
    if not known.config:
        return list(argv)
    where = f"--config {known.config!r}"
    try:
        recorded = read_recorded(known.config)
    except ValueError as e:
        parser.error(f"{where} {e}")
    actions = {a.dest: a for a in parser._actions if a.option_strings}
    unknown = sorted(set(recorded) - set(actions) | set(recorded) & set(NOT_ARGUMENTS))
    if unknown:
        parser.error(f"{where} records unknown arguments {unknown}")
    if recorded.get("layout") and not (_given(argv, "--layout") or _given(argv, "--scenario")):
        parser.error(f"{where} records --layout {recorded['layout']!r}; a layout file is read "
                     "only when the command line names it: add --layout "
                     f"{recorded['layout']!r} (or another world)")
    world_given = _given(argv, "--layout") or _given(argv, "--scenario")
    front = []
    for name, value in recorded.items():
        if name in NOT_REPLAYED or (name in WORLD_ONLY and world_given):
            continue
        action = actions[name]
        try:
            tokens = _tokens(action, name, value)
            for t in tokens[:1] if action.nargs != 0 else []:
                text = t.split("=", 1)[1]
                typed = action.type(text) if action.type else text
                if action.choices is not None and typed not in action.choices:
                    raise ValueError(f"{name} {value!r} is not one of "
                                     f"{', '.join(map(str, action.choices))}")
        except (ValueError, argparse.ArgumentTypeError) as e:  # the flag's own check
            parser.error(f"{where} records {action.option_strings[-1]} {value!r}: {e}")
        front += tokens
    return front + list(argv)


# ----------------------------------------------------------------------------- --resume
#: The summary's entries (dotted: within a mapping) that say which study it is; a --resume
#: must ask for the same values, or it would replace that study with another one's results.
IDENTITY = ("scenario", "world", "arguments.methods", "sizes.seeds", "sizes.eval_seeds",
            "sizes.episodes", "sizes.horizon", "sizes.grid", "seeds.study_base_seed",
            "arguments.params", "arguments.select", "arguments.c", "arguments.beta",
            "arguments.tau", "arguments.band", "arguments.theta", "arguments.ties")


def _identity(summary: dict) -> dict:
    def get(key):
        value = summary
        for part in key.split("."):
            value = value.get(part) if isinstance(value, dict) else None
        return value

    return {k: get(k) for k in IDENTITY}


def requested_identity(args) -> dict:
    """What a summary of the study ``args`` ask for would record under :data:`IDENTITY`."""
    spec, _ = StudySpec.from_args(args)
    wanted = {"scenario": spec.name, "world": repr(spec.world),
              "arguments": {"methods": list(spec.methods), "params": spec.settings,
                            "select": spec.criterion, "c": spec.c, "beta": spec.beta,
                            "tau": spec.tau, "band": spec.band, "theta": spec.theta,
                            "ties": spec.ties},
              "sizes": spec.sizes.as_dict(), "seeds": {"study_base_seed": spec.seed}}
    return _identity(json.loads(json.dumps(wanted)))


def check_resume(args) -> None:
    """A ``--resume`` of a finished study must ask for that study (:data:`IDENTITY`), or it is
    refused naming each difference; a ``summary.json`` that cannot be read is set aside (the
    chunks, named by what they hold, decide what is reused)."""
    path = os.path.join(args.out, "summary.json")
    if not os.path.lexists(path):
        return
    try:
        recorded = _identity(io.load_json(path, 64 << 20, "summary.json", within=args.out))
    except io.FileCheckError as e:
        if os.path.islink(path) or not os.path.isfile(path):
            raise StudyError(f"{path!r} is not a study's summary ({e.reason}); move it away or "
                             "choose another --out") from None
        if args.process_id:  # process 0 alone moves files (the others see the same folder)
            return
        try:
            moved = io.set_aside(path)
        except OSError as err:
            raise StudyError(f"{e}; it cannot be set aside ({err.strerror}): move it away") \
                from None
        print(f"warning: {e}; set aside as {os.path.basename(moved)!r}, the study resumes from "
              "its chunks", file=sys.stderr)
        return
    wanted = requested_identity(args)
    differ = [f"{k.split('.')[-1]} {recorded[k]!r} (asked: {wanted[k]!r})" for k in IDENTITY
              if recorded[k] != wanted[k] and k != "world"]
    if not differ and recorded["world"] != wanted["world"]:
        differ = ["the world's layout or rewards"]
    if differ:
        shown = "; ".join(d if len(d) < 200 else d[:197] + "..." for d in differ)
        raise StudyError(f"--resume: {args.out!r} holds another study: {shown}; resume it with "
                         "its own arguments (--config " + path + "), or choose another --out")
