"""The pure rule functions of jaxim.agents against hand-computed values: TD targets and updates
(Alg. 1-2, terminal vs time-out discount), epsilon-greedy (Alg. 3) and its probabilities, TDE
(§3.3.5, docs/design.md §3.7), the competence-based intrinsic rewards IM / CM / CPM (Alg. 4-6,
docs/design.md §3.5-3.6), ranged misachievement and the count bonus. Each is checked eagerly and
under ``jit`` (and, where it matters, under ``vmap``)."""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxim.agents import (cm_reward, count_reward, cpm_reward, epsilon_greedy,
                          expected_sarsa_greedy_target, expected_sarsa_target, greedy_mask, im_reward, misachievement,
                          policy_probs, q_learning_target, sarsa_target, tde_epsilon, td_update)

F32 = dict(rtol=1e-6, atol=1e-6)


@pytest.fixture(params=["eager", "jit"])
def mode(request):
    """Call a rule function eagerly or jitted (static Python arguments stay static)."""
    if request.param == "eager":
        return lambda f, *args, **kw: f(*args, **kw)
    return lambda f, *args, **kw: _jitted(f, tuple(sorted(kw.items())))(*args)


_JITTED = {}


def _jitted(f, kw):
    if (f, kw) not in _JITTED:
        _JITTED[f, kw] = jax.jit(lambda *a: f(*a, **dict(kw)))
    return _JITTED[f, kw]


def f32(x):
    return jnp.asarray(x, jnp.float32)


# ----------------------------------------------------------------------------- TD rules
Q_T = f32([0.0, 2.0, 4.0, -1.0])  # Q(s_t, .) of a tiny table


def test_sarsa_target_bootstraps_with_the_discount(mode):
    # r + discount * Q(s_t, a_t): a step that did not end (incl. a time-out) uses gamma,
    assert np.isclose(mode(sarsa_target, f32(1.0), f32(0.9), Q_T, jnp.int32(1)), 1.0 + 0.9 * 2.0)
    assert np.isclose(mode(sarsa_target, f32(1.0), f32(0.9), Q_T, jnp.int32(3)), 1.0 - 0.9)
    # ... a terminal step passes discount 0: no bootstrap, whatever Q(s_t, .) holds.
    assert mode(sarsa_target, f32(1.0), f32(0.0), Q_T, jnp.int32(2)) == 1.0
    assert mode(sarsa_target, f32(-3.0), f32(0.0), f32([1e6, -1e6, 0, 0]), jnp.int32(0)) == -3.0


def test_q_learning_target_uses_the_max(mode):
    assert np.isclose(mode(q_learning_target, f32(1.0), f32(0.9), Q_T), 1.0 + 0.9 * 4.0)
    assert mode(q_learning_target, f32(1.0), f32(0.0), Q_T) == 1.0
    assert np.isclose(mode(q_learning_target, f32(0.0), f32(0.5), f32([-3.0, -2.0, -5.0, -2.5])),
                      -1.0)


def test_expected_sarsa_target_is_the_policy_expectation(mode):
    probs = f32([0.1, 0.2, 0.3, 0.4])
    expect = 1.0 + 0.5 * (0.1 * 0 + 0.2 * 2 + 0.3 * 4 + 0.4 * -1)
    assert np.isclose(mode(expected_sarsa_target, f32(1.0), f32(0.5), Q_T, probs), expect)
    assert mode(expected_sarsa_target, f32(1.0), f32(0.0), Q_T, probs) == 1.0
    # With the greedy policy it is the Q-learning target; with a one-hot on a_t, SARSA's.
    onehot = f32([0, 0, 1, 0])
    assert np.isclose(mode(expected_sarsa_target, f32(1.0), f32(0.9), Q_T, onehot),
                      mode(q_learning_target, f32(1.0), f32(0.9), Q_T))
    probs = policy_probs(Q_T, 0.2)
    assert np.isclose(mode(expected_sarsa_target, f32(0.0), f32(1.0), Q_T, probs),
                      0.05 * (0 + 2 + 4 - 1) + 0.8 * 4.0)


@pytest.mark.parametrize("random_ties", [True, pytest.param(False, marks=pytest.mark.slow)])
@pytest.mark.parametrize("mode", ["eager", pytest.param("jit", marks=pytest.mark.slow)],
                         indirect=True)
