"""The study's progress lines and its time accounting.

Each stage (one method's parameter study or comparison) has one line, rewritten on a terminal
after every finished chunk (a log keeps one line per chunk), saying where the stage stands:
agents done, agent-steps done, seconds elapsed and an ETA from the measured rate. Compile time
is measured apart (JAX reports every trace, lowering and XLA compile through
:mod:`jax.monitoring`) and never folded into the rate: a log shows it once, on the line of the
chunk that compiled; a terminal's one line shows the stage's compile time so far. A chunk
loaded from a finished chunk file is marked ``reused`` and has no rate.
"""

from __future__ import annotations

import os
import sys
import time

#: JAX's duration events that are compile work (tracing, lowering to MLIR, the XLA compile).
COMPILE_EVENTS = "/jax/core/compile/"

_compiles: list = []  # (perf_counter at the event's end, seconds), this process's
_installed = [False]


def _listen(name, seconds, **_):
    if name.startswith(COMPILE_EVENTS):
        _compiles.append((time.perf_counter(), float(seconds)))


def compile_seconds(since: float, until: float | None = None) -> float:
    """Seconds spent compiling in compile work that ended in ``[since, until]`` (perf_counter
    times; ``until`` None: now). Starts listening on the first call."""
    if not _installed[0]:
        import jax.monitoring

        jax.monitoring.register_event_duration_secs_listener(_listen)
        _installed[0] = True
    until = time.perf_counter() if until is None else until
    return sum(s for t, s in _compiles if since <= t <= until)


def _count_chunks(folder: str | None) -> int:
    if folder is None or not os.path.isdir(folder):
        return 0
    return sum(n.startswith("chunk-") and n.endswith(".npz") for n in os.listdir(folder))


def _seconds(s: float) -> str:
    return f"{s / 60:.1f} min" if s >= 600 else f"{s:.1f} s"


class StageMeter:
    """One stage's progress: fed after every chunk by the sweep's ``progress`` callback."""

    def __init__(self, progress: "Progress", label: str, agents: int, cache_dir: str | None):
        from .. import io

        compile_seconds(0.0)  # listening from here on
        self.progress, self.label, self.agents, self.cache_dir = progress, label, agents, cache_dir
        self.watch = cache_dir is not None and io.is_main_process()  # only process 0 writes
        self.files = _count_chunks(cache_dir) if self.watch else 0
        self.t0 = time.perf_counter()
        self.chunks = self.reused = 0
        self.steps = self.ran_steps = 0
        self.ran_agents = self.ran_seconds = 0.0
        self.last_done, self.last_time, self.compiled = 0, self.t0, 0.0

    def chunk(self, done: int, total: int, seconds: float, steps: int) -> None:
        """A chunk finished: ``done`` of ``total`` (unique) agents, this chunk's ``seconds``
        and ``steps``."""
        now = time.perf_counter()
        self.chunks += 1
        self.steps += int(steps)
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
        if self.progress.tty:  # one line per stage: the stage's compile time so far
            compiled = self.compiled
        self.progress.line(self._line(done, total, now, reused, compiled), final=done >= total)

    def _line(self, done, total, now, reused, compiled) -> str:
        width = 24
        filled = int(width * done / max(total, 1))
        text = (f"   [{'#' * filled}{'.' * (width - filled)}] {self.label}: {done}/{total} "
                f"agents, {self.steps / 1e6:.3g} M agent-steps, {_seconds(now - self.t0)}")
        if reused:
            return text + "; chunk reused (a finished chunk file)"
        rate = self.ran_steps / self.ran_seconds if self.ran_seconds > 0 else None
        if done < total:
            per_agent = self.ran_seconds / self.ran_agents if self.ran_agents else None
            text += (f", ETA {_seconds((total - done) * per_agent)}" if per_agent is not None
                     else ", ETA unknown")
        if rate is not None:
            text += f", {rate / 1e6:.3g} M agent-steps/s"
        if compiled >= 0.05:
            text += f" (compile {_seconds(compiled)}, not in the rate)"
        return text

    def totals(self) -> dict:
        """The stage's chunks, reused chunks, seconds, compile and run seconds (so far)."""
        seconds = time.perf_counter() - self.t0
        compiled = min(compile_seconds(self.t0), seconds)
        return dict(chunks=self.chunks, reused=self.reused, seconds=seconds,
                    compile_seconds=compiled, run_seconds=seconds - compiled)


class Progress:
    """The study's lines on stderr: stage headers and each stage's chunk lines; ``quiet``:
    none. On a terminal a stage's chunk lines rewrite one line in place (one line per stage);
    in a log every chunk keeps its line."""

    def __init__(self, stream=None, quiet=False):
        self.stream = stream or sys.stderr
        self.quiet = quiet
        self.tty = bool(getattr(self.stream, "isatty", lambda: False)())
        self._open = 0  # width of a line left open for rewriting (terminals only)

    def stage(self, text):
        self.line(f"== {text}")

    def line(self, text, final: bool = True):
        """Print ``text``; ``final=False``: on a terminal, the next line replaces it."""
        if self.quiet:
            return
        if self.tty and self._open:
            text = "\r" + text.ljust(self._open)
        if self.tty and not final:
            print(text, end="", file=self.stream, flush=True)
            self._open = len(text.lstrip("\r"))
        else:
            print(text, file=self.stream, flush=True)
            self._open = 0

    def meter(self, label: str, agents: int, cache_dir: str | None = None) -> StageMeter:
        """The meter of a stage of ``agents`` agents whose chunks are kept in ``cache_dir``."""
        return StageMeter(self, label, agents, cache_dir)
