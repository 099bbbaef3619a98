"""The study's and the report's clocks: each stage's seconds of the last run on this machine,
kept in :data:`RECORD` beside the compile cache, and the estimates and ETAs they give
(:class:`StudyClock` for a study's stages, :class:`ReportClock` for the report's batches).
"""

from __future__ import annotations

import hashlib
import os
import time

import jax

from .. import io
from .progress import seconds_text

#: The file, in the compile cache's folder, that keeps each stage's seconds of the last run.
RECORD = "jaxim-stage-seconds.json"
#: The most bytes the record is read to (a stage's entry is under 200 bytes).
RECORD_LIMIT = 4 << 20


def record_path() -> str | None:
    """Where the stages' seconds are kept: :data:`RECORD` in the compile cache's folder (None
    while the persistent compile cache is off)."""
    folder = jax.config.jax_compilation_cache_dir
    if not jax.config.jax_enable_compilation_cache or not folder:
        return None
    return os.path.join(folder, RECORD)


def stage_key(world, stage: str, method: str, episodes: int, horizon: int, devices: int) -> str:
    """The record's key of one stage: the world's content, the stage, the method, the sizes
    and the device count (the agent count scales the recorded seconds)."""
    digest = hashlib.sha256(repr(world.content_key).encode()).hexdigest()[:16]
    return f"{world.name}/{digest}/{stage}/{method}/E{episodes}/H{horizon}/D{devices}"


def read_record(path: str | None) -> dict:
    """The record at ``path`` (``{}`` where there is none or it does not read as one)."""
    if path is None or not os.path.lexists(path):
        return {}
    try:  # the one safe reader: size and nesting caps, no FIFO, device or link out of its folder
        data = io.load_json(path, RECORD_LIMIT, "the stage record", within=os.path.dirname(path))
    except (OSError, ValueError):  # io.FileCheckError is a ValueError: no record, no estimate
        return {}
    return {k: v for k, v in data.items() if isinstance(v, dict)
            and isinstance(v.get("seconds"), (int, float)) and isinstance(v.get("agents"), int)
            and v["agents"] > 0} if isinstance(data, dict) else {}


class StudyClock:
    """The whole study's estimate: each stage's seconds from the record (scaled by its
    agents), and after each finished stage the ETA of the rest, from the record scaled by how
    this run compares with it (or, with no record, this run's seconds per agent so far)."""

    def __init__(self, stages: list, path: str | None, devices: int = 1):
        self.stages, self.path, self.devices = stages, path, devices  # [(key, label, agents)]
        self.record = read_record(path)
        self.pilot: dict = {}  # key -> seconds a pilot predicts, where the record has none
        self.compiled: dict = {}  # key -> seconds its pilot spent compiling the stage's loop
        self.done: dict = {}  # key -> (seconds, agents)
        self.t0 = time.perf_counter()

    def key(self, spec, stage: str, method: str) -> str:
        """:func:`stage_key` of ``stage`` of ``method`` in the study ``spec``."""
        return stage_key(spec.world, stage, method, spec.sizes.episodes, spec.sizes.horizon,
                         self.devices)

    def expected(self, key: str, agents: int) -> float | None:
        """Stage ``key``'s seconds: its record scaled to ``agents``, else its pilot's."""
        r = self.record.get(key)
        return self.pilot.get(key) if r is None else r["seconds"] * agents / r["agents"]

    def basis(self, key: str) -> str:
        return "the last run" if key in self.record else "the pilot"

    def pace(self) -> float:
        """This run's seconds over the record's, on the finished stages on record (1 if none):
        a pilot's prediction is of this run already, so it is not paced."""
        pairs = [(s, self.expected(k, n)) for k, (s, n) in self.done.items() if k in self.record]
        pairs = [(s, x) for s, x in pairs if x]
        return sum(s for s, _ in pairs) / sum(x for _, x in pairs) if pairs else 1.0

    def stage_seconds(self, key: str, agents: int) -> float | None:
        """The seconds stage ``key`` should take: its record at this run's pace so far, or its
        pilot's."""
        e = self.expected(key, agents)
        return e if e is None or key not in self.record else e * self.pace()

    def estimate(self) -> float | None:
        """The seconds of every stage, recorded or piloted (None unless every stage has one)."""
        each = [self.expected(k, n) for k, _, n in self.stages]
        return None if any(e is None for e in each) else sum(each)

    def finished(self, key: str, seconds: float, agents: int) -> None:
        self.done[key] = (seconds, agents)

    def eta(self) -> float | None:
        """Seconds the stages not finished yet should take."""
        rest = [(k, n) for k, _, n in self.stages if k not in self.done]
        if not self.done or not rest:
            return None if rest else 0.0
        each = [self.stage_seconds(k, n) for k, n in rest]
        if all(e is not None for e in each):
            return sum(each)
        per_agent = sum(s for s, _ in self.done.values()) / sum(n for _, n in self.done.values())
        return per_agent * sum(n for _, n in rest)

    def status(self) -> str:
        """``k of K stages, T elapsed[, about E to go]``."""
        eta = self.eta()
        text = (f"{len(self.done)} of {len(self.stages)} stages done, "
                f"{seconds_text(time.perf_counter() - self.t0)} elapsed")
        return text + (f", about {seconds_text(eta)} to go" if eta else "")

    def save(self) -> None:
        """Keep the finished stages' seconds for the next run's estimate (process 0)."""
        if self.path is None or not self.done or not io.is_main_process():
            return
        record = read_record(self.path)
        record.update({k: {"seconds": round(s, 3), "agents": int(n)}
                       for k, (s, n) in self.done.items()})
        try:
            io.atomic_text(self.path, io.strict_json(record, indent=1, sort_keys=True))
        except OSError:
            pass  # an estimate is never worth failing a finished study for