def test_closed_form_expected_sarsa_equals_the_policy_expectation(mode, random_ties):
    """eps * mean Q + (1 - eps) * max Q is sum_a pi(a|s) Q(s, a) for either tie rule, ties
    included (rows 0-1 tie at the max), under jit and vmap."""
    q = f32([[1.0, 3.0, 3.0, -2.0], [0.0, 0.0, 0.0, 0.0], [-1.0, 2.5, 0.5, 2.0]])
    eps = f32([0.1, 0.5, 1.0])
    r, d = f32([1.0, -1.0, 0.0]), f32([0.9, 0.0, 0.5])
    want = expected_sarsa_target(r, d, q, policy_probs(q, eps, random_ties))
    got = mode(expected_sarsa_greedy_target, r, d, q, eps)
    np.testing.assert_allclose(got, want, **F32)
    np.testing.assert_allclose(got[2], 0.5 * (1.0 * 1.0), **F32)   # eps 1: the mean, 4 / 4
    one = jax.vmap(expected_sarsa_greedy_target)(r, d, q, eps)
    np.testing.assert_allclose(one, want, **F32)


def test_td_update(mode):
    assert np.isclose(mode(td_update, f32(2.0), f32(4.0), f32(0.5)), 3.0)
    assert mode(td_update, f32(2.0), f32(4.0), f32(0.0)) == 2.0   # alpha 0: no learning
    assert mode(td_update, f32(2.0), f32(4.0), f32(1.0)) == 4.0   # alpha 1: the target
    assert np.isclose(mode(td_update, f32(-1.0), f32(-3.0), f32(0.25)), -1.5)


def test_hand_computed_sarsa_episode():
    """Two SARSA updates on a 2-state table by hand: a time-out that bootstraps (gamma) and a
    terminal that does not."""
    q = np.array([[0.0, 1.0], [2.0, 0.0]], np.float32)  # Q[s, a]
    alpha, gamma = f32(0.5), f32(0.9)
    # step s0 --a1--> s1, r = -1, time-out; next action at s1 is a0 (Q = 2): bootstraps
    tgt = sarsa_target(f32(-1.0), gamma, f32(q[1]), jnp.int32(0))
    q[0, 1] = td_update(f32(q[0, 1]), tgt, alpha)
    assert np.isclose(q[0, 1], 1.0 + 0.5 * (-1.0 + 0.9 * 2.0 - 1.0))  # 0.9
    # step s1 --a0--> terminal, r = 10: discount 0
    tgt = sarsa_target(f32(10.0), f32(0.0), f32(q[0]), jnp.int32(1))
    q[1, 0] = td_update(f32(q[1, 0]), tgt, alpha)
    assert np.isclose(q[1, 0], 2.0 + 0.5 * (10.0 - 2.0))  # 6
    np.testing.assert_allclose(q, [[0.0, 0.9], [6.0, 0.0]], **F32)


def test_td_rules_vmap_over_a_batch():
    r = f32([1.0, 2.0, 3.0])
    d = f32([0.9, 0.0, 0.5])
    q = f32([[0.0, 1.0], [5.0, 5.0], [-2.0, -4.0]])
    a = jnp.array([1, 0, 1], jnp.int32)
    np.testing.assert_allclose(jax.vmap(sarsa_target)(r, d, q, a), [1.9, 2.0, 1.0], **F32)
    np.testing.assert_allclose(sarsa_target(r, d, q, a), [1.9, 2.0, 1.0], **F32)
    np.testing.assert_allclose(jax.vmap(q_learning_target)(r, d, q), [1.9, 2.0, 2.0], **F32)


# ----------------------------------------------------------------------------- epsilon-greedy
U_GRID = jnp.asarray((np.arange(4096) + 0.5) / 4096, jnp.float32)  # evenly spread u in (0, 1)


def eg(q, eps, u0, u1, random_ties=True):
    q = jnp.broadcast_to(f32(q), jnp.shape(u0) + (len(q),))
    return np.asarray(jax.jit(epsilon_greedy, static_argnums=5)(
        q, f32(eps), f32(u0), f32(u1), f32(u1), random_ties))


def test_epsilon_zero_never_explores():
    q = [0.0, 1.0, 5.0, 2.0]
    # u0 = 0 is not < 0: greedy even at the very bottom of [0, 1)
    for u0 in (0.0, 1e-7, 0.5, 0.9999999):
        assert (eg(q, 0.0, jnp.full(4096, u0), U_GRID) == 2).all()


