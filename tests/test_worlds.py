"""The worlds as modules (jaxim.envs.worlds) and the mechanic interface: the registry is built
from the modules, a world without a mechanic carries no extras, the relocating world's extras
come back by name and the chunk checker checks them (docs/design.md §1.4, §2)."""

import os
import sys
import warnings

import numpy as np
import pytest

import jaxim
from jaxim import engine, io, sweep
from jaxim.envs import registry, variants, worlds
from jaxim.envs.mechanic import Mechanic, statistics

GRID = dict(epsilon=[0.1], alpha=[0.5, 1.0], gamma=[0.5], seeds=3, episodes=12, horizon=150,
            max_batch=3)


def test_the_registry_is_built_from_one_module_per_world():
    mods = worlds.modules()
    assert tuple(m.NAME for m in mods) == tuple(registry.WORLDS)[:5] == jaxim.thesis.SCENARIOS
    for m in mods:
        for attr in ("LAYOUT", "KWARGS", "DESCRIPTION", "LABEL", "SENTENCES", "VARIANTS"):
            assert getattr(m, attr), (m.NAME, attr)
        env = jaxim.make(m.NAME)
        assert env.layout.text == jaxim.make_from_layout(m.LAYOUT).layout.text
        assert variants.SENTENCES[m.NAME] == m.SENTENCES
        assert variants.VARIANTS[m.NAME] == m.VARIANTS


def test_reading_a_world_module_imports_no_jax():
    import subprocess
    code = ("import sys; from jaxim.envs.worlds import gridworld, market, traps, two_goals; "
            "import jaxim.envs.layouts; print('jax' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         env={**os.environ, "PYTHONPATH": os.getcwd()}, check=True)
    assert out.stdout.strip() == "False"


@pytest.mark.parametrize("name", ["gridworld", "two-goals", "traps", "market"])
def test_a_static_world_has_no_mechanic_and_no_extras(name):
    env = jaxim.make(name)
    assert env.mechanic is None and statistics(env.mechanic) == ()
    res = engine.learn(env, engine.Config(episodes=3, horizon=40), engine.make_params(4))
    assert res.extras == {}
    with pytest.raises(AttributeError, match="extras: none"):
        res.relocations


def test_the_relocating_world_declares_its_statistics():
    env = jaxim.make_from_layout("S...\n.#..\n...T", relocate_every=2)
    assert isinstance(env.mechanic, Mechanic)
    assert env.mechanic.statistics == ("relocations", "target_cell")
    res = engine.learn(env, engine.Config(episodes=12, horizon=300),
                       engine.make_params(6, epsilon=0.1, alpha=0.5, gamma=0.9))
    assert set(res.extras) == {"relocations", "target_cell"}
    assert res.relocations is res.extras["relocations"]
    assert res.relocations.dtype == np.int32 and res.relocations.sum() > 0
    free = ~env.layout.walls.reshape(-1)
    assert free[res.target_cell].all()  # a target stands on free cells only
    # the target's cell changes exactly after an episode with a relocation
    moved = res.target_cell[:, 1:] != res.target_cell[:, :-1]
    np.testing.assert_array_equal(moved, res.relocations[:, :-1] > 0)


def test_grid_results_read_extras_by_name_and_keep_them():
    g = sweep.run_grid(jaxim.make("relocating"), "sarsa", **{**GRID, "max_batch": None})
    assert g.relocations.shape == g.returns.shape
    assert "target_cell" in dir(g)
    assert np.array_equal(g.isel(seed=1).relocations, g.relocations[..., 1, :])


def _run(cache):
    return sweep.run_grid(jaxim.make("relocating"), "sarsa", cache_dir=cache, **GRID)


def _forge(path, name, value):
    arrays, meta = io.read_arrays(path)
    arrays[name] = arrays[name].copy()
    arrays[name][0, 0] = value
    io.write_arrays(path, arrays, meta)


def _drop(path, name):
    arrays, meta = io.read_arrays(path)
    del arrays[name]
    io.write_arrays(path, arrays, meta)


@pytest.mark.slow
@pytest.mark.parametrize("fault, needle", [
    (lambda p: _forge(p, "relocations", -1), "relocations outside [0, steps]"),
    (lambda p: _forge(p, "target_cell", 100), "target_cell outside [0, 100)"),
    (lambda p: _drop(p, "target_cell"), "holds the statistics ['relocations']"),
])
def test_the_chunk_checker_checks_a_mechanics_extras(tmp_path, fault, needle):
    cache = str(tmp_path)
    ref = _run(cache)
    files = sorted(os.path.join(cache, f) for f in os.listdir(cache) if f.endswith(".npz"))
    fault(files[0])
    with pytest.warns(sweep.ChunkRejected) as record:
        again = _run(cache)
    assert any(needle in str(w.message) for w in record), [str(w.message) for w in record]
    for k in ("returns", "relocations", "target_cell"):
        np.testing.assert_array_equal(getattr(again, k), getattr(ref, k), err_msg=k)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        _run(cache)  # the recomputed chunk verifies


def test_one_scenario_record_per_world():
    """thesis.RECORDS: one record per world, in the registry's order; the by-name views and the
    world modules' labels are read from it."""
    from jaxim import thesis
    from jaxim.reproduce.figures import WORLD

    assert tuple(r.name for r in thesis.RECORDS) == thesis.SCENARIOS == worlds_names()
    for r in thesis.RECORDS:
        assert thesis.scenario(r.name) is r
        assert (thesis.EPISODES[r.name], thesis.EVAL_SEEDS[r.name],
                thesis.METHODS_BY_SCENARIO[r.name], thesis.PUBLISHED[r.name]) == \
            (r.episodes, r.eval_seeds, r.methods, r.published)
        assert set(r.published) == set(r.methods)
        assert WORLD[r.name] == r.label
    assert [m.LABEL for m in worlds.modules()] == [r.label for r in thesis.RECORDS]
    assert thesis.scenario("market").episodes == 300 and thesis.scenario("market").eval_seeds == 20
    with pytest.raises(ValueError, match="no scenario 'maze'; scenarios: gridworld, two-goals"):
        thesis.scenario("maze")


def worlds_names():
    return tuple(m.NAME for m in worlds.modules())
