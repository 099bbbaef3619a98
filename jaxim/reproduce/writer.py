"""Writing ``reproduction.md``: sizes, settings, the verdict table, each finding with its claim,
rule, numbers and figures, then the sensitivity and future-work sections (atomically)."""

from __future__ import annotations

import datetime
import json
import os
import re
import sys

from .. import io, thesis
from ..io import atomic_text
from ..study import layouts as sampled
from ..study.folder import clean_leftovers, regular_file, sha256_file
from .findings import TITLES
from .picks import table_setting
from .robustness import checked_worlds, differing, layouts_section
from .runner import COMPARISON_SEED, SOURCE_LABEL, SOURCES, STUDY_SEED
from .summary import summary_lines

#: Section headings of the report, in order (the tests check each is present).
SECTIONS = ("Sizes and seeds", "Settings compared", "Chosen settings against the thesis's",
            "Verdicts", "Findings", "Across worlds", "Robustness",
            "Sensitivity to the open choices", "The thesis's future work", "What is missing")


def _environment_text():
    # lazy: the report's start imports this module and stays free of JAX, which both import
    # at their top (importing jax costs ~0.8 s, -X importtime); only a finished report asks
    import jax

    from ..study.outputs import versions  # lazy: as above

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


def _layout_worlds(sizes) -> str:
    """``20 per world (gridworld, ...)``, or with one world checked (the quick report's trim)
    ``2 of the gridworld alone``."""
    worlds = checked_worlds(sizes)
    if len(worlds) == 1:
        return f"{sizes.layouts} of the {worlds[0]} alone"
    return f"{sizes.layouts} per world ({', '.join(worlds)})"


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
         f"| inconclusive verdicts | judged again on up to {sizes.more_seeds}x the comparison "
         "seeds (the same base seed: the first runs are the report's own), both n printed |"
         if sizes.more_seeds > 1 else
         "| inconclusive verdicts | not judged again on more seeds |",
         f"| sampled layouts | {_layout_worlds(sizes)}, drawn from the thesis's sentences (seed {sampled.LAYOUT_SEED}), every finding but "
         "those read from the study's arrays judged on each at the compared settings and the "
         "comparison seeds |",
         "| precision | float64 for every run (the precision of record); float32 as a "
         "robustness check |",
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
        for m in thesis.scenario(scen).methods:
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
    L += summary_lines(findings, extra.get("robustness"), _comparison_seeds(sizes))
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


# ----------------------------------------------------------------------------- the folder
#: What the report writes into --out, besides ``figures/``: the list of its files with their
#: SHA-256 and the sizes it ran at, so that ``--force`` proves a file its own and ``--resume``
#: proves the report the same.
REPORT = "reproduction.md"
MANIFEST = "jaxim-report.json"
MANIFEST_FORMAT = "jaxim-report/1"
#: The first line of every report: a reproduction.md that starts so and has no manifest (the
#: repository's own docs/) is the report's.
HEADER = "# Reproduction report: the thesis's findings in jaxim\n"
_FIGURE = re.compile(r"figures/[A-Za-z0-9_.+-]+\.png")