def test_epsilon_one_always_explores_uniformly():
    q = [0.0, 1.0, 5.0, 2.0, 0.0, 0.0, 0.0, 0.0, 0.0]
    a = eg(q, 1.0, U_GRID[::-1], U_GRID)
    counts = np.bincount(a, minlength=9)
    assert counts.sum() == 4096 and counts.min() >= 4096 // 9 - 1 and counts.max() <= 4096 // 9 + 1
    # floor(u1 * A), and the top of [0, 1) stays in range
    assert eg(q, 1.0, jnp.zeros(1), jnp.full(1, 0.0))[0] == 0
    assert eg(q, 1.0, jnp.zeros(1), jnp.full(1, 0.99999994))[0] == 8
    assert eg(q, 1.0, jnp.zeros(1), jnp.full(1, 0.5))[0] == 4


def test_exploration_threshold_is_u0_below_epsilon():
    q = [0.0, 0.0, 9.0]
    u1 = jnp.zeros(3)  # a random action would be 0; greedy is 2
    np.testing.assert_array_equal(eg(q, 0.25, f32([0.2499, 0.25, 0.2501]), u1), [0, 2, 2])


def test_ties_are_broken_uniformly_among_every_maximiser():
    q = [1.0, 3.0, 3.0, 0.0, 3.0, -2.0, 3.0, 2.9, 2.0]
    a = eg(q, 0.0, jnp.full(4096, 0.7), U_GRID)
    counts = np.bincount(a, minlength=9)
    assert set(np.flatnonzero(counts)) == {1, 2, 4, 6}
    np.testing.assert_array_equal(counts[[1, 2, 4, 6]], [1024] * 4)
    # the k-th maximiser in index order for u in [k/4, (k+1)/4), clamped at the top
    np.testing.assert_array_equal(eg(q, 0.0, jnp.ones(5), f32([0.0, 0.26, 0.51, 0.76, 0.99999994])),
                                  [1, 2, 4, 6, 6])
    # all equal (the Q = 0 start): every action, equally often
    counts = np.bincount(eg([0.0] * 9, 0.0, jnp.ones(4096), U_GRID), minlength=9)
    assert counts.min() >= 4096 // 9 - 1 and counts.max() <= 4096 // 9 + 1


def test_first_index_option_picks_the_first_maximiser():
    q = [1.0, 3.0, 3.0, 0.0, 3.0]
    assert (eg(q, 0.0, jnp.ones(4096), U_GRID, random_ties=False) == 1).all()
    assert (eg([0.0] * 9, 0.0, jnp.ones(4096), U_GRID, random_ties=False) == 0).all()
    # exploration is unchanged by the option
    np.testing.assert_array_equal(eg(q, 1.0, jnp.zeros(4096), U_GRID, random_ties=False),
                                  eg(q, 1.0, jnp.zeros(4096), U_GRID, random_ties=True))


def test_greedy_mask():
    q = f32([[1.0, 3.0, 3.0], [0.0, 0.0, 0.0], [-1.0, -2.0, -0.5]])
    np.testing.assert_array_equal(greedy_mask(q), [[0, 1, 1], [1, 1, 1], [0, 0, 1]])
    np.testing.assert_array_equal(greedy_mask(q, False), [[0, 1, 0], [1, 0, 0], [0, 0, 1]])


def test_epsilon_greedy_works_under_vmap_with_per_row_epsilon():
    q = f32([[0.0, 1.0, 0.0], [2.0, 0.0, 0.0]])
    eps = f32([0.0, 1.0])
    u = f32([0.5, 0.5])
    a = jax.vmap(lambda q, e, u0, u1: epsilon_greedy(q, e, u0, u1, u1))(q, eps, u, f32([0.9, 0.9]))
    np.testing.assert_array_equal(a, [1, 2])
    assert a.dtype == jnp.int32


@pytest.mark.parametrize("random_ties", [True, False])
def test_policy_probs_sum_to_one_and_match_the_sampler(random_ties):
    rng = np.random.default_rng(0)
    q = rng.integers(-2, 3, size=(64, 9)).astype(np.float32)  # many ties
    eps = rng.random(64).astype(np.float32)
    eps[:4] = [0.0, 1.0, 0.0, 1.0]
    p = np.asarray(policy_probs(f32(q), f32(eps), random_ties))
    np.testing.assert_allclose(p.sum(-1), 1.0, rtol=1e-6)
    assert (p >= 0).all() and np.isfinite(p).all()
    # exact frequencies of epsilon_greedy over a fine product grid of (u0, u1)
    g = 360  # frequencies on a g x g grid are exact to 1/g
    u = (np.arange(g) + 0.5) / g
    u0, u1 = np.meshgrid(u, u, indexing="ij")
    for i in range(8):
        qi, ei = q[i], eps[i]
        a = eg(list(qi), ei, f32(u0.ravel()), f32(u1.ravel()), random_ties)
        freq = np.bincount(a, minlength=9) / a.size
        np.testing.assert_allclose(freq, p[i], atol=2.0 / g)


