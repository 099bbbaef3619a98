"""The report's sizes as a type: one :class:`jaxim.study.Sizes` per world, named as the study
names them (``seeds`` per setting of the parameter study, ``eval_seeds`` per method in the
comparisons, ``episodes``, ``horizon``, ``grid``), and the few counts only the report has (the
sensitivity runs' seeds, the ranged-misachievement bands, the quick report's trimming, and a
parameter-study horizon of its own)."""

from __future__ import annotations

import dataclasses
import types
from collections import Counter
from collections.abc import Mapping
from dataclasses import dataclass

from .. import thesis
from ..study.spec import Sizes

#: The worlds the report runs.
WORLDS = tuple(thesis.SCENARIOS)


def _positive(name: str, value) -> None:
    if isinstance(value, bool) or not isinstance(value, int) or value < 1:
        raise ValueError(f"{name} must be a positive integer, got {value!r}")


@dataclass(frozen=True)
class ReportSizes:
    """How big the report is: ``worlds`` (world -> :class:`Sizes`: each world's study seeds,
    comparison ``eval_seeds``, episodes, horizon and grid), the seeds of the sensitivity,
    count-bonus and two-goals c-sweep runs (``sens_seeds``), the ``bands`` of ranged
    misachievement, ``trim`` (only the first case of each sensitivity block and one layout
    variant: the quick report's fewer compiles), ``study_horizon`` (the parameter study's
    horizon; None: each world's ``horizon``, as the study's own command line runs it) and
    ``more_seeds``: a finding that is inconclusive at the comparisons' ``eval_seeds`` is judged
    again on up to ``more_seeds`` x as many (:meth:`seed_cap`; 1: never), and ``layouts``: how
    many layouts per world, sampled from the thesis's sentences, every finding is judged on
    again for the robust column (jaxim.reproduce.robustness)."""

    worlds: Mapping[str, Sizes]
    sens_seeds: int
    bands: tuple
    trim: bool = False
    study_horizon: int | None = None
    more_seeds: int = 1
    layouts: int = 20

    def __post_init__(self):
        worlds = dict(self.worlds)
        if set(worlds) != set(WORLDS):
            raise ValueError(f"worlds must name exactly {', '.join(WORLDS)}; got "
                             f"{', '.join(map(str, worlds)) or 'none'}")
        for w, s in worlds.items():
            if not isinstance(s, Sizes):
                raise TypeError(f"worlds[{w!r}] must be a jaxim.study.Sizes, got {s!r}")
            for name in ("seeds", "eval_seeds", "episodes", "horizon"):
                _positive(f"worlds[{w!r}].{name}", getattr(s, name))
        object.__setattr__(self, "worlds", types.MappingProxyType({w: worlds[w] for w in WORLDS}))
        object.__setattr__(self, "bands", tuple(float(b) for b in self.bands))
        _positive("sens_seeds", self.sens_seeds)
        if self.study_horizon is not None:
            _positive("study_horizon", self.study_horizon)
        _positive("more_seeds", self.more_seeds)
        _positive("layouts", self.layouts)
        if not isinstance(self.trim, bool):
            raise TypeError(f"trim must be True or False, got {self.trim!r}")

    @classmethod
    def thesis(cls) -> "ReportSizes":
        """The thesis's sizes in every world (:meth:`Sizes.thesis`: its episodes, comparison
        seeds, horizon and appendix grid), the sensitivity runs on as many seeds as a setting
        of the parameter study, bands 0, 2 and 5, and an inconclusive verdict judged again on
        four times the comparison seeds (200 per method, 80 on the market), and every finding
        judged again on 20 sampled layouts per world."""
        worlds = {w: Sizes.thesis(w) for w in WORLDS}
        return cls(worlds=worlds, sens_seeds=thesis.STUDY_SEEDS, bands=(0.0, 2.0, 5.0),
                   more_seeds=4, layouts=20)

    @classmethod
    def quick(cls) -> "ReportSizes":
        """Tiny sizes that only check that every section renders: :meth:`Sizes.quick` in every
        world with a one-value alpha axis (fewer compiles; in one process, such as the test
        suite, the quick report then reuses the quick study's compiled loops), 2 sensitivity
        seeds, bands 0 and 5, 2 sampled layouts, trimmed."""
        worlds = {w: Sizes.quick().replace(grid={"alpha": [0.5]}) for w in WORLDS}
        return cls(worlds=worlds, sens_seeds=2, bands=(0.0, 5.0), trim=True, layouts=2)

    def of(self, world: str) -> Sizes:
        """The sizes of ``world``: its comparisons, sensitivity and future-work runs."""
        if world not in self.worlds:
            raise ValueError(f"no sizes for world {world!r}; the report's worlds are "
                             f"{', '.join(WORLDS)}")
        return self.worlds[world]

    def seed_cap(self, world: str) -> int:
        """The most comparison seeds an inconclusive verdict on ``world`` is judged on:
        ``more_seeds`` x its ``eval_seeds``."""
        return self.more_seeds * self.of(world).eval_seeds

    def study(self, world: str) -> Sizes:
        """The sizes the parameter study of ``world`` runs at: :meth:`of`, at ``study_horizon``
        where one is set."""
        s = self.of(world)
        return s if self.study_horizon is None else s.replace(horizon=self.study_horizon)

    def replace(self, *, seeds=None, eval_seeds=None, market_eval_seeds=None, horizon=None,
                study_horizon=None, sens_seeds=None, layouts=None) -> "ReportSizes":
        """A copy with the command line's changes (None: unchanged). ``seeds``, ``eval_seeds``
        and ``horizon`` mean what they mean in :class:`Sizes` and apply to every world;
        ``market_eval_seeds`` then sets the market's ``eval_seeds`` alone."""
        per_world = {k: v for k, v in (("seeds", seeds), ("eval_seeds", eval_seeds),
                                       ("horizon", horizon)) if v is not None}
        worlds = {w: s.replace(**per_world) for w, s in self.worlds.items()}
        if market_eval_seeds is not None:
            worlds["market"] = worlds["market"].replace(eval_seeds=market_eval_seeds)
        own = {k: v for k, v in (("study_horizon", study_horizon), ("sens_seeds", sens_seeds),
                                 ("layouts", layouts)) if v is not None}
        return dataclasses.replace(self, worlds=worlds, **own)

    def common(self, name: str):
        """The value of the :class:`Sizes` field ``name`` if every world has the same, else
        None."""
        values = [getattr(s, name) for s in self.worlds.values()]
        return values[0] if all(v == values[0] for v in values) else None

    def per_world_text(self, name: str, study: bool = False) -> str:
        """The :class:`Sizes` field ``name`` (``study``: of :meth:`study`'s sizes) in words: the
        most common value, then the worlds that differ (``50 (market 20)``)."""
        values = {w: getattr(self.study(w) if study else s, name) for w, s in self.worlds.items()}
        common = Counter(values.values()).most_common(1)[0][0]
        other = [f"{w} {v}" for w, v in values.items() if v != common]
        return f"{common}" + (f" ({', '.join(other)})" if other else "")

    def text(self) -> str:
        """The sizes in words (the log line and ``--quick``'s help): the parameter study's, the
        comparisons', and the report's own counts."""
        grid = self.common("grid")
        return (f"parameter study: seeds {self.per_world_text('seeds', study=True)}, horizon "
                f"{self.per_world_text('horizon', study=True)}, grid "
                + ("per world" if grid is None else grid_text(grid))
                + f" — comparisons: eval seeds {self.per_world_text('eval_seeds')}, episodes "
                f"{self.per_world_text('episodes')}, horizon {self.per_world_text('horizon')} — "
                f"sensitivity seeds {self.sens_seeds}, bands "
                + ", ".join(f"{b:g}" for b in self.bands)
                + f", {self.layouts} sampled layouts per world"
                + (f", inconclusive verdicts again on up to {self.more_seeds}x the eval seeds"
                   if self.more_seeds > 1 else "")
                + (", one case per sensitivity block" if self.trim else ""))


def grid_text(grid: dict) -> str:
    """``epsilon=0.01,0.1; alpha=0.5; gamma=0.5,1`` (the study's ``--grid`` syntax)."""
    return "; ".join(f"{k}=" + ",".join(f"{v:g}" for v in vals) for k, vals in grid.items())
