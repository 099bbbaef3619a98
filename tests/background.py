"""The whole-program runs some tests read (the quick benchmark, the quick report, the five quick
studies), run in the background from the start of the session.

The suite keeps about one and a third of the two cores busy: most tests are short compiles and
checks on one core. These runs are the suite's longest and only read back from their files, so
``tests/conftest.py`` starts the ones the selected tests need as soon as collection ends, one
after another in one background lane (a thread waiting on subprocesses), in the order the tests
will want them; a test's fixture waits for its run (:meth:`Lane.wait`) and fails with the run's
log if it failed. Each run is the command a user types, in a fresh interpreter, writing into a
temporary folder of the session (removed at its end).
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import tempfile
import threading

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
SCENARIOS = ("gridworld", "two-goals", "traps", "relocating", "market")
#: Worlds whose quick study draws its figures (the others' figures use no other code).
FIGURE_WORLDS = ("traps", "relocating", "market")
BENCHMARK_ARGS = ("--quick", "--quiet", "--methods-rows", "--worlds", "gridworld,market",
                  "--methods", "sarsa,im", "--numpy")


def _benchmark(folder):
    return [["-m", "benchmarks.throughput", *BENCHMARK_ARGS,
             "--out", os.path.join(folder, "quick.json")]]


def _report(folder):
    return [["-m", "jaxim.reproduce", "--quick", "--out", folder, "--quiet"]]


def _studies(folder):
    return [["-m", "jaxim.study", "--scenario", sc, "--quick", "--out", os.path.join(folder, sc),
             *([] if sc in FIGURE_WORLDS else ["--no-figures"])] for sc in SCENARIOS]


#: run name -> (the fixture whose tests read it, its commands given its folder), in lane order.
RUNS = {"benchmark": ("quick_run", _benchmark), "report": ("quick_report", _report),
        "studies": ("quick_runs", _studies)}
TIMEOUT_S = 900


class Lane:
    """The runs the selected tests need, one after another in a background thread."""

    def __init__(self, needed):
        self.root = tempfile.mkdtemp(prefix="jaxim-tests-background-")
        self.runs = {n: os.path.join(self.root, n) for n in RUNS if n in needed}
        self.done = {n: threading.Event() for n in self.runs}
        self.logs: dict = {}
        self.failed: dict = {}
        self._procs: list = []
        self._stop = False
        self._thread = threading.Thread(target=self._work, daemon=True)
        if self.runs:
            self._thread.start()

    @staticmethod
    def _env(name):
        """The session's environment, the checkout first on the path; the benchmark's without
        device flags (it chooses its own layouts)."""
        if name == "benchmark":
            from benchmarks import harness

            return harness.worker_env()
        env = dict(os.environ)
        path = [p for p in env.get("PYTHONPATH", "").split(os.pathsep) if p and p != ROOT]
        env["PYTHONPATH"] = os.pathsep.join([ROOT] + path)
        return env

    def _work(self):
        for name, folder in self.runs.items():
            os.makedirs(folder)
            log = []
            try:
                for argv in RUNS[name][1](folder):
                    if self._stop:
                        raise RuntimeError("the session ended")
                    proc = subprocess.Popen([sys.executable, *argv], cwd=ROOT, env=self._env(name),
                                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                                            text=True)
                    self._procs.append(proc)
                    out, _ = proc.communicate(timeout=TIMEOUT_S)
                    log.append(f"$ python {' '.join(argv)}\n{out}")
                    if proc.returncode:
                        raise RuntimeError(f"exit {proc.returncode}")
            except Exception as e:  # reported to the test that waits for it
                self.failed[name] = f"{e}"
            finally:
                self.logs[name] = "\n".join(log)
                self.done[name].set()

    def wait(self, name: str) -> tuple[str, str]:
        """``(folder, log)`` of run ``name`` once it has finished; fails with its log if it
        failed."""
        if name not in self.runs:
            raise KeyError(f"run {name!r} was not started: no selected test asked for it")
        if not self.done[name].wait(TIMEOUT_S * len(RUNS[name][1]("."))):
            raise TimeoutError(f"background run {name!r} did not finish")
        if name in self.failed:
            raise AssertionError(f"background run {name!r} failed ({self.failed[name]}):\n"
                                 + self.logs.get(name, "")[-4000:])
        return self.runs[name], self.logs[name]

    def close(self):
        self._stop = True
        for proc in self._procs:
            if proc.poll() is None:
                proc.kill()
                proc.wait()
        shutil.rmtree(self.root, ignore_errors=True)
