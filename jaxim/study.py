"""``python -m jaxim.study --scenario NAME``: the thesis's experiments for one world, end to end.

Stages (issue 4; thesis §3 and appendix):

(a) the parameter study: for each method, epsilon x alpha x gamma x seeds (TDE: alpha x gamma),
    each method's grid one compiled call (split by ``--max-batch``);
(b) the best setting per method: highest mean external return over all episodes and seeds,
    ties to fewer mean steps (or ``--params thesis``: the thesis's published settings);
(c) the comparison: every method with its setting over ``--eval-seeds`` fresh seeds.

Writes to ``--out`` (default ``results/<scenario>/``): ``summary.json``, ``curves.csv``,
``arrays.npz`` and PNG figures, every file atomically. Finished chunks are kept under
``chunks/`` so ``--resume`` continues an interrupted study without redoing them.
"""

from __future__ import annotations

import argparse
import csv
import io
import json
import math
import os
import platform
import shutil
import sys
import time

import numpy as np

from . import thesis

SCENARIOS = thesis.SCENARIOS

QUICK = dict(seeds=2, eval_seeds=3, episodes=8, horizon=150,
             grid=dict(epsilon=[0.01, 0.1], alpha=[0.5, 1.0], gamma=[0.5, 1.0]))


class StudyError(Exception):
    """A bad argument found after parsing (reported argparse-style, exit code 2)."""


# ----------------------------------------------------------------------------- arguments
def _unit_list(text: str):
    try:
        vals = [float(v) for v in text.split(",") if v.strip()]
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected comma-separated numbers, got {text!r}")
    if not vals:
        raise argparse.ArgumentTypeError("expected at least one value")
    return vals


def _grid(text: str):
    """``epsilon=0.01,0.1;alpha=0.5;gamma=1``"""
    out = {}
    for part in text.split(";"):
        if not part.strip():
            continue
        if "=" not in part:
            raise argparse.ArgumentTypeError(
                f"--grid part {part!r} is not NAME=V1,V2 (NAME one of epsilon, alpha, gamma)")
        name, vals = part.split("=", 1)
        name = name.strip()
        if name not in ("epsilon", "alpha", "gamma"):
            raise argparse.ArgumentTypeError(
                f"--grid parameter {name!r} is unknown; allowed: epsilon, alpha, gamma")
        vals = _unit_list(vals)
        bad = [v for v in vals if not 0 <= v <= 1]
        if bad:
            raise argparse.ArgumentTypeError(f"--grid {name} value {bad[0]!r} is outside [0, 1]")
        out[name] = vals
    return out


def _pos_int(text: str):
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {text!r}")
    if v < 1:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {v}")
    return v


