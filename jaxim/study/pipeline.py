"""The study's folder and files: the lock on ``--out``, the memory check, and
:func:`write_study`, which turns a :class:`~jaxim.study.experiment.StudyResult` into
``arrays.npz``, the CSVs, the figures and ``summary.json``. :func:`run` is the command line's
whole study: parsed arguments -> :class:`~jaxim.study.spec.StudySpec` ->
:func:`~jaxim.study.experiment.run_study` -> :func:`write_study`."""

from __future__ import annotations

import contextlib
import dataclasses
import math
import os
import sys
import time
import warnings

import jax
import numpy as np
from jax.experimental import multihost_utils

from .. import budget, engine, io, sweep
from ..engine.spec import state_bytes, step_cost
from .experiment import StudyResult, run_study
from .folder import StudyError, clean_leftovers, remove_own_outputs, write_manifest
from .outputs import json_default, write_files
from .clock import StudyClock, record_path
from .progress import Progress, compile_seconds, seconds_text
from .spec import StudySpec
from .summary import format_stages, format_table, summary_of


# ----------------------------------------------------------------------------- the estimates
def _stages(spec: StudySpec):
    """``(engine config, agents)`` of every run the study makes, for the estimates."""
    common = dict(episodes=spec.sizes.episodes, horizon=spec.sizes.horizon, theta=spec.theta,
                  tau=spec.tau, band=spec.band)
    runs = []
    if spec.settings == "study":
        for m in spec.methods:
            grid = spec.grid(m)
            runs.append((engine.Config(method=engine.METHODS[m], return_q=False, **common),
                         int(np.prod([len(v) for v in grid.values()])) * spec.sizes.seeds))
    runs += [(engine.Config(method=engine.METHODS[m], return_q=True, **common),
              spec.sizes.eval_seeds) for m in spec.methods]
    for cfg, _ in runs:  # the sizes as the engine holds them (int32 counts, float32 tau)
        try:
            engine.validate_config(cfg)
        except ValueError as e:
            raise StudyError(str(e)) from None
    return runs


def study_clock(spec: StudySpec, runs=None) -> StudyClock:
    """The :class:`~jaxim.study.clock.StudyClock` of ``spec``'s stages (``runs``: its
    :func:`_stages`), reading and keeping the record beside the compile cache."""
    runs = _stages(spec) if runs is None else runs
    names = ([("study", m) for m in spec.methods] if spec.settings == "study" else []) \
        + [("compare", m) for m in spec.methods]
    clock = StudyClock([], record_path(), len(engine.default_devices()))
    clock.stages = [(clock.key(spec, st, m), f"{st} {m}", n)
                    for (st, m), (_, n) in zip(names, runs)]
    return clock


#: The pilot's share of a stage's episodes (the queue order's pilot, docs/design.md §4.2).
PILOT_FRACTION = 0.1


def _known_calls(spec: StudySpec, max_batch: int):
    """``(stage, method, cfg, unique params)`` of every stage whose agents are known before the
    study runs: each parameter study, and with the thesis's settings each comparison; built
    as :func:`jaxim.sweep.run_grid` builds them (its alpha = 0 copies left out)."""
    kw = spec.run_kwargs(max_batch)
    common = {k: kw[k] for k in ("episodes", "horizon", "theta", "tau", "band", "random_ties")}
    calls = []
    for m in spec.methods:
        if spec.settings == "study":
            g, seeds, seed, c, stage = spec.grid(m), spec.sizes.seeds, spec.seed, None, "study"
        else:
            s = spec.published(m)
            g = dict(epsilon=[s.epsilon], alpha=[s.alpha], gamma=[s.gamma])
            seeds, seed, c, stage = spec.sizes.eval_seeds, spec.seed + 1, [spec.c], "compare"
        cfg = engine.Config(method=engine.resolve_method(m), return_q=False, **common)
        params, _ = sweep.grid_params(g["epsilon"], g["alpha"], g["gamma"], seeds, seed, c,
                                      spec.beta, cfg.precision)
        calls.append((stage, m, cfg, sweep._dedupe(params)[0]))
    return calls


