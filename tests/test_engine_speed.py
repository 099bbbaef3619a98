"""The engine's speed changes keep every number.

``GridWorld.visit_target`` finds the current target's candidate index by a gather from
``relocation_index`` instead of a search over every relocation cell; the engine runs the
relocation under ``lax.cond`` only in iterations where some lane's target moves (docs/design.md
§4). Both must give the draws and cells of the search they replace."""

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxim


def _search_visit_target(env, visits, target, hit, u):
    """The rule of §3.3.3 as it was written before: a search for the current target."""
    visits = visits + int(hit)
    relocated = visits >= env.relocate_every
    cells = env.relocation_cells
    n = len(cells)
    current = int(np.argmax(np.all(cells == np.asarray(target), axis=1)))
    k = min(int(np.float32(u) * np.float32(n - 1)), n - 2)
    k = k + (k >= current)
    return (0 if relocated else visits), (cells[k] if relocated else np.asarray(target)), relocated


@pytest.mark.parametrize("layout", ["relocating", "small"])
def test_relocation_index_is_the_search(layout):
    env = (jaxim.make("relocating") if layout == "relocating"
           else jaxim.make_from_layout("S...\n.#..\n...T", relocate_every=2))
    cells = env.relocation_cells
    flat = cells[:, 0] * env.width + cells[:, 1]
    assert np.array_equal(env.relocation_index[flat], np.arange(len(cells)))
    step = jax.jit(env.visit_target)
    us = np.float32([0.0, 0.3, 0.5, 0.999, np.nextafter(np.float32(1), np.float32(0))])
    for target in cells:
        for visits in range(env.relocate_every):
            for u in us:
                got = step(jnp.int32(visits), jnp.asarray(target), jnp.bool_(True), jnp.float32(u))
                want = _search_visit_target(env, visits, target, True, u)
                assert int(got[0]) == want[0] and bool(got[2]) == want[2]
                assert np.array_equal(np.asarray(got[1]), want[1])


@pytest.mark.slow
def test_lane_pool_simulation_is_the_engine():
    """benchmarks.ablations' lane-pool simulation (the widths table) gives the engine's own
    lane_steps from the agents' lengths, in two queue orders, with the pool refilled (more
    agents per device than lanes) and two phases."""
    from benchmarks import ablations
    from jaxim import engine
    from jaxim.engine import lanes

    env = jaxim.make("two-goals")
    n = 160
    params = engine.make_params(n, epsilon=np.repeat([0.01, 0.3], n // 2), alpha=0.5, gamma=0.9,
                                seed=np.arange(n))
    cfg = engine.Config(episodes=8, horizon=60, lanes=32, return_q=False)
    devices = engine.default_devices()
    per_dev = min(cfg.lanes, -(-n // len(devices)))
    assert per_dev < n / len(devices) and len(lanes.phase_widths(per_dev)) == 2
    for order in (np.arange(n), np.random.default_rng(1).permutation(n)):
        res = engine.run_chunk(env, cfg, params, order, devices, -(-n // len(devices)))
        # run_chunk returns its rows in queue order (row r is agent order[r])
        it = ablations.agent_iterations(res.steps, res.terminal)
        sim = sum(ablations.pool_lane_steps(it[d::len(devices)], lanes.phase_widths(per_dev))
                  for d in range(len(devices)))
        assert sim == res.lane_steps


# ----------------------------------------------------------------------------- shared loops
def _loops_compiled(thunk):
    """``(loops, result)``: the loops the engine compiled (its compile-key misses) while
    ``thunk()`` runs."""
    from jaxim.engine import schedule

    before = schedule._compiled_for.cache_info().misses
    result = thunk()
    return schedule._compiled_for.cache_info().misses - before, result


# A world of a shape no other test uses (loops are shared by shape: GridWorld.loop_key), so
# that which loops exist is up to these tests alone.
_SHARED = jaxim.make_from_layout("S..#..#\n...T...\n.t.....",
                                 target_rewards={"T": 5.0, "t": 1.0})


def test_the_pilot_and_a_small_call_run_in_the_runs_loop():
    """A run with a pilot compiles one loop for both; a smaller call of the same config after it
    (the study's comparison after its grid) runs in that loop too; and an agent's numbers in
    the shared loop are those of the same agent in a loop of its own shape."""
    from jaxim import engine, sweep

    cfg = engine.Config(method=engine.METHODS["im"], episodes=6, horizon=40, lanes=16)
    params, _ = sweep.grid_params((0.05, 0.3), (0.5, 1.0), (0.5, 0.9), 20)  # 160 agents
    devices = engine.default_devices()
    n, big = _loops_compiled(lambda: engine.learn(_SHARED, cfg, params))
    assert n == 1  # the pilot ran (160 >= 2 x 16 lanes x devices) in the run's loop
    few = engine.Params(*(np.asarray(p)[[3, 77, 150]] for p in params))
    n, small = _loops_compiled(lambda: engine.learn(_SHARED, dataclasses.replace(
        cfg, episodes=5, return_q=True), few))
    assert n == 0
    own = engine.run_chunk(_SHARED, dataclasses.replace(cfg, episodes=5, return_q=True), few,
                           np.arange(3), devices, 8, engine.episode_capacity(5))  # its own loop
    for f in ("returns", "intrinsic", "steps", "terminal", "epsilon", "visits", "q"):
        np.testing.assert_array_equal(getattr(small, f), getattr(own, f), err_msg=f)
    for f in ("returns", "intrinsic", "steps", "terminal", "epsilon"):  # E = 5 of E = 6
        np.testing.assert_array_equal(getattr(small, f), getattr(big, f)[[3, 77, 150], :5],
                                      err_msg=f)


def test_a_loop_far_larger_than_the_call_is_not_reused(monkeypatch):
    """The reuse is bounded by the extra bytes (schedule.REUSE_BYTES): past it a call compiles
    a loop of its own shape."""
    from jaxim import engine
    from jaxim.engine import schedule

    cfg = engine.Config(method=engine.METHODS["sarsa"], episodes=4, horizon=20, lanes=16)
    devices = engine.default_devices()
    per = jaxim.budget.per_agent_bytes(_SHARED, engine.episode_capacity(4), True)
    far = schedule.REUSE_BYTES // per + 64
    static = engine.spec.compile_key(cfg)[0]
    key = (schedule.loop_key(_SHARED, static), static, tuple(devices))
    monkeypatch.setitem(schedule._SHAPES, key, {(far, 16)})  # as if compiled (it is not)
    assert schedule.loop_shape(_SHARED, cfg, 8, devices) == (8, 16)
    assert schedule.loop_shape(_SHARED, cfg, 64, devices) == (far, 16)
