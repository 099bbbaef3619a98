"""``python -m jaxim.study --scenario NAME``: the thesis's experiments for one world, end to end.

Stages (thesis §3 and appendix), run by :func:`run_study` on a :class:`StudySpec`:

(a) the parameter study: for each method, epsilon x alpha x gamma x seeds (TDE: alpha x gamma),
    each method's grid one compiled call (split by ``--max-batch``);
(b) the best setting per method by a criterion that rewards learning (default
    ``efficient-rate``, ``--select NAME``; :mod:`jaxim.study.select`), or ``--params thesis``:
    the thesis's published settings;
(c) the comparison: every method with its setting over ``--eval-seeds`` fresh seeds.

:func:`write_study` writes a :class:`StudyResult` to ``--out`` (default ``results/<scenario>/``):
``summary.json``, ``curves.csv``, ``episodes.csv``, ``arrays.npz``, PNG figures and
``jaxim-manifest.json`` (every file written, with its SHA-256: what ``--force`` may remove), every
file atomically, while holding a lock on the folder. Finished chunks are kept under ``chunks/`` so
``--resume`` continues an interrupted study without redoing them; each is verified before it is
used (``--strict``: stop on one that does not).
"""

from __future__ import annotations

import importlib

from .spec import Sizes

#: The quick sizes as a dict (:meth:`Sizes.quick`).
QUICK = Sizes.quick().as_dict()

#: Names re-exported from a submodule, imported on first use (PEP 562): ``python -m
#: jaxim.reproduce`` reads only this package's specs, selection and sampled layouts, and its start
#: stays free of JAX, which the running modules (experiment, pipeline, progress, summary) import
#: at their top.
_NAMES = {"default_max_batch": "..budget", "Setting": "..setting",
          "SCENARIOS": ".cli", "StudyError": ".cli", "build_parser": ".cli",
          "check_args": ".cli", "main": ".cli",
          "StageTiming": ".experiment", "StudyResult": ".experiment", "run_study": ".experiment",
          "run": ".pipeline", "study_folder": ".pipeline", "write_study": ".pipeline",
          "Progress": ".progress", "run_layouts": ".layouts", "best_setting": ".select", "final_performance": ".select",
          "StudySpec": ".spec", "format_table": ".summary"}

__all__ = ["QUICK", "SCENARIOS", "Progress", "Setting", "Sizes", "StageTiming", "StudyError",
           "StudyResult", "StudySpec", "best_setting", "build_parser", "check_args",
           "default_max_batch", "final_performance", "format_table", "main", "run", "run_layouts",
           "run_study",
           "study_folder", "write_study"]


def __getattr__(name: str):
    if name not in _NAMES:
        raise AttributeError(f"module 'jaxim.study' has no attribute {name!r}")
    # lazy: the package's front door (PEP 562); python -m jaxim.reproduce --help stays free of
    # JAX (it reads .spec, .select and .layouts; importing jax costs ~0.8 s, -X importtime)
    value = getattr(importlib.import_module(_NAMES[name], __name__), name)
    globals()[name] = value  # later lookups skip this function
    return value


def __dir__():
    return sorted(set(globals()) | set(_NAMES))