def _pilot_call(world, cfg, unique, devices, max_batch: int) -> dict:
    """Time one stage's pilot in the stage's own loop (so its compile is the stage's): one
    agent of every setting for :data:`PILOT_FRACTION` of the episodes (each agent's predicted
    steps, :func:`jaxim.budget.predicted_steps`, and the seconds of a loop iteration while
    few lanes are busy), then the stage's first call's agents for one episode and for two
    (the seconds of an agent-step in a busy pool, apart from what a call costs beside its
    steps: the difference of the two over the difference of their steps)."""
    n, d = len(unique.seed), len(devices)
    shape = sweep._loop_shape(n, cfg, d, max_batch)
    first, inverse = engine.settings_of(unique)
    first = first[:shape[0] * d]  # the settings a loop of this shape holds at once
    pilot = engine.Params(*(np.asarray(p)[first] for p in unique))
    pcfg = dataclasses.replace(cfg, episodes=max(1, math.ceil(PILOT_FRACTION * cfg.episodes)))
    t0 = time.perf_counter()
    res = engine.run_chunk(world, pcfg, pilot, np.arange(len(first)), devices, *shape)
    t1 = time.perf_counter()
    busy, timed = min(n, max_batch), []
    for episodes in (1, 2):  # two points: a call's fixed cost apart from its steps' cost
        t = time.perf_counter()
        one = engine.run_chunk(world, dataclasses.replace(cfg, episodes=episodes), unique,
                               np.arange(busy), devices, *shape)
        t2 = time.perf_counter()
        timed.append((t2 - t - compile_seconds(t, t2), int(one.steps.sum())))
    compiled = compile_seconds(t0, t2)
    pred = budget.predicted_steps(res.steps, cfg.episodes)  # per piloted setting
    each = np.where(inverse < len(pred), pred[np.minimum(inverse, len(pred) - 1)], pred.mean())
    pilot_s = max(t1 - t0 - compile_seconds(t0, t1), 1e-9)
    per_iteration = pilot_s / max(int(res.steps.sum(axis=1).max()), 1)
    (s1, n1), (s2, n2) = timed
    per_step = max(s2 - s1, 0.0) / (n2 - n1) if n2 > n1 and s2 > s1 else max(s2, 1e-9) / max(n2, 1)
    fixed = max(s1 - n1 * per_step, 0.0)  # what a call costs beside its steps
    return dict(agents=len(first) + busy, seconds=t2 - t0, compile=compiled,
                steps=float(each.sum()), longest=float(each.max()), per_agent=float(each.mean()),
                per_step=per_step, per_iteration=per_iteration, fixed=fixed,
                calls=-(-n // max_batch))


def pilot_study(spec: StudySpec, clock: StudyClock, max_batch: int, progress: Progress) -> dict:
    """Predict the seconds of every stage of ``spec`` not on record in ``clock`` from a pilot
    (:func:`_pilot_call`) of each stage whose agents are known up front, into ``clock.pilot``;
    a comparison that follows a parameter study takes its method's pilot (its setting is chosen
    later). Returns ``{"agents", "seconds", "compile"}`` of the pilots (zeros where none ran)."""
    devices = engine.default_devices()
    compile_seconds(0.0)  # listening from here on
    done = dict(agents=0, seconds=0.0, compile=0.0)
    want = {k for k, _, _ in clock.stages if k not in clock.record}
    by_method = {}
    calls = [c for c in _known_calls(spec, max_batch)
             if {clock.key(spec, c[0], c[1]), clock.key(spec, "compare", c[1])} & want]
    with progress.loops_as_stages():  # the loops compiled as the stages' own
        for i, (stage, m, cfg, unique) in enumerate(calls, 1):
            p = by_method[m] = _pilot_call(spec.world, cfg, unique, devices, max_batch)
            clock.compiled[clock.key(spec, stage, m)] = p["compile"]  # the stage's compile
            for k in ("agents", "seconds", "compile"):
                done[k] += p[k]
            if progress.tty and i < len(calls):  # the pilots' own ETA, at their pace so far
                progress.line(f"   pilot: {i} of {len(calls)} stages timed, "
                              f"{seconds_text(done['seconds'])}, ETA "
                              f"{seconds_text(done['seconds'] / i * (len(calls) - i))}",
                              final=False)
    for key, label, agents in clock.stages:
        stage, m = label.split(" ", 1)
        p = by_method.get(m)
        if key not in want or p is None:
            continue
        steps, longest = (p["steps"], p["longest"]) if stage == "study" \
            or spec.settings != "study" else (p["per_agent"] * agents, p["per_agent"])
        calls = p["calls"] if stage == "study" or spec.settings != "study" else 1
        clock.pilot[key] = calls * p["fixed"] + budget.stage_seconds(
            steps, longest, p["per_step"], p["per_iteration"])
    return done


def estimate_text(expected: float | None, piloted: dict | None, recorded: bool,
                  bound: str) -> str:
    """The study's estimate line: what it is based on, then the upper bound ``bound``."""
    if expected is None:
        return f"estimate: {bound}; no earlier run of these stages on record"
    if not piloted or not piloted["agents"]:
        return (f"estimate: about {seconds_text(expected)} by the last run of these stages on "
                f"this machine (their seconds, scaled to their agents); {bound}")
    return (f"estimate: from a pilot of {piloted['agents']:,} agents: about "
            f"{seconds_text(expected)} to go (the pilot took {seconds_text(piloted['seconds'])}, "
            f"{seconds_text(piloted['compile'])} of it compiling the stages' loops"
            + ("; stages on record by their last run" if recorded else "") + f"); {bound}")


def check_memory(spec: StudySpec, max_batch: int, available: int | None = None) -> int:
    """Raise :class:`StudyError` if the study's results (all stages, kept to the end) and one
    call's working set would not fit in ``available`` memory (default: MemAvailable); returns
    the most agent-steps the study can take."""
    runs = _stages(spec)
    results = sum(budget.need(spec.world, cfg, n, max_batch)[0] for cfg, n in runs)
    working = max(budget.need(spec.world, cfg, n, max_batch, state_bytes(spec.world, cfg))[1]
                  for cfg, n in runs)
    try:
        budget.check(results, working, f"this study ({sum(n for _, n in runs):,} agents x "
                     f"{spec.sizes.episodes:,} episodes)", available,
                     fixes="Run fewer --seeds, --eval-seeds or --grid values, or fewer "
                           "--episodes, to shrink the results; a smaller --max-batch shrinks "
                           "the per-call working set")
    except MemoryError as e:
        raise StudyError(str(e)) from None
    return sum(budget.max_agent_steps(cfg, n) for cfg, n in runs)


# ----------------------------------------------------------------------------- the folder
@contextlib.contextmanager
def _locked(out: str, main: bool):
    """Process 0 holds ``out``'s lock while the study runs; with several processes its success
    is broadcast, so all stop together if it fails."""
    lock = io.FolderLock(out, command=" ".join(sys.argv))
    err = None
    if main:
        try:
            lock.__enter__()
        except io.FolderLocked as e:
            err = e
    if jax.process_count() > 1:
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


@contextlib.contextmanager
def study_folder(out: str, *, force: bool = False, strict: bool = False):
    """Hold ``out`` for a study: its lock (:class:`jaxim.io.FolderLocked` if another study
    holds it), with ``force`` the earlier study's own files removed, and ``out/chunks`` made;
    yields that chunk folder. ``strict``: a chunk that does not verify stops the study, left as
    it is. A study that fails before its first chunk leaves no empty ``chunks/`` behind."""
    main = io.is_main_process()  # only process 0 writes files
    chunks = os.path.join(out, "chunks")
    made = not os.path.isdir(chunks)
    with _locked(out, main), warnings.catch_warnings():
        if strict:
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
                clean_leftovers(out)  # a killed study's temporaries; the lock is ours
            if force and main:
                remove_own_outputs(out)
            os.makedirs(chunks, exist_ok=True)
            yield chunks
        except BaseException:
            if made and main and os.path.isdir(chunks) and not os.listdir(chunks):
                os.rmdir(chunks)
            raise


# ----------------------------------------------------------------------------- the files
def write_study(result: StudyResult, out: str, *, arguments: dict | None = None, argv=None,
                figures: bool = True, lock: bool = True) -> dict:
    """Write ``result`` into ``out`` (process 0 only; the others return the summary): the
    arrays, the CSVs, the figures, then ``summary.json`` (its presence marks a finished
    study); returns the summary. ``arguments``: what ``summary.json`` records to replay the
    study (``--config``); ``lock=False`` when the caller holds ``out`` already
    (:func:`study_folder`)."""
    t_start = time.perf_counter()
    summary = summary_of(result, arguments, argv)
    if not io.is_main_process():
        return summary
    with study_folder(out) if lock else contextlib.nullcontext():
        paths, names = write_files(result, out, figures)
        if figures:
            summary["figures"] = names
        summary["seconds"] = result.seconds + (time.perf_counter() - t_start)
        text = io.strict_json(summary, indent=2, default=json_default)
        write_manifest(out, [os.path.relpath(p, out).replace(os.sep, "/") for p in paths],
                       pending={"summary.json": text})  # before the summary, which marks the end
        paths.append(os.path.join(out, "summary.json"))
        io.atomic_text(paths[-1], text)
        # every file of the study is written: ``paths`` lists them all
    return summary


def run(args, progress: Progress | None = None, after_chunk=None) -> dict:
    """The study of parsed (and checked) ``args``; returns the summary dict. ``after_chunk(n)``
    is called after the n-th finished chunk (a test uses it to simulate a kill).

    Before any work: the sizes are resolved (explicit flags win over ``--quick``), the memory
    the study needs is checked (:class:`StudyError` if it would not fit), and ``--out`` is
    locked for the study's lifetime (:class:`jaxim.io.FolderLocked` if another study holds it)."""
    quiet = getattr(args, "quiet", False)
    progress = progress or Progress(quiet=quiet)
    spec, notes = StudySpec.from_args(args)
    args.scenario = spec.name  # recorded in summary.json's arguments under this label
    for note in notes:
        progress.stage(note)
    runs = _stages(spec)
    max_batch = spec.max_batch or budget.default_max_batch(
        spec.world, spec.sizes.episodes, max(state_bytes(spec.world, cfg) for cfg, _ in runs))
    steps = check_memory(spec, max_batch)
    cost = max(step_cost(spec.world, cfg) for cfg, _ in runs)
    clock = progress.clock = study_clock(spec, runs)
    bound = budget.describe_steps(steps, cost)
    # A first run's pilot runs with --out locked and checked (a second study into it, a forged
    # manifest or another study's --resume stops before any compile), and in one process only:
    # each process's record can differ, and the pilot's calls are no collective.
    pilot = clock.estimate() is None and not quiet and jax.process_count() == 1
    progress.stage(f"estimate: {bound}; a pilot of each stage not on record times it next"
                   if pilot else estimate_text(clock.estimate(), None, bool(clock.record), bound))
    with study_folder(args.out, force=args.force, strict=args.strict) as chunks:
        if pilot:
            progress.stage("estimate: timing a pilot of each stage not on record (one agent "
                           "of every setting for a tenth of the episodes, then its first call "
                           "for one episode and for two; it compiles the loops the stages run)")
            piloted = pilot_study(spec, clock, max_batch, progress)
            progress.stage(estimate_text(clock.estimate(), piloted, bool(clock.record), bound))
        result = run_study(spec, progress=progress, cache_dir=chunks, after_chunk=after_chunk)
        clock.save()
        summary = write_study(result, args.out, lock=False, figures=not args.no_figures,
                              arguments={k: v for k, v in vars(args).items() if k != "argv"},
                              argv=getattr(args, "argv", None))
    if not io.is_main_process():
        progress.stage("done; process 0 writes the results")
    elif not quiet:
        print(format_table(summary))
        print(format_stages(summary["stages"]))
    return summary
