"""jaxim.results: GridResult queries (scalars for axes, sel with lists, isel, dir), what it
says about itself (world, layout, config, seed, versions; repr), save/load round trips in
another process, load's verification (tampered records, oversize entries), to_dataframe and
to_xarray, combining methods, and the study's self-describing arrays.npz loaded back as
results."""

from __future__ import annotations

import csv
import dataclasses
import io
import json
import os
import subprocess
import sys
import tracemalloc
import zipfile

import numpy as np
import pytest

import jaxim
from jaxim import engine
from jaxim import io as jio
from jaxim import results as jresults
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
    assert (a.world, a.layout, a.config, a.seed, a.versions) == \
        (b.world, b.layout, b.config, b.seed, b.versions)
    assert [type(v) for vals in a.axes.values() for v in vals] == \
        [type(v) for vals in b.axes.values() for v in vals]
    for f in dataclasses.fields(engine.Results):
        x, y = getattr(a.results, f.name), getattr(b.results, f.name)
        if f.name == "extras":  # a world's statistics, by name
            assert sorted(x) == sorted(y)
            for k in x:
                assert x[k].dtype == y[k].dtype, k
                np.testing.assert_array_equal(x[k], y[k], err_msg=k)
        elif isinstance(x, np.ndarray):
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


def test_a_result_says_what_produced_it(grid):
    env = jaxim.make("two-goals")
    assert grid.world == "two-goals" and grid.layout == env.layout.text
    assert grid.seed == 0 and grid.method == "cpm"
    cfg = grid.config
    assert (cfg["episodes"], cfg["horizon"], cfg["theta"], cfg["lanes"]) == (4, 60, 10, 16)
    assert cfg["method"] == {"td": "sarsa", "schedule": "constant", "intrinsic": "cpm"}
    assert cfg["c"] == -100.0 and cfg["beta"] == 0.1 and cfg["tau"] == 0.1
    assert set(grid.versions) == {"jaxim", "jax", "numpy", "python"}
    assert grid.versions["jaxim"] == jaxim.__version__
    r = repr(grid)
    assert len(r) < 200 and "'cpm'" in r and "'two-goals'" in r and "epsilon: 3" in r
    assert "episodes=4" in r and "agents=12" in r
    # c on the grid: an axis, not a constant
    g = run_grid(env, "im", c=[-100.0, -50.0], seeds=1, episodes=2, horizon=20, lanes=8, seed=7)
    assert "c" not in g.config and g.axes["c"] == [-100.0, -50.0] and g.seed == 7


def test_saved_in_one_process_loaded_in_another(grid, tmp_path):
    path = str(tmp_path / "grid.npz")
    grid.save(path)
    code = ("import json, sys; from jaxim.results import GridResult; "
            "g = GridResult.load(sys.argv[1]); "
            "print(json.dumps([g.world, g.layout, g.config, g.seed, g.versions, g.method, "
            "g.axes, float(g.returns.sum())]))")
    out = subprocess.run([sys.executable, "-c", code, path], capture_output=True, text=True,
                         check=True, env={**os.environ, "JAX_PLATFORMS": "cpu"})
    world, layout, config, seed, versions, method, axes, total = json.loads(out.stdout)
    assert (world, layout, config, seed, versions, method, axes) == \
        (grid.world, grid.layout, grid.config, grid.seed, grid.versions, grid.method, grid.axes)
    assert total == pytest.approx(float(grid.returns.sum()))


def _entries(path):
    with zipfile.ZipFile(path) as zf:
        return {i.filename: zf.read(i) for i in zf.infolist()}


def _write_entries(path, entries):
    with zipfile.ZipFile(path, "w") as zf:
        for name, data in entries.items():
            zf.writestr(name, data)


def _retouch(path, out, **changes):
    """The file at ``path`` with record fields changed and its checksum recomputed, as a
    careful forger would."""
    arrays, meta = jio.read_arrays(path)
    meta.update(changes)
    jio.write_arrays(out, arrays, meta)