def build_parser():
    from .engine import METHODS

    THESIS_METHODS = thesis.THESIS_METHODS

    p = argparse.ArgumentParser(
        prog="python -m jaxim.study",
        description="Parameter study, best settings and method comparison for one of the "
                    "thesis's worlds, with figures and open-format results.")
    p.add_argument("--scenario", required=True, choices=SCENARIOS,
                   help="the world: " + ", ".join(SCENARIOS))
    p.add_argument("--methods", type=lambda s: [m.strip() for m in s.split(",") if m.strip()],
                   default=list(THESIS_METHODS),
                   help="comma-separated methods (default: the thesis's five: "
                        + ",".join(THESIS_METHODS) + "); available: " + ",".join(METHODS))
    p.add_argument("--seeds", type=_pos_int, default=20, help="seeds per setting in the "
                   "parameter study (default 20, as the thesis)")
    p.add_argument("--eval-seeds", type=_pos_int, default=None,
                   help="seeds in the comparison (default 50; 20 for the market, Fig 4.5)")
    p.add_argument("--episodes", type=_pos_int, default=None,
                   help="episodes per run (default the thesis's: 100 first world, 200 "
                        "scenarios 1-3, 300 market)")
    p.add_argument("--horizon", type=_pos_int, default=5000, help="steps before a time-out "
                   "(default 5000, §3.2)")
    p.add_argument("--params", choices=("study", "thesis"), default="study",
                   help="compare with the best settings the study found (default) or with the "
                        "thesis's published ones (then the parameter study is skipped)")
    p.add_argument("--grid", type=_grid, default=None,
                   help="override the study grid, e.g. 'epsilon=0.01,0.1;alpha=0.5,1;gamma=1'")
    p.add_argument("--c", type=float, default=-100.0, help="intrinsic constant c (§3.4, -100)")
    p.add_argument("--theta", type=_pos_int, default=10, help="CPM window theta (§3.4.3, 10)")
    p.add_argument("--tau", type=float, default=0.1, help="TDE decay (DESIGN.md §3.7, 0.1)")
    p.add_argument("--band", type=float, default=0.0,
                   help="ranged misachievement: l_g <= band counts as 0 (default 0, the thesis)")
    p.add_argument("--beta", type=float, default=0.1, help="count bonus scale (method count)")
    p.add_argument("--relocate-every", type=_pos_int, default=None,
                   help="relocating world: visits before the target moves (default 10)")
    p.add_argument("--ties", choices=("random", "first"), default="random",
                   help="argmax ties broken uniformly at random (default) or by first index")
    p.add_argument("--out", default=None, help="output folder (default results/<scenario>/)")
    p.add_argument("--quick", action="store_true", help="tiny sizes, for smoke tests")
    p.add_argument("--max-batch", type=_pos_int, default=None,
                   help="most agents in one compiled call (default: by memory, ~1 GB)")
    p.add_argument("--resume", action="store_true",
                   help="continue an interrupted study in --out, reusing finished chunks")
    p.add_argument("--force", action="store_true", help="overwrite existing results in --out")
    p.add_argument("--seed", type=int, default=0, help="base seed (default 0)")
    p.add_argument("--no-figures", action="store_true", help="skip the PNG figures")
    p.add_argument("--coordinator", default=None,
                   help="HOST:PORT of process 0, to run as one of --num-processes processes")
    p.add_argument("--num-processes", type=_pos_int, default=None)
    p.add_argument("--process-id", type=int, default=None)
    return p


def check_args(args) -> None:
    """Checks argparse cannot express; raises StudyError naming the value."""
    from .engine import METHODS

    for m in args.methods:
        if m not in METHODS:
            raise StudyError(f"unknown method {m!r}; valid methods: {', '.join(METHODS)}")
    if not args.methods:
        raise StudyError("--methods is empty")
    if len(set(args.methods)) != len(args.methods):
        raise StudyError(f"--methods repeats a method: {','.join(args.methods)}")
    if not (args.tau > 0 and math.isfinite(args.tau)):
        raise StudyError(f"--tau must be a positive number, got {args.tau}")
    if not (args.band >= 0 and math.isfinite(args.band)):
        raise StudyError(f"--band must be >= 0, got {args.band}")
    if not math.isfinite(args.c):
        raise StudyError(f"--c must be finite, got {args.c}")
    if args.relocate_every is not None and args.scenario != "relocating":
        raise StudyError("--relocate-every applies only to --scenario relocating")
    if args.coordinator is not None and (args.num_processes is None or args.process_id is None):
        raise StudyError("--coordinator needs --num-processes and --process-id")
    if args.process_id is not None and args.num_processes is not None \
            and not 0 <= args.process_id < args.num_processes:
        raise StudyError(f"--process-id must be in [0, {args.num_processes}), got "
                         f"{args.process_id}")
    if args.resume and args.force:
        raise StudyError("--resume and --force exclude each other")
    out = args.out
    probe = out
    while probe and not os.path.exists(probe):
        probe = os.path.dirname(os.path.abspath(probe))
    if probe and (not os.path.isdir(probe) or not os.access(probe, os.W_OK)):
        raise StudyError(f"--out {out!r} is not writable ({probe!r} is "
                         + ("not a folder" if not os.path.isdir(probe) else "read-only") + ")")
    if args.force:
        check_force_target(out)
    if os.path.isdir(out) and not (args.resume or args.force):
        if any(os.path.exists(os.path.join(out, f)) for f in ("summary.json", "chunks")):
            raise StudyError(f"--out {out!r} already holds results; pass --resume to continue "
                             "them or --force to overwrite them")


#: What a study writes into --out: --force removes these and nothing else.
OWN_FILES = ("summary.json", "curves.csv", "arrays.npz")
OWN_DIRS = ("chunks",)


