"""jaxim.results: GridResult queries (scalars for axes, sel with lists, isel, dir), save/load
round trips with verification, to_dataframe, and the study's self-describing arrays.npz and
long-format episodes.csv."""

from __future__ import annotations

import csv
import dataclasses
import io
import json
import os
import sys
import zipfile

import numpy as np
import pytest

import jaxim
from jaxim import engine
from jaxim.results import GridResult, load_study_arrays
from jaxim.study import outputs
from jaxim.sweep import run_grid

pytestmark = [pytest.mark.xdist_group("shared-programs"), pytest.mark.early(7)]

EPS, GAMMA = [0.01, 0.1, 0.5], [0.5, 1.0]


@pytest.fixture(scope="module")
def grid():
    return run_grid(jaxim.make("two-goals"), "cpm", epsilon=EPS, alpha=[0.5], gamma=GAMMA,
                    seeds=2, episodes=4, horizon=60, lanes=16)


def test_scalars_are_one_value_axes(grid):
    one = run_grid(jaxim.make("two-goals"), "cpm", epsilon=0.1, alpha=0.5, gamma=1.0, seeds=2,
                   episodes=4, horizon=60, lanes=16)
    assert one.axes == {"epsilon": [0.1], "alpha": [0.5], "gamma": [1.0], "seed": [0, 1]}
    np.testing.assert_array_equal(one.returns[0, 0, 0], grid.returns[1, 0, 1])
    np.testing.assert_array_equal(one.q[0, 0, 0], grid.q[1, 0, 1])


@pytest.mark.parametrize("kw, needle", [
    (dict(epsilon="0.1"), "epsilon takes a number or a list of numbers, got '0.1'"),
    (dict(alpha=[]), "alpha needs at least one value"),
    (dict(gamma=[0.5, float("nan")]), "gamma takes finite numbers, got nan"),
    (dict(c=[True]), "c takes finite numbers, got True"),
    (dict(epsilon=[[0.1]]), "epsilon takes a number or a list of numbers"),
])
def test_bad_axis_values_name_the_axis(kw, needle):
    with pytest.raises(ValueError, match=needle.replace("[", r"\[").replace("(", r"\(")):
        run_grid(jaxim.make("gridworld"), "sarsa", **kw, seeds=1, episodes=1, horizon=5)


def test_sel_with_lists_keeps_the_axis_in_the_given_order(grid):
    sub = grid.sel(epsilon=[0.5, 0.01], gamma=1.0)
    assert sub.axes == {"epsilon": [0.5, 0.01], "alpha": [0.5], "seed": [0, 1]}
    np.testing.assert_array_equal(sub.returns, grid.returns[[2, 0]][:, :, 1])
    np.testing.assert_array_equal(sub.q, grid.q[[2, 0]][:, :, 1])
    assert grid.sel(epsilon=np.array([0.1])).returns.shape == (1, 1, 2, 2, 4)
    assert sub.method == "cpm" and sub.terminal_names == ("T0", "T1")


def test_isel_by_index(grid):
    np.testing.assert_array_equal(grid.isel(epsilon=-1, seed=1).steps, grid.steps[2, :, :, 1])
    sub = grid.isel(epsilon=[0, 2], gamma=slice(1, None))
    assert sub.axes["epsilon"] == [0.01, 0.5] and sub.axes["gamma"] == [1.0]
    np.testing.assert_array_equal(sub.intrinsic, grid.intrinsic[[0, 2]][:, :, 1:])
    np.testing.assert_array_equal(grid.isel(seed=range(2)).returns, grid.returns)


@pytest.mark.parametrize("call, exc, needle", [
    (lambda g: g.sel(epsilon=0.2), ValueError,
     r"epsilon=0.2 is not on the grid; epsilon values: \[0.01, 0.1, 0.5\]"),
    (lambda g: g.sel(epsilon=[0.1, 0.3]), ValueError, r"epsilon=0.3 is not on the grid"),
    (lambda g: g.sel(delta=1), ValueError, r"unknown axis 'delta'; axes: \['epsilon', 'alpha'"),
    (lambda g: g.sel(gamma="x"), ValueError, "gamma takes numbers, got 'x'"),
    (lambda g: g.isel(epsilon=3), IndexError,
     r"epsilon index 3 is out of range; epsilon has 3 values \(indices 0..2\)"),
    (lambda g: g.isel(seed=[0, 1.5]), IndexError, "seed index 1.5 is out of range"),
    (lambda g: g.isel(gamma=[]), ValueError, "gamma: an empty selection"),
    (lambda g: g.rewards, AttributeError, "no attribute 'rewards'; arrays: returns"),
])
def test_query_errors_name_the_axis_and_allowed_values(grid, call, exc, needle):
    with pytest.raises(exc, match=needle):
        call(grid)


