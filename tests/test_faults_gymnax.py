"""gymnax ``EnvParams`` a world cannot run, and actions given by name, are named in a
``ValueError`` before anything runs; traced params (``vmap`` over them) are left alone."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxim import gymnax


@pytest.fixture(scope="module")
def relocating():
    env, params = gymnax.make("relocating", max_steps_in_episode=50)
    _, state = env.reset(jax.random.PRNGKey(0), params)
    return env, params, state


@pytest.mark.parametrize("change, needle", [
    (dict(max_steps_in_episode=0), "max_steps_in_episode must be a positive integer"),
    (dict(max_steps_in_episode=-3), "max_steps_in_episode must be a positive integer"),
    (dict(relocate_every=0), "relocate_every must be a positive integer"),
    (dict(terminal_rewards=jnp.zeros(3)), "terminal_rewards has shape (3,); 'relocating' has 1"),
    (dict(terminal_rewards=jnp.array([jnp.inf])), "terminal_rewards must be finite"),
    (dict(wall_reward=1e39), "wall_reward must be finite numbers within +-3.4e38"),
    (dict(trap_reward=float("nan")), "trap_reward must be finite"),
])
def test_bad_params_are_named_in_step_and_reset(change, needle, relocating):
    env, params, state = relocating
    bad = params.replace(**change)
    with pytest.raises(ValueError) as e:
        env.step(jax.random.PRNGKey(1), state, 1, bad)
    assert needle in str(e.value)
    with pytest.raises(ValueError):
        env.reset(jax.random.PRNGKey(1), bad)


@pytest.mark.parametrize("action", ["east", np.array(["north"]), None])
def test_an_action_that_is_no_number_is_named_with_the_names(action, relocating):
    env, params, state = relocating
    with pytest.raises(ValueError, match=r"is not a number; 'relocating' takes integers 0..8, "
                                         r"in this order: wait, north"):
        env.step(jax.random.PRNGKey(1), state, action, params)


def test_good_and_traced_params_still_run(relocating):
    env, params, state = relocating
    _, _, reward, _, _, _ = env.step(jax.random.PRNGKey(1), state, 1, params)
    assert np.isfinite(reward)
    stacked = jax.tree.map(lambda x: jnp.stack([x, x]), params)
    rewards = jax.vmap(lambda p: env.step(jax.random.PRNGKey(1), state, 1, p)[2])(stacked)
    assert rewards.shape == (2,)
