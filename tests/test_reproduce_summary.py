"""The report's summary (jaxim.reproduce.summary): each verdict row in its group, and what each
depends on, from hand-built verdicts (no run)."""

from jaxim.reproduce.findings import FindingResult
from jaxim.reproduce.robustness import LayoutShare, Robustness
from jaxim.reproduce.summary import LAYOUT_SHARE, summary_lines
from jaxim.reproduce.verdicts import CONTRADICTED, INCONCLUSIVE, REPRODUCED, Judgement


def _j(verdict, larger=None):
    return Judgement(verdict, "reason", [], "", (), larger)


def _f(key, title, note="", **judgements):
    return FindingResult(key, title, "§x", "claim", "rule", judgements, [], note)


def _text(findings, rob=None):
    return "\n".join(summary_lines(findings, rob, "50 per method"))


def _line(text, start):
    return next(line for line in text.splitlines() if line.startswith(start))


def _share(main, holding, n=20, kind_value="x"):
    verdicts = tuple([main] * holding + [CONTRADICTED if main != CONTRADICTED else REPRODUCED]
                     * (n - holding))
    features = tuple({"w: wall": kind_value if i >= holding else "y"} for i in range(n))
    return LayoutShare(main, verdicts, features)


def _rob(findings, checks=None, shares=None):
    checks = checks or {}
    verdicts = {f.key: {label: {"float32": checks.get((f.key, label), j.verdict),
                                "fresh seeds": j.verdict}
                        for label, j in f.judgements.items()} for f in findings}
    layouts = {f.key: {label: (shares or {}).get((f.key, label)) for label in f.judgements}
               for f in findings}
    return Robustness(verdicts, {"float32": "d", "fresh seeds": "d"}, [], {}, layouts,
                      {"two-goals": [None] * 20})


FINDINGS = [
    _f("F1", "First grid world: SARSA", **{"thesis": _j(REPRODUCED), "study": _j(REPRODUCED)}),
    _f("F2c", "Scenario 1: CPM follows IM", note="flushed to 0 in float32",
       **{"thesis": _j(CONTRADICTED), "Fig 3.17": _j(INCONCLUSIVE, _j(REPRODUCED))}),
    _f("F6", "Traps: IM pushes", **{"thesis": _j(INCONCLUSIVE, _j(INCONCLUSIVE))}),
]


def test_each_row_in_its_outcome_with_counts_and_the_larger_n():
    text = _text(FINDINGS)
    assert "5 verdict rows (3 findings" in text and "seeds, 50 per method, in float64" in text
    assert "2 reproduced, 1 contradicted, 2 inconclusive" in text
    assert _line(text, "- **Hold").endswith("F1 (thesis; study).")
    assert "F2c (thesis)" in _line(text, "- **Contradicted")
    open_line = _line(text, "- **Open")
    assert open_line.startswith("- **Open (inconclusive):** F2c (Fig 3.17), F6 (thesis).")
    assert "1 of 2 is decided: F2c (Fig 3.17): reproduced" in open_line
    assert "robustness checks and sampled layouts did not run" in text


def test_short_labels_of_every_source_and_of_rows_serving_several():
    from jaxim.reproduce.findings import IDENTICAL, LABELS, SHORT, short_label

    for source, label in LABELS.items():
        assert short_label(label) == SHORT[source]
    both = f"{LABELS['thesis']} = {LABELS['tde-gamma1']} = {LABELS['explore']}{IDENTICAL}3 rows)"
    assert short_label(both) == f"thesis = {SHORT['tde-gamma1']} = {SHORT['explore']}"
    assert short_label("something else = thesis parameters") == "something else = thesis parameters"


def test_settings_dependence_names_only_findings_whose_rows_disagree():
    line = _line(_text(FINDINGS), "- **The settings**")
    assert "F2c (thesis: contradicted; Fig 3.17: inconclusive)" in line
    assert "F1" not in line and "F6" not in line


def test_a_check_that_changes_a_verdict_is_named_and_cpm_rounding_is_a_finding():
    rob = _rob(FINDINGS, checks={("F2c", "Fig 3.17"): REPRODUCED})
    text = _text(FINDINGS, rob)
    assert "F2c (Fig 3.17): inconclusive → reproduced" in _line(text, "- **float32**")
    assert _line(text, "- **fresh seeds**").endswith("changes no verdict.")
    cpm = _line(text, "- **Rounding decides verdicts about CPM.**")
    assert "changes 1 row of findings about them (F2c); of findings about CPM alone: F2c" in cpm
    assert "F2c's note" in cpm
    # a float32 change in a finding about no intrinsic reward says nothing about them
    rob = _rob(FINDINGS, checks={("F1", "study"): INCONCLUSIVE})
    text = _text(FINDINGS, rob)
    assert "F1 (study): reproduced → inconclusive" in _line(text, "- **float32**")
    assert "Rounding decides" not in text
    # one about IM and CPM together is named as about both, and not as CPM's alone
    both = FINDINGS + [_f("F5b", "Market: IM and CPM end higher", **{"thesis": _j(REPRODUCED)})]
    text = _text(both, _rob(both, checks={("F5b", "thesis"): INCONCLUSIVE}))
    line = _line(text, "- **Rounding decides verdicts about IM, CPM.**")
    assert "(F5b)" in line and "CPM alone" not in line


def test_layout_dependence_at_the_edge_of_its_share():
    edge = int(LAYOUT_SHARE * 20)  # 16 of 20 holds on the share itself: not dependent
    shares = {("F1", "thesis"): _share(REPRODUCED, edge),
              ("F1", "study"): _share(REPRODUCED, edge - 1, kind_value="gap 3"),
              ("F6", "thesis"): _share(INCONCLUSIVE, 2)}
    line = _line(_text(FINDINGS, _rob(FINDINGS, shares=shares)), "- **The layout**")
    assert "F1 (thesis)" not in line
    assert (f"F1 (study): holds on {edge - 1} of 20, else {21 - edge} contradicted, most where "
            "w: wall = gap 3") in line
    assert line.index("F6 (thesis): holds on 2 of 20") < line.index("F1 (study)")  # fewest first
    none = _line(_text(FINDINGS, _rob(FINDINGS)), "- **The layout**")
    assert none.endswith(": none.")
