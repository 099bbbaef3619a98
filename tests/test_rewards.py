"""jaxim.rewards: the thesis's intrinsic rewards for any JAX agent, against the tabular engine.

The engine records each episode's intrinsic return (``Results.intrinsic``) together with how
the episode ended (``terminal``) and its length (``steps``). IM, CM and CPM give r_i only on the
step that reaches a goal, so replaying the engine's episodes -- one transition per episode, the
goal it reached and its p_g -- through the pure functions must give the engine's numbers, episode
by episode. The count bonus depends on the whole trajectory; its total over a run depends only on
how often each state was entered, which the engine returns (``visits``). Both comparisons run
under ``jit(vmap(...))`` over agents with different c, theta windows and both CPM first-visit
readings. The wrapper is checked on random trajectories of jaxim's gymnax worlds against the
pure functions and a NumPy recount, and inside gymnax's own wrappers.
"""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxim
from jaxim import rewards
from jaxim.sweep import run_grid

C_AXIS = [-100.0, -37.0]


@functools.lru_cache(maxsize=None)
def engine_run(world: str, method: str, theta: int = 10, band: float = 0.0,
               cpm_first: str = "zero-reward"):
    env = jaxim.make(world)
    g = run_grid(env, method, epsilon=0.2, alpha=0.5, gamma=0.9, c=C_AXIS, seeds=3,
                 episodes=40, horizon=150, theta=theta, band=band, cpm_first=cpm_first,
                 beta=0.3)
    return env, g


def replay(env, g, method, theta, band, cpm_first):
    """Per-episode r_i of the pure rule over the engine's episodes, every agent at once."""
    r = g.results
    cs = np.repeat(np.asarray(C_AXIS, np.float32), 3)  # the c axis is before the seed axis
    rule = functools.partial(rewards.cpm, first_visit=cpm_first) if method == "cpm" \
        else rewards.get(method)

    optimal = np.asarray(env.optimal_steps)

    def one_agent(c, terminal, steps):
        rs = rewards.init(optimal, c=c, theta=theta, band=band)

        def body(rs, x):
            return rule(rs, rewards.Transition(goal=x[0], steps=x[1]))

        return jax.lax.scan(body, rs, (terminal, steps))[1]

    return np.asarray(jax.jit(jax.vmap(one_agent))(jnp.asarray(cs), jnp.asarray(r.terminal),
                                                   jnp.asarray(r.steps)))


CASES = [("two-goals", "im", 10, 0.0, "zero-reward"),
         ("two-goals", "cm", 10, 2.0, "zero-reward"),
         ("two-goals", "cpm", 3, 0.0, "zero-reward"),
         ("market", "cpm", 4, 1.0, "zero-mean"),
         pytest.param("market", "im", 10, 0.0, "zero-reward", marks=pytest.mark.slow),
         pytest.param("two-goals", "cpm", 10, 0.0, "zero-mean", marks=pytest.mark.slow)]


@pytest.mark.parametrize("world,method,theta,band,cpm_first", CASES)
def test_replayed_episodes_give_the_engines_intrinsic_returns(world, method, theta, band,
                                                              cpm_first):
    env, g = engine_run(world, method, theta, band, cpm_first)
    r = g.results
    assert (r.terminal >= 0).mean() > 0.5, "too few goals reached to test anything"
    if method == "cpm":  # the window wraps round (more visits to a goal than theta)
        assert max((r.terminal[0] == k).sum() for k in range(len(g.terminal_names))) > theta
    got = replay(env, g, method, theta, band, cpm_first)
    np.testing.assert_allclose(got, r.intrinsic, rtol=1e-6, atol=1e-6)
    # the c axis changes the numbers (so vmap over c is really tested)
    assert not np.allclose(got[:3], got[3:])


