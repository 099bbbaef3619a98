"""The experiment itself: :func:`run_study` runs a :class:`~jaxim.study.spec.StudySpec`'s
stages and returns a :class:`StudyResult`; it writes no file (:mod:`jaxim.study.pipeline` does).

Stages: (a) each method's parameter study, ranked by the criterion; (b) the setting each
method is compared at; (c) the comparison over fresh seeds (base seed + 1). Every stage's time
is accounted for (:class:`StageTiming`): compile seconds apart from run seconds, agent-steps,
lane-steps and the useful fraction of the lane pool.
"""

from __future__ import annotations

import time
from dataclasses import asdict, dataclass, field

from .. import budget, distributed, sweep
from ..setting import Setting, setting_text
from .progress import Progress
from .select import criterion, rank_settings
from .spec import StudySpec, method_grid


@dataclass(frozen=True)
class StageTiming:
    """Where one stage's time went: ``seconds`` in all, of them ``compile_seconds`` compiling
    (tracing, lowering, XLA) and ``run_seconds`` the rest; the ``agents`` it ran, its
    ``chunks`` (``reused`` of them loaded from finished chunk files), ``agent_steps`` (the
    steps run: an ``alpha = 0`` agent run once and copied to the other gammas counts once),
    ``lane_steps`` (lanes x loop iterations) and ``useful_fraction`` (their ratio); of the
    ``agents``, ``ran`` were run and ``copied`` are copies (``agents = ran + copied``)."""

    stage: str
    method: str
    agents: int
    chunks: int
    reused: int
    seconds: float
    compile_seconds: float
    run_seconds: float
    agent_steps: int
    lane_steps: int
    useful_fraction: float
    ran: int = 0
    copied: int = 0

    def as_dict(self) -> dict:
        return asdict(self)


@dataclass
class StudyResult:
    """What a study found: per method its parameter-study ``grids`` (GridResult), the
    ``ranked`` best cells (best first, :func:`jaxim.study.select.rank_settings`), the
    ``chosen`` :class:`~jaxim.setting.Setting`, the ``compare`` results (engine Results, with
    Q tables); the ``timings`` of every stage, the ``max_batch`` used and the ``seconds``;
    per ``"study/<method>"`` and ``"compare/<method>"`` the ``provenance`` its
    :func:`jaxim.sweep.run_grid` gave (world, layout, config, base seed, versions)."""

    spec: StudySpec
    max_batch: int
    grids: dict = field(default_factory=dict)
    ranked: dict = field(default_factory=dict)
    chosen: dict = field(default_factory=dict)
    compare: dict = field(default_factory=dict)
    timings: list = field(default_factory=list)
    seconds: float = 0.0
    provenance: dict = field(default_factory=dict)

    @property
    def env(self):
        return self.spec.world

    @property
    def name(self) -> str:
        return self.spec.name

    @property
    def episodes(self) -> int:
        return self.spec.sizes.episodes

    def timing(self, stage: str, method: str) -> StageTiming:
        """The timing of ``stage`` (``"study"`` or ``"compare"``) of ``method``."""
        for t in self.timings:
            if (t.stage, t.method) == (stage, method):
                return t
        raise KeyError(f"no stage {stage!r} of {method!r} ran; stages: "
                       + ", ".join(f"{t.stage} {t.method}" for t in self.timings))


def run_study(spec: StudySpec, *, progress: Progress | None = None, cache_dir: str | None = None,
              after_chunk=None, compare: bool = True, run_grid=None) -> StudyResult:
    """Run ``spec``'s stages; ``compare=False`` stops after (b) (the report compares by
    itself). ``cache_dir``: where finished chunks are kept and reused (None: nowhere).
    ``after_chunk(n)`` is called after the n-th finished chunk (a test uses it to simulate a
    kill). ``run_grid``: what runs one grid, with :func:`jaxim.sweep.run_grid`'s signature
    (the default; the report passes its memoising runner's)."""
    t_start = time.perf_counter()
    progress = progress or Progress()
    sizes = spec.sizes
    result = StudyResult(spec, spec.max_batch or budget.default_max_batch(spec.world,
                                                                         sizes.episodes))
    progress.stage(f"{spec.name}: {spec.world!r}; {distributed.describe()}; methods "
                   f"{','.join(spec.methods)}; {sizes.episodes} episodes, horizon {sizes.horizon}")
    runner = _Runner(spec, result, progress, cache_dir, after_chunk, run_grid)
    if spec.settings == "study":
        for m in spec.methods:
            _parameter_study(runner, m)
    for m in spec.methods:
        result.chosen[m] = (Setting.of(result.ranked[m][0]["setting"], "parameter study")
                            if spec.settings == "study" else spec.published(m))
    if compare:
        for m in spec.methods:
            _comparison(runner, m)
    result.seconds = time.perf_counter() - t_start
    return result


