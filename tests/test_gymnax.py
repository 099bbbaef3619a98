"""jaxim.gymnax: every world as a gymnax Environment. Its transition against GridWorld.step on
every (state, action) and along random trajectories (jit, vmap), params that vmap (rewards and
the relocation period against worlds built with those values), auto-reset into the same world,
spaces, out-of-range actions, gymnax's wrappers, and the pure-JAX Q-learning example."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest

pytest.importorskip("gymnax")
from gymnax.environments import environment, spaces  # noqa: E402
from gymnax.wrappers.purerl import FlattenObservationWrapper, LogWrapper  # noqa: E402
from jax.experimental import checkify  # noqa: E402

import jaxim  # noqa: E402
import jaxim.gymnax as jg  # noqa: E402

pytestmark = pytest.mark.early(12)

NAMES = jaxim.envs.NAMES
# The fast edit loop checks the two worlds with extra rules (relocation; fruit and pick); the
# full run checks all five.
FAST = ("relocating", "market")
WORLDS = [n if n in FAST else pytest.param(n, marks=pytest.mark.slow) for n in NAMES]
# A small relocating world where random actions reach (and move) the target often.
SMALL = "S...\n....\n...T"


def all_pairs(world, rng):
    """Every (state, action) of ``world`` as a gymnax state batch, with random relocating
    targets/visits and random times."""
    s = np.repeat(np.arange(world.num_states), world.num_actions)
    a = np.tile(np.arange(world.num_actions), world.num_states)
    ws = world.state_from_index(jnp.asarray(s))
    if world.relocate_every:
        cells = world.relocation_cells[rng.integers(0, len(world.relocation_cells), s.size)]
        ws = ws._replace(target=jnp.asarray(cells),
                         visits=jnp.asarray(rng.integers(0, world.relocate_every, s.size),
                                            jnp.int32))
    t = jnp.asarray(rng.integers(0, 100, s.size), jnp.int32)
    state = jg.EnvState(time=t, pos=ws.pos, fruit=ws.fruit, target=ws.target, visits=ws.visits)
    return ws._replace(t=t), state, jnp.asarray(a, jnp.int32)


@pytest.mark.slow
@pytest.mark.parametrize("name", WORLDS)
def test_step_env_matches_gridworld_step_on_every_state_action(name):
    env, params = jg.make(name)
    world = env.world
    assert isinstance(env, environment.Environment)
    rng = np.random.default_rng(1)
    ws, state, actions = all_pairs(world, rng)
    keys = jax.random.split(jax.random.key(3), actions.shape[0])
    ref_state, ref_r, ref_term, ref_info = jax.jit(jax.vmap(world.step))(ws, actions, keys)
    obs, new, r, term, info = jax.jit(jax.vmap(env.step_env, in_axes=(0, 0, 0, None)))(
        keys, state, actions, params)
    np.testing.assert_array_equal(new.pos, ref_state.pos)
    np.testing.assert_array_equal(new.fruit, ref_state.fruit)
    np.testing.assert_array_equal(new.target, ref_state.target)
    np.testing.assert_array_equal(new.visits, ref_state.visits)
    np.testing.assert_array_equal(new.time, ref_state.t)
    np.testing.assert_array_equal(r, ref_r)
    np.testing.assert_array_equal(term, ref_term)
    for f in ("terminal", "goal", "relocated"):
        np.testing.assert_array_equal(info[f], getattr(ref_info, f))
    np.testing.assert_array_equal(obs, world.state_index(ref_state))
    if world.relocate_every:
        assert bool(info["relocated"].any())  # the test reached the relocation rule
    assert bool(term.any()) and bool((r == world.wall_reward).any())


def reference_rollout(world, horizon, key, actions):
    """gymnax's documented step, by hand on GridWorld: split the key, step with the first half,
    and after a terminal or ``horizon`` steps restart the episode in the same world."""

    def body(carry, a):
        key, state = carry
        key, sub = jax.random.split(key)
        k_step, _ = jax.random.split(sub)
        state, r, term, _ = world.step(state, a, k_step)
        trunc = state.t >= horizon
        state = jax.tree.map(lambda x, y: jnp.where(term | trunc, x, y), world.restart(state),
                             state)
        return (key, state), (world.state_index(state), r, term, trunc, state.target)

    return jax.lax.scan(body, (key, world.reset()), actions)[1]


@pytest.mark.slow
def test_step_auto_resets_into_the_same_world_under_jit_and_vmap():
    env, params = jg.make(SMALL, relocate_every=1, max_steps_in_episode=7)
    world = env.world
    n, T = 3, 80
    keys = jax.random.split(jax.random.key(0), n)
    # Mostly moves towards T (south, east, south-east), some bumps and waits.
    actions = jnp.array([2, 4, 8, 8, 1, 0])[jax.random.randint(jax.random.key(1), (n, T), 0, 6)]

    def rollout(key, acts):
        _, state = env.reset(key, params)

        def body(carry, a):
            key, state = carry
            key, sub = jax.random.split(key)
            obs, state, r, term, trunc, info = env.step(sub, state, a, params)
            return (key, state), (obs, r, term, trunc, state.target)

        return jax.lax.scan(body, (key, state), acts)[1]

    got = jax.jit(jax.vmap(rollout))(keys, actions)
    ref = jax.jit(jax.vmap(lambda k, a: reference_rollout(world, 7, k, a)))(keys, actions)
    for g, want in zip(got, ref):
        np.testing.assert_array_equal(g, want)
    obs, r, term, trunc, target = got
    assert bool(term.any()) and bool(trunc.any())
    # The target moved and persisted across episodes (a reset_env would put it back).
    assert bool((np.asarray(target) != world.initial_target).any())


def test_final_observation_is_where_the_episode_ended():
    env, params = jg.make("two-goals")
    _, state = env.reset(jax.random.key(0), params)
    west = env.world.action_names.index("west")
    for _ in range(4):  # T1 is 4 steps west of S
        obs, state, r, term, trunc, info = env.step(jax.random.key(1), state, west, params)
    assert bool(term) and float(r) == 10.0 and int(obs) == env.world.start_index
    assert int(info["final_observation"]) == int(env.world.state_index(
        env.world.state_from_index(env.world.start_index - 4)))
    assert env.world.terminal_names[int(info["terminal"])] == "T1" and int(state.time) == 0


@pytest.mark.parametrize("name", ["traps", pytest.param("market", marks=pytest.mark.slow)])
def test_params_vmap_over_rewards_matches_worlds_built_with_them(name):
    env, params = jg.make(name)
    world = env.world
    walls, traps = [-1.0, -2.0, -0.5], [-1.0, -3.0, 0.0]
    scale = jnp.array([1.0, 2.0, -1.0])
    batch = jax.tree.map(lambda *x: jnp.stack(x), *[
        params.replace(wall_reward=w, trap_reward=t, terminal_rewards=params.terminal_rewards * s)
        for w, t, s in zip(walls, traps, scale)])
    ws, state, actions = all_pairs(world, np.random.default_rng(0))
    keys = jax.random.split(jax.random.key(0), actions.shape[0])
    per_pair = jax.vmap(env.step_env, in_axes=(0, 0, 0, None))
    _, _, r, _, _ = jax.jit(jax.vmap(per_pair, in_axes=(None, None, None, 0)))(
        keys, state, actions, batch)
    for i, (w, t, s) in enumerate(zip(walls, traps, np.asarray(scale))):
        if world.is_market:
            other = jaxim.make(name, wall_reward=w, trap_reward=t,
                               fruit_rewards=tuple(world.terminal_rewards * s))
        else:
            other = jaxim.make(name, wall_reward=w, trap_reward=t,
                               target_rewards={"T": float(world.terminal_rewards[0] * s)})
        ref = jax.jit(jax.vmap(other.step))(ws, actions, keys)[1]
        np.testing.assert_allclose(r[i], ref, rtol=0, atol=1e-6)


@pytest.mark.slow
def test_params_vmap_over_relocation_period_matches_worlds_built_with_it():
    env, params = jg.make(SMALL, relocate_every=3)
    periods = [1, 2, 5]
    batch = jax.tree.map(lambda *x: jnp.stack(x),
                         *[params.replace(relocate_every=k) for k in periods])
    # The agent one step north of T (T at (2, 3)) with 0..4 earlier visits, then south onto T.
    visits = jnp.arange(5, dtype=jnp.int32)
    state = jg.EnvState(time=jnp.zeros(5, jnp.int32), pos=jnp.tile(jnp.array([1, 3]), (5, 1)),
                        fruit=jnp.zeros(5, jnp.int32), target=jnp.tile(jnp.array([2, 3]), (5, 1)),
                        visits=visits)
    south = env.world.action_names.index("south")
    keys = jax.random.split(jax.random.key(4), 5)
    step = jax.vmap(env.step_env, in_axes=(0, 0, None, None))
    _, got, _, term, info = jax.jit(jax.vmap(step, in_axes=(None, None, None, 0)))(
        keys, state, south, batch)
    assert bool(term.all())
    for i, k in enumerate(periods):
        world = jaxim.make_from_layout(SMALL, relocate_every=k)
        v = visits[:k]  # a world of period k never holds k or more visits
        ws = jaxim.envs.EnvState(pos=state.pos[:k], fruit=state.fruit[:k],
                                 target=state.target[:k], visits=v, t=state.time[:k])
        ref, _, _, ref_info = jax.jit(jax.vmap(world.step, in_axes=(0, None, 0)))(ws, south,
                                                                          keys[:k])
        np.testing.assert_array_equal(got.visits[i, :k], ref.visits)
        np.testing.assert_array_equal(got.target[i, :k], ref.target)
        np.testing.assert_array_equal(info["relocated"][i, :k], ref_info.relocated)
        assert info["relocated"][i, :k].tolist() == [False] * (k - 1) + [True]


def test_spaces():
    env, params = jg.make("market")
    assert isinstance(env.action_space(params), spaces.Discrete)
    assert env.action_space(params).n == 10 == env.num_actions
    assert env.observation_space(params).n == 800
    obs, _ = env.reset(jax.random.key(0), params)
    assert bool(env.observation_space(params).contains(obs))
    hot, hp = jg.make("market", observation="onehot")
    obs, _ = hot.reset(jax.random.key(0), hp)
    assert obs.shape == (800,) and float(obs[env.world.start_index]) == 1.0 and obs.sum() == 1
    assert isinstance(hot.observation_space(hp), spaces.Box)


def test_out_of_range_actions():
    env, params = jg.make("gridworld")
    _, state = env.reset(jax.random.key(0), params)
    for bad in (42, -3, 9, np.array([1, 12]), 1.5):
        with pytest.raises(ValueError, match=r"out of range.*allowed: integers 0\.\.8 \(wait"):
            env.step(jax.random.key(0), state, bad, params)
    # Traced: flagged in info; with check_actions, checkify raises it.
    info = jax.jit(env.step)(jax.random.key(0), state, 42, params)[-1]
    assert bool(info["invalid_action"])
    assert not bool(jax.jit(env.step)(jax.random.key(0), state, 8, params)[-1]["invalid_action"])
    checked, cparams = jg.make("gridworld", check_actions=True)
    step = jax.jit(checkify.checkify(checked.step))
    err, _ = step(jax.random.key(0), state, jnp.int32(42), cparams)
    with pytest.raises(checkify.JaxRuntimeError, match="action 42 is out of range"):
        err.throw()
    err, _ = step(jax.random.key(0), state, jnp.int32(3), cparams)
    assert err.get() is None


def test_make_errors_and_inputs():
    with pytest.raises(ValueError, match="unknown world 'gridwrld'; valid names: gridworld"):
        jg.make("gridwrld")
    with pytest.raises(ValueError, match="observation must be one of"):
        jg.make("gridworld", observation="pixels")
    with pytest.raises(ValueError, match="max_steps_in_episode must be a positive integer"):
        jg.make("gridworld", max_steps_in_episode=0)
    with pytest.raises(ValueError, match="need a name or a layout"):
        jg.make(jaxim.make("traps"), relocate_every=3)
    env, params = jg.make("S.T", target_rewards={"T": 2.0})
    assert env.world.optimal_steps.tolist() == [2] and params.terminal_rewards.tolist() == [2.0]
    assert jg.make(jaxim.make("traps"))[0].world.name == "traps"


def test_runs_under_gymnax_wrappers():
    base, params = jg.make(SMALL, observation="onehot", max_steps_in_episode=5)
    env = LogWrapper(FlattenObservationWrapper(base))
    assert env.observation_space(params).shape == (12,)
    obs, state = env.reset(jax.random.key(0), params)
    acts = jax.random.randint(jax.random.key(1), (40,), 0, 9)

    def body(state, xs):
        k, a = xs
        obs, state, r, term, trunc, info = env.step(k, state, a, params)
        return state, (r, term | trunc, info["returned_episode_returns"])

    _, (r, done, logged) = jax.lax.scan(body, state, (jax.random.split(jax.random.key(2), 40),
                                                       acts))
    r, done, logged = map(np.asarray, (r, done, logged))
    ends = np.flatnonzero(done)
    assert ends.size >= 2
    start = 0
    for e in ends:  # the wrapper's logged return is the sum of the episode's rewards
        assert np.isclose(logged[e], r[start:e + 1].sum())
        start = e + 1


def load_example():
    path = Path(__file__).resolve().parent.parent / "examples" / "gymnax_q_learning.py"
    spec = importlib.util.spec_from_file_location("gymnax_q_learning", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.mark.slow
def test_q_learning_example_learns_the_first_grid_world():
    example = load_example()
    _, lengths = example.main(num_seeds=4)
    optimum = jaxim.make("gridworld").optimal_steps_by_name()["T0"]
    assert optimum == 19
    assert (np.asarray(lengths) <= 1.5 * optimum).all(), lengths


def test_q_learning_example_untrained_does_not_reach_the_target():
    # The learning test above could pass with a broken path-length measure; an all-zero Q table
    # (first-index argmax = wait forever) must be reported as never arriving.
    example = load_example()
    env, params = jg.make("gridworld")
    q = jnp.zeros((env.world.num_states, env.world.num_actions))
    assert int(example.greedy_path_length(env, params, q, max_steps=50)) == 50


@pytest.mark.parametrize("name", WORLDS)
def test_legacy_is_terminal_and_discount_agree_with_step(name):
    env, params = jg.make(name)
    rng = np.random.default_rng(4)
    _, state, actions = all_pairs(env.world, rng)
    keys = jax.random.split(jax.random.key(2), actions.shape[0])
    _, new, _, term, info = jax.jit(jax.vmap(env.step_env, in_axes=(0, 0, 0, None)))(
        keys, state, actions, params)
    is_term = jax.vmap(env.is_terminal, in_axes=(0, None))(new, params)
    discount = jax.vmap(env.discount, in_axes=(0, None))(new, params)
    keep = ~np.asarray(info["relocated"])  # a relocating visit leaves the target elsewhere
    np.testing.assert_array_equal(np.asarray(is_term)[keep], np.asarray(term)[keep])
    np.testing.assert_array_equal(np.asarray(discount)[keep], 1.0 - np.asarray(term)[keep])
    assert np.asarray(term).any() and not np.asarray(term).all()
    # is_terminal does not include the time limit; is_truncated does
    late = new.replace(time=jnp.full_like(new.time, params.max_steps_in_episode))
    assert not np.asarray(jax.vmap(env.is_terminal, in_axes=(0, None))(late, params))[
        ~np.asarray(term)].any()


def test_one_gymnax_floor_everywhere():
    import re
    root = Path(__file__).resolve().parent.parent
    floors = set(re.findall(r'"gymnax>=([\d.]+)"', (root / "pyproject.toml").read_text()))
    assert len(floors) == 1, floors
    (floor,) = floors
    assert f"gymnax>={floor}" in (root / "jaxim" / "gymnax.py").read_text()
    api = (root / "docs" / "api.md").read_text()
    assert f"gymnax >= {floor}" in api
    assert set(re.findall(r"gymnax ?>= ?([\d.]+)", api)) == {floor}
