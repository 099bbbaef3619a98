"""The study's progress lines, its time accounting and its estimates.

Each stage (one method's parameter study or comparison) has one line. On a terminal it is
rewritten every second while the stage runs: the loop itself reports from inside its compiled
``while_loop`` how many agents finished (:data:`jaxim.engine.loop.LISTENERS`, a host callback
every :data:`REPORT_EVERY` iterations), and the line says agents finished (run, and copied:
an ``alpha = 0`` agent runs once and its results are copied to the other gammas), agent-steps
done, seconds elapsed, the rate and an ETA from the measured rate. In a log (not a terminal)
a stage writes its one line when it ends. Compile time is measured apart (JAX reports every
trace, lowering and XLA compile through :mod:`jax.monitoring`) and never folded into the rate.
A chunk loaded from a finished chunk file is counted ``reused`` and has no rate.

The estimate before a study comes from the last run of the same stages on this machine
(jaxim.study.clock); with none on record it is the upper bound of every agent timing out in
every episode. A loop that reports is another compile,
and one JAX's persistent compilation cache does not keep, so only a stage with no earlier run
on record reports (docs/design.md §4.11); a stage on record takes its ETA from the record.
``JAXIM_LIVE_PROGRESS=1`` always reports, ``0`` never.
"""

from __future__ import annotations

import contextlib
import os
import sys
import threading
import time

import jax
import jax.monitoring

from .. import io
from ..engine import loop, schedule

#: JAX's duration events that are compile work (tracing, lowering to MLIR, the XLA compile).
COMPILE_EVENTS = "/jax/core/compile/"
#: Loop iterations between the loop's reports (a few hundred microseconds of loop work each).
REPORT_EVERY = 512
#: Seconds between a terminal line's refreshes.
TICK = 1.0

_compiles: list = []  # (perf_counter at the event's end, seconds), this process's
_installed = [False]


def _listen(name, seconds, **_):
    if name.startswith(COMPILE_EVENTS):
        _compiles.append((time.perf_counter(), float(seconds)))


def compile_seconds(since: float, until: float | None = None) -> float:
    """Seconds spent compiling in compile work that ended in ``[since, until]`` (perf_counter
    times; ``until`` None: now). Starts listening on the first call."""
    if not _installed[0]:
        jax.monitoring.register_event_duration_secs_listener(_listen)
        _installed[0] = True
    until = time.perf_counter() if until is None else until
    return sum(s for t, s in list(_compiles) if since <= t <= until)


def _count_chunks(folder: str | None) -> int:
    if folder is None or not os.path.isdir(folder):
        return 0
    return sum(n.startswith("chunk-") and n.endswith(".npz") for n in os.listdir(folder))


def seconds_text(s: float) -> str:
    """``s`` seconds as ``12.3 s`` or, from 10 minutes, ``12.3 min`` (from 2 hours ``h``)."""
    if s >= 7200:
        return f"{s / 3600:.1f} h"
    return f"{s / 60:.1f} min" if s >= 600 else f"{s:.1f} s"