OWN_FIGURES = ("layout.png", "comparison.png", "relocations.png")
OWN_FIGURE_PREFIXES = ("study_", "heatmap_", "policy_")


def _own_entry(name: str) -> bool:
    if name in OWN_FILES or name in OWN_DIRS or name in OWN_FIGURES or name.startswith(".tmp-"):
        return True
    return name.endswith(".png") and name.startswith(OWN_FIGURE_PREFIXES)


def check_force_target(out: str) -> None:
    """Refuse ``--force`` on a folder jaxim would not have written: the current directory or an
    ancestor of it, or a non-empty folder holding none of a study's own files."""
    real = os.path.realpath(out)
    cwd = os.path.realpath(os.getcwd())
    if cwd == real or cwd.startswith(real.rstrip(os.sep) + os.sep):
        raise StudyError(f"--out {out!r} is the current directory or one of its parents; "
                         "--force never clears it: name a results folder of its own")
    if not os.path.isdir(out):
        return
    names = os.listdir(out)
    if names and not any(n in OWN_FILES or n in OWN_DIRS for n in names):
        raise StudyError(f"--out {out!r} is not empty and holds no study results "
                         f"(found e.g. {sorted(names)[0]!r}); --force only replaces a study's "
                         "own files: choose another --out")


def remove_own_outputs(out: str) -> None:
    """Delete what a study writes (its result files, figures and ``chunks/``), nothing else."""
    for name in os.listdir(out):
        if not _own_entry(name):
            continue
        path = os.path.join(out, name)
        if os.path.isdir(path) and not os.path.islink(path):
            if name in OWN_DIRS:
                shutil.rmtree(path)
        else:
            os.remove(path)


# ----------------------------------------------------------------------------- helpers
class Progress:
    """One line per chunk on stderr: stage, chunk, seconds, agent-steps/s."""

    def __init__(self, stream=None, quiet=False):
        self.stream = stream or sys.stderr
        self.quiet = quiet

    def stage(self, text):
        if not self.quiet:
            print(f"== {text}", file=self.stream, flush=True)

    def chunk(self, label, done, total, seconds, steps):
        if self.quiet:
            return
        width = 24
        filled = int(width * done / max(total, 1))
        rate = steps / seconds / 1e6 if seconds > 0 else float("nan")
        print(f"   [{'#' * filled}{'.' * (width - filled)}] {label}: {done}/{total} agents, "
              f"{seconds:6.1f} s (compile included on a first call), {rate:6.2f} M agent-steps/s",
              file=self.stream, flush=True)