def test_load_refuses_foreign_and_corrupt_files(grid, tmp_path):
    text = tmp_path / "notes.npz"
    text.write_text("not a zip file")
    with pytest.raises(jio.FileCheckError, match="notes.npz: cannot be read"):
        GridResult.load(str(text))
    other = tmp_path / "other.npz"
    np.savez(other, x=np.arange(3))
    with pytest.raises(jio.FileCheckError, match=r"other.npz: has no jaxim record"):
        GridResult.load(str(other))
    good = str(tmp_path / "good.npz")
    grid.save(good)
    # One array changed, the record left alone: the checksum catches it.
    tampered = tmp_path / "tampered.npz"
    with np.load(good) as z:
        entries = {k: z[k] for k in z.files}
    entries["steps"] = entries["steps"] + 1
    np.savez(tampered, **entries)
    with pytest.raises(jio.FileCheckError, match="checksum does not match"):
        GridResult.load(str(tampered))
    entries["steps"] = entries["steps"] - 1
    del entries["visits"]
    np.savez(tampered, **entries)
    with pytest.raises(jio.FileCheckError, match=r"arrays missing \['visits'\]"):
        GridResult.load(str(tampered))
    # Bytes flipped inside the file: zip's CRC (or the checksum) refuses it.
    raw = bytearray(open(good, "rb").read())
    with zipfile.ZipFile(good) as zf:
        info = zf.getinfo("returns.npy")
    spot = info.header_offset + 30 + len(info.filename) + 200
    raw[spot] ^= 0xFF
    flipped = tmp_path / "flipped.npz"
    flipped.write_bytes(bytes(raw))
    with pytest.raises(jio.FileCheckError, match="flipped.npz"):
        GridResult.load(str(flipped))
    with pytest.raises(jio.FileCheckError, match="missing.npz: does not exist"):
        GridResult.load(str(tmp_path / "missing.npz"))


@pytest.mark.parametrize("changes,needle", [
    ({"kind": "something"}, "kind is 'something'"),
    ({"axes": [1, 2]}, "record field 'axes' is \\[1, 2\\], not a dict"),
    ({"axes": {"epsilon": "abc", "seed": [0, 1]}}, "axis 'epsilon' is 'abc'"),
    ({"axes": {"epsilon": [0.1], "seed": [0, 1]}}, "the axes make 2 agents"),
    ({"method": None}, "record field 'method' is None"),
    ({"world": 3}, "record field 'world' is 3"),
    ({"config": "x"}, "record field 'config' is 'x'"),
    ({"seed": "zero"}, "record field 'seed' is 'zero'"),
    ({"terminal_names": ["T0"]}, "terminal values outside -1..0"),
    ({"terminal_names": [1, 2]}, "are not all strings"),
    ({"useful_steps": 1.5}, "'useful_steps' is 1.5"),
])
def test_load_refuses_every_tampered_record_with_one_error(grid, tmp_path, changes, needle):
    good = str(tmp_path / "good.npz")
    grid.save(good)
    bad = str(tmp_path / "bad.npz")
    _retouch(good, bad, **changes)
    with pytest.raises(jio.FileCheckError, match=needle):
        GridResult.load(bad)


def test_load_refuses_wrong_arrays_under_a_valid_checksum(grid, tmp_path):
    good = str(tmp_path / "good.npz")
    grid.save(good)
    arrays, meta = jio.read_arrays(good)
    arrays["steps"] = arrays["steps"].astype(np.float32)
    jio.write_arrays(str(tmp_path / "bad.npz"), arrays, meta)
    with pytest.raises(jio.FileCheckError, match="array 'steps' is <f4"):
        GridResult.load(str(tmp_path / "bad.npz"))
    arrays, meta = jio.read_arrays(good)
    arrays["visits"] = arrays["visits"][:, :5]
    jio.write_arrays(str(tmp_path / "bad.npz"), arrays, meta)
    with pytest.raises(jio.FileCheckError, match=r"array 'last_visit' is <i4\[12, 100\], which "
                                                  "does not fit 12 agents x 5 states"):
        GridResult.load(str(tmp_path / "bad.npz"))