class _Runner:
    """One study's ``run_grid`` calls, each a stage with its meter."""

    def __init__(self, spec, result, progress, cache_dir, after_chunk, run_grid):
        self.spec, self.result, self.progress, self.run_grid = spec, result, progress, run_grid
        self.cache_dir, self.after_chunk, self.chunks_done = cache_dir, after_chunk, 0
        self.kw = spec.run_kwargs(result.max_batch)

    def grid(self, stage, method, agents, **kw):
        run_grid = self.run_grid or sweep.run_grid
        meter = self.progress.meter(f"{stage} {method}", agents, self.cache_dir,
                                    copied=copies(kw), max_batch=self.kw["max_batch"])

        def on_chunk(done, total, seconds, steps):
            meter.chunk(done, total, seconds, steps)
            self.chunks_done += 1
            if self.after_chunk is not None:
                self.after_chunk(self.chunks_done)

        clock = self.progress.clock
        key = None if clock is None else clock.key(self.spec, stage, method)
        expected = None if clock is None else clock.stage_seconds(key, agents)
        with self.progress.running(meter, expected, on_record=(
                clock is not None and key in clock.record),
                basis="the last run" if clock is None else clock.basis(key)):
            g = run_grid(self.spec.world, method, progress=on_chunk, cache_dir=self.cache_dir,
                         **self.kw, **kw)
        totals = meter.totals()
        if clock is not None and key in clock.compiled:  # its loop compiled in its pilot
            compiled = clock.compiled.pop(key)
            totals["seconds"] += compiled
            totals["compile_seconds"] += compiled
        timing = StageTiming(
            stage=stage, method=method, agents=agents, **totals,
            agent_steps=int(g.results.useful_steps), lane_steps=int(g.results.lane_steps),
            useful_fraction=float(g.results.useful_fraction))
        self.result.timings.append(timing)
        self.result.provenance[f"{stage}/{method}"] = {
            k: getattr(g, k, None) for k in ("world", "layout", "config", "seed", "versions")}
        if clock is not None:
            clock.finished(clock.key(self.spec, stage, method), timing.seconds, agents)
            self.progress.stage(f"study: {clock.status()}")
        return g


def copies(grid: dict) -> int:
    """How many of a grid's agents are copies, not run: an ``alpha = 0`` agent never changes
    its Q table, so it runs once per (epsilon, seed) and is copied to the other gammas
    (:func:`jaxim.sweep.run_grid`, docs/design.md §4.7)."""
    n_zero = sum(float(a) == 0.0 for a in grid["alpha"])
    return n_zero * len(grid["epsilon"]) * (len(grid["gamma"]) - 1) * grid["seeds"]


def _parameter_study(runner: _Runner, m: str) -> None:
    """Stage (a) of method ``m``: its grid, ranked by the criterion."""
    spec, progress = runner.spec, runner.progress
    grid, seeds = spec.grid(m), spec.sizes.seeds
    progress.stage(f"(a) parameter study {m}: {len(grid['epsilon'])} epsilon x "
                   f"{len(grid['alpha'])} alpha x {len(grid['gamma'])} gamma x {seeds} seeds")
    agents = len(grid["epsilon"]) * len(grid["alpha"]) * len(grid["gamma"]) * seeds
    g = runner.grid("study", m, agents, **grid, seeds=seeds, seed=spec.seed, c=None,
                    return_q=False)
    top = rank_settings(g, spec.world, spec.criterion, top=5)
    runner.result.grids[m], runner.result.ranked[m] = g, top
    crit = criterion(spec.criterion).name
    for rank, t in enumerate(top, 1):
        progress.stage(f"    {'best' if rank == 1 else f'#{rank}  '} {m}: "
                       + setting_text(t["setting"], names=True)
                       + f" ({crit} {t['score']:.3f} ± {t['score_ci95']:.3f}, n = {t['runs']}; "
                       f"steps {t['steps']:.1f})")


def _comparison(runner: _Runner, m: str) -> None:
    """Stage (c) of method ``m``: its chosen setting over fresh seeds (base seed + 1)."""
    spec, s = runner.spec, runner.result.chosen[m]
    seeds = spec.sizes.eval_seeds
    runner.progress.stage(f"(c) comparison {m}: {s.text(names=True)} x {seeds} seeds")
    g = runner.grid("compare", m, seeds, epsilon=[s.epsilon], alpha=[s.alpha], gamma=[s.gamma],
                    c=[spec.c], seeds=seeds, seed=spec.seed + 1, return_q=True)
    runner.result.compare[m] = g.results


def one_setting(method: str, setting) -> tuple:
    """``(epsilon, alpha, gamma)`` a comparison of ``method`` at ``setting`` runs with: the
    setting's, with the epsilon axis collapsed as the study collapses it
    (:func:`jaxim.study.spec.method_grid`)."""
    s = Setting.of(setting)
    g = method_grid({"epsilon": [s.epsilon], "alpha": [s.alpha], "gamma": [s.gamma]}, method)
    return g["epsilon"][0], s.alpha, s.gamma

