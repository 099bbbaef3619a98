"""``python -m jaxim.reproduce [--quick] [--out DIR] [--study-seeds N] ...``: every experiment
behind the thesis's findings, judged by explicit rules, written to ``DIR/reproduction.md``
(default ``results/reproduction/``; ``--out docs`` regenerates the repository's report).

For each finding the report gives the thesis's claim, jaxim's numbers (mean over runs with its
95% interval and n) with the thesis's published parameters (:func:`jaxim.thesis.published_setting`),
with the best settings of a parameter study run here at the comparisons' horizon and the thesis's
20 seeds (or read from ``results/<scenario>/summary.json`` with ``--use-study-results``) and, for
the comparisons, with every method at one setting; a figure; a verdict computed in code from
intervals alone (reproduced, contradicted or inconclusive; docs/design.md §3.11), with its
primary interval and whether it survives other layout reconstructions, twice the seeds drawn
fresh and float32 (the report's runs being float64).
Beside the findings: each chosen setting against the thesis's on the thesis's measures, and an
aggregate of the methods across worlds (IQM, probability of improvement, performance profiles).
Then the sensitivity to the choices the thesis leaves open (docs/design.md §3) and the thesis's
future work (§4.2, §5.3), evaluated. The report is generated, never hand-edited; every file is
written atomically.

Modules by role: :mod:`.rules` and :mod:`.claims` (the verdict rules, pure), :mod:`.verdicts`
(what a rule returns, shared curve measures), :mod:`.findings` (the findings as data, and judging
them), :mod:`.evidence` (the arrays they read, and the runner's view a check reads), :mod:`.runner`
(running and memoising the experiments, the compared settings), :mod:`.figures` and
:mod:`.sections` (figures, sensitivity and future work), :mod:`.picks` (chosen against
published settings, the aggregate across worlds), :mod:`.robustness` (the checks behind the
*robust* column), :mod:`.writer` (the markdown), :mod:`.sizes` (the report's sizes: a
:class:`jaxim.study.Sizes` per world, named and set as the study's), :mod:`.cli` (the options).
"""

from .cli import FULL, QUICK, build_parser, main
from .findings import FINDINGS, TITLES, Evidence, Finding, FindingResult, run_findings
from .runner import SOURCES, Runner, choose_settings
from .sizes import ReportSizes
from .verdicts import (CONTRADICTED, INCONCLUSIVE, REPRODUCED, VERDICTS, Condition, Judgement,
                       conjoin)
from .writer import SECTIONS

__all__ = ["CONTRADICTED", "FINDINGS", "FULL", "INCONCLUSIVE", "QUICK", "REPRODUCED", "SECTIONS",
           "SOURCES", "TITLES", "VERDICTS", "Condition", "Evidence", "Finding", "FindingResult",
           "Judgement", "ReportSizes", "Runner",
           "build_parser", "choose_settings", "conjoin", "main", "run_findings"]
