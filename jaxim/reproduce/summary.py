"""The report's summary, at its top: which of the thesis's claims hold, which are contradicted,
which stay open, and on what each verdict depends.

Everything here is read from the verdicts already judged (no run, no JAX): each verdict row
(a finding at one settings source) by its outcome at the report's seeds and, where it was
inconclusive there, at the larger n (:func:`jaxim.reproduce.findings.extend_inconclusive`);
then what the row depends on: a finding whose rows disagree across settings sources depends on
the settings, a row that a robustness check changes depends on that check (float32: on
rounding; the fresh seeds: on the seeds), and a row that holds on fewer than
:data:`LAYOUT_SHARE` of the sampled layouts depends on the layout.
"""

from __future__ import annotations

from .findings import FINDINGS, short_label
from .robustness import differing
from .verdicts import CONTRADICTED, INCONCLUSIVE, REPRODUCED

#: A verdict depends on the layout where it holds on fewer than this share of the sampled
#: layouts (4 in 5: with 20 layouts, where it fails on more than 4).
LAYOUT_SHARE = 0.8

#: The summary's three groups, in the order printed.
GROUPS = ((REPRODUCED, "Hold (reproduced)"), (CONTRADICTED, "Contradicted"),
          (INCONCLUSIVE, "Open (inconclusive)"))


#: The methods whose names mark a finding as one about the thesis's intrinsic rewards.
INTRINSIC = ("IM", "CM", "CPM")


def rows(findings) -> list:
    """``[(finding, short label, judgement)]`` for every verdict row, in report order."""
    return [(f, short_label(label), j) for f in findings for label, j in f.judgements.items()]


def _grouped(items) -> str:
    """``F2c (thesis parameters; Fig 3.17), F3a (...)``: row names grouped by finding."""
    by = {}
    for f, label, _ in items:
        by.setdefault(f.key, []).append(label)
    return ", ".join(f"{k} ({'; '.join(labels)})" for k, labels in by.items()) or "none"


def _larger(items) -> str:
    """What the inconclusive rows say at the larger n: ``"F4 (same parameters) reproduced at
    200 seeds per method"`` for each that it decides, or how many stay open."""
    decided = [f"{f.key} ({label}): {j.larger.verdict}" for f, label, j in items
               if j.larger is not None and j.larger.verdict != INCONCLUSIVE]
    ran = sum(j.larger is not None for _, _, j in items)
    if not ran:
        return ""
    return (f" Judged again on more seeds (up to the report's cap), {len(decided)} of {ran} "
            + ("is" if len(decided) == 1 else "are") + " decided" + (": " + "; ".join(decided) if decided else "")
            + "; the others stay open.")


def _settings_dependent(findings) -> list:
    """Findings whose rows disagree across settings sources: ``"F2c (thesis parameters:
    contradicted; ...)"``."""
    out = []
    for f in findings:
        verdicts = {short_label(label): j.verdict for label, j in f.judgements.items()}
        if len(set(verdicts.values())) > 1:
            out.append(f"{f.key} (" + "; ".join(f"{k}: {v}" for k, v in verdicts.items()) + ")")
    return out


def _layout_dependent(findings, rob) -> list:
    """Rows that hold on fewer than :data:`LAYOUT_SHARE` of the sampled layouts, fewest
    first: ``"F3a (label): holds on 9 of 20, most failing where ..."``."""
    got = []
    for f in findings:
        for label in f.judgements:
            share = rob.layouts.get(f.key, {}).get(label)
            if share is None or not share.n:
                continue
            k = sum(share.holds)
            if k < LAYOUT_SHARE * share.n:
                where = (" on every layout" if k == 0 else
                         f", most where {share.kind}" if share.kind else "")
                got.append((k / share.n, f"{f.key} ({short_label(label)}): holds on {k} of "
                            f"{share.n}, else {share.others()}{where}"))
    return [text for _, text in sorted(got, key=lambda g: g[0])]