def _default_max_batch(env, episodes):
    per_agent = env.num_states * env.num_actions * 4 + episodes * 24 + env.num_states * 8 + 4096
    return max(64, int(1e9 // per_agent))


def _fraction_table(terminal, names):
    """Fraction of episodes ending at each terminal, and at the horizon."""
    out = {n: float((terminal == i).mean()) for i, n in enumerate(names)}
    out["time-out"] = float((terminal < 0).mean())
    return out


def final_performance(res, env, episodes):
    """Final-performance row of one method: last 20% of episodes."""
    from .plots import mean_ci

    k = thesis.final_window(episodes)
    last = slice(episodes - k, episodes)
    per_run = res.returns[:, last].mean(axis=1)
    m, half = mean_ci(per_run)
    steps_run = res.steps[:, last].mean(axis=1)
    sm, shalf = mean_ci(steps_run)
    row = {"final_return_mean": float(m), "final_return_ci95": float(half),
           "final_steps_mean": float(sm), "final_steps_ci95": float(shalf),
           "last_episodes": k, "runs": int(res.returns.shape[0]),
           "terminal_fractions": _fraction_table(res.terminal[:, last], env.terminal_names),
           "mean_return_all_episodes": float(res.returns.mean()),
           "mean_steps_all_episodes": float(res.steps.mean())}
    if env.relocate_every:
        rel = res.relocations.sum(axis=1)
        rm, rhalf = mean_ci(rel)
        row.update(relocations_mean=float(rm), relocations_ci95=float(rhalf))
    return row


def best_setting(grid_result):
    """Stage (b): the grid cell with the highest mean external return over all episodes and
    seeds; ties (within 1e-9) go to fewer mean steps."""
    ret = grid_result.returns.mean(axis=(-2, -1)).ravel()
    steps = grid_result.steps.mean(axis=(-2, -1)).ravel()
    order = np.lexsort((steps, -np.round(ret, 9)))
    i = int(order[0])
    settings = grid_result.settings()
    return settings[i], float(ret[i]), float(steps[i])


def _atomic_text(path, text):
    from .sweep import atomic_write

    def write(tmp):
        with open(tmp, "w") as f:
            f.write(text)

    atomic_write(path, write)


def _versions():
    import jax

    from . import __version__

    return {"jaxim": __version__, "jax": jax.__version__, "numpy": np.__version__,
            "python": platform.python_version(), "platform": platform.platform()}


def _set_default_devices():
    """The study owns its process: give XLA one host device per core unless the user chose
    (DESIGN.md §4: two host devices ran 3x faster than one on 2 cores). Results do not depend on
    the device count."""
    if "xla_force_host_platform_device_count" in os.environ.get("XLA_FLAGS", ""):
        return
    if os.environ.get("JAX_NUM_CPU_DEVICES"):
        return
    import jax

    try:
        jax.config.update("jax_num_cpu_devices", os.cpu_count() or 1)
    except Exception:  # backend already initialised (e.g. called from a notebook): keep it
        pass


# ----------------------------------------------------------------------------- the study
def run(args, progress: Progress | None = None) -> dict:
    """Run the study for parsed ``args``; returns the summary dict."""
    from . import distributed, engine, plots, sweep
    from .envs import make

    main = distributed.is_main_process()  # only process 0 writes files
    progress = progress or Progress()
    t_start = time.perf_counter()
    kw = {}
    if args.relocate_every is not None:
        kw["relocate_every"] = args.relocate_every
    env = make(args.scenario, **kw)
    episodes = args.episodes or thesis.EPISODES[args.scenario]
    eval_seeds = args.eval_seeds or thesis.EVAL_SEEDS[args.scenario]
    seeds, horizon = args.seeds, args.horizon
    grid = thesis.study_grid()
    if args.quick:
        seeds, eval_seeds = QUICK["seeds"], QUICK["eval_seeds"]
        episodes = args.episodes or QUICK["episodes"]
        horizon = min(horizon, QUICK["horizon"])
        grid = dict(QUICK["grid"])
    if args.grid:
        grid.update(args.grid)
    max_batch = args.max_batch or _default_max_batch(env, episodes)
    out = args.out
    chunks = os.path.join(out, "chunks")
    if args.force and os.path.isdir(out) and main:
        remove_own_outputs(out)
    os.makedirs(chunks, exist_ok=True)
    devices = engine.default_devices()
    progress.stage(f"{args.scenario}: {env!r}; {distributed.describe()}; methods "
                   f"{','.join(args.methods)}; {episodes} episodes, horizon {horizon}")

    common = dict(episodes=episodes, horizon=horizon, theta=args.theta, tau=args.tau,
                  band=args.band, random_ties=args.ties == "random")
    arrays = {}
    study = {}
    stop_after = int(os.environ.get("JAXIM_STUDY_STOP_AFTER_CHUNKS", "0") or 0)
    chunks_done = [0]

    def on_chunk(label):
        def cb(done, total, seconds, steps):
            progress.chunk(label, done, total, seconds, steps)
            chunks_done[0] += 1
            if stop_after and chunks_done[0] >= stop_after:  # test hook: simulate a kill
                raise SystemExit(3)
        return cb

    # (a) the parameter study
    if args.params == "study":
        for m in args.methods:
            mgrid = dict(grid)
            if engine.METHODS[m].schedule == "tde":
                mgrid["epsilon"] = [engine.Config().epsilon0]
            progress.stage(f"(a) parameter study {m}: {len(mgrid['epsilon'])} epsilon x "
                           f"{len(mgrid['alpha'])} alpha x {len(mgrid['gamma'])} gamma x "
                           f"{seeds} seeds")
            t0 = time.perf_counter()
            g = sweep.run_grid(env, m, **mgrid, seeds=seeds, seed=args.seed, c=None,
                               beta=args.beta, max_batch=max_batch, cache_dir=chunks,
                               progress=on_chunk(f"study {m}"), return_q=False, **common)
            secs = time.perf_counter() - t0
            best, best_ret, best_steps = best_setting(g)
            study[m] = {"best": best, "best_mean_return": best_ret, "best_mean_steps": best_steps,
                        "seconds": secs, "agent_steps": g.agent_steps,
                        "useful_fraction": g.useful_fraction,
                        "grid": {k: v for k, v in g.axes.items() if k != "seed"}}
            arrays[f"study_{m}_returns"] = g.returns.astype(np.float32)
            arrays[f"study_{m}_steps"] = g.steps.astype(np.int32)
            arrays[f"study_{m}_terminal"] = g.terminal.astype(np.int8)
            progress.stage(f"    best {m}: " + ", ".join(f"{k}={v:g}" for k, v in best.items())
                           + f" (mean return {best_ret:.2f}, mean steps {best_steps:.1f})")
            study[m]["_grid_result"] = g

    # (b) the settings to compare
    chosen = {}
    for m in args.methods:
        if args.params == "study":
            b = study[m]["best"]
            chosen[m] = {"epsilon": b["epsilon"], "alpha": b["alpha"], "gamma": b["gamma"],
                         "source": "parameter study"}
        else:
            e, a, gm, note = thesis.published_setting(args.scenario, m)
            chosen[m] = {"epsilon": e, "alpha": a, "gamma": gm, "source": note}

    # (c) the comparison
    compare = {}
    for m in args.methods:
        s = chosen[m]
        progress.stage(f"(c) comparison {m}: epsilon={s['epsilon']:g}, alpha={s['alpha']:g}, "
                       f"gamma={s['gamma']:g} x {eval_seeds} seeds")
        g = sweep.run_grid(env, m, epsilon=[s["epsilon"]], alpha=[s["alpha"]],
                           gamma=[s["gamma"]], c=[args.c], seeds=eval_seeds,
                           seed=args.seed + 1, beta=args.beta, max_batch=max_batch,
                           cache_dir=chunks, progress=on_chunk(f"compare {m}"), return_q=True,
                           **common)
        compare[m] = g.results
        r = g.results
        for name in ("returns", "intrinsic", "steps", "terminal", "relocations"):
            arrays[f"compare_{m}_{name}"] = getattr(r, name)
        arrays[f"compare_{m}_visits"] = r.visits
        arrays[f"compare_{m}_last_visit"] = r.last_visit
        arrays[f"compare_{m}_q"] = r.q

    table = {m: final_performance(compare[m], env, episodes) for m in args.methods}
    summary = {
        "scenario": args.scenario, "world": repr(env),
        "optimal_steps": env.optimal_steps_by_name(),
        "arguments": {k: v for k, v in vars(args).items()},
        "sizes": {"seeds": seeds, "eval_seeds": eval_seeds, "episodes": episodes,
                  "horizon": horizon, "grid": grid, "max_batch": max_batch},
        "seeds": {"study_base_seed": args.seed, "comparison_base_seed": args.seed + 1,
                  "agent_seed_rule": "base * 1000003 + index (mod 2**32), see jaxim.sweep"},
        "best_setting_criterion": "highest mean external return over all episodes and seeds; "
                                  "ties to fewer mean steps",
        "parameter_study": {m: {k: v for k, v in d.items() if not k.startswith("_")}
                            for m, d in study.items()},
        "chosen_settings": chosen,
        "final_performance": table,
        "versions": _versions(),
        "devices": len(devices),
        "processes": distributed.process_count(),
        "seconds": None,
    }

    # files: arrays, curves, figures, summary last (its presence marks a finished study)
    def write_npz(tmp):
        with open(tmp, "wb") as f:
            np.savez_compressed(f, **arrays)

    if not main:
        progress.stage("done; process 0 writes the results")
        return summary
    sweep.atomic_write(os.path.join(out, "arrays.npz"), write_npz)
    _atomic_text(os.path.join(out, "curves.csv"), _curves_csv(compare))
    if not args.no_figures:
        figures = _figures(env, args, compare, study, chosen, episodes, out, plots)
        summary["figures"] = figures
    summary["seconds"] = time.perf_counter() - t_start
    _atomic_text(os.path.join(out, "summary.json"), json.dumps(summary, indent=2, default=_json))
    print(format_table(summary))
    return summary


def _json(o):
    if isinstance(o, (np.integer,)):
        return int(o)
    if isinstance(o, (np.floating,)):
        return float(o)
    if isinstance(o, np.ndarray):
        return o.tolist()
    return str(o)


def _curves_csv(compare) -> str:
    from .plots import mean_ci

    buf = io.StringIO()
    w = csv.writer(buf)
    w.writerow(["method", "episode", "return_mean", "return_ci95", "steps_mean", "steps_ci95",
                "intrinsic_mean", "runs"])
    for m, r in compare.items():
        rm, rh = mean_ci(r.returns)
        sm, sh = mean_ci(r.steps)
        im, _ = mean_ci(r.intrinsic)
        for e in range(rm.shape[0]):
            w.writerow([m, e, f"{rm[e]:.6g}", f"{rh[e]:.6g}", f"{sm[e]:.6g}", f"{sh[e]:.6g}",
                        f"{im[e]:.6g}", r.returns.shape[0]])
    return buf.getvalue()


def _figures(env, args, compare, study, chosen, episodes, out, plots):
    files = []

    def path(name):
        files.append(name)
        return os.path.join(out, name)

    lay = env.layout
    title = f"{args.scenario}"
    plots.layout(lay, f"{args.scenario}: {env!r}", path("layout.png"))
    plots.comparison({m: (r.returns, r.steps) for m, r in compare.items()},
                     f"{title}: method comparison", path("comparison.png"))
    for m, d in study.items():
        g = d["_grid_result"]
        axes = dict(g.axes)
        plots.parameter_study(g.returns, g.steps, axes, f"{title}: parameter study, {m}",
                              path(f"study_{m}.png"))
    fs = env.num_fruit_states
    for m, r in compare.items():
        cells_last = r.last_visit[0].reshape(-1, fs).max(axis=1)
        cells_visits = r.visits.reshape(r.visits.shape[0], -1, fs).sum(axis=2)
        s = chosen[m]
        label = f"{title}: {m} (eps={s['epsilon']:g}, alpha={s['alpha']:g}, gamma={s['gamma']:g})"
        plots.heatmaps(lay, cells_last, cells_visits, episodes, label, path(f"heatmap_{m}.png"))
        plots.policy(lay, r.q[0], label + ", run 0", path(f"policy_{m}.png"))
    if env.relocate_every:
        plots.relocations({m: r.relocations.sum(axis=1) for m, r in compare.items()},
                          f"{title}: target relocations per run", path("relocations.png"),
                          optimum=episodes // env.relocate_every)
    return files


def format_table(summary) -> str:
    """The final-performance table as text."""
    names = None
    lines = [f"final performance, {summary['scenario']} (last "
             f"{next(iter(summary['final_performance'].values()))['last_episodes']} episodes, "
             f"mean over runs with 95% CI)"]
    for m, row in summary["final_performance"].items():
        if names is None:
            names = list(row["terminal_fractions"])
            lines.append(f"{'method':<15} {'setting':<26} {'return':>16} {'steps':>16}  "
                         + "  ".join(f"{n:>8}" for n in names)
                         + ("  relocations" if "relocations_mean" in row else ""))
        s = summary["chosen_settings"][m]
        setting = f"e={s['epsilon']:g} a={s['alpha']:g} g={s['gamma']:g}"
        line = (f"{m:<15} {setting:<26} {row['final_return_mean']:8.2f} ± "
                f"{row['final_return_ci95']:5.2f} {row['final_steps_mean']:8.1f} ± "
                f"{row['final_steps_ci95']:5.1f}  "
                + "  ".join(f"{row['terminal_fractions'][n]:8.2f}" for n in names))
        if "relocations_mean" in row:
            line += f"  {row['relocations_mean']:6.2f} ± {row['relocations_ci95']:.2f}"
        lines.append(line)
    return "\n".join(lines)


def main(argv=None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.out is None:
        args.out = os.path.join("results", args.scenario)
    try:
        check_args(args)
    except StudyError as e:
        parser.error(str(e))  # exit code 2
    if args.coordinator or args.num_processes or os.environ.get("JAXIM_DISTRIBUTED"):
        from .distributed import initialize

        initialize(args.coordinator, args.num_processes, args.process_id)
    else:
        _set_default_devices()
    run(args)
    return 0


if __name__ == "__main__":
    sys.exit(main())
