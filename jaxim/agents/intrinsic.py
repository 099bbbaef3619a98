"""Competence-based intrinsic rewards (§3.4, Alg. 4-6) and the future-work variants.

All take the level of misachievement ``l_g`` of the terminal just reached and return ``r_i``,
which the learner adds to the external reward of that step (``r = r_e + r_i``, §3.4). Every
division is guarded as the algorithms say, so no NaN or inf can come out. The rewards are
computed in the float type of the constant ``c`` (``beta`` for the count bonus), float32 at the
least: a float64 run's per-agent constants make them float64.
"""

import jax.numpy as jnp


def misachievement(optimal_steps, steps, band=0.0):
    """Level of misachievement ``l_g = |p*_g - p_g|`` (§3.4): ``p*_g`` the fewest actions from S
    to g, ``p_g`` the actions taken this episode. Ranged misachievement (§4.2, §5.3 future work):
    ``l_g <= band`` counts as full competence (0); ``band = 0`` is the thesis's definition."""
    l = jnp.abs(jnp.asarray(optimal_steps, jnp.float32) - jnp.asarray(steps, jnp.float32))
    return jnp.where(l <= band, 0.0, l)


def _float(x):
    """``x`` as an array of its own float type, float32 at the least (a Python number or an
    integer: float32)."""
    return jnp.asarray(x, jnp.result_type(x, jnp.float32))


def _guarded_ratio(c, d):
    """``c / d``, and ``c`` where ``d == 0`` (the guard of Alg. 4-6)."""
    zero = d == 0
    return jnp.where(zero, c, c / jnp.where(zero, 1.0, d))


def im_reward(l, c=-100.0):
    """Incompetence motivation (Alg. 4): ``c / l_g``, ``c`` if ``l_g = 0``; ``c < 0``."""
    return _guarded_ratio(_float(c), l)


def cm_reward(l, c=-100.0):
    """Competence motivation (Alg. 5): ``-c / l_g``, ``-c`` if ``l_g = 0``."""
    return _guarded_ratio(-_float(c), l)


def cpm_reward(l, mean_previous, n_previous, c=-100.0, first_visit="zero-reward"):
    """Competence progress motivation (Alg. 6): ``c / (mean_l - l_g)``, ``c`` if the difference
    is 0, with ``mean_l`` the mean misachievement of the previous (at most theta) visits to g.

    Alg. 6 leaves the first visit open (no previous visit, ``n_previous = 0``):
    ``first_visit="zero-reward"`` gives r_i = 0 there (docs/design.md §3.6, the default);
    ``"zero-mean"`` takes the empty mean as 0, so r_i = c / (0 - l_g) = -c / l_g (c if l_g = 0)."""
    c = _float(c)
    if first_visit == "zero-mean":
        return _guarded_ratio(c, jnp.where(n_previous > 0, mean_previous, 0.0) - l)
    if first_visit != "zero-reward":
        raise ValueError(f"first_visit must be 'zero-reward' or 'zero-mean', got {first_visit!r}")
    r = _guarded_ratio(c, mean_previous - l)
    return jnp.where(n_previous > 0, r, 0.0)


def window_mean(window, n_previous, theta: int, total=None):
    """CPM's window (Alg. 6, thesis §3.4.3): goal g's last (at most ``theta``) misachievements
    held in a ring ``window`` ``[..., theta]`` into which ``n_previous`` have been written.
    Returns ``(mean, k)``: ``k = min(n_previous, theta)`` the entries the mean is over and their
    mean (0 where ``k = 0``, the first visit). ``total``: the sum over the last axis
    (``jnp.sum`` by default; the engine passes its unrolled column sum, docs/design.md §4.5).
    The next misachievement enters at :func:`window_slot`."""
    k = jnp.minimum(n_previous, theta)
    masked = jnp.where(jnp.arange(theta) < k[..., None], window, 0.0)
    return (jnp.sum(masked, axis=-1) if total is None else total(masked)) / jnp.maximum(k, 1), k


def window_slot(n_previous, theta: int):
    """Where the next misachievement enters CPM's ring window (the oldest entry, once full)."""
    return n_previous % theta


def count_reward(visits, beta=0.1):
    """Knowledge-based count bonus (the end of §4.2 suggests "a growing negative intrinsic reward
    for already explored states"): ``-beta * log(1 + n(s'))``, ``n(s')`` the agent's earlier
    visits to the state it enters. Given on every step, not only at terminals."""
    beta = _float(beta)
    return -beta * jnp.log1p(jnp.asarray(visits, beta.dtype))