def test_load_refuses_oversize_files_before_reading_them(grid, tmp_path):
    good = str(tmp_path / "good.npz")
    grid.save(good)
    entries = _entries(good)
    # An .npy header that claims 10^9 float32 (4 GB) over the few bytes the entry holds.
    data = entries["returns.npy"]
    header_len = int.from_bytes(data[8:10], "little")
    header = data[10:10 + header_len].decode("latin1")
    shape = str(tuple(grid.results.returns.shape))
    fake = header.replace(shape, "(1000000000,)").ljust(header_len)[:header_len - 1] + "\n"
    entries["returns.npy"] = data[:10] + fake.encode("latin1") + data[10 + header_len:]
    huge = str(tmp_path / "huge.npz")
    _write_entries(huge, entries)
    assert os.path.getsize(huge) < 2_000_000
    tracemalloc.start()
    try:
        with pytest.raises(jio.FileCheckError, match="claims <f4\\[1000000000\\]"):
            GridResult.load(huge)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert peak < 50_000_000
    with pytest.raises(jio.FileCheckError, match="more than the 1000 allowed"):
        GridResult.load(good, max_bytes=1000)


def test_chunk_files_of_the_earlier_layout_still_load(tmp_path):
    """Chunks (jaxim.sweep.save_results) keep their format: a file written by write_arrays
    without the size checks reads back the same."""
    from jaxim.sweep import load_results, save_results
    g = run_grid(jaxim.make("gridworld"), "sarsa", seeds=2, episodes=3, horizon=30, lanes=8)
    path = str(tmp_path / "chunk.npz")
    save_results(path, g.results)
    back = load_results(path)
    np.testing.assert_array_equal(back.returns, g.results.returns)


def test_to_dataframe_is_long_format(grid):
    pd = pytest.importorskip("pandas")
    df = grid.to_dataframe()
    assert isinstance(df, pd.DataFrame)
    assert list(df.columns) == ["method", "epsilon", "alpha", "gamma", "seed", "episode", "return",
                                "intrinsic", "steps", "terminal", "episode_epsilon"]
    assert len(df) == grid.returns.size
    means = df.groupby(["epsilon", "gamma"])["return"].mean()
    np.testing.assert_allclose(means.loc[(0.5, 1.0)], grid.returns[2, :, 1].mean(), rtol=1e-6)
    row = df[(df.epsilon == 0.1) & (df.gamma == 0.5) & (df.seed == 1) & (df.episode == 3)]
    assert float(row["steps"].iloc[0]) == grid.steps[1, 0, 0, 1, 3]
    want = grid.terminal[1, 0, 0, 1, 3]
    assert row["terminal"].iloc[0] == (("T0", "T1")[want] if want >= 0 else "time-out")
    assert set(df["terminal"]) <= {"T0", "T1", "time-out"} and set(df["method"]) == {"cpm"}


def test_methods_combine_into_one_table(grid):
    pytest.importorskip("pandas")
    sarsa = run_grid(jaxim.make("two-goals"), "sarsa", c=[-100.0], seeds=2, episodes=4,
                     horizon=60, lanes=16)
    df = jresults.to_dataframe([grid, sarsa])
    assert len(df) == grid.returns.size + sarsa.returns.size
    assert df.groupby("method").size().to_dict() == {"cpm": grid.returns.size,
                                                     "sarsa": sarsa.returns.size}
    assert df[df.method == "cpm"]["c"].isna().all()  # an axis only sarsa has
    mean = df[df.method == "sarsa"]["return"].mean()
    assert mean == pytest.approx(float(sarsa.returns.mean()))
    df = jresults.to_dataframe({"A": grid, "B": grid.sel(epsilon=0.1)})
    assert df.groupby("method").size().to_dict() == {"A": 48, "B": 16}
    with pytest.raises(TypeError, match="takes GridResults, got dict"):
        jresults.to_dataframe([{}])