def test_count_bonus_total_matches_the_engine():
    env, g = engine_run("two-goals", "count")
    r = g.results
    # arrivals by steps: the engine's visits count every episode's start as a visit of S
    arrivals = r.visits.copy()
    arrivals[:, env.start_index] -= r.returns.shape[1]
    longest = int(arrivals.sum(axis=1).max())
    seqs = np.full((arrivals.shape[0], longest), -1, np.int32)
    for i, a in enumerate(arrivals):
        s = np.repeat(np.arange(env.num_states), a)
        seqs[i, :s.size] = np.random.default_rng(i).permutation(s)  # order does not matter

    optimal = np.asarray(env.optimal_steps)

    def total(seq):
        rs = rewards.init(optimal, beta=0.3, num_states=env.num_states)
        rs, ri = jax.lax.scan(lambda rs, s: rewards.count(rs, rewards.Transition(-1, 0, s)),
                              rs, seq)
        return ri.sum(), rs.visits

    tot, visits = jax.jit(jax.vmap(total))(jnp.asarray(seqs))
    np.testing.assert_allclose(np.asarray(tot), r.intrinsic.sum(axis=1), rtol=2e-5)
    np.testing.assert_array_equal(np.asarray(visits), arrivals)


def test_hand_values():
    rs = rewards.init([19.0, 4.0], c=-100.0, theta=2)
    step = jax.jit(lambda rs, g, p: rewards.cpm(rs, rewards.Transition(g, p)))
    assert float(rewards.im(rs, rewards.Transition(0, 24))[1]) == pytest.approx(-20.0)
    assert float(rewards.im(rs, rewards.Transition(0, 19))[1]) == -100.0
    assert float(rewards.cm(rs, rewards.Transition(1, 6))[1]) == pytest.approx(50.0)
    assert float(rewards.im(rs, rewards.Transition(-1, 6))[1]) == 0.0  # no goal, no reward
    rs, r = step(rs, 1, 9)        # first visit: l = 5, no past -> 0
    assert float(r) == 0.0
    rs, r = step(rs, 1, 7)        # l = 3 against mean 5: -100 / 2
    assert float(r) == pytest.approx(-50.0)
    rs, r = step(rs, 1, 8)        # l = 4 against mean(5, 3) = 4: no progress -> c
    assert float(r) == -100.0
    rs, r = step(rs, 1, 4)        # l = 0 against the window (3, 4) of theta = 2: -100 / 3.5
    assert float(r) == pytest.approx(-100.0 / 3.5)
    rs, r = step(rs, -1, 4)       # nothing reached: nothing changes
    assert float(r) == 0.0 and rs.hist_n.tolist() == [0, 4]
    rs = rewards.init([3.0], beta=0.5, num_states=4)
    for k in range(3):
        rs, r = rewards.count(rs, rewards.Transition(-1, 0, 2))
        assert float(r) == pytest.approx(-0.5 * np.log1p(k))


def test_bad_input_is_refused_with_the_value():
    with pytest.raises(ValueError, match="theta must be a positive integer.*0"):
        rewards.init([4.0], theta=0)
    with pytest.raises(ValueError, match="optimal_steps.*1-D"):
        rewards.init([[4.0]])
    with pytest.raises(ValueError, match="band must be >= 0.*-1"):
        rewards.init([4.0], band=-1.0)
    with pytest.raises(ValueError, match="c must be a finite number.*nan"):
        rewards.init([4.0], c=float("nan"))
    with pytest.raises(ValueError, match="unknown intrinsic reward 'icm'; allowed: none, im"):
        rewards.get("icm")
    with pytest.raises(ValueError, match="num_states"):
        rewards.count(rewards.init([4.0]), rewards.Transition(-1, 1, 0))
    with pytest.raises(ValueError, match="count needs the state entered"):
        rewards.count(rewards.init([4.0], num_states=3), rewards.Transition(-1, 1))


# ------------------------------------------------------------------ the gymnax wrapper
gymnax = pytest.importorskip("gymnax")
import jaxim.gymnax as jg  # noqa: E402


