"""Running the report's experiments: the memoising :class:`Runner` and the settings it compares.

Every comparison run uses the same base seed (:data:`COMPARISON_SEED`), so seed index i gets the
same random stream for every method, setting and c (the sweep's common random numbers): the
rules can pair runs by seed. The parameter study uses base seed 0, disjoint from the runs it
selects settings for.
"""

from __future__ import annotations

import os
import sys
import time
import types

import numpy as np

from .. import envs, io, thesis
from ..budget import default_max_batch
from ..study.layouts import make_layout
from ..study.select import criterion
from ..study.spec import StudySpec


def _running() -> types.SimpleNamespace:
    """The modules that run the report's grids: ``variants`` (the worlds' other layouts),
    ``sweep``, the study's ``experiment`` and ``progress``."""
    # lazy: python -m jaxim.reproduce's start and value checks import this module and stay free
    # of JAX, which these import at their top (importing jax costs ~0.8 s, -X importtime; the
    # relocating world's mechanic, read by envs.variants, imports it too)
    from .. import sweep
    from ..envs import variants  # lazy: as above
    from ..study import clock, experiment, progress  # lazy: as above

    return types.SimpleNamespace(variants=variants, sweep=sweep, experiment=experiment,
                                 progress=progress, clock=clock)


#: Base seed of every comparison run (paired across methods and settings).
COMPARISON_SEED = 1
#: Base seed of the parameter study that chooses the "study" settings.
STUDY_SEED = 0

#: Where the compared settings come from; "same" runs every method at one setting (SARSA's
#: published one) for the claims about a method rather than its tuning.
SOURCES = ("thesis", "study", "same")
SOURCE_LABEL = {"thesis": "thesis parameters", "study": "study-best parameters",
                "same": "same parameters (SARSA's thesis setting)"}


class Runner:
    """Runs (and memoises) every batch at ``sizes`` (a :class:`~jaxim.reproduce.sizes.ReportSizes`:
    each world's episodes, horizon and comparison seeds), with progress lines and time
    accounting, in ``precision`` (the engine's float type of every run that names none:
    float64, the precision of record; float32 is the robustness check's)."""

    def __init__(self, sizes, cache_dir=None, quiet=False, precision="float64"):
        self.sizes = sizes
        self.precision = precision
        self.cache_dir = cache_dir
        self.quiet = quiet
        self.memo = {}
        self.t0 = time.perf_counter()
        self.agent_steps = 0
        self.envs = {}
        self.batches = 0
        self.reused = 0  # batches whose every chunk came from --cache-dir
        self.studies = {}  # scenario -> the StudyResult of the parameter study run here
        self.clock = _running().clock.ReportClock(f"report/{sizes.text()}")  # the whole report's ETA

    def log(self, text):
        if not self.quiet:
            print(f"[{time.perf_counter() - self.t0:7.1f} s] {text}", file=sys.stderr, flush=True)

    def env(self, scenario, **kw):
        """The world ``scenario`` with keyword overrides; ``variant``: another reconstruction of
        its layout (jaxim.envs.variants); ``layout``: a layout text sampled from the thesis's
        sentences (jaxim.study.layouts)."""
        key = (scenario, tuple(sorted(kw.items())))
        if key not in self.envs:
            variant, layout = kw.pop("variant", None), kw.pop("layout", None)
            self.envs[key] = (make_layout(scenario, layout, **kw) if layout is not None
                              else envs.make(scenario, **kw) if variant is None
                              else _running().variants.make_variant(scenario, variant, **kw))
        return self.envs[key]

    def grid(self, scenario, method, epsilon, alpha, gamma, seeds, *, c=None,
             seed=COMPARISON_SEED, horizon=None, env_kw=None, td=None, beta=0.1, label="",
             **cfg):
        """:func:`jaxim.sweep.run_grid` of one world and method, memoised on every argument
        (``precision``, the engine's float type, the runner's when not given)."""
        env_kw = env_kw or {}
        episodes = self.sizes.of(scenario).episodes
        horizon = horizon or self.sizes.of(scenario).horizon
        cfg["precision"] = cfg.get("precision", self.precision)
        key = (scenario, tuple(sorted(env_kw.items())), method, td, tuple(epsilon), tuple(alpha),
               tuple(gamma), None if c is None else tuple(c), beta, seeds, seed, horizon,
               tuple(sorted(cfg.items())))
        if key in self.memo:
            return self.memo[key]
        env = self.env(scenario, **env_kw)
        t = time.perf_counter()
        cache, before = None, 0
        if self.cache_dir:
            cache = os.path.join(self.cache_dir, scenario)
            os.makedirs(cache, exist_ok=True)
            before = len(os.listdir(cache))
        sweep = _running().sweep
        g = sweep.run_grid(env, method, epsilon=list(epsilon), alpha=list(alpha),
                           gamma=list(gamma), c=None if c is None else list(c), seeds=seeds,
                           episodes=episodes, horizon=horizon, seed=seed, beta=beta, td=td,
                           max_batch=default_max_batch(env, episodes), cache_dir=cache,
                           return_q=False, **cfg)
        self.agent_steps += g.agent_steps
        self.batches += 1
        if cache is not None and len(os.listdir(cache)) == before:
            self.reused += 1
        self.log(f"{scenario} {method}{'/' + td if td else ''} {label}: "
                 f"{int(np.prod(g.shape))} agents, {g.agent_steps / 1e6:.1f} M steps, "
                 f"{time.perf_counter() - t:.1f} s{self.clock.after_batch()}")
        self.memo[key] = g
        return g

    def seeds_for(self, scenario) -> int:
        """Comparison seeds of a world (the market has its own count, as Fig 4.5)."""
        return self.sizes.of(scenario).eval_seeds

    def one(self, scenario, method, setting, seeds=None, *, c=thesis.C, **kw):
        """Results of one setting ``(epsilon, alpha, gamma, ...)`` over ``seeds`` comparison
        seeds (TDE's epsilon is its schedule's start, jaxim.thesis.TDE_EPSILON0)."""
        seeds = self.seeds_for(scenario) if seeds is None else seeds
        e, a, g = _running().experiment.one_setting(method, setting)
        return self.grid(scenario, method, [e], [a], [g], seeds, c=[c], **kw).results


