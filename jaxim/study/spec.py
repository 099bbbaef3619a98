"""What an experiment is, as types: its :class:`Sizes` and its :class:`StudySpec`.

The study's command line and the report both build a :class:`StudySpec` and hand it to
:func:`jaxim.study.experiment.run_study`; nothing below this point sees an argparse object.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

from .. import thesis
from ..setting import Setting
from .select import criterion
from .world import resolve_world

#: Where the compared settings come from: the parameter study's best, or the thesis's.
SETTINGS_SOURCES = ("study", "thesis")


def engine_methods() -> dict:
    """The engine's methods by name (:data:`jaxim.engine.METHODS`)."""
    # lazy: python -m jaxim.reproduce --help imports this module and stays free of JAX
    # (jaxim.engine imports jax: ~0.8 s, python -X importtime -c "import jaxim.engine")
    from ..engine import METHODS

    return METHODS


def scheduled_epsilon(method: str) -> bool:
    """Whether ``method``'s epsilon follows TDE's schedule (so a given epsilon means nothing)."""
    return engine_methods()[method].schedule == "tde"


def method_grid(grid: dict, method: str) -> dict:
    """The grid ``method`` is studied on: ``grid``, except that a method whose epsilon follows
    TDE's schedule has one epsilon, the schedule's start."""
    out = {k: list(v) for k, v in grid.items()}
    if scheduled_epsilon(method):
        out["epsilon"] = [thesis.TDE_EPSILON0]
    return out


@dataclass(frozen=True)
class Sizes:
    """How big an experiment is: ``seeds`` per setting of the parameter study, ``eval_seeds``
    per method in the comparison, ``episodes`` per run, the ``horizon`` of an episode, and the
    parameter study's ``grid`` (``{"epsilon": [...], "alpha": [...], "gamma": [...]}``)."""

    seeds: int
    eval_seeds: int
    episodes: int
    horizon: int
    grid: dict = field(default_factory=thesis.study_grid)

    @classmethod
    def thesis(cls, world: str | None = None, episodes: int | None = None) -> "Sizes":
        """The thesis's sizes for ``world`` (its episodes and comparison seeds; a world the
        thesis does not have: ``episodes`` and the default comparison seeds)."""
        if episodes is None:
            if world not in thesis.EPISODES:
                raise ValueError(f"the thesis gives no episodes for world {world!r}; pass "
                                 f"episodes=..., or one of {', '.join(thesis.EPISODES)}")
            episodes = thesis.scenario(world).episodes
        return cls(seeds=thesis.STUDY_SEEDS,
                   eval_seeds=thesis.EVAL_SEEDS.get(world, thesis.DEFAULT_EVAL_SEEDS),
                   episodes=int(episodes), horizon=thesis.HORIZON, grid=thesis.study_grid())

    @classmethod
    def quick(cls) -> "Sizes":
        """Tiny sizes for smoke runs (their numbers mean nothing)."""
        return cls(seeds=2, eval_seeds=3, episodes=8, horizon=150,
                   grid=dict(epsilon=[0.01, 0.1], alpha=[0.5, 1.0], gamma=[0.5, 1.0]))

    def replace(self, **changes) -> "Sizes":
        """A copy with ``changes``; a partial ``grid`` updates only the axes it names."""
        if "grid" in changes:
            changes["grid"] = {**self.grid, **changes["grid"]}
        return dataclasses.replace(self, **changes)

    def as_dict(self) -> dict:
        return {"seeds": self.seeds, "eval_seeds": self.eval_seeds, "episodes": self.episodes,
                "horizon": self.horizon, "grid": {k: list(v) for k, v in self.grid.items()}}


def quick_text() -> str:
    """``--quick``'s sizes in words (its help and its note when run say them)."""
    q = Sizes.quick()
    return (f"{q.seeds} seeds, {q.eval_seeds} eval seeds, {q.episodes} episodes, horizon "
            f"{q.horizon}, grid " + "; ".join(f"{k}=" + ",".join(f"{v:g}" for v in vals)
                                              for k, vals in q.grid.items()))


def resolve_sizes(args, episodes: int, eval_seeds: int) -> tuple[dict, list[str]]:
    """The run's sizes as a dict (see :meth:`Sizes.as_dict`) from the thesis's defaults
    (``episodes`` and ``eval_seeds``: the world's), ``--quick``'s, and the explicit flags,
    which win over both; and notes naming the explicit flags that override ``--quick``."""
    sizes, notes = sizes_from_args(args, episodes, eval_seeds)
    return sizes.as_dict(), notes