class StageMeter:
    """One stage's progress: fed after every chunk by the sweep's ``progress`` callback and,
    while a chunk runs, by the loop's reports (:meth:`listen`). ``agents``: the stage's agents
    as its grid counts them, ``copied`` of them copies of an agent run once (alpha = 0)."""

    def __init__(self, progress: "Progress", label: str, agents: int, cache_dir: str | None,
                 copied: int = 0, max_batch: int | None = None):
        compile_seconds(0.0)  # listening from here on
        self.progress, self.label, self.agents, self.cache_dir = progress, label, agents, cache_dir
        self.copied, self.total = copied, agents - copied
        self.max_batch = max_batch or self.total
        self.watch = cache_dir is not None and io.is_main_process()  # only process 0 writes
        self.files = _count_chunks(cache_dir) if self.watch else 0
        self.t0 = time.perf_counter()
        self.chunks = self.reused = 0
        self.steps = self.ran_steps = 0
        self.ran_agents = self.ran_seconds = 0.0
        self.last_done, self.last_time, self.compiled = 0, self.t0, 0.0
        self.live: dict = {}  # device -> (finished, agents) of the call running now
        self.closed = False
        self.expected: float | None = None  # the stage's seconds by the record or the pilot
        self.basis = "the last run"

    def listen(self, device: int, finished: int, agents: int) -> None:
        """A report from inside the running loop: ``finished`` of ``agents`` on ``device``."""
        self.live[device] = (finished, agents)

    def _live_done(self) -> int:
        """Agents finished in the call running now (0 while the pilot runs: its agents are
        one per setting, not the call's)."""
        live = list(self.live.values())
        if sum(a for _, a in live) != min(self.max_batch, self.total - self.last_done):
            return 0
        return sum(f for f, _ in live)

    def chunk(self, done: int, total: int, seconds: float, steps: int) -> None:
        """A chunk finished: ``done`` of ``total`` (run, not copied) agents, this chunk's
        ``seconds`` and ``steps``."""
        now = time.perf_counter()
        self.chunks += 1
        self.steps += int(steps)
        self.total = int(total)
        self.live = {}
        files = _count_chunks(self.cache_dir) if self.watch else 0
        reused = self.watch and files == self.files
        self.files = files
        # compile work of this chunk: since it started, not before the last chunk ended
        compiled = compile_seconds(max(now - seconds, self.last_time), now)
        self.last_time = now
        if reused:
            self.reused += 1
        else:
            self.ran_seconds += max(seconds - compiled, 0.0)
            self.ran_agents += done - self.last_done
            self.ran_steps += int(steps)
        self.last_done = done
        self.compiled += compiled
        final = done >= total
        if final:
            self.closed = True
        if self.progress.tty or final:
            self.progress.line(self.text(now), final=final)

    def tick(self) -> None:
        """Rewrite the terminal line with the running call's reports (the ticker's call)."""
        if not self.closed:
            self.progress.line(self.text(time.perf_counter()), final=False)

    def text(self, now: float) -> str:
        """The stage's line as it stands at ``now``."""
        live = self._live_done()
        done = self.last_done + live
        width = 24
        filled = int(width * done / max(self.total, 1))
        copied = f" (+{self.copied} copied, alpha = 0)" if self.copied else ""
        text = (f"   [{'#' * filled}{'.' * (width - filled)}] {self.label}: {done}/{self.total} "
                f"agents run{copied}, " + (f"{self.steps / 1e6:.3g} M agent-steps, "
                                           if self.steps else "")
                + seconds_text(now - self.t0))
        compiled = compile_seconds(self.t0, now)  # the stage's so far (its pilot's included)
        ran_agents, ran_seconds = self.ran_agents, self.ran_seconds
        if live:  # the running call so far, its compiling apart
            ran_agents += live
            ran_seconds += max(now - self.last_time - compile_seconds(self.last_time, now), 0.0)
        if done < self.total and ran_agents:
            text += f", ETA {seconds_text((self.total - done) * ran_seconds / ran_agents)}"
        elif done < self.total and self.expected is not None:
            left = max(self.expected - (now - self.t0), 0.0)
            text += f", ETA about {seconds_text(left)} (by {self.basis})"
        elif done < self.total:
            text += ", ETA after the first agents finish"
        if self.ran_seconds > 0:
            text += f", {self.ran_steps / self.ran_seconds / 1e6:.3g} M agent-steps/s"
        if self.reused:
            text += f"; {self.reused} of {self.chunks} chunks reused (finished chunk files)"
        if compiled >= 0.05:
            text += f" (compile {seconds_text(compiled)}, not in the rate)"
        return text

    def totals(self) -> dict:
        """The stage's chunks, reused chunks, seconds, compile and run seconds (so far), the
        agents run and copied."""
        seconds = time.perf_counter() - self.t0
        compiled = min(compile_seconds(self.t0), seconds)
        return dict(chunks=self.chunks, reused=self.reused, seconds=seconds,
                    compile_seconds=compiled, run_seconds=seconds - compiled, ran=self.total,
                    copied=self.agents - self.total)


