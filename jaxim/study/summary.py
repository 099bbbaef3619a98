"""``summary.json``, built from a :class:`~jaxim.study.experiment.StudyResult`, and the
final-performance table printed from it."""

from __future__ import annotations

from .. import distributed, engine
from ..setting import Setting
from .outputs import provenance, versions
from .select import criterion, final_performance

#: How a run's RNG seed follows from the base seed and the run's index.
AGENT_SEED_RULE = "base * 1000003 + index (mod 2**32), see jaxim.sweep"


def _parameter_study(result) -> dict:
    """Per studied method: the best cell, the top 5, the grid's axes and the stage's cost (the
    steps run, as in the stages table: a copied ``alpha = 0`` agent's count once)."""
    out = {}
    for m, g in result.grids.items():
        top, t = result.ranked[m], result.timing("study", m)
        out[m] = {"best": top[0]["setting"], "best_score": top[0]["score"],
                  "best_steps": top[0]["steps"], "top5": top, "seconds": t.seconds,
                  "agent_steps": g.useful_steps, "useful_fraction": g.useful_fraction,
                  "grid": {k: v for k, v in g.axes.items() if k != "seed"}}
    return out


def summary_of(result, arguments: dict | None = None, argv=None) -> dict:
    """The summary of ``result``: the world, the recorded ``arguments`` (for ``--config``), the
    sizes and seeds, the criterion, the parameter study, the chosen settings, the final
    performance, where the time went per stage, versions and provenance (``argv``).
    ``seconds`` is filled in by the writer."""
    spec, env, sizes = result.spec, result.env, result.spec.sizes
    crit = criterion(spec.criterion)
    return {
        "scenario": spec.name, "world": repr(env),
        "optimal_steps": env.optimal_steps_by_name(),
        "arguments": dict(arguments or {}),
        "sizes": {**sizes.as_dict(), "max_batch": result.max_batch},
        "seeds": {"study_base_seed": spec.seed, "comparison_base_seed": spec.seed + 1,
                  "agent_seed_rule": AGENT_SEED_RULE},
        "selection": {"criterion": crit.name, "formula": crit.formula},
        "parameter_study": _parameter_study(result),
        "chosen_settings": {m: s.as_dict() for m, s in result.chosen.items()},
        "final_performance": {m: final_performance(r, env, sizes.episodes)
                              for m, r in result.compare.items()},
        "stages": [t.as_dict() for t in result.timings],
        "versions": versions(),
        "provenance": provenance(argv),
        "devices": len(engine.default_devices()),
        "processes": distributed.process_count(),
        "seconds": None,
    }


def format_table(summary) -> str:
    """The final-performance table as text: per method its setting, final return (mean over n
    runs, Student-t 95%) and steps (mean, bootstrap 95%), terminal fractions, and converged seeds
    (Wilson 95%)."""
    names = None
    first = next(iter(summary["final_performance"].values()))
    lines = [f"final performance, {summary['scenario']} (last {first['last_episodes']} episodes; "
             f"mean over n = {first['runs']} runs, return with Student-t 95% half-width, "
             f"steps with bootstrap 95% interval; converged: "
             f"fraction of runs with Wilson 95% interval)"]
    if "selection" in summary:
        lines.append(f"settings chosen by {summary['selection']['criterion']}: "
                     f"{summary['selection']['formula']}")
    for m, row in summary["final_performance"].items():
        if names is None:
            names = list(row["terminal_fractions"])
            lines.append(f"{'method':<15} {'setting':<26} {'return':>16} {'steps':>16}  "
                         + "  ".join(f"{n:>8}" for n in names) + f"  {'converged':>18}"
                         + ("  relocations" if "relocations_mean" in row else ""))
        setting = Setting.of(summary["chosen_settings"][m]).text(sep=" ")
        lo, hi = row["converged_ci95"]
        slo, shi = row.get("final_steps_interval", [float("nan")] * 2)
        line = (f"{m:<15} {setting:<26} {row['final_return_mean']:8.2f} ± "
                f"{row['final_return_ci95']:5.2f} {row['final_steps_mean']:8.1f} "
                f"[{slo:.0f}, {shi:.0f}]  "
                + "  ".join(f"{row['terminal_fractions'][n]:8.2f}" for n in names)
                + f"  {row['converged_fraction']:4.2f} [{lo:4.2f}, {hi:4.2f}]")
        if "relocations_mean" in row:
            line += f"  {row['relocations_mean']:6.2f} ± {row['relocations_ci95']:.2f}"
        lines.append(line)
    return "\n".join(lines)


def format_stages(stages) -> str:
    """Where a study's time went, as text: one row per stage (``summary["stages"]``) with its
    agents, chunks (reused), compile and run seconds, agent-steps, the run rate and the useful
    fraction of the lanes; the last row the totals."""
    head = (f"{'stage':<16} {'agents (copied)':>15} {'chunks':>9} {'compile s':>9} {'run s':>8} "
            f"{'agent-steps':>12} {'M/s run':>8} {'useful':>6}")
    lines = ["time per stage (compile apart from run; rate = agent-steps / run s; copied: "
             "alpha = 0 agents run once and copied to the other gammas)", head]

    def row(label, agents, copied, chunks, reused, comp, run, steps, lane):
        rate = f"{steps / run / 1e6:8.3g}" if run > 0 else f"{'-':>8}"
        useful = f"{steps / lane:6.2f}" if lane else f"{'-':>6}"
        return (f"{label:<16} {f'{agents} ({copied})':>15} {f'{chunks} ({reused})':>9} {comp:9.1f} {run:8.1f} "
                f"{steps:>12,} {rate} {useful}")

    keys = ("agents", "copied", "chunks", "reused", "compile_seconds", "run_seconds", "agent_steps",
            "lane_steps")
    for t in stages:
        lines.append(row(f"{t['stage']} {t['method']}", *(t.get(k, 0) for k in keys)))
    lines.append(row("all", *(sum(t.get(k, 0) for t in stages) for k in keys)))
    return "\n".join(lines)
