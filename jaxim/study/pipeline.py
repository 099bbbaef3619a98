"""The study's stages: (a) the parameter study, (b) the settings, (c) the comparison."""

from __future__ import annotations

import contextlib
import os
import sys
import time
import warnings

import numpy as np

from .. import budget, io, thesis
from .cli import resolve_sizes
from .folder import StudyError, clean_leftovers, remove_own_outputs, write_manifest
from .outputs import (curves_csv, format_table, json_default, provenance, versions,
                      write_figures)
from .select import criterion, final_performance, rank_settings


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


def default_max_batch(env, episodes: int, state: int = 0) -> int:
    """Agents per compiled call so that one call's arrays (with ``state`` bytes of intrinsic
    state per agent, :func:`jaxim.budget.state_bytes`) take about 1 GB."""
    per_agent = (env.num_states * env.num_actions * 4 + episodes * 24 + env.num_states * 8 + 4096
                 + state)
    return max(64, int(1e9 // per_agent))


# ----------------------------------------------------------------------------- the study
def run(args, progress: Progress | None = None, after_chunk=None) -> dict:
    """Run the study for parsed ``args``; returns the summary dict. ``after_chunk(n)`` is
    called after the n-th finished chunk (a test uses it to simulate a kill).

    Before any work: the sizes are resolved (explicit flags win over ``--quick``), the memory
    the study needs is checked (:class:`StudyError` if it would not fit), and ``--out`` is
    locked for the study's lifetime (:class:`jaxim.io.FolderLocked` if another study holds it).
    A run that fails before its first chunk leaves no empty ``chunks/`` behind."""
    from .. import sweep
    from .world import resolve_world

    progress = progress or Progress(quiet=getattr(args, "quiet", False))
    env, args.scenario, default_episodes = resolve_world(args)
    sizes, notes = resolve_sizes(
        args, episodes=default_episodes,
        eval_seeds=thesis.EVAL_SEEDS.get(args.scenario, thesis.DEFAULT_EVAL_SEEDS))
    for note in notes:
        progress.stage(note)
    from ..engine.spec import state_bytes, step_cost

    runs = _stages(env, args, sizes)
    max_batch = args.max_batch or default_max_batch(
        env, sizes["episodes"], max(state_bytes(env, cfg) for cfg, _ in runs))
    steps = check_memory(env, args, sizes, max_batch)
    cost = max(step_cost(env, cfg) for cfg, _ in runs)
    progress.stage(f"estimate: {budget.describe_steps(steps, cost)}")
    main = io.is_main_process()  # only process 0 writes files
    chunks = os.path.join(args.out, "chunks")
    made = not os.path.isdir(chunks)
    with _locked(args.out, main), warnings.catch_warnings():
        if args.strict:  # a chunk that does not verify stops the study, left as it is
            warnings.simplefilter("error", sweep.ChunkRejected)
        shown = warnings.showwarning

        def show(message, category, *rest, **kw):  # a rejected chunk as one plain line
            if issubclass(category, sweep.ChunkRejected):
                print(f"warning: {message}", file=sys.stderr, flush=True)
            else:
                shown(message, category, *rest, **kw)

        warnings.showwarning = show
        try:
            if main:
                clean_leftovers(args.out)  # a killed study's temporaries; the lock is ours
            if args.force and main:
                remove_own_outputs(args.out)
            os.makedirs(chunks, exist_ok=True)
            return _study(args, env, sizes, max_batch, progress, after_chunk)
        except BaseException:
            if made and main and os.path.isdir(chunks) and not os.listdir(chunks):
                os.rmdir(chunks)
            raise


def _stages(env, args, sizes):
    """``(engine config, agents)`` of every run the study makes, for the estimates."""
    from .. import engine

    common = dict(episodes=sizes["episodes"], horizon=sizes["horizon"], theta=args.theta,
                  tau=args.tau, band=args.band)
    grid = sizes["grid"]
    runs = []
    if args.params == "study":
        for m in args.methods:
            n_eps = 1 if engine.METHODS[m].schedule == "tde" else len(grid["epsilon"])
            runs.append((engine.Config(method=engine.METHODS[m], return_q=False, **common),
                         n_eps * len(grid["alpha"]) * len(grid["gamma"]) * sizes["seeds"]))
    runs += [(engine.Config(method=engine.METHODS[m], return_q=True, **common),
              sizes["eval_seeds"]) for m in args.methods]
    return runs


def check_memory(env, args, sizes, max_batch, available: int | None = None) -> int:
    """Raise :class:`StudyError` if the study's results (all stages, kept to the end) and one
    call's working set would not fit in ``available`` memory (default: MemAvailable); returns
    the most agent-steps the study can take."""
    from .. import engine

    runs = _stages(env, args, sizes)
    for cfg, _ in runs:  # the sizes as the engine holds them (int32 counts, float32 tau)
        try:
            engine.validate_config(cfg)
        except ValueError as e:
            raise StudyError(str(e)) from None
    results = sum(budget.need(env, cfg, n, max_batch)[0] for cfg, n in runs)
    working = max(budget.need(env, cfg, n, max_batch, engine.spec.state_bytes(env, cfg))[1]
                  for cfg, n in runs)
    try:
        budget.check(results, working, f"this study ({sum(n for _, n in runs):,} agents x "
                     f"{sizes['episodes']:,} episodes)", available,
                     fixes="Run fewer --seeds, --eval-seeds or --grid values, or fewer "
                           "--episodes, to shrink the results; a smaller --max-batch shrinks "
                           "the per-call working set")
    except MemoryError as e:
        raise StudyError(str(e)) from None
    return sum(budget.max_agent_steps(cfg, n) for cfg, n in runs)


@contextlib.contextmanager
def _locked(out: str, main: bool):
    """Process 0 holds ``out``'s lock while the study runs; with several processes its success
    is broadcast, so all stop together if it fails."""
    import jax

    lock = io.FolderLock(out, command=" ".join(sys.argv))
    err = None
    if main:
        try:
            lock.__enter__()
        except io.FolderLocked as e:
            err = e
    if jax.process_count() > 1:
        from jax.experimental import multihost_utils

        ok = bool(multihost_utils.broadcast_one_to_all(np.array(err is None)))
        if not ok and err is None:
            err = io.FolderLocked(f"process 0 could not lock {out!r}; see its message")
    if err is not None:
        raise err
    try:
        yield
    finally:
        if main:
            lock.__exit__(None, None, None)


def _parameter_study(args, env, sizes, run_kw, progress, on_chunk, arrays) -> dict:
    """Stage (a): every method's grid, ranked by the criterion; the arrays kept for the file."""
    from .. import engine, sweep

    study = {}
    for m in args.methods:
        mgrid = dict(sizes["grid"])
        if engine.METHODS[m].schedule == "tde":
            mgrid["epsilon"] = [thesis.TDE_EPSILON0]
        progress.stage(f"(a) parameter study {m}: {len(mgrid['epsilon'])} epsilon x "
                       f"{len(mgrid['alpha'])} alpha x {len(mgrid['gamma'])} gamma x "
                       f"{sizes['seeds']} seeds")
        t0 = time.perf_counter()
        g = sweep.run_grid(env, m, **mgrid, seeds=sizes["seeds"], seed=args.seed, c=None,
                           progress=on_chunk(f"study {m}"), return_q=False, **run_kw)
        secs = time.perf_counter() - t0
        top = rank_settings(g, env, args.select, top=5)
        study[m] = {"best": top[0]["setting"], "best_score": top[0]["score"],
                    "best_steps": top[0]["steps"], "top5": top, "seconds": secs,
                    "agent_steps": g.agent_steps, "useful_fraction": g.useful_fraction,
                    "grid": {k: v for k, v in g.axes.items() if k != "seed"}}
        arrays[f"study_{m}_returns"] = g.returns.astype(np.float32)
        arrays[f"study_{m}_steps"] = g.steps.astype(np.int32)
        arrays[f"study_{m}_terminal"] = g.terminal.astype(np.int8)
        for rank, t in enumerate(top, 1):
            progress.stage(f"    {'best' if rank == 1 else f'#{rank}  '} {m}: "
                           + ", ".join(f"{k}={v:g}" for k, v in t["setting"].items())
                           + f" ({criterion(args.select).name} {t['score']:.3f} ± "
                           f"{t['score_ci95']:.3f}, n = {t['runs']}; steps {t['steps']:.1f})")
        study[m]["_grid_result"] = g
    return study


def _chosen_settings(args, study) -> dict:
    """Stage (b): the setting each method is compared at (the study's best, or the thesis's)."""
    chosen = {}
    for m in args.methods:
        if args.params == "study":
            b = study[m]["best"]
            chosen[m] = {"epsilon": b["epsilon"], "alpha": b["alpha"], "gamma": b["gamma"],
                         "source": "parameter study"}
        else:
            e, a, gm, note = thesis.published_setting(args.scenario, m)
            chosen[m] = {"epsilon": e, "alpha": a, "gamma": gm, "source": note}
    return chosen


def _comparison(args, env, sizes, chosen, run_kw, progress, on_chunk, arrays) -> dict:
    """Stage (c): every method at its setting over fresh seeds (base seed + 1)."""
    from .. import sweep

    compare = {}
    for m in args.methods:
        s = chosen[m]
        progress.stage(f"(c) comparison {m}: epsilon={s['epsilon']:g}, alpha={s['alpha']:g}, "
                       f"gamma={s['gamma']:g} x {sizes['eval_seeds']} seeds")
        g = sweep.run_grid(env, m, epsilon=[s["epsilon"]], alpha=[s["alpha"]],
                           gamma=[s["gamma"]], c=[args.c], seeds=sizes["eval_seeds"],
                           seed=args.seed + 1, progress=on_chunk(f"compare {m}"),
                           return_q=True, **run_kw)
        r = compare[m] = g.results
        for name in ("returns", "intrinsic", "steps", "terminal", "relocations", "visits",
                     "last_visit", "q"):
            arrays[f"compare_{m}_{name}"] = getattr(r, name)
    return compare


def _write_outputs(args, env, summary, arrays, study, compare, chosen, t_start) -> None:
    """The files, process 0 only: arrays, CSVs, figures, and summary.json last (its presence
    marks a finished study)."""
    from .outputs import arrays_schema, episodes_csv

    out = args.out

    def write_npz(tmp):
        with open(tmp, "wb") as f:
            np.savez_compressed(f, **arrays, __schema__=np.array(arrays_schema(
                arrays, env, {m: d["_grid_result"].axes for m, d in study.items()})))

    io.atomic_write(os.path.join(out, "arrays.npz"), write_npz)
    io.atomic_text(os.path.join(out, "curves.csv"), curves_csv(compare))
    io.atomic_text(os.path.join(out, "episodes.csv"),
                   episodes_csv(compare, chosen, env.terminal_names))
    if not args.no_figures:
        summary["figures"] = write_figures(env, args, compare, study, chosen,
                                           summary["sizes"]["episodes"], out)
    summary["seconds"] = time.perf_counter() - t_start
    text = io.strict_json(summary, indent=2, default=json_default)
    write_manifest(out, ["arrays.npz", "curves.csv", "episodes.csv", *summary.get("figures", [])],
                   pending={"summary.json": text})  # before the summary, which marks the end
    io.atomic_text(os.path.join(out, "summary.json"), text)


def _study(args, env, sizes, max_batch, progress, after_chunk) -> dict:
    from .. import distributed, engine

    t_start = time.perf_counter()
    episodes, horizon = sizes["episodes"], sizes["horizon"]
    devices = engine.default_devices()
    progress.stage(f"{args.scenario}: {env!r}; {distributed.describe()}; methods "
                   f"{','.join(args.methods)}; {episodes} episodes, horizon {horizon}")
    run_kw = dict(episodes=episodes, horizon=horizon, theta=args.theta, tau=args.tau,
                  band=args.band, random_ties=args.ties == "random", beta=args.beta,
                  max_batch=max_batch, cache_dir=os.path.join(args.out, "chunks"))
    chunks_done = [0]

    def on_chunk(label):
        def cb(done, total, seconds, steps):
            progress.chunk(label, done, total, seconds, steps)
            chunks_done[0] += 1
            if after_chunk is not None:
                after_chunk(chunks_done[0])
        return cb

    arrays = {}
    study = (_parameter_study(args, env, sizes, run_kw, progress, on_chunk, arrays)
             if args.params == "study" else {})
    chosen = _chosen_settings(args, study)
    compare = _comparison(args, env, sizes, chosen, run_kw, progress, on_chunk, arrays)
    summary = {
        "scenario": args.scenario, "world": repr(env),
        "optimal_steps": env.optimal_steps_by_name(),
        "arguments": {k: v for k, v in vars(args).items() if k != "argv"},
        "sizes": {"seeds": sizes["seeds"], "eval_seeds": sizes["eval_seeds"],
                  "episodes": episodes, "horizon": horizon, "grid": sizes["grid"],
                  "max_batch": max_batch},
        "seeds": {"study_base_seed": args.seed, "comparison_base_seed": args.seed + 1,
                  "agent_seed_rule": "base * 1000003 + index (mod 2**32), see jaxim.sweep"},
        "selection": {"criterion": criterion(args.select).name,
                      "formula": criterion(args.select).formula},
        "parameter_study": {m: {k: v for k, v in d.items() if not k.startswith("_")}
                            for m, d in study.items()},
        "chosen_settings": chosen,
        "final_performance": {m: final_performance(compare[m], env, episodes)
                              for m in args.methods},
        "versions": versions(),
        "provenance": provenance(getattr(args, "argv", None)),
        "devices": len(devices),
        "processes": distributed.process_count(),
        "seconds": None,
    }
    if not io.is_main_process():
        progress.stage("done; process 0 writes the results")
        return summary
    _write_outputs(args, env, summary, arrays, study, compare, chosen, t_start)
    if not getattr(args, "quiet", False):
        print(format_table(summary))
    return summary