def _about(f) -> list:
    """The intrinsic-reward methods (:data:`INTRINSIC`) finding ``f`` is a claim about: its
    ``Finding.about`` where it names them, else those its title names."""
    about = next((g.about for g in FINDINGS if g.key == f.key and g.about), None)
    words = set(about or f.title.replace(",", " ").replace(":", " ").split())
    return [m for m in INTRINSIC if m in words]


def _rounding_line(findings, changed: list) -> str:
    """The line the rows float32 changes get where their findings are about the thesis's
    intrinsic rewards: a finding about those methods, whose arithmetic the thesis leaves at
    plain floating point; CPM named on its own where a finding is about CPM alone."""
    by_key = {f.key: f for f in findings}
    about = [c for c in changed if _about(by_key[c.split(" ", 1)[0]])]
    if not about:
        return ""
    keys = list(dict.fromkeys(c.split(" ", 1)[0] for c in about))
    cpm_only = [k for k in keys if _about(by_key[k]) == ["CPM"]]
    noted = [k for k in keys if "float32" in str(by_key[k].note)]
    named = sorted({m for k in keys for m in _about(by_key[k])}, key=INTRINSIC.index)
    return (f"- **Rounding decides verdicts about {', '.join(named)}.** The float32 check "
            f"changes {len(about)} row{'s' if len(about) != 1 else ''} of findings about them "
            f"({', '.join(keys)})"
            + (f"; of findings about CPM alone: {', '.join(cpm_only)}" if cpm_only else "")
            + ". This is a finding about the thesis's methods, not about jaxim: the thesis "
            "states no precision, and the same random stream gives another verdict when only "
            "the rounding changes"
            + (f" (the mechanism, measured: {', '.join(noted)}'s note)" if noted else "")
            + ". The report's verdicts are float64's.")


def summary_lines(findings, rob=None, seeds_text: str = "") -> list:
    """The section *Summary*: the rows in each outcome, then what they depend on. ``rob``: the
    :class:`~jaxim.reproduce.robustness.Robustness` of the report (None: not run);
    ``seeds_text``: the comparison seeds in words, named beside the counts."""
    all_rows = rows(findings)
    by = {v: [r for r in all_rows if r[2].verdict == v] for v, _ in GROUPS}
    counts = ", ".join(f"{len(by[v])} {v}" for v, _ in GROUPS)
    L = ["## Summary", "",
         f"{len(all_rows)} verdict rows ({len(findings)} findings, each judged at the settings "
         f"its rows name) at the report's seeds{f', {seeds_text},' if seeds_text else ''} "
         f"in float64: {counts}. A row is reproduced when its intervals lie inside the "
         "claim's region, contradicted when outside, inconclusive when one straddles an edge "
         "(docs/design.md §3.11).", ""]
    for v, title in GROUPS:
        extra = _larger(by[v]) if v == INCONCLUSIVE else ""
        L.append(f"- **{title}:** {_grouped(by[v])}.{extra}")
    L += ["", "What the verdicts depend on:", ""]
    settings = _settings_dependent(findings)
    L.append("- **The settings** (rows of one finding that disagree): "
             + ("; ".join(settings) if settings else "none") + ".")
    if rob is None:
        L += ["- The robustness checks and sampled layouts did not run.", ""]
        return L
    changed = differing(findings, rob, brief=True)
    for check, items in changed.items():
        L.append(f"- **{check}** (the robustness check): "
                 + ("; ".join(items) if items else "changes no verdict") + ".")
    layouts = _layout_dependent(findings, rob)
    if rob.sampled:
        n = len(next(iter(rob.sampled.values())))
        L.append(f"- **The layout** (rows holding on fewer than {LAYOUT_SHARE:.0%} of the {n} "
                 "sampled layouts per world): " + ("; ".join(layouts) if layouts else "none")
                 + ".")
    rounding = _rounding_line(findings, changed.get("float32", []))
    return L + ([rounding] if rounding else []) + [""]