class Progress:
    """The study's lines on stderr: stage headers and each stage's line; ``quiet``: none. On a
    terminal a stage's line is rewritten in place every :data:`TICK` seconds; in a log each
    stage writes one line, when it ends. ``live``: whether the loops report from inside
    (``True``, ``False``; None: ``JAXIM_LIVE_PROGRESS``, ``1`` always, ``0`` never, unset
    where the stage has no earlier run on record, whose time then gives the ETA instead)."""

    def __init__(self, stream=None, quiet=False, live: bool | None = None):
        self.stream = stream or sys.stderr
        self.quiet = quiet
        self.tty = bool(getattr(self.stream, "isatty", lambda: False)())
        if live is None:
            env = os.environ.get("JAXIM_LIVE_PROGRESS", "").strip().lower()
            live = True if env in ("1", "on") else False if env in ("0", "off") else None
        self.live = None if quiet or not self.tty else live  # None: where not on record
        self._open = 0  # width of a line left open for rewriting (terminals only)
        self._lock = threading.Lock()
        self.clock: StudyClock | None = None

    def stage(self, text):
        self.line(f"== {text}")

    def line(self, text, final: bool = True):
        """Print ``text``; ``final=False``: on a terminal, the next line replaces it."""
        if self.quiet:
            return
        with self._lock:
            if self.tty and self._open:
                text = "\r" + text.ljust(self._open)
            if self.tty and not final:
                print(text, end="", file=self.stream, flush=True)
                self._open = len(text.lstrip("\r"))
            else:
                print(text, file=self.stream, flush=True)
                self._open = 0

    def meter(self, label: str, agents: int, cache_dir: str | None = None, copied: int = 0,
              max_batch: int | None = None) -> StageMeter:
        """The meter of a stage of ``agents`` agents (``copied`` of them copies) whose chunks
        are kept in ``cache_dir``."""
        return StageMeter(self, label, agents, cache_dir, copied, max_batch)

    def reports(self, on_record: bool) -> bool:
        """Whether a stage's loops report from inside: ``live``, else where it is not on record
        (never in a log or quiet)."""
        if self.quiet or not self.tty:
            return False
        return self.live if self.live is not None else not on_record

    def running(self, meter: StageMeter, expected: float | None = None,
                on_record: bool | None = None, basis: str = "the last run"):
        """A context in which ``meter``'s line ticks on a terminal and, where the loops report
        (:meth:`reports`; ``on_record`` default: whether ``expected`` is given), they report
        to it; the ETA before the first agents finish is ``expected`` (by ``basis``)."""
        meter.expected, meter.basis = expected, basis
        if self.quiet or not self.tty:
            return _Nothing()
        return _Live(meter, self.reports(expected is not None if on_record is None
                                         else on_record))

    @contextlib.contextmanager
    def loops_as_stages(self):
        """A context in which a loop compiles as a stage with no record runs it (reporting or
        not, :meth:`reports`), so that a pilot's compile is the stage's own."""
        saved = schedule.REPORT_EVERY[0]
        schedule.REPORT_EVERY[0] = REPORT_EVERY if self.reports(False) else saved
        try:
            yield
        finally:
            schedule.REPORT_EVERY[0] = saved


class _Nothing:
    def __enter__(self):
        return self

    def __exit__(self, *exc):
        return False


class _Live:
    """A thread rewrites the meter's line; with ``reports`` the loops compiled in here report
    to the meter."""

    def __init__(self, meter: StageMeter, reports: bool = True):
        self.meter, self.stop, self.reports = meter, threading.Event(), reports

    def __enter__(self):
        self.saved = schedule.REPORT_EVERY[0]
        schedule.REPORT_EVERY[0] = REPORT_EVERY if self.reports else self.saved
        loop.LISTENERS.append(self.meter.listen)
        self.thread = threading.Thread(target=self._tick, daemon=True)
        self.thread.start()
        return self

    def _tick(self):
        while not self.stop.wait(TICK):
            self.meter.tick()

    def __exit__(self, *exc):
        self.stop.set()
        self.thread.join()
        loop.LISTENERS.remove(self.meter.listen)
        schedule.REPORT_EVERY[0] = self.saved
        return False