class ReportClock:
    """A long run of many batches (``python -m jaxim.reproduce``): after each batch, how far
    the run is and the ETA of the whole, from the last finished run under the same ``key`` (its
    seconds after each batch, kept in :data:`RECORD`), scaled by this run's pace against it.
    While it runs its batches are kept apart (under ``key + RUNNING``), so that a run cut off
    never stands as the whole for the next one; :meth:`finish` makes it the record."""

    RUNNING = "#running"

    def __init__(self, key: str, path: str | None = None):
        self.key, self.path = key, record_path() if path is None else path
        last = read_record(self.path).get(key, {})
        cum = last.get("after_each", [])
        self.last = [float(c) for c in cum] if isinstance(cum, list) else []
        self.after_each: list = []
        self.t0 = time.perf_counter()

    def _update(self, keep: str | None = None, drop: str | None = None) -> None:
        """Write this run's batch times under ``keep`` and remove ``drop`` (either may be
        None), on process 0."""
        if self.path is None or not io.is_main_process():
            return
        record = read_record(self.path)
        if keep is not None:
            record[keep] = {"seconds": self.after_each[-1] if self.after_each else 0.0,
                            "agents": max(1, len(self.after_each)),
                            "after_each": self.after_each}
        record.pop(drop, None)
        try:
            io.atomic_text(self.path, io.strict_json(record, indent=1, sort_keys=True))
        except OSError:
            pass  # an estimate is never worth failing a report for

    def after_batch(self) -> str:
        """Note a finished batch; returns ``"; batch k of N, about T to go"`` (or ``""``
        where no finished run is on record or it had fewer batches)."""
        now = time.perf_counter() - self.t0
        self.after_each.append(round(now, 3))
        self._update(keep=self.key + self.RUNNING)
        k = len(self.after_each)
        if k > len(self.last) or self.last[k - 1] <= 0:
            return ""
        pace = now / self.last[k - 1]
        return (f"; batch {k} of {len(self.last)}, about "
                f"{seconds_text(pace * (self.last[-1] - self.last[k - 1]))} to go "
                "(the last run's times at this run's pace)")

    def finish(self, reused: int = 0) -> None:
        """The run finished: its batch times become the record the next run's ETA reads,
        unless ``reused`` (the batches read back from --cache-dir) is half of them or more: a
        run that mostly read finished work says little about how long running it takes (the
        last run that ran stays on record)."""
        if not self.after_each:
            return
        ran = 2 * int(reused) < len(self.after_each)
        self._update(keep=self.key if ran else None, drop=self.key + self.RUNNING)