def test_to_xarray_has_named_dims_coords_and_provenance(grid):
    pytest.importorskip("xarray")
    ds = grid.to_xarray()
    assert ds["returns"].dims == ("epsilon", "alpha", "gamma", "seed", "episode")
    assert ds["q"].dims == ("epsilon", "alpha", "gamma", "seed", "state", "action")
    assert list(ds["epsilon"].values) == EPS
    np.testing.assert_array_equal(ds["steps"].sel(epsilon=0.1, gamma=1.0).values,
                                  grid.sel(epsilon=0.1, gamma=1.0).steps)
    np.testing.assert_array_equal(ds["episode_epsilon"].values, grid.epsilon)
    assert ds.attrs["world"] == "two-goals" and ds.attrs["method"] == "cpm"
    assert json.loads(ds.attrs["config"]) == grid.config


def test_to_xarray_without_xarray_says_what_to_install(grid, monkeypatch):
    monkeypatch.setitem(sys.modules, "xarray", None)
    with pytest.raises(ImportError, match=r"needs xarray.*pip install 'jaxim\[xarray\]'"):
        grid.to_xarray()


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
    with pytest.raises(jio.FileCheckError, match="has no jaxim record"):
        np.savez(tmp_path / "old.npz", x=np.zeros(2))
        load_study_arrays(str(tmp_path / "old.npz"))
    # the study's file is jaxim's one array format: an array changed after writing is caught
    with np.load(os.path.join(out, "arrays.npz")) as z:
        entries = {k: z[k] for k in z.files}
    entries["compare_cpm_returns"] = entries["compare_cpm_returns"] + 1
    np.savez(tmp_path / "tampered.npz", **entries)
    with pytest.raises(jio.FileCheckError, match="checksum does not match"):
        load_study_arrays(str(tmp_path / "tampered.npz"))
    # ... and loads back as results, the same numbers by method
    back = jresults.load_study(out)
    assert set(back["study"]) == set(back["compare"]) == {"sarsa", "cpm"}
    cmp = back["compare"]["cpm"]
    np.testing.assert_array_equal(cmp.returns, arrays["compare_cpm_returns"])
    assert cmp.axes == {"seed": list(range(n))} and cmp.terminal_names == ("T0", "T1")
    st = back["study"]["sarsa"]
    assert {k: v for k, v in st.axes.items() if k != "seed"} == \
        summary["parameter_study"]["sarsa"]["grid"]
    np.testing.assert_array_equal(st.terminal, arrays["study_sarsa_terminal"])
    # the provenance run_grid gave (the world's name, the base seed, its config), not the summary
    assert st.epsilon is None and st.world == "two-goals" and st.seed == 0
    assert st.config["episodes"] == e and st.config != summary
    row = st.sel(epsilon=st.axes["epsilon"][0]).isel(seed=0)
    assert row.returns.shape[-1] == e
    pd = pytest.importorskip("pandas")
    df = jresults.to_dataframe(back["compare"])
    assert isinstance(df, pd.DataFrame) and "episode_epsilon" not in df.columns


def test_a_worlds_extras_survive_save_load_and_the_tables(tmp_path):
    """The relocating world's extras (relocations, target_cell) through save/load, sel,
    to_dataframe and to_xarray, by name; a file whose extra is not an integer array is
    refused."""
    g = run_grid(jaxim.make_from_layout("S...\n.#..\n...T", relocate_every=2), "sarsa",
                 epsilon=[0.1], alpha=[0.5], gamma=[0.5, 0.9], seeds=2, episodes=6, horizon=60)
    assert set(g.results.extras) == {"relocations", "target_cell"} and g.relocations.sum() > 0
    path = str(tmp_path / "reloc.npz")
    g.save(path)
    assert_same(GridResult.load(path), g)
    assert g.sel(gamma=0.9).relocations.shape == (1, 1, 2, 6)
    pd = pytest.importorskip("pandas")
    df = g.to_dataframe()
    assert list(df.columns)[-2:] == ["relocations", "target_cell"]
    assert int(df["relocations"].sum()) == int(g.relocations.sum())
    assert isinstance(df, pd.DataFrame)
    arrays, meta = jio.read_arrays(path)
    arrays["target_cell"] = arrays["target_cell"].astype(np.float32)
    jio.write_arrays(path, arrays, meta)
    with pytest.raises(jio.FileCheckError, match="array 'target_cell' is <f4"):
        GridResult.load(path)
