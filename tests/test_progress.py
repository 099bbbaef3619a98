"""The study's progress lines: live reports from inside the compiled loop, one line per stage
in a log, agents run and copied counted as the stage table counts them, and the estimates
from the record of the last run."""

import importlib
import json
import time

import numpy as np
import pytest

import jaxim
from jaxim.study import clock as clock_mod
from jaxim.study import progress as progress_mod
from jaxim.study.experiment import copies

loop = importlib.import_module("jaxim.engine.loop")
schedule = importlib.import_module("jaxim.engine.schedule")


class _Lines:
    def __init__(self):
        self.lines = []

    def write(self, text):
        self.lines += [t for t in text.split("\n") if t]

    def flush(self):
        pass


class _Tty(_Lines):
    def __init__(self):
        super().__init__()
        self.raw = ""

    def write(self, text):
        self.raw += text

    def isatty(self):
        return True


def test_a_log_gets_one_line_per_stage_with_compile_apart_and_reused_chunks(tmp_path):
    out = _Lines()
    p = jaxim.study.Progress(stream=out)
    cache = tmp_path / "chunks"
    cache.mkdir()
    meter = p.meter("study sarsa", 48, str(cache), copied=8)
    # chunk 1: 2 s, 1.5 s of it compiling, 10 agents, 1e6 steps, a new chunk file
    progress_mod._listen("/jax/core/compile/backend_compile_duration", 1.5)
    (cache / "chunk-a.npz").write_bytes(b"x")
    meter.chunk(10, 40, 2.0, 10**6)
    assert "10/40 agents run" in meter.text(time.perf_counter())
    assert "ETA 1.5 s" in meter.text(time.perf_counter())  # 30 agents x 0.05 s of running each
    meter.chunk(20, 40, 0.01, 10**6)  # no new file: reused, no rate
    (cache / "chunk-b.npz").write_bytes(b"x")
    meter.chunk(40, 40, 1.0, 10**6)
    assert len(out.lines) == 1  # a log: the stage's one line, when it ends
    line = out.lines[0]
    assert "40/40 agents run (+8 copied, alpha = 0)" in line and "3 M agent-steps" in line
    assert "ETA" not in line and "1 of 3 chunks reused" in line
    assert f"{2e6 / 1.5 / 1e6:.3g} M agent-steps/s" in line  # the ran chunks' rate only
    assert "compile 1.5 s" in line
    totals = meter.totals()
    assert (totals["chunks"], totals["reused"], totals["ran"], totals["copied"]) == (3, 1, 40, 8)
    quiet = _Lines()
    m2 = jaxim.study.Progress(stream=quiet, quiet=True).meter("x", 1)
    m2.chunk(1, 1, 0.1, 5)
    assert quiet.lines == []


def test_the_loops_reports_move_the_line_and_its_eta_before_the_chunk_ends():
    out = _Tty()
    p = jaxim.study.Progress(stream=out, live=False)
    meter = p.meter("study im", 100, max_batch=100)
    time.sleep(0.05)
    meter.listen(0, 2, 30)  # the pilot: 30 + 30 agents, not the call's 100: not counted
    meter.listen(1, 3, 30)
    assert "0/100 agents run" in meter.text(time.perf_counter())
    meter.listen(0, 10, 50)
    meter.listen(1, 15, 50)
    meter.tick()
    line = out.raw.split("\r")[-1]
    assert "25/100 agents run" in line and "ETA" in line and "\n" not in out.raw
    # 25 agents in t s of running: 75 to go take 3 t
    t = time.perf_counter() - meter.t0
    eta = float(line.split("ETA ")[1].split(" s")[0])
    assert 2.5 * t < eta < 3.5 * t + 0.1
    meter.chunk(100, 100, 0.1, 1000)
    p.stage("next")
    assert out.raw.endswith("== next\n") and "100/100 agents run" in out.raw.split("\r")[-1]