def rollout(env, params, num_agents, num_steps, cs):
    """Random actions through the wrapped env, one reward state per agent (c from ``cs``)."""

    def agent(key, c):
        k0, key = jax.random.split(key)
        rs0 = rewards.init(env.world.optimal_steps, c=c, theta=3,
                           num_states=env.world.num_states)
        obs, state = env.reset(k0, params, rs0)

        def body(state, key):
            ka, ks = jax.random.split(key)
            a = jax.random.randint(ka, (), 0, env.num_actions)
            time = state.env_state.time
            _, state, r, term, trunc, info = env.step(ks, state, a, params)
            return state, dict(r=r, r_e=info["r_e"], r_i=info["r_i"], goal=info["goal"],
                               steps=time + 1, entered=info["final_observation"])

        return jax.lax.scan(body, state, jax.random.split(key, num_steps))

    keys = jax.random.split(jax.random.key(5), num_agents)
    return jax.jit(jax.vmap(agent))(keys, jnp.asarray(cs, jnp.float32))


@pytest.mark.parametrize("reward", [pytest.param("im", marks=pytest.mark.slow),
                                    pytest.param("cpm", marks=pytest.mark.slow), "count"])
def test_wrapper_rewards_are_the_pure_functions_on_random_trajectories(reward):
    base, params = jg.make("S.T\n.t.", max_steps_in_episode=12)
    env = rewards.wrap(base, reward, theta=3)
    cs = [-100.0, -10.0]
    final, out = rollout(env, params, 2, 400, cs)
    out = jax.tree.map(np.asarray, out)
    np.testing.assert_allclose(out["r"], out["r_e"] + out["r_i"], rtol=1e-6)
    assert (out["goal"] >= 0).sum() > 20
    world = env.world
    for i, c in enumerate(cs):
        if reward == "count":  # NumPy recount of earlier arrivals
            n = np.zeros(world.num_states, int)
            want = []
            for s in out["entered"][i]:
                want.append(-0.1 * np.log1p(n[s]))
                n[s] += 1
            np.testing.assert_allclose(out["r_i"][i], want, rtol=1e-5, atol=1e-6)
            np.testing.assert_array_equal(np.asarray(final.reward_state.visits[i]), n)
            continue
        # one transition at a time through the pure rule, outside the env
        rs = rewards.init(world.optimal_steps, c=c, theta=3)
        want = []
        for g, p in zip(out["goal"][i], out["steps"][i]):
            rs, r = rewards.get(reward)(rs, rewards.Transition(int(g), int(p)))
            want.append(float(r))
        np.testing.assert_allclose(out["r_i"][i], want, rtol=1e-5)
        hit = out["goal"][i] >= 0
        assert np.all(out["r_i"][i][~hit] == 0)
        if reward == "im":
            assert np.all(out["r_i"][i][hit] < 0)
    if reward != "count":
        assert not np.allclose(out["r_i"][0], out["r_i"][1])  # c differs per agent


def test_wrapper_inside_gymnax_wrappers_and_auto_reset_keeps_competence():
    from gymnax.wrappers.purerl import FlattenObservationWrapper, LogWrapper
    base, params = jg.make("S.T\n.t.", observation="onehot", max_steps_in_episode=30)
    env = LogWrapper(FlattenObservationWrapper(rewards.wrap(base, "cpm")))
    obs, state = env.reset(jax.random.key(0), params)
    step = jax.jit(env.step)
    actions = jax.random.randint(jax.random.key(1), (200,), 0, base.num_actions)
    for k in range(200):
        obs, state, r, term, trunc, info = step(jax.random.key(k), state, actions[k], params)
    rs = state.env_state.reward_state
    assert int(rs.hist_n.sum()) >= 1  # goals counted across episodes, never cleared
    assert obs.shape == (base.world.num_states,)


def test_wrapper_refuses_what_it_cannot_use():
    base, params = jg.make("two-goals")
    with pytest.raises(ValueError, match="unknown intrinsic reward 'xx'"):
        rewards.wrap(base, "xx")
    with pytest.raises(TypeError, match="jaxim.gymnax.make"):
        rewards.wrap(object(), "im")
    with pytest.raises(TypeError, match="RewardState"):
        rewards.IntrinsicWrapper(base, "im", rewards.read_jaxim(base), {"c": -100})
