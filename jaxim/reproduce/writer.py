"""Writing ``reproduction.md``: sizes, settings, the verdict table, each finding with its claim,
rule, numbers and figures, then the sensitivity and future-work sections (atomically)."""

from __future__ import annotations

import datetime
import json
import os

from .. import thesis
from ..io import atomic_text
from .findings import TITLES
from .picks import table_setting
from .robustness import differing, layouts_section
from .runner import COMPARISON_SEED, SOURCE_LABEL, SOURCES, STUDY_SEED

#: Section headings of the report, in order (the tests check each is present).
SECTIONS = ("Sizes and seeds", "Settings compared", "Chosen settings against the thesis's",
            "Verdicts", "Findings", "Across worlds", "Robustness",
            "Sensitivity to the open choices", "The thesis's future work", "What is missing")


def _environment_text():
    import jax

    from ..study.outputs import versions

    v = versions()
    devs = jax.devices()
    return (f"jaxim {v['jaxim']}, JAX {v['jax']}, NumPy {v['numpy']}, Python {v['python']}; "
            f"{v['platform']}; {os.cpu_count()} CPU core(s); {len(devs)} JAX device(s) "
            f"({devs[0].platform})")


def _grid_text(grid):
    if grid != thesis.study_grid():
        return json.dumps(grid)
    return " × ".join(f"{k} {{{', '.join(f'{v:g}' for v in vals)}}}" for k, vals in grid.items()) + \
        " (TDE: α × γ)"


def _study_grids(sizes):
    """The parameter study's grid, or each world's where they differ."""
    grid = sizes.common("grid")
    if grid is not None:
        return _grid_text(grid)
    return "; ".join(f"{w} {_grid_text(s.grid)}" for w, s in sizes.worlds.items())


def _comparison_seeds(sizes):
    """``50 per method (20 on the market, as Fig 4.5)``: the other worlds' eval seeds (each
    world's where they differ), then the market's."""
    others = {w: s.eval_seeds for w, s in sizes.worlds.items() if w != "market"}
    counts = set(others.values())
    text = (f"{counts.pop()}" if len(counts) == 1 else
            ", ".join(f"{w} {n}" for w, n in others.items()))
    return f"{text} per method ({sizes.of('market').eval_seeds} on the market, as Fig 4.5)"


def _sizes(sizes, args):
    """The section *Sizes and seeds* (:class:`~jaxim.reproduce.sizes.ReportSizes`: the
    comparisons' ``eval_seeds``, the report's sensitivity seeds, each world's episodes, the
    horizon, and the parameter study's ``seeds``, horizon and grid)."""
    study_seeds = sizes.per_world_text("seeds", study=True)
    study_horizon = sizes.per_world_text("horizon", study=True)
    L = ["## Sizes and seeds", "", "| item | value |", "|---|---|",
         f"| comparison seeds | {_comparison_seeds(sizes)}; base seed {COMPARISON_SEED} for every "
         "method and setting, so seed i is the same random stream everywhere and comparisons "
         "pair runs by seed |",
         f"| sensitivity / count / two-goals c-sweep seeds | {sizes.sens_seeds} |",
         "| episodes | " + ", ".join(f"{w} {s.episodes}" for w, s in sizes.worlds.items()) + " |",
         f"| horizon | {sizes.per_world_text('horizon')} steps (comparisons, sensitivity, future "
         "work) |",
         f"| parameter study | {study_seeds} seed(s) per setting (base seed {STUDY_SEED}), "
         f"horizon {study_horizon}, grid {_study_grids(sizes)}"
         + (" — chosen settings read from results/ where present (--use-study-results)"
            if args.use_study_results else "") + " |",
         "| best setting | jaxim.study.best_setting's default criterion (docs/design.md §3.9) |",
         "| intervals | 95%: Student-t over runs for means, bootstrap (BCa) for steps, Wilson "
         "for fractions of runs (and for per-run fractions that are all 0 or all 1), paired "
         "Student-t over common seeds for every comparison; runs that are all equal say \"no "
         "variation in n runs\"; n given with each |", ""]
    if any(sizes.study(w).horizon < s.horizon or sizes.study(w).seeds < thesis.STUDY_SEEDS
           for w, s in sizes.worlds.items()):
        L += [f"The parameter study is smaller than the comparisons' sizes (the thesis: "
              f"{thesis.STUDY_SEEDS} seeds, horizon {thesis.HORIZON}): {study_seeds} "
              f"seed(s), horizon {study_horizon}.", ""]
    return L


def _settings(settings):
    L = ["## Settings compared", "", "| scenario | method | " + " | ".join(
        f"{SOURCE_LABEL[s]} (ε, α, γ) | note" for s in SOURCES) + " |",
        "|---|---|" + "---|---|" * len(SOURCES)]
    for scen in thesis.SCENARIOS:
        for m in thesis.METHODS_BY_SCENARIO[scen]:
            cells = []
            for src in SOURCES:
                s = settings[scen][src][m]
                cells += [table_setting(s, m), str(s[3])]
            L.append(f"| {scen} | {m.upper()} | " + " | ".join(cells) + " |")
    return L + ["", f"TDE's ε is its schedule: {thesis.TDE_EPSILON0:g} for the first quarter of "
                "the episodes, then decaying with τ = "
                f"{thesis.TDE_TAU:g} (docs/design.md §3.7). The same-parameter runs judge the "
                "comparison findings (F3b, F4, F5b, F7) as claims about the methods, not their "
                "tuning.", ""]


