"""``plots.batch()``: figures queued in the block are drawn on several processes at its end,
byte for byte the files a direct call writes; errors reach the caller; nothing is left behind."""

from __future__ import annotations

import os
import tempfile

import matplotlib
import numpy as np
import pytest

from jaxim import make, plots
from jaxim.plots import parallel


def _curves(seed):
    rng = np.random.default_rng(seed)
    return {m: (rng.normal(size=(3, 12)), rng.uniform(1, 50, size=(3, 12)))
            for m in ("sarsa", "im")}


def _draw_four(folder, env):
    for i in range(3):
        plots.comparison(_curves(i), f"figure {i}", os.path.join(folder, f"c{i}.png"))
    plots.layout(env.layout, "layout", os.path.join(folder, "layout.png"))


@pytest.fixture(autouse=True)
def private_tempdir(tmp_path_factory, monkeypatch):
    """plots.batch()'s claim folders go to a temp folder of this test's own: another process
    drawing figures on the machine (a second test run, a study) made a shared folder's count
    change under a test (seen with two suites at once)."""
    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path_factory.mktemp("tempdir")))


def _leftovers():
    return {n for n in os.listdir(tempfile.gettempdir()) if n.startswith("jaxim-figures-")}


@pytest.mark.slow
def test_a_batch_on_two_processes_writes_the_files_a_direct_call_writes(tmp_path):
    """Under the caller's rcParams (which the workers must get), four figures drawn in a batch
    equal byte for byte the direct calls' files; the rcParams do change the files."""
    env = make("two-goals")
    direct, batched, plain = tmp_path / "direct", tmp_path / "batched", tmp_path / "plain"
    for d in (direct, batched, plain):
        d.mkdir()
    before = _leftovers()
    with matplotlib.rc_context({"axes.facecolor": "#ffe0e0", "lines.linewidth": 3.0}):
        _draw_four(str(direct), env)
        with plots.batch(workers=2):
            _draw_four(str(batched), env)
            assert os.listdir(batched) == []  # queued, not drawn yet
    _draw_four(str(plain), env)
    names = sorted(os.listdir(direct))
    assert names == sorted(os.listdir(batched)) and len(names) == 4
    for n in names:
        assert (direct / n).read_bytes() == (batched / n).read_bytes(), n
    assert (plain / "c0.png").read_bytes() != (direct / "c0.png").read_bytes()
    assert _leftovers() == before


def test_outside_a_batch_or_without_a_path_a_figure_is_drawn_and_returned(tmp_path):
    fig = plots.comparison(_curves(0), "no path")
    assert fig is not None and fig.axes
    with plots.batch(workers=2):
        assert plots.comparison(_curves(0), "no path") is not None  # drawn at once
        assert plots.comparison(_curves(0), "queued", str(tmp_path / "q.png")) is None
    assert (tmp_path / "q.png").stat().st_size > 0


@pytest.mark.slow
def test_a_failing_figure_is_raised_after_the_others_are_drawn(tmp_path):
    before = _leftovers()
    bad = {"sarsa": (np.zeros((2, 5)), "no steps")}
    with pytest.raises(Exception, match="could not convert string to float"):
        with plots.batch(workers=2):
            for i in range(3):
                plots.comparison(_curves(i), "ok", str(tmp_path / f"ok{i}.png"))
            plots.comparison(bad, "bad", str(tmp_path / "bad.png"))
    assert {f"ok{i}.png" for i in range(3)} <= set(os.listdir(tmp_path))
    assert "bad.png" not in os.listdir(tmp_path)
    assert _leftovers() == before


def test_a_block_that_raises_draws_nothing(tmp_path):
    with pytest.raises(KeyError):
        with plots.batch(workers=2):
            plots.comparison(_curves(0), "never", str(tmp_path / "never.png"))
            raise KeyError("stop")
    assert os.listdir(tmp_path) == []


@pytest.mark.slow
def test_a_job_that_cannot_be_pickled_is_drawn_here(tmp_path):
    jobs = [("jaxim.plots", "comparison", (_curves(i), "x", str(tmp_path / f"{i}.png")), {})
            for i in range(2)]
    jobs.append(("jaxim.plots", "comparison",
                 (_curves(5), "x", str(tmp_path / "local.png")), {"labels": {"im": lambda: 0}}))
    assert parallel._portable(jobs[-1]) is None and parallel._portable(jobs[0]) is not None
    parallel.draw_all(jobs, 2)  # no worker could get the last: this process drew it
    assert sorted(os.listdir(tmp_path)) == ["0.png", "1.png", "local.png"]


PROBE = '''
import sys

from jaxim.plots.parallel import deferrable


@deferrable
def modules(path=None):
    with open(path, "w") as f:
        f.write(",".join(m for m in ("jax", "jaxim.engine", "jaxim.envs.grid") if m in sys.modules))


@deferrable
def grid_states(path=None):
    import jaxim

    with open(path, "w") as f:
        f.write(str(jaxim.make("gridworld").num_states))
'''


@pytest.mark.slow
def test_a_worker_draws_without_importing_jax_yet_a_figure_can_use_all_of_jaxim(tmp_path):
    """The worker's own entry point, given the jobs as draw_all gives them: a job that imports
    only jaxim's figure modules runs without JAX; one that calls ``jaxim.make`` imports the
    worlds (and JAX) then, and gets the world it asked for."""
    import pickle
    import subprocess
    import sys

    (tmp_path / "figure_probe.py").write_text(PROBE)
    folder = tmp_path / "jobs"
    folder.mkdir()
    jobs = [("figure_probe", "modules", (), {"path": str(tmp_path / "modules.txt")}),
            ("figure_probe", "grid_states", (), {"path": str(tmp_path / "states.txt")}),
            ("figure_probe", "modules", (), {"path": str(tmp_path / "after.txt")})]
    with open(folder / "jobs.pkl", "wb") as f:
        pickle.dump(({}, [str(tmp_path)] + sys.path, [pickle.dumps(j) for j in jobs]), f)
    proc = subprocess.run([sys.executable, "-c", parallel._WORKER, parallel.__file__,
                           str(folder)], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert (tmp_path / "modules.txt").read_text() == ""
    assert (tmp_path / "states.txt").read_text() == str(make("gridworld").num_states)
    assert "jax" in (tmp_path / "after.txt").read_text().split(",")