def same_settings(scenario) -> dict:
    """Every method at SARSA's published setting of ``scenario`` (TDE: its schedule)."""
    s = thesis.published_setting(scenario, "sarsa")
    return {m: (*s[:3], "SARSA's thesis setting") for m in thesis.scenario(scenario).methods}


def _number_in_unit(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and 0 <= v <= 1


def read_study_summary(args, scen):
    """``(summary, path)`` of ``RESULTS/<scen>/summary.json`` with ``--use-study-results``
    (``(None, path)`` without the flag or the file), read through the one safe reader and
    checked to be a parameter study of the world ``scen`` whose chosen settings are numbers in
    [0, 1]; ValueError (one line, naming the file) for anything else."""
    folder = os.path.join(args.results_dir, scen)
    path = os.path.join(folder, "summary.json")
    if not (args.use_study_results and os.path.lexists(path)):
        return None, path
    try:
        summary = io.load_json(path, 64 << 20, "--use-study-results", within=folder)
    except io.FileCheckError as e:
        raise ValueError(str(e)) from None
    recorded = summary.get("arguments")
    if summary.get("scenario") != scen or not isinstance(recorded, dict) \
            or recorded.get("layout") is not None:
        raise ValueError(f"{path}: is the summary of a study of "
                         f"{summary.get('scenario')!r}, not of the thesis's {scen!r} world; "
                         f"put that study's folder under {args.results_dir}/{scen}/")
    if recorded.get("params", "study") != "study":
        raise ValueError(f"{path}: that study compared the thesis's settings (--params "
                         f"{recorded.get('params')}), it chose none; run it without --params")
    chosen, sizes = summary.get("chosen_settings", {}), summary.get("sizes", {})
    if not isinstance(chosen, dict) or not isinstance(sizes, dict):
        raise ValueError(f"{path}: chosen_settings and sizes must be JSON objects")
    for m in thesis.scenario(scen).methods:
        s = chosen.get(m)
        if s is None:
            continue
        if not isinstance(s, dict) or not all(_number_in_unit(s.get(k))
                                              for k in ("epsilon", "alpha", "gamma")):
            raise ValueError(f"{path}: chosen_settings.{m} must hold epsilon, alpha and gamma "
                             f"as numbers in [0, 1], got {str(s)[:120]}")
    return summary, path


def _load_summary(args, scen):
    return read_study_summary(args, scen)


def _study_run(runner, sizes, scen, methods):
    """Stages (a) and (b) of :func:`jaxim.study.run_study` for ``methods`` on ``scen`` at the
    report's study sizes, each grid run (and memoised, and accounted) by ``runner.grid``."""
    def run_grid(env, method, *, epsilon, alpha, gamma, seeds, seed, c, horizon, beta, theta,
                 tau, band, random_ties, **_):
        return runner.grid(scen, method, epsilon, alpha, gamma, seeds, c=c, seed=seed,
                           horizon=horizon, beta=beta, theta=theta, tau=tau, band=band,
                           random_ties=random_ties, label="parameter study")

    spec = StudySpec(world=runner.env(scen), name=scen, methods=tuple(methods),
                     sizes=sizes.study(scen), seed=STUDY_SEED)
    running = _running()
    return running.experiment.run_study(spec, progress=running.progress.Progress(quiet=True),
                                        compare=False, run_grid=run_grid)


def _traps_study_from_results(args, loaded):
    """The traps SARSA parameter study's ``(returns, axes)`` from the study's arrays.npz
    (verified by :func:`jaxim.io.read_arrays`, its shape checked against the grid the summary
    records), or None where there is none."""
    folder = os.path.join(args.results_dir, "traps")
    arrays = os.path.join(folder, "arrays.npz")
    if not (loaded and os.path.lexists(arrays)):
        return None
    got, _ = io.read_arrays(arrays, within=folder)
    if "study_sarsa_returns" not in got:
        return None
    try:
        ax = dict(loaded["parameter_study"]["sarsa"]["grid"])
        r = got["study_sarsa_returns"]
        want = tuple(len(v) for v in ax.values())
    except (KeyError, TypeError, ValueError) as e:
        raise ValueError(f"{arrays}: its summary's parameter_study.sarsa.grid is malformed "
                         f"({e!r})") from None
    if r.ndim != len(want) + 2 or r.shape[:len(want)] != want:
        raise ValueError(f"{arrays}: study_sarsa_returns is {list(r.shape)}, which does not fit "
                         f"the grid its summary records ({list(want)} settings x seeds x "
                         "episodes)")
    ax["seed"] = list(range(r.shape[-2]))
    return r, ax


def choose_settings(runner, args, sizes):
    """``settings[scenario][source][method] = (epsilon, alpha, gamma, note)`` for every source of
    :data:`SOURCES`, and the traps SARSA study's ``(returns, axes)`` (for F3c). The
    "study" settings are :func:`jaxim.study.run_study`'s chosen settings at the report's
    ``sizes.study(scenario)`` (a :class:`~jaxim.reproduce.sizes.ReportSizes`)."""
    settings, traps_study = {}, None
    for scen in thesis.SCENARIOS:
        methods = thesis.scenario(scen).methods
        settings[scen] = {"thesis": {m: thesis.published_setting(scen, m) for m in methods},
                          "study": {}, "same": same_settings(scen)}
        loaded, path = _load_summary(args, scen)
        if loaded is not None and loaded.get("world") != repr(runner.env(scen)):
            raise ValueError(f"{path}: its world is not the report's {scen!r} world (another "
                             "layout or rewards); its settings were chosen for another world")
        recorded = (loaded or {}).get("chosen_settings", {})
        for m in methods:
            if m in recorded:
                s, size = recorded[m], loaded.get("sizes", {})
                settings[scen]["study"][m] = (
                    s["epsilon"], s["alpha"], s["gamma"],
                    f"{path}: {s.get('source', '')} ({size.get('seeds', '?')} seeds, horizon "
                    f"{size.get('horizon', '?')})")
        todo = [m for m in methods if m not in recorded]
        res = _study_run(runner, sizes, scen, todo) if todo else None
        if res is not None:
            runner.studies[scen] = res
        for m in todo:
            best, top = res.chosen[m], res.ranked[m][0]
            settings[scen]["study"][m] = (best.epsilon, best.alpha, best.gamma,
                                          f"parameter study here ({criterion(None).name} "
                                          f"{top['score']:.2f}, final steps {top['steps']:.0f})")
        if scen == "traps":
            if res is not None and "sarsa" in res.grids:
                g = res.grids["sarsa"]
                traps_study = (g.returns, dict(g.axes))
            else:
                traps_study = _traps_study_from_results(args, loaded)
            if traps_study is None:
                g = _study_run(runner, sizes, scen, ["sarsa"]).grids["sarsa"]
                traps_study = (g.returns, dict(g.axes))
    return settings, traps_study
