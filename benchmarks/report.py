"""The benchmark's report: equal-core comparisons, targets and the printed tables.

Everything here works on the plain dict the run builds (and ``--out`` writes as JSON), so a
saved report can be re-printed (``python -m benchmarks.throughput --show FILE.json``).
"""

from __future__ import annotations

#: key -> (op, bound, description): the speed targets (benchmarks/README.md, Targets)
TARGETS = {
    "headline_all_cores": (">=", 1.2, "headline, all cores: run_grid (no flags) / numba"),
    "market_all_cores": (">=", 1.0, "market IM grid, all cores: run_grid (no flags) / numba"),
    "headline_1_core": (">=", 1.2, "headline, 1 core: run_grid / numba serial"),
    "useful_fraction": (">=", 0.9, "headline useful fraction (run_grid, no flags)"),
    "market_study_s": ("<=", 90.0, "default market study, wall s"),
    "five_studies_s": ("<=", 360.0, "the five default studies, wall s"),
}

#: the jaxim configurations: run key -> (cores: "all" or 1, label)
JAXIM_RUNS = {
    "jaxim_default": ("all", "run_grid, fresh process, no flags"),
    "jaxim_devices": ("all", "run_grid, XLA host devices = cores"),
    "jaxim_1core": (1, "run_grid, pinned to one core"),
}
NUMBA_ALL = ("numba_prange", "numba_procs")


def rate(d) -> float | None:
    return None if not d else d.get("steps_per_s")


def ratio(a, b) -> float | None:
    return None if a is None or not b else a / b


def judge(value, op, bound):
    if value is None:
        return None
    return value >= bound if op == ">=" else value <= bound


def numba_all_cores(runs: dict, workload: str):
    """The faster of the two all-core numba loops on ``workload``: ``(run key, entry)``."""
    have = [(k, runs[k][workload]) for k in NUMBA_ALL if workload in runs.get(k, {})]
    if not have:
        return None, None
    return max(have, key=lambda kv: kv[1]["steps_per_s"])


def _numba_label(key: str, d: dict) -> str:
    if key == "numba_prange":
        return f"prange, {d['numba_threads']} threads"
    if key == "numba_procs":
        return f"{d['processes']} processes, serial loop each"
    return "serial loop, pinned to one core"


def comparisons(report: dict) -> list[dict]:
    """One row per workload x jaxim configuration, beside numba on the same cores."""
    runs, rows = report["runs"], []
    for wl in report["workloads"]:
        for key, (cores, label) in JAXIM_RUNS.items():
            j = runs.get(key, {}).get(wl)
            if j is None:
                continue
            nkey, n = (numba_all_cores(runs, wl) if cores == "all"
                       else ("numba_1core", runs.get("numba_1core", {}).get(wl)))
            rows.append(dict(workload=wl, cores=report["machine"]["usable_cores"]
                             if cores == "all" else 1, jaxim=key, jaxim_label=label,
                             jaxim_rate=rate(j), numba=nkey,
                             numba_label=_numba_label(nkey, n) if n else "not measured",
                             numba_rate=rate(n), ratio=ratio(rate(j), rate(n)),
                             time_ratio=ratio(n and n.get("wall_s"), j.get("wall_s"))))
    return rows


def finish(report: dict) -> None:
    """Comparisons, the numba loops' agreement and the targets, from the measurements."""
    rows = comparisons(report)
    report["comparisons"] = rows
    runs = report["runs"]
    report["numba_identical"] = {
        wl: len({runs[k][wl]["digest"] for k in ("numba_1core",) + NUMBA_ALL
                 if wl in runs.get(k, {})}) == 1 for wl in report["workloads"]}

    def find(wl, jkey):
        return next((r["ratio"] for r in rows if r["workload"] == wl and r["jaxim"] == jkey),
                    None)

    studies = report.get("studies", {})
    five = (sum(s["wall_s"] for s in studies.values())
            if len(studies) == len(report.get("scenarios", ())) > 1 else None)
    head = runs.get("jaxim_default", {}).get("headline") or {}
    values = dict(headline_all_cores=find("headline", "jaxim_default"),
                  market_all_cores=find("market", "jaxim_default"),
                  headline_1_core=find("headline", "jaxim_1core"),
                  useful_fraction=head.get("useful_fraction"),
                  market_study_s=(studies.get("market") or {}).get("wall_s"),
                  five_studies_s=five)
    report["targets"] = {k: dict(description=desc, op=op, bound=bound, value=values[k],
                                 met=judge(values[k], op, bound))
                         for k, (op, bound, desc) in TARGETS.items()}


def _table(rows, right_from=1) -> list[str]:
    widths = [max(len(r[i]) for r in rows) for i in range(len(rows[0]))]
    lines = ["  ".join(c.rjust(w) if i >= right_from else c.ljust(w)
                       for i, (c, w) in enumerate(zip(r, widths))) for r in rows]
    lines.insert(1, "-" * len(lines[0]))
    return lines


