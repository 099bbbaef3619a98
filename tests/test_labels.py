"""Grid labels: the agent stored at a grid index ran with that index's epsilon, alpha, gamma, c
and seed. Each cell of a grid run is rerun alone and compared bit for bit; the
seed from the documented rule, computed here; the per-episode epsilon record read back."""

import numpy as np
import pytest

import jaxim
from jaxim import engine
from jaxim.sweep import run_grid

AXES = dict(epsilon=[0.05, 0.4], alpha=[0.25, 0.75, 1.0], gamma=[0.3, 0.95], c=[-100.0, -300.0])
SIZES = dict(seeds=2, episodes=6, horizon=60, seed=7)
FIELDS = ("returns", "intrinsic", "steps", "terminal", "visits", "q")


@pytest.fixture(scope="module")
def grid():
    env = jaxim.make("two-goals")  # T1 is 4 steps away: goals are reached, so c matters
    return env, run_grid(env, "im", **AXES, **SIZES)


def _cell(g, idx):
    return {f: getattr(g, f)[idx] for f in FIELDS}


def test_every_axis_changes_what_an_agent_does(grid):
    """The label tests below can fail: moving along any axis changes some agent's record."""
    _, g = grid
    names = list(g.axes)
    for k, name in enumerate(names):
        if len(g.axes[name]) < 2:
            continue
        assert any(not np.array_equal(np.take(getattr(g, f), 0, axis=k),
                                      np.take(getattr(g, f), 1, axis=k)) for f in FIELDS), name


@pytest.mark.slow
def test_each_cell_matches_a_run_of_that_cell_alone(grid):
    env, g = grid
    for i, e in enumerate(AXES["epsilon"]):
        for j, a in enumerate(AXES["alpha"]):
            for k, gm in enumerate(AXES["gamma"]):
                for m, c in enumerate(AXES["c"]):
                    alone = run_grid(env, "im", epsilon=[e], alpha=[a], gamma=[gm], c=[c],
                                     **SIZES)
                    want = _cell(g, (i, j, k, m))
                    got = _cell(alone, (0, 0, 0, 0))
                    for f in FIELDS:
                        np.testing.assert_array_equal(got[f], want[f], err_msg=f"{f} at "
                                                      f"epsilon={e}, alpha={a}, gamma={gm}, c={c}")


def test_seed_index_i_runs_the_documented_seed(grid):
    """Seed index i under base b is (b * 1000003 + i) mod 2**32 (jaxim.sweep.agent_seeds),
    run here as a lone agent through the engine."""
    env, g = grid
    cfg = engine.Config(method=engine.resolve_method("im"), episodes=SIZES["episodes"],
                        horizon=SIZES["horizon"])
    for i in range(SIZES["seeds"]):
        seed = (SIZES["seed"] * 1_000_003 + i) % 2**32
        p = engine.make_params(epsilon=[AXES["epsilon"][1]], alpha=[AXES["alpha"][2]],
                               gamma=[AXES["gamma"][0]], c=[AXES["c"][1]],
                               seed=np.array([seed], np.uint32))
        lone = engine.learn(env, cfg, p)
        np.testing.assert_array_equal(lone.returns[0], g.returns[1, 2, 0, 1, i])
        np.testing.assert_array_equal(lone.steps[0], g.steps[1, 2, 0, 1, i])
        np.testing.assert_array_equal(lone.q[0], g.q[1, 2, 0, 1, i])
    assert not np.array_equal(g.returns[..., 0, :], g.returns[..., 1, :])


def test_per_episode_epsilon_record_matches_the_label(grid):
    _, g = grid
    eps = np.asarray(AXES["epsilon"], np.float32)
    np.testing.assert_array_equal(g.epsilon, np.broadcast_to(
        eps[:, None, None, None, None, None], g.epsilon.shape))


def test_settings_list_is_in_flat_grid_order(grid):
    _, g = grid
    settings = g.settings()
    for flat, idx in enumerate(np.ndindex(*g.shape[:-1])):
        assert settings[flat] == {n: g.axes[n][i] for n, i in zip(g.axes, idx)}
