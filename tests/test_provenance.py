"""What a loaded result says about where it came from, and the units of its arrays."""

import pytest

import jaxim
from jaxim import io, results, study_arrays


def test_to_xarray_gives_every_variable_its_units():
    pytest.importorskip("xarray")
    g = jaxim.sweep.run_grid(jaxim.make("two-goals"), "sarsa", seeds=2, episodes=5)
    ds = g.to_xarray()
    assert ds["returns"].attrs == {"units": "reward",
                                   "description": "external reward summed over the episode"}
    assert ds["steps"].attrs["units"] == "steps" and ds["visits"].attrs["units"] == "count"
    assert all("units" in ds[v].attrs for v in ds.data_vars)
    assert set(results.UNITS) >= set(ds.data_vars)


def test_a_studys_provenance_record_is_checked_before_it_is_used():
    good = {"world": "market", "layout": "S.T", "config": {"episodes": 3}, "seed": 4,
            "versions": {"jaxim": "x"}}
    assert study_arrays._provenance("p", good, {}, {}) == good
    for k, v in (("seed", "4"), ("seed", True), ("config", []), ("world", None)):
        with pytest.raises(io.FileCheckError, match=f"provenance field '{k}'"):
            study_arrays._provenance("p", {**good, k: v}, {}, {})
    # a study written without the record: the schema's world description and the summary
    old = study_arrays._provenance("p", None, {"world": "GridWorld('market', ...)"}, {"seed": 2})
    assert old == {"world": "GridWorld('market', ...)", "config": {"seed": 2}, "seed": 2}


def test_a_mechanics_statistics_carry_the_units_its_world_declares():
    import jaxim
    from jaxim import results
    from jaxim.sweep import run_grid

    env = jaxim.make("relocating")
    r = run_grid(env, "sarsa", epsilon=[0.1], alpha=[0.5], gamma=[0.5], seeds=2, episodes=2,
                 horizon=50)
    ds = r.to_xarray()
    for name in env.mechanic.statistics:
        assert (ds[name].attrs["units"], ds[name].attrs["description"]) == \
            env.mechanic.units[name]
    assert not set(env.mechanic.statistics) & set(results.UNITS)  # the world's own words