def test_the_loop_reports_from_inside_and_its_numbers_do_not_change(monkeypatch):
    env = jaxim.make("two-goals")
    kw = dict(epsilon=[0.1], alpha=[0.0, 0.5], gamma=[0.5, 0.9], seeds=6, episodes=20)
    plain = jaxim.sweep.run_grid(env, "sarsa", **kw)
    seen = []
    monkeypatch.setattr(schedule, "REPORT_EVERY", [16])
    monkeypatch.setattr(loop, "LISTENERS", [lambda d, f, n: seen.append((d, f, n))])
    live = jaxim.sweep.run_grid(env, "sarsa", **kw)
    for k in ("returns", "steps", "visits"):
        assert np.array_equal(getattr(plain.results, k), getattr(live.results, k)), k
    by_device = {}
    for d, f, n in seen:
        by_device.setdefault(d, []).append((f, n))
    assert set(by_device) == set(range(len(jaxim.engine.default_devices())))
    # 24 agents less the 6 alpha = 0 copies: 18 run, dealt over the devices
    assert copies(kw) == 6 and sum(v[-1][1] for v in by_device.values()) == 18
    for v in by_device.values():
        finished = [f for f, _ in v]
        assert finished == sorted(finished) and 0 <= finished[0] and finished[-1] <= v[-1][1]


def test_copies_counts_the_alpha_zero_agents_the_sweep_runs_once():
    from jaxim.sweep import _dedupe, grid_params

    grid = dict(epsilon=[0.01, 0.1], alpha=[0.0, 0.5, 1.0], gamma=[0.0, 0.5, 0.9, 1.0], seeds=3)
    params, _ = grid_params(grid["epsilon"], grid["alpha"], grid["gamma"], grid["seeds"])
    unique, _ = _dedupe(params)
    assert copies(grid) == len(params.seed) - len(unique.seed) == 18
    assert copies(dict(grid, alpha=[0.5])) == 0


def test_the_estimate_and_the_eta_come_from_the_record_of_the_last_run(tmp_path):
    path = str(tmp_path / clock_mod.RECORD)
    stages = [("a", "study sarsa", 100), ("b", "study im", 200), ("c", "compare im", 10)]
    clock = clock_mod.StudyClock(stages, path)
    assert clock.estimate() is None and clock.eta() is None
    clock.finished("a", 10.0, 100)
    assert clock.eta() == pytest.approx(0.1 * 210)  # no record: this run's seconds per agent
    clock.finished("b", 40.0, 200)
    clock.finished("c", 1.0, 10)
    clock.save()
    assert json.load(open(path))["b"] == {"seconds": 40.0, "agents": 200}
    again = clock_mod.StudyClock([("a", "", 50), ("b", "", 400), ("c", "", 10)], path)
    assert again.estimate() == pytest.approx(5.0 + 80.0 + 1.0)  # scaled to the agents
    again.finished("a", 10.0, 50)  # twice as slow as the record: the rest too
    assert again.eta() == pytest.approx(2 * 81.0)
    (tmp_path / clock_mod.RECORD).write_text("not json")
    assert clock_mod.read_record(path) == {}


def test_a_long_runs_eta_follows_the_last_runs_batch_times(tmp_path, monkeypatch):
    path = str(tmp_path / clock_mod.RECORD)
    now = [0.0]
    monkeypatch.setattr(progress_mod.time, "perf_counter", lambda: now[0])
    first = clock_mod.ReportClock("report/x", path)
    for t in (1.0, 3.0, 10.0):
        now[0] = t
        assert first.after_batch() == ""  # nothing on record yet
    now[0] = 50.0
    assert clock_mod.ReportClock("report/x", path).last == []  # cut off: not a whole run
    first.finish()
    now[0] = 100.0
    again = clock_mod.ReportClock("report/x", path)
    now[0] = 102.0  # batch 1 took 2 s where it took 1: twice as slow, 9 s of the last run left
    assert again.after_batch() == ("; batch 1 of 3, about 18.0 s to go (the last run's times "
                                   "at this run's pace)")
    # this run is cut off after one batch: the next still reads the last finished run's three
    assert clock_mod.ReportClock("report/x", path).last == [1.0, 3.0, 10.0]
    # a run that read most of its batches back from --cache-dir finishes without replacing it
    quick = clock_mod.ReportClock("report/x", path)
    for t in (100.1, 100.2, 100.3):
        now[0] = t
        quick.after_batch()
    quick.finish(reused=2)
    assert clock_mod.ReportClock("report/x", path).last == [1.0, 3.0, 10.0]
    assert "report/x" + clock_mod.ReportClock.RUNNING not in clock_mod.read_record(path)
    assert clock_mod.ReportClock("report/other", path).last == []


