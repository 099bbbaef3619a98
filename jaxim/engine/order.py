"""The queue order, learned by the run itself (docs/design.md §4.2).

Starting the longest agents first keeps the lanes busy to the end (docs/design.md §4): the
lanes that finish early take the short agents, the long ones do not start last and leave the
pool idle around them. How long an agent runs depends on the world and its setting, so the run
measures it: a short pilot runs one agent of every setting (the per-agent numbers but the seed)
for a tenth of the episodes, and its steps predict the cost of every agent of that setting.
The order changes speed only, never results (each agent's numbers depend on its seed alone).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from .schedule import run_chunk
from .spec import Config, Params


def cost_order(params: Params) -> np.ndarray:
    """Queue order, longest predicted agents first (docs/design.md §4: starting the long agents first
    keeps the lanes busy to the end). A heuristic fitted to the first grid world's appendix
    study (mean steps over 100 episodes, horizon 5000, per alpha x gamma x epsilon cell): agents
    that learn slowly (small alpha) with 0 < gamma < 1 and some exploration are the longest
    (~460k steps at alpha 0.25, epsilon 0.1), non-learners (alpha = 0: ~170k) and myopic ones
    (gamma = 0: ~110k) come next, gamma = 1 and tiny epsilon are short (~20-70k). It changes
    speed only, never results."""
    eps = np.asarray(params.epsilon, np.float64)
    alpha = np.asarray(params.alpha, np.float64)
    gamma = np.asarray(params.gamma, np.float64)
    learner = 22 + 440 * np.minimum(np.sqrt(eps / 0.05), 1.0)
    learner = learner * (1 - 0.6 * alpha ** 2) * np.where(gamma >= 1, 0.2, 1.0)
    cost = np.where(alpha == 0, 167.0, np.where(gamma == 0, 110.0, learner))
    return np.argsort(-cost, kind="stable")


def settings_of(params: Params):
    """``(first, inverse)``: the first agent of every distinct setting (all per-agent numbers
    but the seed) and each agent's setting."""
    keys = np.stack([np.asarray(p, np.float32).view(np.uint32) for p in params[:-1]], axis=1)
    _, first, inverse = np.unique(keys, axis=0, return_index=True, return_inverse=True)
    return first, inverse.ravel()


def pilot_order(env, cfg: Config, params: Params, devices: tuple, *, fraction: float = 0.1,
                min_agents: int | None = None, shape: tuple | None = None) -> np.ndarray:
    """The agents, longest predicted first, from a pilot of ``fraction`` of the episodes on one
    agent per setting. The natural order where a pilot cannot pay: a batch under
    ``min_agents`` (default: 2 agents per lane of every device, below which the pool is
    refilled too seldom for the order to matter much), or fewer than 2 agents per setting.
    ``shape``: the ``(slots per device, episode capacity)`` of the run's own loop, which the
    pilot then runs in (one compile for both) where its agents fit."""
    total = int(params.seed.shape[0])
    natural = np.arange(total)
    if min_agents is None:
        min_agents = 2 * cfg.lanes * len(devices)
    first, inverse = settings_of(params)
    if total < min_agents or 2 * len(first) > total:
        return natural
    episodes = max(1, math.ceil(fraction * cfg.episodes))
    pcfg = dataclasses.replace(cfg, episodes=episodes, return_q=False)
    pilot = Params(*(np.asarray(p)[first] for p in params))
    m = len(first)
    per_dev, capacity = -(-m // len(devices)), 0
    if shape is not None and shape[0] >= per_dev:
        per_dev, capacity = shape
    res = run_chunk(env, pcfg, pilot, np.arange(m), devices, per_dev, capacity)
    cost = res.steps.astype(np.int64).sum(axis=1)
    return np.argsort(-cost[inverse], kind="stable")
