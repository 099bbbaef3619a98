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

from ..budget import default_max_batch
from ..setting import Setting
from .cli import SCENARIOS, StudyError, build_parser, check_args, main
from .experiment import StageTiming, StudyResult, run_study
from .pipeline import run, study_folder, write_study
from .progress import Progress
from .select import best_setting, final_performance
from .spec import Sizes, StudySpec
from .summary import format_table

#: The quick sizes as a dict (:meth:`Sizes.quick`).
QUICK = Sizes.quick().as_dict()

__all__ = ["QUICK", "SCENARIOS", "Progress", "Setting", "Sizes", "StageTiming", "StudyError",
           "StudyResult", "StudySpec", "best_setting", "build_parser", "check_args",
           "default_max_batch", "final_performance", "format_table", "main", "run", "run_study",
           "study_folder", "write_study"]