def test_the_loops_report_only_where_the_stage_has_no_earlier_run_on_record(monkeypatch):
    monkeypatch.delenv("JAXIM_LIVE_PROGRESS", raising=False)
    monkeypatch.setattr(schedule, "REPORT_EVERY", [0])
    p = jaxim.study.Progress(stream=_Tty())
    meter = p.meter("study im", 10)
    with p.running(meter, expected=None):  # a first run: the loops report
        assert schedule.REPORT_EVERY[0] == progress_mod.REPORT_EVERY
        assert meter.listen in loop.LISTENERS
    assert schedule.REPORT_EVERY[0] == 0 and meter.listen not in loop.LISTENERS
    with p.running(meter, expected=30.0):  # on record: plain loops, the ETA from the record
        assert schedule.REPORT_EVERY[0] == 0
        assert "ETA about 30" in meter.text(meter.t0) or "ETA about 29" in meter.text(meter.t0)
    monkeypatch.setenv("JAXIM_LIVE_PROGRESS", "1")
    with jaxim.study.Progress(stream=_Tty()).running(meter, expected=30.0):
        assert schedule.REPORT_EVERY[0] == progress_mod.REPORT_EVERY
    with jaxim.study.Progress(stream=_Lines()).running(meter, expected=None):  # a log: never
        assert schedule.REPORT_EVERY[0] == 0


def test_the_pilots_arithmetic_matches_a_hand_computation():
    from jaxim import budget

    # 5 pilot episodes of 50: each agent's own 5, then 45 more at its last fifth's mean (1 ep)
    steps = np.array([[10, 8, 6, 4, 2], [5, 5, 5, 5, 5]])
    assert budget.predicted_steps(steps, 50).tolist() == [30 + 45 * 2, 25 + 45 * 5]
    # a tail of 0.4: the last 2 episodes' mean, (4 + 2) / 2 = 3
    assert budget.predicted_steps(steps, 50, tail=0.4)[0] == 30 + 45 * 3
    assert budget.predicted_steps(steps, 5).tolist() == [30, 25]  # the pilot was all of it
    # a busy pool's 1e6 steps at 100 ns: 0.1 s; its longest agent alone, 5e4 iterations at
    # 10 us: 0.5 s, so the call takes 0.5 s; with a 1e4-step longest agent, 0.1 s
    assert budget.stage_seconds(1e6, 5e4, 1e-7, 1e-5) == pytest.approx(0.5)
    assert budget.stage_seconds(1e6, 1e4, 1e-7, 1e-5) == pytest.approx(0.1)
    # the clock: a stage on record by its record (scaled), one without by its pilot
    clock = clock_mod.StudyClock([("a", "study sarsa", 100), ("b", "study im", 50)], None)
    clock.record = {"a": {"seconds": 20.0, "agents": 200}}
    assert clock.estimate() is None
    clock.pilot["b"] = 7.5
    assert clock.estimate() == pytest.approx(10.0 + 7.5)
    assert (clock.basis("a"), clock.basis("b")) == ("the last run", "the pilot")
    clock.finished("a", 40.0, 100)  # 4x the record's 10 s: the pace of stages on record only
    assert clock.pace() == pytest.approx(4.0)
    assert clock.eta() == pytest.approx(7.5)  # a pilot predicts this run already: not paced


