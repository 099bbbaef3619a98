"""Temporal-difference targets over one transition (t-1 -> t), rlax naming.

``discount_t`` is ``gamma`` for a step that did not end in a terminal (a time-out at the horizon
is truncation and bootstraps, docs/design.md §3.2) and ``0`` for a step into a terminal. ``q_t`` is
``[..., A]``, the action values at ``s_t``.
"""

from .columns import col_max, col_select, col_sum


def sarsa_target(r_t, discount_t, q_t, a_t):
    """SARSA (Alg. 2, §1.2.1): ``r_t + discount_t * Q(s_t, a_t)`` with ``a_t`` the action the
    policy actually takes next."""
    return r_t + discount_t * col_select(q_t, a_t)


def q_learning_target(r_t, discount_t, q_t):
    """Q-learning (Alg. 1, §1.2.1): ``r_t + discount_t * max_a Q(s_t, a)``."""
    return r_t + discount_t * col_max(q_t)


def expected_sarsa_target(r_t, discount_t, q_t, probs_t):
    """Expected SARSA: ``r_t + discount_t * sum_a pi(a | s_t) Q(s_t, a)`` (Sutton & Barto §6.6),
    ``probs_t`` the policy's action probabilities at ``s_t`` (see ``policy_probs``)."""
    return r_t + discount_t * col_sum(probs_t * q_t)


def expected_sarsa_greedy_target(r_t, discount_t, q_t, epsilon_t):
    """Expected SARSA under the epsilon-greedy policy of Alg. 3, in closed form:
    ``sum_a pi(a | s_t) Q(s_t, a) = epsilon * mean_a Q(s_t, a) + (1 - epsilon) * max_a Q(s_t, a)``
    (every maximiser has the value max Q, so the tie rule does not matter). The same expectation
    as :func:`expected_sarsa_target` with ``policy_probs``, without building the probabilities
    (measured on the traps world: 3.2x -> 1.3x SARSA's per-step cost, benchmarks/RESULTS.md, engine ablations);
    it rounds differently in the last bits."""
    n_actions = q_t.shape[-1]
    mean = col_sum(q_t) / n_actions
    return r_t + discount_t * (epsilon_t * mean + (1 - epsilon_t) * col_max(q_t))


def td_update(q_tm1, target, alpha):
    """The update of Alg. 1 and 2: ``Q(s, a) + alpha * (target - Q(s, a))``."""
    return q_tm1 + alpha * (target - q_tm1)
