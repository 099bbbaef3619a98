"""A study over layouts sampled from the thesis's text: the world of a scenario rebuilt on each
of N layouts that keep every sentence the thesis gives about it (each drawn by its world
module's ``sample_layouts`` and checked by BFS, docs/design.md §2.5), with what each layout
varies (its world module's ``features``), and :func:`run_layouts`, which runs a study's methods
on every one of them (``python -m jaxim.study --scenario NAME --layouts sampled:N``).

The settings the methods are compared at stay the study's own per layout (a parameter study
per layout, as ``--params study`` runs it) or the thesis's (``--params thesis``).
"""

from __future__ import annotations

import argparse
import dataclasses
import os

from .. import envs, io
from ..envs import worlds
from .folder import StudyError
from .spec import StudySpec


#: The sampler's seed when none is given: the same N layouts for the report and the study.
LAYOUT_SEED = 0
#: The ``--layouts`` syntax.
SYNTAX = "sampled:N"


def _running() -> tuple:
    """The study's running modules: experiment, pipeline, progress."""
    # lazy: python -m jaxim.reproduce --help and the study's parser (--layouts) import this
    # module's sampler and stay free of JAX, which these modules import (jax: ~0.8 s, python -X
    # importtime -c "import jax")
    from . import experiment, pipeline, progress

    return experiment, pipeline, progress


def _module(world: str):
    by_name = {m.NAME: m for m in worlds.modules()}
    if world not in by_name:
        raise ValueError(f"no layout sampler for world {world!r}; worlds with one: "
                         f"{', '.join(by_name)}")
    return by_name[world]


@dataclasses.dataclass(frozen=True)
class SampledLayout:
    """The ``index``-th layout drawn for ``world``: its ``text`` and what it varies
    (``features``: name -> value, e.g. ``{"walls": 2, "wall 1 gap rows": "3-4", ...}``)."""

    world: str
    index: int
    text: str
    features: dict


def sample(world: str, n: int, seed: int = LAYOUT_SEED) -> list[SampledLayout]:
    """``n`` layouts of ``world`` that keep every sentence of the thesis about it, drawn by
    ``seed`` (the same seed, the same layouts), each with its features."""
    if isinstance(n, bool) or not isinstance(n, int) or n < 1:
        raise ValueError(f"the number of sampled layouts must be a positive integer, got {n!r}")
    m = _module(world)
    return [SampledLayout(world, i, t, m.features(t))
            for i, t in enumerate(m.sample_layouts(seed, n))]


def features(world: str, text: str) -> dict:
    """What the layout ``text`` of ``world`` varies (its world module's ``features``)."""
    return _module(world).features(text)


def make_layout(world: str, text: str, index: int | None = None, **overrides):
    """The thesis's world ``world`` (its rewards and options, keyword overrides as
    :func:`jaxim.make`) on the layout ``text`` (the ``index``-th sampled: named so)."""
    m = _module(world)
    name = f"{world}[sampled{'' if index is None else f' {index}'}]"
    return envs.GridWorld(text, name=name, **{**m.KWARGS, **overrides})


def parse(text: str) -> int:
    """N of ``sampled:N`` (a positive integer); ValueError naming the value otherwise."""
    head, _, count = str(text).partition(":")
    if head != "sampled" or not count.strip().isdigit() or int(count) < 1:
        raise ValueError(f"--layouts expects {SYNTAX} with N a positive integer, got {text!r}")
    return int(count)


@dataclasses.dataclass
class LayoutRun:
    """One sampled layout and the study's result on it (a
    :class:`~jaxim.study.experiment.StudyResult`)."""

    layout: SampledLayout
    result: object


def run_layouts(spec, n: int, *, world: str | None = None, seed: int = LAYOUT_SEED,
                progress=None, cache_dir: str | None = None, **overrides) -> list[LayoutRun]:
    """Run the study ``spec`` (a :class:`~jaxim.study.spec.StudySpec`) on ``n`` layouts of
    ``world`` (default ``spec.name``: one of the thesis's worlds) sampled by ``seed``: its
    methods, sizes and settings source on each layout's world; ``overrides`` go to
    :func:`make_layout` (e.g. ``relocate_every``). ``cache_dir``: chunks kept per layout under
    ``cache_dir/layout-<i>``. Returns one :class:`LayoutRun` per layout, in order."""
    run_study = _running()[0].run_study
    world = spec.name if world is None else world
    every = getattr(spec.world, "relocate_every", None)
    if every:  # the study's own period (--relocate-every) on every layout
        overrides.setdefault("relocate_every", every)
    out = []
    for lay in sample(world, n, seed):
        env = make_layout(world, lay.text, lay.index, **overrides)
        one = dataclasses.replace(spec, world=env)  # its name stays the scenario's
        cache = None if cache_dir is None else os.path.join(cache_dir, f"layout-{lay.index}")
        if cache is not None:
            os.makedirs(cache, exist_ok=True)
        out.append(LayoutRun(lay, run_study(one, progress=progress, cache_dir=cache)))
    return out


def argument(text: str) -> str:
    """The ``--layouts`` argument type: ``sampled:N`` checked where it is parsed (a clear
    one-line error otherwise), kept as written so that ``--config`` replays it."""
    try:
        return f"sampled:{parse(text)}"
    except ValueError as e:
        raise argparse.ArgumentTypeError(str(e)) from None


def run_from_args(args, progress=None) -> list:
    """``python -m jaxim.study --scenario NAME --layouts sampled:N``: the study of ``args`` on
    each of N sampled layouts, each written as a study of its own into ``--out/layout-<i>/``
    (its layout text in its summary), and ``--out/layouts.json`` listing each layout's text and
    features. Returns the summaries."""
    experiment, pipeline, meter = _running()

    n = parse(args.layouts)
    if args.scenario is None:
        raise StudyError(f"--layouts {args.layouts} samples one of the thesis's worlds: give "
                         "--scenario, not --layout")
    if args.coordinator or args.num_processes:
        raise StudyError("--layouts runs in one process; drop --coordinator/--num-processes")
    progress = progress or meter.Progress(quiet=getattr(args, "quiet", False))
    spec, notes = StudySpec.from_args(args)
    for note in notes:
        progress.stage(note)
    every = getattr(spec.world, "relocate_every", None)
    over = {"relocate_every": every} if every else {}
    arguments = {k: v for k, v in vars(args).items() if k != "argv"}
    summaries, listed = [], []
    os.makedirs(args.out, exist_ok=True)
    for lay in sample(args.scenario, n):
        out = os.path.join(args.out, f"layout-{lay.index}")
        one = dataclasses.replace(spec, world=make_layout(args.scenario, lay.text, lay.index,
                                                          **over))
        progress.stage(f"sampled layout {lay.index + 1} of {n} -> {out}")
        with pipeline.study_folder(out, force=args.force, strict=args.strict) as chunks:
            result = experiment.run_study(one, progress=progress, cache_dir=chunks)
            summaries.append(pipeline.write_study(
                result, out, lock=False, figures=not args.no_figures, arguments=arguments,
                argv=getattr(args, "argv", None)))
        listed.append({"index": lay.index, "folder": f"layout-{lay.index}", "text": lay.text,
                       "features": lay.features})
    io.atomic_text(os.path.join(args.out, "layouts.json"),
                   io.strict_json({"world": args.scenario, "seed": LAYOUT_SEED,
                                   "layouts": listed}, indent=2))
    return summaries
