"""``python -m jaxim.study --scenario NAME``: the thesis's experiments for one world, end to end.

Stages (thesis §3 and appendix), one module each:

(a) the parameter study: for each method, epsilon x alpha x gamma x seeds (TDE: alpha x gamma),
    each method's grid one compiled call (split by ``--max-batch``);
(b) the best setting per method by a criterion that rewards learning (default
    ``efficient-return``, ``--select NAME``; :mod:`jaxim.study.select`), or ``--params thesis``:
    the thesis's published settings;
(c) the comparison: every method with its setting over ``--eval-seeds`` fresh seeds.

Writes to ``--out`` (default ``results/<scenario>/``): ``summary.json``, ``curves.csv``,
``episodes.csv``, ``arrays.npz`` and PNG figures, every file atomically, while holding a lock on
the folder. Finished chunks are kept under ``chunks/`` so ``--resume`` continues an interrupted
study without redoing them; each is verified before it is used (``--strict``: stop on one that
does not).
"""

from .cli import QUICK, SCENARIOS, StudyError, build_parser, check_args, main
from .pipeline import Progress, default_max_batch, run
from .select import best_setting, final_performance
from .outputs import format_table

__all__ = ["QUICK", "SCENARIOS", "Progress", "StudyError", "best_setting", "build_parser",
           "check_args", "default_max_batch", "final_performance", "format_table", "main", "run"]
