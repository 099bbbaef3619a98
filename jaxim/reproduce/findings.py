"""The thesis's findings as data: which experiments, which figure and sentence, which rule, which
arrays; and :func:`run_findings`, which fetches the arrays and applies the rules.

Each :class:`Finding` names its rule (a function of :mod:`jaxim.reproduce.rules`, looked up when
judged) and an ``inputs(evidence, source)`` function that picks the rule's arguments from
:class:`Evidence`; the settings sources it is judged at are listed in ``sources``, its figures as
:class:`jaxim.reproduce.figures.Figure` objects. Comparison findings (F3b, F4, F5b, F7) are
judged at each method's own setting and at one common setting ("same"), on the same seeds;
where two sources give every method of the finding's worlds the same setting (the thesis uses one
setting for all methods on scenarios 2 and 3), the runs are identical and judged once, in one
row that names both sources.
"""

from __future__ import annotations

import dataclasses
from typing import Callable

import numpy as np

from .. import thesis
from . import figures as F
from . import rules
from .evidence import (C_SWEEP, EXPLORE_EPSILON, EXTRA_SETTINGS, CheckRunner,  # noqa: F401
                       Evidence)
from .figures import FIG47, FIG47_C  # noqa: F401 (FIG47, C_SWEEP: read through findings)
from .verdicts import (INCONCLUSIVE, exploited_relocations, final_mean, return_bounds,
                       with_larger_n)

#: F5c's mid-run banana phase, in episodes of the thesis's 300 (§4.2, Fig A.40).
BANANA_PHASE = (100, 250)
#: Non-superiority and equivalence margins on final return: 5% of the world's largest reward.
RETURN_MARGIN = 0.05

#: Every source's label in the report.
LABELS = {**F.LABELS, "tde-gamma1": "thesis parameters, TDE at γ = 1",
          "explore": f"SARSA at ε = {EXPLORE_EPSILON:g} beside its thesis setting"}


#: Every source's short name, for the summary and the figures' titles.
SHORT = {"thesis": "thesis", "study": "study-best", "same": "same", "grid": "study arrays",
         "fig47": "Fig 4.7", "fig317": "Fig 3.17", "tde-study": "TDE at its study-best α, γ",
         "tde-gamma1": "TDE at γ = 1", "explore": f"SARSA at ε = {EXPLORE_EPSILON:g}"}
#: What :func:`judge` appends to the label of one judgement serving several sources.
IDENTICAL = " (identical runs: one judgement serves "


def short_label(label: str) -> str:
    """A verdict row's label in short: each source's :data:`SHORT` name (``"thesis = same"``
    for a judgement that serves both), or the label itself where it names no known source."""
    by_label = {v: k for k, v in LABELS.items()}
    rest, out = label.split(IDENTICAL)[0], []
    while rest:  # the longest known label first: a label may hold " = " itself ("γ = 1")
        hit = max((k for k in by_label if rest == k or rest.startswith(k + " = ")), key=len,
                  default=None)
        if hit is None:
            return label
        out.append(SHORT[by_label[hit]])
        rest = rest[len(hit) + 3:]
    return " = ".join(out)


@dataclasses.dataclass(frozen=True)
class Finding:
    key: str
    title: str
    source_text: str
    claim: str
    rule: str  # a function name in jaxim.reproduce.rules
    inputs: Callable  # (Evidence, source) -> the rule's keyword arguments
    worlds: tuple  # the worlds whose runs it reads (for finding identical runs)
    sources: tuple = ("thesis", "study")
    figures: tuple = ()  # jaxim.reproduce.figures.Figure
    note: Callable | str = ""
    about: tuple = ()  # the methods it is a claim about, where not every one its title names


@dataclasses.dataclass
class FindingResult:
    key: str
    title: str
    source_text: str
    claim: str
    rule: str
    judgements: dict  # setting label -> Judgement
    figures: list  # file names
    note: str = ""


def _methods(ms, fn):
    return {m: fn(m) for m in ms}


T5 = thesis.THESIS_METHODS
LOW = ("sarsa", "tde", "cm")


