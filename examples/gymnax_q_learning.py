"""Tabular Q-learning in pure JAX on a jaxim world through its gymnax interface.

The PureJaxRL shape: one agent's whole training is a ``lax.scan`` over environment steps, and
``vmap`` runs many agents (seeds, and here also learning rates) at once in one compiled call.
The environment resets itself at each episode's end (gymnax's auto-reset), so the loop never
branches. Run it as ``python examples/gymnax_q_learning.py``: it trains 8 agents (seeds, with
learning rates 0.3 to 0.7) for 50,000 steps each on the first grid world and prints each one's
greedy path length from S to T0. With these defaults they are 19 or 20 steps, by seed (the BFS
optimum is 19; tests/test_gymnax.py holds every seed to at most 1.5 times it).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

import jaxim.gymnax


def train(key, env, params, num_steps: int, alpha=0.5, gamma=0.95, epsilon=0.1):
    """One agent's Q table after ``num_steps`` epsilon-greedy Q-learning steps (Alg. 1 of the
    thesis: ``Q(s,a) += alpha * (r + gamma * max_a' Q(s',a') - Q(s,a))``, no bootstrap from a
    terminal)."""
    n_s = env.observation_space(params).n
    n_a = env.action_space(params).n
    key, reset_key = jax.random.split(key)
    obs, state = env.reset(reset_key, params)

    def one_step(carry, key):
        q, obs, state = carry
        k_explore, k_action, k_tie, k_env = jax.random.split(key, 4)
        # Greedy with ties broken at random: with Q = 0 everywhere at first, a first-index
        # argmax would always wait (action 0) and never find the target.
        row = q[obs]
        greedy = jnp.argmax(jnp.where(row == row.max(), jax.random.uniform(k_tie, (n_a,)), -1.0))
        action = jnp.where(jax.random.uniform(k_explore) < epsilon,
                           jax.random.randint(k_action, (), 0, n_a), greedy)
        next_obs, state, reward, terminated, _, info = env.step(k_env, state, action, params)
        # With auto-reset, next_obs after the episode's end is already S of the next episode:
        # bootstrap from the observation the episode ended in, and not at all from a terminal.
        last = info["final_observation"]
        target = reward + gamma * jnp.max(q[last]) * (1.0 - terminated)
        q = q.at[obs, action].add(alpha * (target - q[obs, action]))
        return (q, next_obs, state), reward

    q0 = jnp.zeros((n_s, n_a), jnp.float32)
    (q, _, _), rewards = jax.lax.scan(one_step, (q0, obs, state), jax.random.split(key, num_steps))
    return q, rewards


def greedy_path_length(env, params, q, max_steps: int = 200):
    """Steps the greedy policy of ``q`` takes from S to a terminal (``max_steps`` if it never
    gets there)."""
    _, state = env.reset(jax.random.key(0), params)

    def one_step(carry, key):
        obs, state, done, length = carry
        action = jnp.argmax(q[obs])
        obs, state, _, terminated, _, _ = env.step(key, state, action, params)
        length = length + (~done).astype(jnp.int32)
        return (obs, state, done | terminated, length), None

    obs = env.observe(None, state, None, params)
    init = (obs, state, jnp.zeros((), bool), jnp.zeros((), jnp.int32))
    (_, _, done, length), _ = jax.lax.scan(one_step, init, jax.random.split(jax.random.key(1),
                                                                             max_steps))
    return jnp.where(done, length, max_steps)


def main(num_seeds: int = 8, num_steps: int = 50_000):
    env, params = jaxim.gymnax.make("gridworld", max_steps_in_episode=500)
    keys = jax.random.split(jax.random.key(0), num_seeds)
    alphas = jnp.linspace(0.3, 0.7, num_seeds)
    run = jax.jit(jax.vmap(lambda k, a: train(k, env, params, num_steps, alpha=a)))
    q, rewards = run(keys, alphas)
    lengths = jax.vmap(lambda q: greedy_path_length(env, params, q))(q)
    print(f"greedy path lengths from S: {lengths.tolist()} "
          f"(BFS optimum {env.world.optimal_steps_by_name()['T0']})")
    return q, lengths


if __name__ == "__main__":
    main()