def _findings(findings, robustness=None):
    L = ["## Verdicts", "", "Primary interval: the interval the verdict rests on most, with its "
         "n. Robust: the same verdict under every check of the section *Robustness* (twice "
         "the seeds drawn fresh, float32), else the checks that differ; and the share of "
         "layouts sampled from the thesis's text on which it holds.", "",
         "| finding | thesis | jaxim | primary interval | verdict | robust |",
         "|---|---|---|---|---|---|"]
    for f in findings:
        for label, j in f.judgements.items():
            rob = "not run" if robustness is None else robustness.cell(f.key, label, j.verdict)
            L.append(f"| {f.key}: {TITLES[f.key]} | {f.source_text} | {label}: {j.reason} | "
                     f"{j.primary or '—'} | **{j.verdict}** | {rob} |")
    L += ["", "## Findings", ""]
    for f in findings:
        L += [f"### {f.key}. {f.title}", "", f"**Thesis** ({f.source_text}): {f.claim}.", "",
              f"**Rule:** {f.rule}", ""]
        for label, j in f.judgements.items():
            L += [f"**jaxim, {label}:**", ""] + [f"- {line}" for line in j.lines]
            L += ["", f"**Verdict ({label}): {j.verdict}** — {j.reason}.", ""]
        if f.note:
            L += [f"*Note:* {f.note}", ""]
        L += [f"![{f.key}](figures/{name})\n" for name in dict.fromkeys(f.figures)]
    return L


def _robustness(rob, findings):
    if rob is None:
        return []
    L = ["## Robustness", "",
         "Every finding is judged again under each check below, at the same compared settings "
         "(the settings chosen on the default layouts; the parameter study is not re-run per "
         "variant, which keeps the whole report within about an hour on 2 cores); the verdict "
         "table's *robust* column gives the outcome. The seeds check reruns the comparisons "
         "on twice the seeds from a base seed no other run of the report uses (an independent "
         "replication). F3c, F4b and F5d read the parameter study's arrays and are not "
         "re-run.", ""]
    L += [f"- **{k}**: {d}" for k, d in rob.described.items()]
    L += [""] + layouts_section(rob)
    L += ["", "The report's runs are float64, the precision of record "
          "(`Config(precision=\"float64\")`, docs/design.md §4.5); the float32 check reruns the "
          "comparisons in float32 on the same random stream, so it differs from the report's "
          "runs only through rounding: a verdict that changes there hinges on exact ties or "
          "near-ties between float32 Q values, and its interval is printed beside the "
          "report's.", "",
          "Verdicts each check changes (the report's verdict → the check's):", ""]
    for k, changed in differing(findings, rob).items():
        L.append(f"- **{k}**: " + ("; ".join(changed) if changed else "none"))
    L += ["",
          "Smallest difference the doubled seeds detect (paired final return, 80% power, 5% "
          "two-sided, from the spread of the paired differences SARSA − each method at the "
          "thesis's settings):", ""] + rob.seeds_note + [""]
    return L


def write_report(path, args, argv, sizes, settings, findings, sens, future, runner, seconds,
                 extra=None):
    """Write the report to ``path`` (atomically) and return its text. ``extra``: the picks,
    aggregate and robustness sections (``{"picks": lines, "aggregate": lines, "robustness":
    Robustness}``), where they ran."""
    extra = extra or {}
    now = datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%d %H:%M UTC")
    cmd = "python -m jaxim.reproduce" + ("" if not argv else " " + " ".join(argv))
    L = ["# Reproduction report: the thesis's findings in jaxim", "",
         f"> **Generated file — do not edit by hand.** Written by `{cmd}` on {now}, in "
         f"{seconds / 60:.1f} min ({runner.agent_steps / 1e6:.0f} M agent-steps; "
         f"{runner.reused} of {runner.batches} batches reused from --cache-dir).",
         f"> Versions and machine: {_environment_text()}.", ""]
    if args.quick:
        L += ["> **QUICK MODE**: tiny sizes (few seeds, few episodes, short horizon, a tiny "
              "parameter grid). The numbers and verdicts are meaningless; this run only checks "
              "that every section is produced.", ""]
    L += ["Each finding: the thesis's claim (quoted, with its section or figure), the rule that "
          "judges it (written in code: `jaxim/reproduce/rules.py`), jaxim's numbers (mean over "
          "runs with its 95% interval and n; comparisons as paired differences over common "
          "seeds) and a verdict, with the thesis's published parameters, with the best settings "
          "of the parameter study and, for comparisons, with every method at one setting.", ""]
    L += _sizes(sizes, args) + _settings(settings)
    if "picks" in extra:
        L += ["## Chosen settings against the thesis's", ""] + extra["picks"]
    L += _findings(findings, extra.get("robustness"))
    if "aggregate" in extra:
        L += ["## Across worlds", ""] + extra["aggregate"]
    L += _robustness(extra.get("robustness"), findings)
    L += ["## Sensitivity to the open choices", "",
          "docs/design.md §3 lists the choices the thesis leaves open. Each table: final return "
          "and steps (last 20% of episodes, mean [95% CI] (n runs)), the fraction of those "
          "episodes ending at each terminal or timing out, with the thesis's parameters.", ""]
    for title, lines in sens:
        L += [f"### {title}", ""] + lines
    L += ["## The thesis's future work", ""]
    for title, lines in future:
        L += [f"### {title}", ""] + lines
    L += ["## What is missing", "",
          "- The thesis's per-run detail figures (A.2-A.40: reward per time-step, heat maps, "
          "Q-function arrows) are not redrawn here; `python -m jaxim.study` draws them.",
          "- Fig 4.1's drawn paths (optimal vs learnt) are summarised by the final steps only.",
          "- Where the thesis publishes no setting (TDE on scenarios 1 and 3) the 'thesis' row "
          "uses SARSA's α, γ (named in the settings table).", ""]
    text = "\n".join(L)
    atomic_text(path, text)
    return text