def test_dir_lists_the_arrays(grid):
    names = dir(grid)
    for n in ("returns", "intrinsic", "steps", "terminal", "visits", "last_visit", "q", "sel",
              "isel", "save", "to_dataframe", "useful_fraction"):
        assert n in names


def assert_same(a: GridResult, b: GridResult):
    assert a.axes == b.axes and a.method == b.method and a.terminal_names == b.terminal_names
    assert [type(v) for vals in a.axes.values() for v in vals] == \
        [type(v) for vals in b.axes.values() for v in vals]
    for f in dataclasses.fields(engine.Results):
        x, y = getattr(a.results, f.name), getattr(b.results, f.name)
        if isinstance(x, np.ndarray):
            assert x.dtype == y.dtype, f.name
            np.testing.assert_array_equal(x, y, err_msg=f.name)
        else:
            assert x == y, f.name


def test_save_load_round_trips_everything(grid, tmp_path):
    path = str(tmp_path / "grid.npz")
    grid.save(path)
    assert not [f for f in os.listdir(tmp_path) if f.startswith(".tmp-")]
    back = GridResult.load(path)
    assert_same(grid, back)
    assert back.sel(epsilon=0.1).returns.shape == (1, 2, 2, 4)
    # q=None (return_q=False) comes back as None, a selected sub-grid keeps its axes
    sub = grid.sel(epsilon=[0.5]).isel(seed=1)
    sub = dataclasses.replace(sub, results=dataclasses.replace(sub.results, q=None))
    sub.save(path)
    back = GridResult.load(path)
    assert back.q is None and back.axes == {"epsilon": [0.5], "alpha": [0.5], "gamma": GAMMA}
    assert_same(sub, back)


def test_load_refuses_foreign_and_corrupt_files(grid, tmp_path):
    text = tmp_path / "notes.npz"
    text.write_text("not a zip file")
    with pytest.raises(ValueError, match="notes.npz is not a readable GridResult file"):
        GridResult.load(str(text))
    other = tmp_path / "other.npz"
    np.savez(other, x=np.arange(3))
    with pytest.raises(ValueError, match=r"other.npz is not a saved GridResult \(no __gridresult"):
        GridResult.load(str(other))
    good = str(tmp_path / "good.npz")
    grid.save(good)
    # Same metadata, one array changed: the recorded digest catches it.
    tampered = tmp_path / "tampered.npz"
    with np.load(good) as z:
        entries = {k: z[k] for k in z.files}
    entries["steps"] = entries["steps"] + 1
    np.savez(tampered, **entries)
    with pytest.raises(ValueError, match="array 'steps' differs from what was saved"):
        GridResult.load(str(tampered))
    entries["steps"] = entries["steps"] - 1
    del entries["visits"]
    np.savez(tampered, **entries)
    with pytest.raises(ValueError, match="array 'visits' is missing"):
        GridResult.load(str(tampered))
    # Bytes flipped inside the file: zip's CRC (or the digest) refuses it.
    raw = bytearray(open(good, "rb").read())
    with zipfile.ZipFile(good) as zf:
        info = zf.getinfo("returns.npy")
    spot = info.header_offset + 30 + len(info.filename) + 200
    raw[spot] ^= 0xFF
    flipped = tmp_path / "flipped.npz"
    flipped.write_bytes(bytes(raw))
    with pytest.raises(ValueError, match="flipped.npz"):
        GridResult.load(str(flipped))
    with pytest.raises(FileNotFoundError):
        GridResult.load(str(tmp_path / "missing.npz"))


def test_to_dataframe_is_long_format(grid):
    pd = pytest.importorskip("pandas")
    df = grid.to_dataframe()
    assert isinstance(df, pd.DataFrame)
    assert list(df.columns) == ["epsilon", "alpha", "gamma", "seed", "episode", "return",
                                "intrinsic", "steps", "terminal", "episode_epsilon",
                                "relocations"]
    assert len(df) == grid.returns.size
    means = df.groupby(["epsilon", "gamma"])["return"].mean()
    np.testing.assert_allclose(means.loc[(0.5, 1.0)], grid.returns[2, :, 1].mean(), rtol=1e-6)
    row = df[(df.epsilon == 0.1) & (df.gamma == 0.5) & (df.seed == 1) & (df.episode == 3)]
    assert float(row["steps"].iloc[0]) == grid.steps[1, 0, 0, 1, 3]
    want = grid.terminal[1, 0, 0, 1, 3]
    assert row["terminal"].iloc[0] == (("T0", "T1")[want] if want >= 0 else "time-out")
    assert set(df["terminal"]) <= {"T0", "T1", "time-out"}


