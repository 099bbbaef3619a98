"""What a study owns in its ``--out`` folder: the only files ``--force`` may remove."""

from __future__ import annotations

import os
import shutil

from .. import io


class StudyError(Exception):
    """A bad argument found after parsing (reported argparse-style, exit code 2)."""


#: What a study writes into --out: --force removes these and nothing else.
OWN_FILES = ("summary.json", "curves.csv", "episodes.csv", "arrays.npz")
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
    names = [n for n in os.listdir(out) if n != io.LOCK_NAME]
    if names and not any(n in OWN_FILES or n in OWN_DIRS for n in names):
        raise StudyError(f"--out {out!r} is not empty and holds no study results "
                         f"(found e.g. {sorted(names)[0]!r}); --force only replaces a study's "
                         "own files: choose another --out")


def _recorded_figures(out: str) -> set:
    """The figure files an earlier study in ``out`` recorded in its summary.json (registered
    figures have names of their own)."""
    import json

    try:
        with open(os.path.join(out, "summary.json")) as f:
            figures = json.load(f).get("figures") or []
    except (OSError, ValueError, AttributeError):
        return set()
    return {n for n in figures if isinstance(n, str) and os.path.basename(n) == n}


def remove_own_outputs(out: str) -> None:
    """Delete what a study writes (its result files, figures and ``chunks/``), nothing else."""
    recorded = _recorded_figures(out)
    for name in os.listdir(out):
        if not (_own_entry(name) or name in recorded):
            continue
        path = os.path.join(out, name)
        if os.path.isdir(path) and not os.path.islink(path):
            if name in OWN_DIRS:
                shutil.rmtree(path)
        else:
            os.remove(path)