def test_policy_probs_hand_values():
    np.testing.assert_allclose(policy_probs(f32([1.0, 3.0, 3.0]), 0.3),
                               [0.1, 0.1 + 0.35, 0.1 + 0.35], **F32)
    np.testing.assert_allclose(policy_probs(f32([1.0, 3.0, 3.0]), 0.3, random_ties=False),
                               [0.1, 0.8, 0.1], **F32)
    np.testing.assert_allclose(policy_probs(f32([0.0, 0.0]), 0.0), [0.5, 0.5], **F32)
    np.testing.assert_allclose(policy_probs(f32([5.0, 0.0]), 1.0), [0.5, 0.5], **F32)


# ----------------------------------------------------------------------------- TDE
@pytest.mark.parametrize("tau", [0.1, 0.5])
def test_tde_epsilon_values(mode, tau):
    E = 100
    eps = lambda e: float(mode(tde_epsilon, jnp.int32(e), E, tau=tau))
    assert eps(0) == 0.5
    assert eps(24) == 0.5
    assert np.isclose(eps(25), 0.5)  # E/4: the decay starts at epsilon0 (not > 1 as printed)
    assert np.isclose(eps(50), 0.5 * math.exp(-25 / (tau * E)), rtol=1e-5)
    end = 0.5 * math.exp(-(99 - 25) / (tau * E))
    assert np.isclose(eps(99), end, rtol=1e-5)
    if tau == 0.1:
        assert 2.5e-4 < eps(99) < 3.5e-4  # "ends near 3e-4" (docs/design.md §3.7)
    else:
        assert np.isclose(eps(99), 0.5 * math.exp(-1.48), rtol=1e-5)  # the printed denominator
    every = np.asarray(tde_epsilon(jnp.arange(E), E, tau))
    assert (np.diff(every) <= 0).all() and (every <= 0.5).all() and (every > 0).all()
    assert every.dtype == np.float32


def test_tde_epsilon_start_value_and_fractional_quarter():
    assert float(tde_epsilon(0, 10, 0.1, epsilon0=0.8)) == pytest.approx(0.8)
    # E = 10: quarter 2.5, so episodes 0, 1, 2 keep epsilon0 and 3 is 0.5 e^{-0.5}
    v = np.asarray(tde_epsilon(jnp.arange(4), 10, 0.1))
    np.testing.assert_allclose(v, [0.5, 0.5, 0.5, 0.5 * math.exp(-0.5)], rtol=1e-6)


# ----------------------------------------------------------------------------- intrinsic
def test_misachievement_and_band(mode):
    assert mode(misachievement, 19, 25) == 6.0
    assert mode(misachievement, 19, 19) == 0.0
    assert mode(misachievement, 19, 12) == 7.0  # |p* - p| (cannot happen, but symmetric)
    # ranged misachievement: l <= band counts as full competence, above it l stays l
    assert mode(misachievement, 19, 21, band=2.0) == 0.0
    assert mode(misachievement, 19, 22, band=2.0) == 3.0
    assert mode(misachievement, 19, 22, band=0.0) == 3.0
    np.testing.assert_array_equal(misachievement(jnp.array([3, 3, 3]), jnp.array([3, 4, 9]), 1.0),
                                  [0.0, 0.0, 6.0])


def test_im_reward(mode):
    assert mode(im_reward, f32(4.0), f32(-100.0)) == -25.0
    assert mode(im_reward, f32(0.0), f32(-100.0)) == -100.0   # l_g = 0: c
    assert mode(im_reward, f32(1.0), f32(-200.0)) == -200.0
    assert mode(im_reward, f32(50.0)) == -2.0                 # default c = -100


def test_cm_reward(mode):
    assert mode(cm_reward, f32(4.0), f32(-100.0)) == 25.0
    assert mode(cm_reward, f32(0.0), f32(-100.0)) == 100.0    # l_g = 0: -c
    assert mode(cm_reward, f32(8.0), f32(-200.0)) == 25.0