def test_to_dataframe_without_pandas_says_what_to_install(grid, monkeypatch):
    monkeypatch.setitem(sys.modules, "pandas", None)  # import pandas now raises ImportError
    with pytest.raises(ImportError, match=r"needs pandas.*pip install 'jaxim\[pandas\]'"):
        grid.to_dataframe()


def test_episodes_csv_has_one_row_per_seed_and_episode(grid):
    compare = {"cpm": grid.sel(epsilon=0.1, gamma=1.0).results,
               "sarsa": grid.sel(epsilon=0.5, gamma=0.5).results}
    chosen = {"cpm": {"epsilon": 0.1, "alpha": 0.5, "gamma": 1.0},
              "sarsa": {"epsilon": 0.5, "alpha": 0.5, "gamma": 0.5}}
    rows = list(csv.DictReader(io.StringIO(outputs.episodes_csv(compare, chosen, ("T0", "T1")))))
    assert len(rows) == 2 * 2 * 4
    assert list(rows[0]) == ["method", "setting", "seed", "episode", "return", "intrinsic",
                             "steps", "terminal"]
    r = [x for x in rows if x["method"] == "sarsa" and x["seed"] == "1" and x["episode"] == "2"]
    assert r[0]["setting"] == "epsilon=0.5;alpha=0.5;gamma=0.5"
    assert float(r[0]["return"]) == pytest.approx(float(grid.returns[2, 0, 0, 1, 2]))
    assert float(r[0]["intrinsic"]) == pytest.approx(float(grid.intrinsic[2, 0, 0, 1, 2]))
    assert int(r[0]["steps"]) == grid.steps[2, 0, 0, 1, 2]
    t = grid.terminal[2, 0, 0, 1, 2]
    assert r[0]["terminal"] == (("T0", "T1")[t] if t >= 0 else "time-out")


def test_arrays_schema_describes_every_array(grid):
    env = jaxim.make("two-goals")
    arrays = {"study_cpm_returns": grid.returns, "study_cpm_terminal": grid.terminal,
              "compare_cpm_q": grid.sel(epsilon=0.1, gamma=1.0, alpha=0.5).q,
              "compare_cpm_last_visit": grid.sel(epsilon=0.1, gamma=1.0, alpha=0.5).last_visit}
    schema = json.loads(outputs.arrays_schema(arrays, env, {"cpm": grid.axes}))
    assert schema["terminal_names"] == ["T0", "T1"] and schema["timeout_index"] == -1
    a = schema["arrays"]
    assert a["study_cpm_returns"]["dims"] == ["epsilon", "alpha", "gamma", "seed", "episode"]
    assert a["study_cpm_returns"]["coords"]["epsilon"] == EPS
    assert a["compare_cpm_q"]["dims"] == ["run", "state", "action"]
    assert a["compare_cpm_q"]["coords"]["action"][-1] == "south-east"
    assert a["compare_cpm_last_visit"]["dims"] == ["run", "state"]
    assert "time-out" in a["study_cpm_terminal"]["units"]
    for k, v in a.items():
        assert v["shape"] == list(arrays[k].shape) and len(v["dims"]) == arrays[k].ndim


@pytest.mark.slow
def test_study_writes_self_describing_arrays_and_episodes_csv(tmp_path):
    from jaxim import study

    out = str(tmp_path / "res")
    assert study.main(["--scenario", "two-goals", "--quick", "--methods", "sarsa,cpm",
                       "--no-figures", "--out", out]) == 0
    arrays, schema = load_study_arrays(os.path.join(out, "arrays.npz"))
    assert set(schema["arrays"]) == set(arrays)
    for k, a in arrays.items():
        assert schema["arrays"][k]["shape"] == list(a.shape), k
    with open(os.path.join(out, "summary.json")) as f:
        summary = json.load(f)
    grid = summary["parameter_study"]["cpm"]["grid"]
    assert schema["arrays"]["study_cpm_returns"]["coords"] == grid
    with open(os.path.join(out, "episodes.csv")) as f:
        rows = list(csv.DictReader(f))
    n, e = summary["sizes"]["eval_seeds"], summary["sizes"]["episodes"]
    assert len(rows) == 2 * n * e
    got = np.array([float(r["return"]) for r in rows if r["method"] == "cpm"]).reshape(n, e)
    np.testing.assert_allclose(got, arrays["compare_cpm_returns"], rtol=1e-6)
    with pytest.raises(ValueError, match="has no __schema__ entry"):
        np.savez(tmp_path / "old.npz", x=np.zeros(2))
        load_study_arrays(str(tmp_path / "old.npz"))