def _relocation_inputs(ev, s):
    res = _methods(T5, lambda m: ev.res("relocating", s, m))
    env = ev.env("relocating")
    return dict(relocations={m: exploited_relocations(r.relocations) for m, r in res.items()},
                all_moves={m: r.relocations.sum(axis=1) for m, r in res.items()},
                steps={m: r.steps for m, r in res.items()},
                returns={m: r.returns for m, r in res.items()},
                optimum=ev.sizes.of("relocating").episodes // env.relocate_every - 1)


def _banana_phase(ev, s):
    return dict(cpm=ev.hit("market", s, "cpm", "banana"),
                sarsa=ev.hit("market", s, "sarsa", "banana"), phase=BANANA_PHASE,
                episodes=thesis.scenario("market").episodes)


def _largest(ev, scen):
    return float(np.max(ev.env(scen).terminal_rewards))


def _only_in(scen, inside, words, region):
    def inputs(ev, s):
        conv, axes = ev.converged(scen)
        grids = np.meshgrid(*[np.asarray(axes[n], float) for n in axes], indexing="ij")
        return dict(converged=conv, axes=axes, inside=inside(*grids), words=words,
                    region=region)
    return inputs


def _far_inputs(ev, s):
    res = _methods(("im", "cpm"), lambda m: ev.res("market", s, m))
    return dict(steps={m: r.steps for m, r in res.items()},
                optimum={m: ev.optimum("market", r) for m, r in res.items()})


def _misachievement_inputs(ev, s):
    r = ev.res("gridworld", s, "sarsa")
    return dict(steps=r.steps, terminal=r.terminal, optimum=ev.optimum("gridworld", r))


def _f4_note(ev):
    E, k = ev.sizes.of("relocating").episodes, ev.env("relocating").relocate_every
    return (f"With {E} episodes and a move after every {k} visits, an agent that reaches the "
            f"target in every episode moves it {E // k} times; the last move happens on the final "
            f"visit (episode {E}), after the last learning step, so no agent exploits it. The rule "
            f"counts as the thesis does (every move but the final episode's: optimum "
            f"{E // k - 1}) and shows all moves beside it.")


_cmp = F.comparisons


FINDINGS = (
    Finding("F1", "First grid world: SARSA converges in about 30 episodes to a near-optimal path",
            "§4.1, Fig 4.1, Fig A.2",
            "\"reaches convergence at about 30 episodes of learning\" (A.2); \"with 22 actions 3 "
            "time-steps away from the optimum of 19 actions\" (Fig 4.1)", "rule_gridworld",
            lambda ev, s: dict(steps=ev.res("gridworld", s, "sarsa").steps,
                               optimum=ev.env("gridworld").optimal_steps_by_name()["T0"]),
            worlds=("gridworld",), figures=_cmp("gridworld"),
            note="Fig 4.1 itself uses ε = 0.001; the published setting of §3.2 is ε = 0.0001."),
    Finding("F1b", "First grid world: SARSA's misachievement l_g is often 1 to 5, seldom 0",
            "§4.2, Fig A.2", "\"SARSA does very seldom come close to a level of misachievement "
            "l_g = 0 or a very small value ... even for domains with a single terminal-state, see "
            "the final state-action-function in Figure A.2 ... We observe a level of "
            "misachievement of l_g ∈ [1, 5] very often\"", "rule_misachievement_range",
            _misachievement_inputs, worlds=("gridworld",)),
    Finding("F2a", "Scenario 1: SARSA, TDE and CM converge to T1 (+10)", "§4.2, Fig 4.2",
            "\"a convergence towards the smaller reward for SARSA, TDE and CM\"",
            "rule_converges_to",
            lambda ev, s: dict(fractions=_methods(LOW, lambda m: ev.final_frac(
                "two-goals", s, m, "T1")), target="T1"),
            worlds=("two-goals",), figures=_cmp("two-goals") + (F.TWO_GOALS_T0,)),
    Finding("F2b", "Scenario 1: IM converges to T0 (+100) by about episode 120", "§4.2, Fig 4.2",
            "\"The IM approach is able to converge towards the higher reward of +100 at about "
            "120 episodes of learning\"", "rule_converges_by",
            lambda ev, s: dict(hit=ev.hit("two-goals", s, "im", "T0"), by=120),
            worlds=("two-goals",), figures=(F.TWO_GOALS_T0,)),
    Finding("F2c", "Scenario 1: CPM follows IM, then turns away from T0 around episode 100-130",
            "§4.2, Fig 4.2", "\"The CPM approach does follow the IM approach delayed first but "
            "starts to avoid the higher reward at about 100 episodes\"; \"starts to diverge at "
            "about 130 episodes\"", "rule_rise_and_fall",
            lambda ev, s: dict(hit=ev.hit("two-goals", s, "cpm", "T0")),
            worlds=("two-goals",), sources=("thesis", "fig317", "study"),
            figures=(F.TWO_GOALS_T0,), about=("CPM",),
            note="The thesis publishes two CPM settings here: γ = 0 (Fig 3.16, the 'thesis "
                 "parameters' row) and γ = 0.5 (Fig 3.17, A.26); both are judged. At the Fig "
                 "3.17 setting the float32 and float64 runs of every seed part within the first 30 "
                 "episodes, each time where a Q value near float32's smallest normal (1.18e-38) "
                 "is flushed to 0 in float32 and ties with the untried actions, broken at "
                 "random, while float64 keeps it apart (benchmarks/precision_flip.py; its "
                 "figures in benchmarks/RESULTS.md): this row hinges on rounding, so it is "
                 "judged in float64, with float32 in the robustness column."),
    Finding("F2d", "Scenario 1: SARSA reaches T0 with a random movement of about 50%",
            "§4.1, Fig A.3", "\"Evaluating ϵ does show the agent is able to reach the higher "
            "rewarding goal T0, with a random movement of about 50%\"",
            "rule_reaches_with_exploration",
            lambda ev, s: dict(explore=ev.hit("two-goals", "explore", "sarsa", "T0"),
                               base=ev.hit("two-goals", "thesis", "sarsa", "T0"),
                               epsilon=EXPLORE_EPSILON),
            worlds=("two-goals",), sources=("explore",)),
    Finding("F2e", "Scenario 1: CM learns to reach T1 with less variance than SARSA",
            "§3.4.2, Fig 3.13", "\"So the agent learns to reach T1 with less variance and "
            "faster than with the classic SARSA approach\"", "rule_less_variance",
            lambda ev, s: dict(cm=ev.res("two-goals", s, "cm").returns,
                               sarsa=ev.res("two-goals", s, "sarsa").returns),
            worlds=("two-goals",), sources=("thesis", "study", "same")),
    Finding("F3a", "Scenario 2: all methods converge to +100", "§4.2, Fig 4.3",
            "\"All approaches converge towards the reward of +100\"", "rule_converges_to",
            lambda ev, s: dict(fractions=_methods(T5, lambda m: ev.final_frac(
                "traps", s, m, "T0")), target="T0 (+100)"),
            worlds=("traps",), figures=_cmp("traps")),
    Finding("F3b", "Scenario 2: TDE needs less than half the steps", "§4.2, Fig 4.3",
            "\"The TDE approach achieves full convergence regarding the reward a bit later, but "
            "with less than half of the time-steps required, since learning episode 0\"",
            "rule_fewer_steps",
            lambda ev, s: dict(steps_by_method=_methods(T5, lambda m: ev.res(
                "traps", s, m).steps)),
            worlds=("traps",), sources=("thesis", "study", "same"),
            figures=_cmp("traps", ("thesis", "study"))),
    Finding("F3c", "Scenario 2: SARSA needs high epsilon and gamma = 1 (Fig A.5)",
            "§3.3.2, §4.1, Fig A.5", "\"indicates the use of a high γ, while using a very high "
            "rate of random exploration (ϵ ≥ 0.05)\"; \"The best results are observed for γ = "
            "1.0\"", "rule_study_preference",
            lambda ev, s: dict(returns=ev.traps_study[0], axes=ev.traps_study[1]),
            worlds=("traps",), sources=("grid",), figures=(F.TRAPS_STUDY,),
            note=lambda ev: (f"Study: {len(ev.traps_study[1]['seed'])} seed(s) per setting, "
                             f"horizon {ev.sizes.study('traps').horizon}.")),
    Finding("F3d", "Scenario 2: TDE converges in reward a bit later than the others",
            "§4.2, Fig 4.3", "\"The TDE approach achieves full convergence regarding the reward "
            "a bit later\"", "rule_bit_later",
            lambda ev, s: dict(returns=_methods(T5, lambda m: ev.res("traps", s, m).returns)),
            worlds=("traps",), sources=("thesis", "study", "same")),
    Finding("F3e", "Scenario 2: IM, CM and CPM perform as bad as SARSA", "§4.2 (end)",
            "\"Our approaches do perform as bad as SARSA on scenario 2 and get outperformed by "
            "the TDE approach\"", "rule_as_bad_as",
            lambda ev, s: dict(final_returns=_methods(T5, lambda m: final_mean(ev.res(
                "traps", s, m).returns)), steps=_methods(T5, lambda m: ev.res(
                    "traps", s, m).steps), margin=RETURN_MARGIN * _largest(ev, "traps")),
            worlds=("traps",), sources=("thesis", "study", "same"),
            note="Margins: final return within 5% of the largest reward (±5), steps within "
                 "10% of SARSA's."),
    Finding("F4", "Scenario 3: all but TDE relocate the target 19 times, with 500+ steps per "
            "episode", "§4.2, Fig 4.4", "\"SARSA, IM, CM and CPM converge towards the reward of "
            "+10 and are able to reposition the terminal state 19 times which is the optimum. "
            "Though they need 500 or more time-steps in every episode\"; \"While all other "
            "algorithms perform very well on this domain by choosing a high learning rate and "
            "low discount factor, TDE performs surprisingly bad\"", "rule_relocations",
            _relocation_inputs,
            worlds=("relocating",), sources=("thesis", "tde-study", "tde-gamma1", "study", "same"),
            figures=_cmp("relocating") + (F.RELOCATIONS,), note=_f4_note),
    Finding("F4b", "Scenario 3: SARSA converges only for ε <= 0.01 (Fig A.7)",
            "§4.1, Fig A.7", "\"Convergence is only achieved for ϵ ≤ 0.01, independent of the "
            "discount factor γ and the learning rate α\" (§4.1); \"Convergence regarding the "
            "observed reward is only reached for ϵ ≤ 0.01\" (Fig A.7)",
            "rule_converges_only_in",
            _only_in("relocating", lambda e, a, g: e <= 0.01,
                     "Convergence is only achieved for ϵ ≤ 0.01", "ε <= 0.01"),
            worlds=("relocating",), sources=("grid",),
            note="Judged on the SARSA parameter study of the relocating world (its seeds)."),
    Finding("F5a", "Market: SARSA, TDE and CM converge to the apple (+10)", "§4.2, Fig 4.5",
            "\"SARSA, TDE and CM are converging towards the terminal state which is the easiest "
            "to reach but provides the lowest reward of 10\"", "rule_converges_to",
            lambda ev, s: dict(fractions=_methods(LOW, lambda m: ev.final_frac(
                "market", s, m, "apple")), target="the apple merchant"),
            worlds=("market",), figures=_cmp("market") + (F.MARKET_TERMINALS,)),
    Finding("F5b", "Market: IM and CPM end higher, around +50", "§4.2, Fig 4.5, Fig 4.6",
            "\"these approaches only seem to converge towards the medium reward of 50 ... picking "
            "up an orange\"; \"the superior performance of our IM and CPM approach regarding the "
            "observed reward\"", "rule_higher_around",
            lambda ev, s: dict(final_returns=_methods(T5, lambda m: final_mean(ev.res(
                "market", s, m).returns)), high=("im", "cpm"), low=LOW,
                               top=return_bounds(ev.env("market"))[1]),
            worlds=("market",), sources=("thesis", "study", "same"),
            figures=_cmp("market", ("thesis", "study", "same"))),
    Finding("F5c", "Market: CPM learns the banana mid-run, above SARSA, then dismisses it",
            "§3.5.5, §4.2, Fig A.40",
            "\"CPM is actually learning a policy which leads the agent towards the banana "
            "merchant at about 150 episodes but dismisses it at about 250 episodes\" (§4.2); "
            "\"trying to learn to get rewarded by the banana merchant (r=+100) between episodes "
            "100 and 200\" (Fig A.40)", "rule_banana_phase", _banana_phase,
            worlds=("market",), sources=("thesis", "study", "same"),
            figures=(F.MARKET_TERMINALS,),
            note=f"Phase: episodes {BANANA_PHASE[0]}-{BANANA_PHASE[1]} of the thesis's "
                 f"{thesis.scenario('market').episodes}, scaled to the report's episodes."),
    Finding("F5d", "Market: SARSA converges only for ε <= 0.01, α in [0.25, 0.5], γ in "
            "[0.75, 1] (Fig A.31)", "Fig A.31", "\"Convergence is only achieved with ϵ ≤ 0.01, "
            "α ∈ [0.5, 0.25], γ ∈ [0.75, 1.0]\"", "rule_converges_only_in",
            _only_in("market", lambda e, a, g: (e <= 0.01) & (a >= 0.25) & (a <= 0.5)
                     & (g >= 0.75), "Convergence is only achieved with ϵ ≤ 0.01, α ∈ [0.5, "
                     "0.25], γ ∈ [0.75, 1.0]", "ε <= 0.01, 0.25 <= α <= 0.5, γ >= 0.75"),
            worlds=("market",), sources=("grid",),
            note="Judged on the SARSA parameter study of the market (its seeds). §4.1 says "
                 "\"convergence only for a small ϵ ≤ 0.1\" of the same study; the caption's "
                 "narrower region is the one judged."),
    Finding("F5e", "Market: IM and CPM are far from optimal in steps", "§4.2, Fig 4.5",
            "\"they are far from optimal regarding the amount of primitive actions or "
            "time-steps needed to terminate\"", "rule_far_from_optimal", _far_inputs,
            worlds=("market",), sources=("thesis", "study", "same")),
    Finding("F6", "Fig 4.7: c = -200 instead of -100 pushes IM towards the banana, unstably",
            "§4.2, Fig 4.7", "\"The IM approach is starting to converge towards the highest "
            "reward of +100 provided by the banana merchant between episodes 130 and 230. The "
            "agent then goes randomly back\"", "rule_push_unstable",
            lambda ev, s: dict(banana_base=ev.banana(thesis.C), banana_more=ev.banana(FIG47_C)),
            worlds=("market",), sources=("fig47",), figures=(F.FIG47_CURVES, F.FIG47_BANANA),
            note="The thesis shows one run per c; here the runs of both c values share seeds."),
    Finding("F7", "CM converges faster than SARSA (scenario 1 and market)",
            "§4.2 (end), §3.4.2", "\"Our CM approach does not seem to bring many benefits, at "
            "best a faster convergence than SARSA towards the same reward in scenario 1 and "
            "scenario 4\"", "rule_faster",
            lambda ev, s: dict(pairs={sc: (ev.res(sc, s, "cm").returns,
                                           ev.res(sc, s, "sarsa").returns)
                                      for sc in ("two-goals", "market")}),
            worlds=("two-goals", "market"), sources=("thesis", "study", "same"),
            figures=_cmp("two-goals", ("thesis", "same")) + _cmp("market", ("thesis", "same"))),
    Finding("F8", "TDE is no better than SARSA on scenario 1 and worse on scenario 3",
            "§3.3.5", "\"While we are not able to achieve a better performance on scenario 1 "
            "with this approach, and an even worse performance on scenario 3\"",
            "rule_no_better_then_worse",
            lambda ev, s: dict(first=tuple(final_mean(ev.res("two-goals", s, m).returns)
                                           for m in ("tde", "sarsa")),
                               third=tuple(final_mean(ev.res("relocating", s, m).returns)
                                           for m in ("tde", "sarsa")),
                               margin=RETURN_MARGIN * _largest(ev, "two-goals")),
            worlds=("two-goals", "relocating"), sources=("thesis", "study", "same"),
            note="No better: TDE - SARSA below +5 (5% of the largest reward) on scenario 1."),
)

#: Finding ids and titles, in report order.
TITLES = {f.key: f.title for f in FINDINGS}


def _runs_key(finding: Finding, ev: Evidence, src: str):
    """What a source's runs of ``finding`` are: every (world, method, setting) it reads; None
    for sources that are not per-method settings."""
    if src in ("grid", "fig47"):
        return None
    try:
        return tuple((w, m, ev.setting(w, src, m)) for w in finding.worlds
                     for m in thesis.scenario(w).methods
                     if src not in EXTRA_SETTINGS or (w, m) in EXTRA_SETTINGS[src])
    except KeyError:
        return None


def judge(finding: Finding, ev: Evidence) -> FindingResult:
    """Apply ``finding``'s rule to its inputs at each of its sources; sources whose runs are
    identical are judged once, under a label naming every source it serves."""
    rule = getattr(rules, finding.rule)
    groups = {}  # runs key (or the source) -> sources
    for s in finding.sources:
        key = _runs_key(finding, ev, s)
        groups.setdefault(s if key is None else key, []).append(s)
    js = {}
    for srcs in groups.values():
        label = LABELS[srcs[0]] if len(srcs) == 1 else (
            " = ".join(LABELS[s] for s in srcs) + f"{IDENTICAL}{len(srcs)} rows)")
        js[label] = rule(**finding.inputs(ev, srcs[0]))
    note = finding.note(ev) if callable(finding.note) else finding.note
    return FindingResult(finding.key, finding.title, finding.source_text, finding.claim,
                         " ".join((rule.__doc__ or finding.rule).split()), js,
                         [f.name for f in finding.figures], note)


def _n_text(seeds: dict, worlds) -> str:
    ns = {w: seeds[w] for w in worlds}
    common = max(set(ns.values()), key=list(ns.values()).count)
    other = [f"{w} {n}" for w, n in ns.items() if n != common]
    return f"n = {common}" + (f" ({', '.join(other)})" if other else "")


def extend_inconclusive(results, runner, settings, traps_study, sizes):
    """Each finding row that is inconclusive at the report's comparison seeds, judged again on
    ``sizes.seed_cap(world)`` seeds (the same base seed, so the first runs are the report's own:
    a second look at a larger n, not an independent replication) and given both verdicts, each
    condition with the smallest difference its n detects. Rows read from the parameter study's
    arrays (F3c, F4b, F5d) keep their n."""
    seeds = {w: sizes.seed_cap(w) for w in thesis.SCENARIOS}
    by_key = {f.key: f for f in FINDINGS}
    ev = Evidence(CheckRunner(runner, seeds=seeds), settings, traps_study, sizes)
    out = []
    for r in results:
        f = by_key[r.key]
        todo = [label for label, j in r.judgements.items() if j.verdict == INCONCLUSIVE]
        if (not todo or "grid" in f.sources
                or not any(seeds[w] > runner.seeds_for(w) for w in f.worlds)):
            out.append(r)
            continue
        more = judge(f, ev).judgements
        js = dict(r.judgements)
        for label in todo:
            if label in more:
                js[label] = with_larger_n(js[label], more[label], _n_text(seeds, f.worlds))
        out.append(dataclasses.replace(r, judgements=js))
    return out


def run_findings(runner, settings, traps_study, sizes, fig=None):
    """Every finding's experiments and verdicts, in report order (an inconclusive row also at
    the larger n of :func:`extend_inconclusive`). ``fig``: figure name -> path (the figures are
    drawn there), or None to judge without drawing."""
    ev = Evidence(runner, settings, traps_study, sizes)
    out = extend_inconclusive([judge(f, ev) for f in FINDINGS], runner, settings, traps_study,
                              sizes)
    if fig is not None:
        F.draw_findings(ev, [f for finding in FINDINGS for f in finding.figures], fig)
    return out