class ReportFolder:
    """``--out`` held for the report, as a study holds its own (docs/design.md §4.8): its lock;
    ``figures/`` never a link; ``reproduction.md`` replaced only with ``--force`` (when it is
    proven the report's: unchanged since listed in :data:`MANIFEST`, or under the report's
    :data:`HEADER` where there is no manifest) or ``--resume`` (an earlier report of the same
    ``identity``); with ``--force`` the listed figures removed first, nothing else. Use
    :meth:`check` before anything runs, then as a context manager; :meth:`finish` lists what
    was written."""

    def __init__(self, out: str, identity: dict, *, force=False, resume=False, command=""):
        self.out, self.identity = out, identity
        self.force, self.resume, self.command = force, resume, command
        self.figures = os.path.join(out, "figures")
        self.report = os.path.join(out, REPORT)
        self._lock = None

    # -- what is there
    def _manifest(self, damaged: str) -> dict | None:
        path = os.path.join(self.out, MANIFEST)
        if not os.path.lexists(path):
            return None
        try:
            rec = io.load_json(path, 16 << 20, "the report's manifest", within=self.out)
            files = rec.get("files")
            if rec.get("format") != MANIFEST_FORMAT or not isinstance(files, dict) or not all(
                    isinstance(k, str) and (k == REPORT or _FIGURE.fullmatch(k))
                    and isinstance(v, str) and re.fullmatch(r"[0-9a-f]{64}", v)
                    for k, v in files.items()) or not isinstance(rec.get("identity"), dict):
                raise io.FileCheckError(path, f"is not a {MANIFEST_FORMAT} manifest")
        except io.FileCheckError as e:
            if damaged == "set aside" and os.path.isfile(path) and not os.path.islink(path):
                moved = io.set_aside(path)
                print(f"warning: {e}; set aside as {os.path.basename(moved)!r}", file=sys.stderr)
            return None
        return rec

    def _matches(self, rel: str, digest: str) -> bool:
        path = os.path.join(self.out, *rel.split("/"))
        try:
            return regular_file(path) and sha256_file(path) == digest
        except OSError:
            return False

    def _is_report(self, listed: dict) -> bool:
        if REPORT in listed:
            return self._matches(REPORT, listed[REPORT])
        try:
            return io.read_text(self.report, 64 << 20, REPORT, within=self.out).startswith(HEADER)
        except io.FileCheckError:
            return False

    def check(self, damaged: str = "ignore", locked: bool = False) -> list[str]:
        """Refuse (ValueError, one line) what the report must not write into; returns the
        relative paths ``--force`` would remove. ``locked``: the lock is this process's."""
        out = self.out
        if os.path.lexists(out) and not os.path.isdir(out):
            raise ValueError(f"--out {out!r} is not a folder")
        for path in (self.figures, self.report):
            if os.path.islink(path):
                raise ValueError(f"{path!r} is a symlink; the report never writes through a "
                                 "link: remove it or choose another --out")
        if os.path.lexists(self.figures) and not os.path.isdir(self.figures):
            raise ValueError(f"{self.figures!r} is not a folder; the report draws its figures "
                             "there: move it away or choose another --out")
        if os.path.lexists(self.report) and not os.path.isfile(self.report):
            raise ValueError(f"{self.report!r} is not a regular file: move it away")
        if os.path.isdir(out) and not locked:
            try:
                holder = io.lock_holder(out)
            except io.FolderLocked as e:
                raise ValueError(str(e)) from None
            if holder is not None:
                raise ValueError(f"--out {out!r} is in use: {io.describe_holder(holder)}; wait "
                                 "for it, or choose another --out")
        rec = self._manifest(damaged)
        listed = (rec or {}).get("files", {})
        there = os.path.lexists(self.report)
        if there and not (self.force or self.resume):
            raise ValueError(f"--out {out!r} already holds a report ({REPORT}); pass --force to "
                             "replace it, or choose another --out")
        if there and not self._is_report(listed):
            raise ValueError(f"{self.report!r} is not proven the report's (changed since it was "
                             f"written, or no report); nothing was removed: move it away or "
                             "choose another --out")
        if self.resume and there:
            self._check_identity(rec)
        plan = [rel for rel in sorted(listed) if rel != REPORT
                and os.path.lexists(os.path.join(out, *rel.split("/")))]
        changed = [rel for rel in plan if not self._matches(rel, listed[rel])]
        if changed and self.force:
            raise ValueError(f"--force removes only the report's own files; changed since the "
                             f"report drew them: {', '.join(map(repr, changed[:5]))}; nothing "
                             "was removed: move them away or choose another --out")
        if not (there or self.force or self.resume) and os.path.isdir(self.figures) and any(
                n.endswith(".png") for n in os.listdir(self.figures)):
            raise ValueError(f"{self.figures!r} holds figures but no report; the report would "
                             "overwrite them: move them away or choose another --out")
        return plan

    def _check_identity(self, rec) -> None:
        if rec is None:
            raise ValueError(f"--resume: {self.out!r} has no readable {MANIFEST} recording the "
                             "report's sizes; pass --force to replace the report")
        old = rec["identity"]
        differ = [f"{k} {old.get(k)!r} (asked: {v!r})" for k, v in self.identity.items()
                  if old.get(k) != v]
        if differ:
            raise ValueError(f"--resume: {self.out!r} holds a report of other sizes: "
                             f"{'; '.join(differ)}; pass --force to replace it, or choose "
                             "another --out")

    # -- holding it
    def __enter__(self):
        os.makedirs(self.out, exist_ok=True)
        self._lock = io.FolderLock(self.out, command=self.command).__enter__()
        try:
            plan = self.check("set aside", locked=True)  # again, under the lock
            clean_leftovers(self.out)
            for rel in plan if self.force else []:
                path = os.path.join(self.out, *rel.split("/"))
                if regular_file(path):
                    os.remove(path)
            os.makedirs(self.figures, exist_ok=True)
            if os.path.islink(self.figures):
                raise ValueError(f"{self.figures!r} became a symlink; nothing was written")
        except BaseException:
            self._lock.__exit__(None, None, None)
            raise
        return self

    def finish(self, figures) -> None:
        """List the report and the ``figures`` it drew (file names) in :data:`MANIFEST`."""
        files = {}
        for rel in [REPORT] + [f"figures/{n}" for n in sorted(set(figures))]:
            path = os.path.join(self.out, *rel.split("/"))
            if (rel == REPORT or _FIGURE.fullmatch(rel)) and regular_file(path):
                files[rel] = sha256_file(path)
        io.atomic_text(os.path.join(self.out, MANIFEST), json.dumps(
            {"format": MANIFEST_FORMAT, "files": files, "identity": self.identity}, indent=1,
            sort_keys=True, allow_nan=False))

    def __exit__(self, *exc):
        self._lock.__exit__(*exc)
        return False
