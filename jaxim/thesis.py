"""The thesis's facts, in one place: scenarios, sizes, the appendix grid, published settings.

Everything here is a number or a name the thesis gives (section, figure or caption cited), or a
choice where it is silent (``docs/design.md`` §3 says why). This module imports nothing from
jaxim, so every layer may use it; nothing else in jaxim restates these values.
"""

from __future__ import annotations

import dataclasses
import types

#: Steps before a time-out (§3.2: "we limit the horizon to 5000 possible steps per episode").
HORIZON = 5000

#: Seeds per setting in the appendix parameter study (§3.2: 20 runs per setting).
STUDY_SEEDS = 20

#: Comparison seeds for a world the thesis does not have (its usual 50).
DEFAULT_EVAL_SEEDS = 50

#: The appendix parameter study's grid (§3.2, Figs A.1-A.40).
STUDY_EPSILON = (0.0001, 0.001, 0.01, 0.05, 0.1, 0.5)
STUDY_ALPHA = (0.0, 0.25, 0.5, 0.75, 1.0)
STUDY_GAMMA = (0.0, 0.25, 0.5, 0.75, 1.0)


def study_grid() -> dict:
    """The appendix grid as ``{"epsilon": [...], "alpha": [...], "gamma": [...]}`` (fresh lists)."""
    return {"epsilon": list(STUDY_EPSILON), "alpha": list(STUDY_ALPHA),
            "gamma": list(STUDY_GAMMA)}


#: The thesis's five methods (§3.2-3.4): SARSA, time-decreasing epsilon, incompetence,
#: competence and competence-progress motivation.
THESIS_METHODS = ("sarsa", "tde", "im", "cm", "cpm")

#: TDE's starting epsilon (§3.3.5: "we start off with a high amount of exploration epsilon = 0.5
#: for the first fourth of the learning episodes"); its schedule is docs/design.md §3.7.
TDE_EPSILON0 = 0.5
#: TDE's decay constant where the thesis's printed formula is unusable (docs/design.md §3.7).
TDE_TAU = 0.1

#: The intrinsic constant c (§3.4: c = -100; Fig 4.7 uses -200) and CPM's window theta (§3.4.3).
C = -100.0
THETA = 10

#: Relocating target: moves after this many visits (§3.3.3, §4.2; some captions say 5).
RELOCATE_EVERY = 10

#: The "final performance" window: the last 20% of the episodes. Our choice, not the thesis's
#: (docs/design.md §3.10 says why).
FINAL_FRACTION = 0.2


def final_window(episodes: int) -> int:
    """Episodes in the final window (the last 20%, at least one)."""
    return max(1, int(round(FINAL_FRACTION * episodes)))


@dataclasses.dataclass(frozen=True)
class Scenario:
    """One world of the thesis, everything the thesis gives about running it: ``name`` (as in
    ``jaxim.make``), ``label`` (how the report's figures name it), ``episodes`` per run,
    ``eval_seeds`` (runs per method in the comparison), ``methods`` (compared there) and the
    ``published`` settings ``{method: (epsilon, alpha, gamma) or None}`` (None: the thesis
    publishes none; :func:`published_setting` names the fallback; TDE's epsilon is its
    schedule, so its epsilon entry is unused)."""

    name: str
    label: str
    episodes: int
    eval_seeds: int
    methods: tuple
    published: dict


