"""Epsilon-greedy action choice (Alg. 3) and the time-decreasing epsilon (TDE, §3.3.5)."""

import jax.numpy as jnp

from .columns import col_max, columns


def greedy_mask(q, random_ties: bool = True):
    """Boolean [..., A]: the actions the greedy part of Alg. 3 may return. With ``random_ties``
    every maximiser (ties broken uniformly at random, docs/design.md §3.1); else the first one."""
    m = col_max(q)
    cols = [c == m for c in columns(q)]
    if not random_ties:
        seen = jnp.zeros(m.shape, bool)
        first = []
        for c in cols:
            first.append(c & ~seen)
            seen = seen | c
        cols = first
    return jnp.stack(cols, axis=-1)


def epsilon_greedy(q, epsilon, u_explore, u_action, u_tie, random_ties: bool = True):
    """Alg. 3: with probability ``epsilon`` a uniformly random action, else a maximiser of ``q``.

    Randomness comes in as uniforms in [0, 1) so the caller owns the generator:
    ``u_explore < epsilon`` explores, ``u_action`` picks the random action, ``u_tie`` picks
    uniformly among tied maximisers (only one of the two is used in a step, so a caller may pass
    the same number for both). ``q``: [..., A]; returns int32 [...].
    """
    n_actions = q.shape[-1]
    u_action, u_tie = jnp.asarray(u_action), jnp.asarray(u_tie)
    mask = columns(greedy_mask(q, random_ties))
    n_ties = sum(c.astype(jnp.int32) for c in mask)
    k = jnp.minimum((u_tie * n_ties).astype(jnp.int32), n_ties - 1)
    # the (k+1)-th maximiser's index = number of positions whose running count is still <= k
    running = jnp.zeros_like(n_ties)
    greedy = jnp.zeros_like(n_ties)
    for c in mask:
        running = running + c.astype(jnp.int32)
        greedy = greedy + (running <= k).astype(jnp.int32)
    random = jnp.minimum((u_action * n_actions).astype(jnp.int32), n_actions - 1)
    return jnp.where(u_explore < epsilon, random, greedy).astype(jnp.int32)


def policy_probs(q, epsilon, random_ties: bool = True):
    """Action probabilities of ``epsilon_greedy`` at ``q`` ([..., A]), for expected SARSA."""
    n_actions = q.shape[-1]
    mask = greedy_mask(q, random_ties).astype(q.dtype)
    n_ties = sum(columns(mask))
    eps = jnp.asarray(epsilon, q.dtype)[..., None]
    return eps / n_actions + (1 - eps) * mask / n_ties[..., None]


def tde_epsilon(episode, episodes, tau=0.1, epsilon0=0.5, scale=None):
    """Time-decreasing epsilon (§3.3.5, Fig A.9), docs/design.md §3.7's reading.

    ``epsilon0`` for the first quarter of the ``episodes``, then
    ``epsilon0 * exp(-(episode - E/4) / (tau * E))``. The printed caption formula
    ``0.5 e^{-(t - 0.75E) / 0.5E}`` exceeds 1 at t = E/4; with ``tau = 0.5`` this keeps its
    denominator, ``tau = 0.1`` (default) ends near 3e-4.

    ``episodes`` may be a traced value; ``scale``, where given, is ``tau * E`` already rounded
    to float32 (the engine computes it on the host, so a traced E gives the numbers a Python E
    gives).
    """
    episode = jnp.asarray(episode, jnp.float32)
    if not isinstance(episodes, (int, float)):
        episodes = jnp.asarray(episodes, jnp.float32)
    quarter = episodes / 4.0
    decayed = epsilon0 * jnp.exp(-(episode - quarter) / (tau * episodes if scale is None
                                                         else scale))
    return jnp.where(episode < quarter, epsilon0, decayed).astype(jnp.float32)
