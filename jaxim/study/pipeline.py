"""The study's folder and files: the lock on ``--out``, the memory check, and
:func:`write_study`, which turns a :class:`~jaxim.study.experiment.StudyResult` into
``arrays.npz``, the CSVs, the figures and ``summary.json``. :func:`run` is the command line's
whole study: parsed arguments -> :class:`~jaxim.study.spec.StudySpec` ->
:func:`~jaxim.study.experiment.run_study` -> :func:`write_study`."""

from __future__ import annotations

import contextlib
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
from .progress import Progress, StudyClock, record_path, seconds_text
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
    """The :class:`~jaxim.study.progress.StudyClock` of ``spec``'s stages (``runs``: its
    :func:`_stages`), reading and keeping the record beside the compile cache."""
    runs = _stages(spec) if runs is None else runs
    names = ([("study", m) for m in spec.methods] if spec.settings == "study" else []) \
        + [("compare", m) for m in spec.methods]
    clock = StudyClock([], record_path(), len(engine.default_devices()))
    clock.stages = [(clock.key(spec, st, m), f"{st} {m}", n)
                    for (st, m), (_, n) in zip(names, runs)]
    return clock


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
    expected = clock.estimate()
    progress.stage(f"estimate: {budget.describe_steps(steps, cost)}; " + (
        f"about {seconds_text(expected)} by the last run of these stages on this machine "
        "(their seconds, scaled to their agents)" if expected is not None
        else "no earlier run of these stages on record"))
    with study_folder(args.out, force=args.force, strict=args.strict) as chunks:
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