# Episodes per run (§3.2-3.5, appendix captions): 100 in the first grid world, 200 in scenarios
# 1-3, 300 in the market. Comparison seeds: 50 (captions of Figs 4.2-4.4: "averaged over 50
# evaluations"), 20 in the market (Fig 4.5). Methods: the first grid world shows SARSA only
# (§3.2). Published settings: §3.2-3.5 and the appendix captions; where the text and a caption
# disagree the text is used (IM scenario 1: caption A.12 gives alpha 1.0, gamma 0.75; SARSA
# scenario 2: Fig 3.7's caption gamma 0.9).
RECORDS = (
    Scenario("gridworld", "first grid world", 100, 50, ("sarsa",),
             {"sarsa": (0.0001, 0.5, 0.5)}),
    Scenario("two-goals", "scenario 1 (two goals)", 200, 50, THESIS_METHODS,
             {"sarsa": (0.01, 0.5, 0.5), "tde": None, "im": (0.01, 0.75, 1.0),
              "cm": (0.01, 0.5, 0.25), "cpm": (0.001, 0.75, 0.0)}),
    Scenario("traps", "scenario 2 (traps)", 200, 50, THESIS_METHODS,
             {"sarsa": (0.1, 0.5, 1.0), "tde": (0.5, 0.5, 1.0), "im": (0.1, 0.5, 1.0),
              "cm": (0.1, 0.5, 1.0), "cpm": (0.1, 0.5, 1.0)}),
    Scenario("relocating", "scenario 3 (relocating target)", 200, 50, THESIS_METHODS,
             {"sarsa": (0.01, 1.0, 0.0), "tde": None, "im": (0.01, 1.0, 0.0),
              "cm": (0.01, 1.0, 0.0), "cpm": (0.01, 1.0, 0.0)}),
    Scenario("market", "scenario 4 (market)", 300, 20, THESIS_METHODS,
             {"sarsa": (0.05, 0.75, 0.75), "tde": (0.5, 0.5, 0.75), "im": (0.001, 0.75, 0.25),
              "cm": (0.01, 0.25, 0.5), "cpm": (0.01, 0.75, 0.75)}),
)

#: The worlds, in the thesis's order (Fig 3.1, scenarios 1-4); names as in ``jaxim.make``.
SCENARIOS = tuple(r.name for r in RECORDS)


def scenario(name: str) -> Scenario:
    """The :class:`Scenario` record of ``name``; ``ValueError`` naming the scenarios for any
    other name."""
    for r in RECORDS:
        if r.name == name:
            return r
    raise ValueError(f"the thesis has no scenario {name!r}; scenarios: {', '.join(SCENARIOS)}")


# Views of the records by scenario name, for readers that look one fact up.
EPISODES = types.MappingProxyType({r.name: r.episodes for r in RECORDS})
EVAL_SEEDS = types.MappingProxyType({r.name: r.eval_seeds for r in RECORDS})
METHODS_BY_SCENARIO = types.MappingProxyType({r.name: r.methods for r in RECORDS})
PUBLISHED = types.MappingProxyType({r.name: r.published for r in RECORDS})

#: CPM's second published setting on scenario 1 (Fig 3.17 and A.26: "With a set of
#: epsilon = 0.001, alpha = 0.75, gamma = 0.5 ... a much stronger state-action-function pushing
#: the agent towards T0"); the first, gamma = 0, is PUBLISHED's (Fig 3.16).
FIG317_SETTING = (0.001, 0.75, 0.5)

#: Fig 4.7's IM setting on the market (epsilon, alpha, gamma), run with c = -100 and -200.
FIG47_SETTING = (0.001, 0.75, 0.5)
#: Fig 4.7's stronger intrinsic constant (§4.2: c = -200 instead of -100).
FIG47_C = -200.0


def published_setting(scenario: str, method: str):
    """``(epsilon, alpha, gamma, note)``: the thesis's setting, or a named fallback where it
    publishes none (TDE: SARSA's alpha and gamma; other methods: SARSA's whole setting)."""
    table = PUBLISHED.get(scenario, {})  # a world the thesis does not have: the fallbacks
    p = table.get(method)
    if p is not None:
        return (*p, "thesis")
    if method == "tde":
        sarsa = table.get("sarsa", (TDE_EPSILON0, 0.5, 0.5))
        return (TDE_EPSILON0, sarsa[1], sarsa[2],
                "not published for TDE here: SARSA's alpha, gamma")
    sarsa = table.get("sarsa", (0.01, 0.5, 0.5))
    return (*sarsa, f"not published for {method} here: SARSA's setting")
