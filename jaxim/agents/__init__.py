"""Learning rules as small pure functions over one transition (rlax style)."""

from .exploration import epsilon_greedy, greedy_mask, policy_probs, tde_epsilon
from .intrinsic import (cm_reward, count_reward, cpm_reward, im_reward, misachievement)
from .td import (expected_sarsa_greedy_target, expected_sarsa_target, q_learning_target,
                 sarsa_target, td_update)

__all__ = ["cm_reward", "count_reward", "cpm_reward", "epsilon_greedy",
           "expected_sarsa_greedy_target", "expected_sarsa_target",
           "greedy_mask", "im_reward", "misachievement", "policy_probs", "q_learning_target",
           "sarsa_target", "tde_epsilon", "td_update"]