def test_cpm_reward(mode):
    c = f32(-100.0)
    # c / (mean_l - l_g): progress (l below the mean) is negative, regress positive
    assert mode(cpm_reward, f32(3.0), f32(5.0), jnp.int32(4), c) == -50.0
    assert mode(cpm_reward, f32(5.0), f32(3.0), jnp.int32(4), c) == 50.0
    assert mode(cpm_reward, f32(1.0), f32(1.5), jnp.int32(2), c) == -200.0
    # zero difference: c
    assert mode(cpm_reward, f32(4.0), f32(4.0), jnp.int32(3), c) == -100.0
    assert mode(cpm_reward, f32(0.0), f32(0.0), jnp.int32(1), c) == -100.0
    # first visit (no history): 0, whatever the other arguments say
    assert mode(cpm_reward, f32(4.0), f32(0.0), jnp.int32(0), c) == 0.0
    assert mode(cpm_reward, f32(0.0), f32(0.0), jnp.int32(0), c) == 0.0


def test_count_reward(mode):
    assert mode(count_reward, jnp.int32(0), f32(0.1)) == 0.0
    assert np.isclose(mode(count_reward, jnp.int32(1), f32(0.1)), -0.1 * math.log(2.0))
    assert np.isclose(mode(count_reward, jnp.int32(99), f32(0.5)), -0.5 * math.log(100.0))
    assert mode(count_reward, jnp.int32(5), f32(0.0)) == 0.0
    v = np.asarray(count_reward(jnp.arange(1000), 0.1))
    assert (np.diff(v) < 0).all()  # a growing penalty for already explored states


def test_intrinsic_rewards_never_nan_or_inf():
    vals = np.concatenate([np.arange(0, 30), [0.5, 1e-3, 5000.0, 1e6]]).astype(np.float32)

    @jax.jit
    def everything(c):
        L, M = jnp.meshgrid(f32(vals), f32(vals), indexing="ij")
        outs = [im_reward(L, c), cm_reward(L, c),
                cpm_reward(L, M, jnp.ones_like(L, jnp.int32), c),
                cpm_reward(L, M, jnp.zeros_like(L, jnp.int32), c)]
        for band in (0.0, 0.5, 3.0):
            lg = misachievement(L, M, band)
            outs += [im_reward(lg, c), cm_reward(lg, c)]
        outs.append(count_reward(jnp.arange(0, 10**6, 997), 0.1))
        # the guards are NaN-free in the gradient too (no 0/0 in the untaken branch)
        outs.append(jax.grad(lambda x: im_reward(x, c))(f32(0.0))[None, None])
        return [o.ravel() for o in outs]

    for c in (-100.0, -200.0, 0.0, 100.0):
        for out in everything(f32(c)):
            assert np.isfinite(np.asarray(out)).all()


def test_cpm_first_visit_readings():
    """Alg. 6 leaves the first visit open: 'zero-reward' gives 0, 'zero-mean' takes the empty
    mean as 0, so r_i = c / (0 - l) = -c / l (and c where l = 0)."""
    from jaxim.agents import cpm_reward

    l = jnp.array([4.0, 0.0, 2.0])
    n = jnp.array([0, 0, 3])
    mean = jnp.array([9.0, 9.0, 3.0])
    np.testing.assert_allclose(cpm_reward(l, mean, n, -100.0), [0.0, 0.0, -100.0])
    np.testing.assert_allclose(cpm_reward(l, mean, n, -100.0, "zero-mean"), [25.0, -100.0, -100.0])
    with pytest.raises(ValueError, match="first_visit"):
        cpm_reward(l, mean, n, -100.0, "bogus")


def test_cpms_window_is_the_mean_of_the_last_theta_misachievements():
    """intrinsic.window_mean / window_slot (Alg. 6's window, used by the engine and by
    jaxim.rewards) against a NumPy deque of the last theta values."""
    from collections import deque

    from jaxim.agents import intrinsic as ii

    theta, rng = 4, np.random.default_rng(3)
    window, last = np.zeros(theta, np.float32), deque(maxlen=theta)
    for n in range(11):
        mean, k = ii.window_mean(jnp.asarray(window), jnp.int32(n), theta)
        assert int(k) == len(last)
        assert float(mean) == pytest.approx(np.mean(last) if last else 0.0, rel=1e-6)
        value = np.float32(rng.integers(0, 30))
        window[int(ii.window_slot(n, theta))] = value
        last.append(value)
