"""The report's two evaluated appendices: the sensitivity to the choices the thesis leaves open
(docs/design.md §3) and the thesis's future work (§4.2, §5.3). Each returns
``[(title, markdown lines)]``; tables give final-window means with their intervals and n
(Student-t; steps bootstrap)."""

from __future__ import annotations

from .. import thesis
from .figures import WORLD, comparison, setting_text
from .findings import C_SWEEP, FIG47
from ..stats import paired_difference
from .verdicts import (exploited_relocations, final_mean, interval, itext, return_bounds,
                       steps_interval)

#: Count-based bonus weights tried on the traps (§4.2's suggestion).
BETAS = (0.1, 1.0)


def perf_row(label, res, env):
    """Table cells of one variant: final return and steps (last 20%), the fraction of those
    episodes ending at each terminal or timing out, and relocations (both counts) where the
    world relocates. Also the mean final return, for picking the best row."""
    k = thesis.final_window(res.returns.shape[1])
    fin = interval(final_mean(res.returns), bounds=return_bounds(env))
    cells = [label, itext(fin), itext(steps_interval(final_mean(res.steps)), 1)]
    term = res.terminal[:, -k:]
    cells += [f"{(term == i).mean():.2f}" for i in range(len(env.terminal_names))]
    cells.append(f"{(term < 0).mean():.2f}")
    if env.relocate_every:
        cells.append(f"{itext(interval(exploited_relocations(res.relocations)), 1)}; all moves "
                     f"{itext(interval(res.relocations.sum(axis=1)), 1)}")
    return cells, fin.value


def table(env, rows):
    head = ["variant", "final return", "final steps"] + [f"→{n}" for n in env.terminal_names] + [
        "time-out"] + (["relocations (thesis count; all moves)"] if env.relocate_every else [])
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    return lines + ["| " + " | ".join(r) + " |" for r in rows]


def paired_lines(curves: dict, ref: str) -> list:
    """Each variant's final return minus ``ref``'s, paired by seed (every variant runs on the
    comparison seeds), as markdown list lines."""
    base = final_mean(curves[ref].returns)
    return [f"- final return, {label} − {ref}, paired by seed: "
            f"{itext(paired_difference(final_mean(res.returns), base))}"
            for label, res in curves.items() if label != ref]


def _block(runner, fig, title, intro, scen, variants, figname):
    """A table, the paired differences to the first variant and a comparison figure of
    ``variants`` = [(label, Results, env or None)]."""
    env = runner.env(scen)
    rows = [perf_row(label, res, e or env)[0] for label, res, e in variants]
    curves = {label: res for label, res, _ in variants}
    comparison(curves, f"{WORLD[scen]}: {title}", fig(figname))
    return [intro, ""] + table(env, rows) + [""] + paired_lines(curves, variants[0][0]) + [
        "", f"![{title}](figures/{figname})", ""]


def run_sensitivity(runner, settings, sizes, fig):
    """Tie-breaking, TDE's tau, CPM's first visits, the relocation interval, SARSA vs Q-learning
    under IM; each at the thesis's parameters over ``sizes.sens_seeds`` seeds."""
    sec = []
    n = sizes.sens_seeds

    def th(scen, m):
        return settings[scen]["thesis"][m]

    def pick(seq):  # --quick: the first case of each block only (fewer compiles)
        return tuple(seq)[:1] if sizes.trim else tuple(seq)

    def head(scen, m, s):
        return f"**{scen}, {m.upper()} ({setting_text(s)}), {n} seeds.**"

    lines = []
    for scen, m in pick((("gridworld", "sarsa"), ("two-goals", "im"))):
        s = th(scen, m)
        v = [(f"{m.upper()} random ties", runner.one(scen, m, s, n, label="ties random"), None),
             (f"{m.upper()} first-index ties",
              runner.one(scen, m, s, n, random_ties=False, label="ties first"), None)]
        lines += _block(runner, fig, f"{m.upper()}, tie-breaking", head(scen, m, s), scen, v,
                        f"sens_ties_{scen}.png")
    sec.append(("Tie-breaking (docs/design.md §3.1: random_ties True vs False)", lines))

    lines = []
    for scen in pick(("traps", "market")):
        s = th(scen, "tde")
        v = [(f"TDE tau={t:g}", runner.one(scen, "tde", s, n, tau=t, label=f"tau {t}"), None)
             for t in (thesis.TDE_TAU, 0.5)]
        lines += _block(runner, fig, f"TDE (α={s[1]:g}, γ={s[2]:g}), tau", f"**{scen}, TDE "
                        f"(α={s[1]:g}, γ={s[2]:g}), {n} seeds.** tau = {thesis.TDE_TAU:g} ends "
                        "near 3e-4; tau = 0.5 keeps the printed denominator.", scen, v,
                        f"sens_tau_{scen}.png")
    sec.append(("TDE's tau (docs/design.md §3.7: 0.1 vs 0.5)", lines))

    lines = []
    for scen in pick(("two-goals", "market")):
        s = th(scen, "cpm")
        v = [(f"CPM first={val}", runner.one(scen, "cpm", s, n, cpm_first=val,
                                             label=f"cpm_first {val}"), None)
             for val in ("zero-reward", "zero-mean")]
        lines += _block(runner, fig, f"CPM ({setting_text(s)}), first visits", head(scen, "cpm", s),
                        scen, v, f"sens_cpm_first_{scen}.png")
    sec.append(("CPM's first visits (docs/design.md §3.6)", lines))

    lines = []
    E = sizes.of("relocating").episodes
    for m in pick(("sarsa", "im")):
        s = th("relocating", m)
        v = [(f"{m.upper()} every {k} (max {E // k - 1} exploited)",
              runner.one("relocating", m, s, n, env_kw={"relocate_every": k},
                         label=f"relocate every {k}"), runner.env("relocating", relocate_every=k))
             for k in (thesis.RELOCATE_EVERY, 5)]
        lines += _block(runner, fig, f"{m.upper()} ({setting_text(s)}), relocation interval",
                        head("relocating", m, s), "relocating", v, f"sens_relocate_{m}.png")
    sec.append(("Relocation after 5 vs 10 visits (docs/design.md §3.3)", lines))

    lines = []
    for scen in pick(("two-goals", "market")):
        s = th(scen, "im")
        v = [("IM + SARSA", runner.one(scen, "im", s, n, label="im sarsa"), None),
             ("IM + Q-learning", runner.one(scen, "im", s, n, td="qlearning", label="im q"), None)]
        lines += _block(runner, fig, f"IM ({setting_text(s)}): SARSA vs Q-learning",
                        head(scen, "im", s), scen, v, f"sens_im_td_{scen}.png")
    sec.append(("SARSA vs Q-learning under IM", lines))
    return sec