def sizes_from_args(args, episodes: int, eval_seeds: int) -> tuple[Sizes, list[str]]:
    """:func:`resolve_sizes` as a :class:`Sizes`."""
    explicit = {"seeds": args.seeds, "eval_seeds": args.eval_seeds, "episodes": args.episodes,
                "horizon": args.horizon}
    sizes = dataclasses.replace(Sizes.thesis(episodes=episodes), eval_seeds=eval_seeds)
    notes = []
    if args.quick:
        sizes = Sizes.quick()
        notes.append(f"--quick: {quick_text()}")
        given = [k for k, v in explicit.items() if v is not None] + (["grid"] if args.grid else [])
        if given:
            notes.append("--quick with explicit " + ", ".join("--" + k.replace("_", "-")
                                                              for k in given)
                         + ": the explicit values win")
    sizes = sizes.replace(**{k: v for k, v in explicit.items() if v is not None})
    if args.grid:
        sizes = sizes.replace(grid=args.grid)
    return sizes, notes


@dataclass(frozen=True)
class StudySpec:
    """One study: the ``world`` (a GridWorld) called ``name``, the ``methods``, the ``sizes``,
    the selection ``criterion`` (:data:`jaxim.study.select.CRITERIA`), the intrinsic and
    schedule constants (``c``, ``theta``, ``tau``, ``band``, ``beta``, ``ties``), the base
    ``seed`` (the comparison runs at ``seed + 1``), where the compared settings come from
    (``settings``: ``"study"`` or ``"thesis"``), and the most agents per compiled call
    (``max_batch``, None: by memory, :func:`jaxim.budget.default_max_batch`)."""

    world: object
    name: str
    methods: tuple
    sizes: Sizes
    criterion: str | None = None
    c: float = thesis.C
    theta: int = thesis.THETA
    tau: float = thesis.TDE_TAU
    band: float = 0.0
    beta: float = 0.1
    ties: str = "random"
    seed: int = 0
    settings: str = "study"
    max_batch: int | None = None

    def __post_init__(self):
        METHODS = engine_methods()
        object.__setattr__(self, "methods", tuple(self.methods))
        unknown = [m for m in self.methods if m not in METHODS]
        if not self.methods or unknown:
            raise ValueError(f"methods must name at least one of {', '.join(METHODS)}; got "
                             f"{list(self.methods)!r}")
        if self.settings not in SETTINGS_SOURCES:
            raise ValueError(f"settings must be one of {', '.join(SETTINGS_SOURCES)}, got "
                             f"{self.settings!r}")
        if self.ties not in ("random", "first"):
            raise ValueError(f"ties must be 'random' or 'first', got {self.ties!r}")
        if not isinstance(self.sizes, Sizes):
            raise TypeError(f"sizes must be a jaxim.study.Sizes, got {self.sizes!r}")
        criterion(self.criterion)  # names the allowed ones if unknown

    @classmethod
    def from_args(cls, args) -> tuple["StudySpec", list[str]]:
        """The spec of parsed study arguments (already checked by the CLI), and the notes on
        sizes to print."""
        env, name, episodes = resolve_world(args)
        sizes, notes = sizes_from_args(
            args, episodes=episodes,
            eval_seeds=thesis.EVAL_SEEDS.get(name, thesis.DEFAULT_EVAL_SEEDS))
        return cls(world=env, name=name, methods=tuple(args.methods), sizes=sizes,
                   criterion=args.select, c=args.c, theta=args.theta, tau=args.tau,
                   band=args.band, beta=args.beta, ties=args.ties, seed=args.seed,
                   settings=args.params, max_batch=args.max_batch), notes

    def grid(self, method: str) -> dict:
        """The grid ``method`` is studied on (:func:`method_grid`)."""
        return method_grid(self.sizes.grid, method)

    def published(self, method: str) -> Setting:
        """The thesis's setting of ``method`` in this world."""
        return Setting.of(thesis.published_setting(self.name, method))

    def run_kwargs(self, max_batch: int) -> dict:
        """The keywords every :func:`jaxim.sweep.run_grid` call of this study shares."""
        return dict(episodes=self.sizes.episodes, horizon=self.sizes.horizon, theta=self.theta,
                    tau=self.tau, band=self.band, random_ties=self.ties == "random",
                    beta=self.beta, max_batch=max_batch)