def test_a_first_run_prints_the_estimate_of_its_pilot_then_the_record(tmp_path, monkeypatch):
    from jaxim import study
    from jaxim.study import pipeline

    path = tmp_path / clock_mod.RECORD
    monkeypatch.setattr(pipeline, "record_path", lambda: str(path))
    argv = ["--scenario", "two-goals", "--quick", "--methods", "sarsa", "--no-figures",
            "--out", str(tmp_path / "res")]

    def estimate_lines():
        out = _Lines()
        p = jaxim.study.Progress(stream=out)
        summary = study.run(study.build_parser().parse_args(argv + ["--force"]), progress=p)
        return [t for t in out.lines if t.startswith("== estimate")], p.clock, summary

    # the pilot compiles the stage's loop unless an earlier test in this process already did:
    # drop the engine's compiled loops so that this test's pilot compiles (or loads) its own
    importlib.import_module("jaxim.engine.schedule")._compiled_for.cache_clear()
    seen, real = {}, pipeline.pilot_study

    def pilot_study(spec, clock, *args):  # note the pilot's compile before its stage takes it
        done = real(spec, clock, *args)
        seen.update(clock.compiled)
        return done

    monkeypatch.setattr(pipeline, "pilot_study", pilot_study)
    first, clock, summary = estimate_lines()
    stage = next(t for t in summary["stages"] if t["stage"] == "study")
    assert list(seen) == [clock.stages[0][0]] and clock.compiled == {}
    assert stage["compile_seconds"] >= seen[clock.stages[0][0]] > 0  # in its stage's timing
    # the quick grid: 2 epsilon x 2 alpha x 2 gamma settings, 2 seeds each; the pilot is one
    # agent of each of the 8 settings, then the stage's 16 agents (for one episode and two)
    # the bound before --out is locked, then the pilot (with --out locked), then its estimate
    assert first[0].startswith("== estimate: at most") and first[0].endswith("times it next")
    assert first[1].startswith("== estimate: timing a pilot")
    assert first[2].startswith("== estimate: from a pilot of 24 agents: about ")
    assert "at most" in first[2] and "agent-steps" in first[2]  # the bound beside it
    assert set(clock.pilot) == {k for k, _, _ in clock.stages}  # the comparison's by its method
    said = first[2].split("about ")[1].split(" to go")[0]
    assert said == progress_mod.seconds_text(sum(clock.pilot.values()))
    again, _, _ = estimate_lines()  # now on record: by the last run, no pilot
    assert len(again) == 1 and "by the last run of these stages" in again[0]



def test_a_folder_that_refuses_the_study_stops_it_before_the_pilot(tmp_path, monkeypatch):
    """The pilot compiles every stage's loop: a locked or refused --out stops the study before
    it (the bound is printed first, the lock taken, then the pilot runs)."""
    from jaxim import io as jio
    from jaxim import study
    from jaxim.study import pipeline

    monkeypatch.setattr(pipeline, "record_path", lambda: str(tmp_path / clock_mod.RECORD))
    piloted = []
    monkeypatch.setattr(pipeline, "pilot_study", lambda *a, **k: piloted.append(1) or {})

    def locked(*a, **k):
        raise jio.FolderLocked("held by another study")

    monkeypatch.setattr(pipeline, "study_folder", locked)
    args = study.build_parser().parse_args(["--scenario", "two-goals", "--quick", "--methods",
                                            "sarsa", "--no-figures", "--out",
                                            str(tmp_path / "res")])
    out = _Lines()
    with pytest.raises(jio.FolderLocked):
        pipeline.run(args, progress=jaxim.study.Progress(stream=out))
    assert piloted == []


def test_the_stage_record_is_read_through_the_safe_reader(tmp_path):
    """A FIFO, a deep nesting or a link out of its folder as the record gives no estimate (an
    empty record), never a hang or a RecursionError."""
    import os

    path = tmp_path / "cache" / clock_mod.RECORD
    path.parent.mkdir()
    os.mkfifo(path)
    assert clock_mod.read_record(str(path)) == {}  # would block on open() otherwise
    path.unlink()
    path.write_text("[" * 100000)
    assert clock_mod.read_record(str(path)) == {}
    outside = tmp_path / "elsewhere.json"
    outside.write_text(json.dumps({"k": {"seconds": 1.0, "agents": 2}}))
    path.unlink()
    path.symlink_to(outside)
    assert clock_mod.read_record(str(path)) == {}
    path.unlink()
    path.write_text(outside.read_text())
    assert clock_mod.read_record(str(path)) == {"k": {"seconds": 1.0, "agents": 2}}