def _bands(runner, settings, sizes, fig):
    lines = ["Ranged misachievement: l_g <= band counts as full competence (l_g = 0). Thesis "
             "parameters; the best final return per row block is named.", ""]
    for scen in ("two-goals", "market"):
        env = runner.env(scen)
        for m in ("im", "cpm"):
            s = settings[scen]["thesis"][m]
            rows, curves, best = [], {}, None
            for b in sizes.bands:
                res = runner.one(scen, m, s, band=b, label=f"band {b}")
                cells, final = perf_row(f"{m.upper()} band={b:g}", res, env)
                rows.append(cells)
                curves[f"{m.upper()} band={b:g}"] = res
                if best is None or final > best[1]:
                    best = (b, final)
            name = f"future_band_{scen}_{m}.png"
            comparison(curves, f"{WORLD[scen]}: {m.upper()} ({setting_text(s)}) with ranged "
                       "misachievement", fig(name))
            lines += [f"**{scen}, {m.upper()} ({setting_text(s)}), {runner.seeds_for(scen)} "
                      f"seeds.** Highest final return with band = {best[0]:g}.", ""] + table(
                env, rows) + [""] + paired_lines(curves, next(iter(curves))) + [
                "", f"![band](figures/{name})", ""]
    return lines


def _count(runner, settings, sizes, fig):
    env = runner.env("traps")
    n = sizes.sens_seeds
    s_tde = settings["traps"]["thesis"]["tde"]
    tde = runner.one("traps", "tde", s_tde, n, label="tde (count block)")
    rows, curves, paired = [perf_row("TDE (thesis)", tde, env)[0]], {"TDE": tde}, []
    for eps in (0.01, 0.1):
        s = (eps, s_tde[1], s_tde[2])
        res = runner.one("traps", "sarsa", s, n, label=f"sarsa eps {eps} (count block)")
        rows.append(perf_row(f"SARSA ε={eps:g}", res, env)[0])
        same_eps = {f"SARSA ε={eps:g}": res}
        for beta in BETAS:
            res = runner.one("traps", "count", s, n, beta=beta, label=f"count eps {eps} b {beta}")
            rows.append(perf_row(f"count ε={eps:g} β={beta:g}", res, env)[0])
            same_eps[f"count ε={eps:g} β={beta:g}"] = res
        paired += paired_lines(same_eps, f"SARSA ε={eps:g}")
        curves.update(same_eps)
    comparison(curves, f"{WORLD['traps']}: count-based bonus vs SARSA and TDE, {n} seeds",
               fig("future_count.png"))
    return [f"r_i = -β log(1 + n(s')) on every step (jaxim.agents.intrinsic.count_reward); "
            f"α = {s_tde[1]:g}, γ = {s_tde[2]:g} (the thesis's TDE setting); {n} seeds.",
            ""] + table(env, rows) + [""] + paired + ["", "![count](figures/future_count.png)", ""]


def _c_sweep(runner, settings, sizes, fig):
    lines = []
    for scen, s in (("market", FIG47), ("two-goals", settings["two-goals"]["thesis"]["im"])):
        env = runner.env(scen)
        nseeds = sizes.of("market").eval_seeds if scen == "market" else sizes.sens_seeds
        g = runner.grid(scen, "im", [s[0]], [s[1]], [s[2]], nseeds, c=list(C_SWEEP),
                        label="c sweep")
        rows, curves = [], {}
        for cval in C_SWEEP:
            res = g.sel(c=cval).results
            rows.append(perf_row(f"IM c={cval:g}", res, env)[0])
            curves[f"IM c={cval:g}"] = res
        name = f"future_c_{scen}.png"
        comparison(curves, f"{WORLD[scen]}: IM ({setting_text(s)}) by the constant c, "
                   f"{nseeds} seeds", fig(name))
        lines += [f"**{scen}, IM ({setting_text(s)}), {nseeds} seeds.**", ""] + table(
            env, rows) + [""] + paired_lines(curves, f"IM c={thesis.C:g}") + [
            "", f"![c](figures/{name})", ""]
    return lines


def run_future(runner, settings, sizes, fig):
    """Ranged misachievement, a count-based bonus, the constant c."""
    return [("Ranged levels of misachievement (§4.2, §5.3)",
             _bands(runner, settings, sizes, fig)),
            ("Count-based intrinsic reward on the traps (§4.2's suggestion)",
             _count(runner, settings, sizes, fig)),
            ("The constant c (§5.3)", _c_sweep(runner, settings, sizes, fig))]


__all__ = ["BETAS", "perf_row", "run_future", "run_sensitivity", "table"]