def _f(x, fmt) -> str:
    return "n/a" if x is None else format(x, fmt)


def format_comparisons(report: dict) -> list[str]:
    rows = [("workload", "cores", "jaxim, as called", "jaxim M/s", "numba", "numba M/s",
             "jaxim/numba", "time ratio")]
    for r in report["comparisons"]:
        rows.append((r["workload"], str(r["cores"]), r["jaxim_label"],
                     _f(r["jaxim_rate"] and r["jaxim_rate"] / 1e6, ".4g"), r["numba_label"],
                     _f(r["numba_rate"] and r["numba_rate"] / 1e6, ".4g"), _f(r["ratio"], ".3f"),
                     _f(r.get("time_ratio"), ".3f")))
    out = ["Equal cores: simulated M agent-steps/s, measured side by side in this run "
           "(time ratio: numba's wall time / jaxim's for the same grid's results; run_grid "
           "simulates the alpha = 0 agents once per epsilon x seed)", ""]
    out += [ln for ln in _table(rows, right_from=5) if ln]
    runs = report["runs"]
    for wl in report["workloads"]:
        kept, _ = numba_all_cores(runs, wl)
        alts = ", ".join(f"{k.split('_')[1]} {rate(runs[k][wl]) / 1e6:.4g}"
                         for k in NUMBA_ALL if wl in runs.get(k, {}))
        out.append(f"  {wl}: numba all cores = the faster of ({alts}) M/s: {kept}; every numba "
                   f"loop gave identical results: {report['numba_identical'][wl]}")
    return out


def format_details(report: dict) -> list[str]:
    rows = [("run", "workload", "agents", "episodes", "sim. steps", "wall s", "first s",
             "compile s", "useful", "devices", "cpus", "peak MB")]
    for key, per in report["runs"].items():
        for wl, d in per.items():
            rows.append((key, wl, str(d["agents"]), str(d["episodes"]),
                         f"{d['simulated_steps']:.4g}", f"{d['wall_s']:.2f}",
                         _f(d.get("first_call_s", d.get("setup_s")), ".2f"),
                         _f(d.get("compile_s"), ".2f"), _f(d.get("useful_fraction"), ".3f"),
                         str(d.get("devices", "-")), ",".join(map(str, d.get("cpus") or [])),
                         f"{d['peak_rss_mb']:.0f}"))
    return ["Every run (first s: jaxim's first call, compile included; the baselines' set-up, "
            "untimed)", ""] + _table(rows, right_from=2)


def format_methods(report: dict) -> list[str]:
    ms = report.get("methods") or []
    if not ms:
        return []
    worlds = list(dict.fromkeys(d["world"] for d in ms))
    methods = list(dict.fromkeys(d["method"] for d in ms))
    cell = {(d["world"], d["method"]): d for d in ms}
    rows = [("method",) + tuple(worlds)]
    for m in methods:
        rows.append((m,) + tuple(
            "-" if (w, m) not in cell else f"{cell[w, m]['ns_per_step']:.0f} ns "
            f"({_f(cell[w, m]['over_sarsa'], '.2f')}x)" for w in worlds))
    d0 = ms[0]
    return [f"Per agent-step cost by method x world (ns; x = over SARSA on that world); "
            f"{d0['agents']} agents x {d0['episodes']} episodes, horizon {d0['horizon']}", ""
            ] + _table(rows)


def format_report(report: dict) -> str:
    out = [f"jaxim benchmark ({report['mode']}), {report['date']}, "
           f"{report['machine']['cpu_model']}, {report['machine']['usable_cores']} usable cores, "
           f"commit {report['git']['commit']}", ""]
    out += format_comparisons(report) + [""] + format_details(report) + [""]
    if report.get("studies"):
        out.append("Studies (default command, fresh process, no flags; first run on an empty "
                   "compilation cache, then the second run on it where measured):")
        for name, s in report["studies"].items():
            out.append(f"  {s['command']:70s} {s['wall_s']:8.1f} s"
                       + (f"  second {s['warm_s']:8.1f} s" if "warm_s" in s else ""))
        out.append("")
        from jaxim.study.summary import format_stages  # the table summary.json's reader sees

        for name, s in report["studies"].items():
            for run, key in (("first run", "stages"), ("second run", "warm_stages")):
                if s.get(key):  # reports saved before stages were recorded have none
                    out += [f"{name}, {run}:", format_stages(s[key]), ""]
    methods = format_methods(report)
    out += methods + ([""] if methods else [])
    out.append("Targets" + (" -- quick sizes, NOT the targets' workloads: the "
                                       "verdicts only show the wiring" if report["mode"] ==
                                       "quick" else ""))
    for t in report["targets"].values():
        state = {True: "met", False: "NOT met", None: "not measured"}[t["met"]]
        out.append(f"  {t['description']:58s} {t['op']} {t['bound']:<6g} "
                   f"{_f(t['value'], '.3g'):>8s}  {state}")
    return "\n".join(out)
