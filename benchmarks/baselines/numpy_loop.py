"""SARSA, one agent after another, in plain Python + NumPy: the baseline the engine replaces.

The rules are the engine's (:mod:`jaxim.engine`, docs/design.md §3) on the world's transition tables
(:meth:`GridWorld.tables`, derived from the world's own ``step``):

* every episode starts on S; the first action is chosen there (Alg. 3, epsilon-greedy: with
  probability epsilon a uniformly random action among all, else a maximiser of Q(s, .), ties
  broken uniformly at random);
* a step into a terminal ends the episode and does not bootstrap:
  ``Q(s, a) += alpha * (r - Q(s, a))``;
* otherwise the next action a' is chosen at s' from Q before the update (Alg. 2) and
  ``Q(s, a) += alpha * (r + gamma * Q(s', a') - Q(s, a))``; when the step is the ``horizon``-th
  the episode is cut (a time-out: it still bootstraps from a').
* an episode's ``steps`` are its environment steps, its ``return`` the sum of its rewards.

Each agent has its own ``numpy.random.default_rng(seed)``. The random streams differ from the
engine's counter-based generator, so results agree in distribution, not bit for bit
(``tests/test_benchmarks.py`` checks the learning curves are statistically equal).

This module imports only NumPy; pass it a world's tables or use :func:`learn` with a world.
"""

from __future__ import annotations

import numpy as np


def sarsa_agent(nxt, rew, term, start, epsilon, alpha, gamma, seed, episodes, horizon,
                random_ties=True):
    """One agent's learning life. Returns ``(steps, returns)``, each ``[episodes]``."""
    rng = np.random.default_rng(int(seed))
    n_actions = nxt.shape[1]
    q = np.zeros(nxt.shape, dtype=np.float64)
    steps = np.zeros(episodes, dtype=np.int64)
    returns = np.zeros(episodes, dtype=np.float64)

    def choose(s):
        if rng.random() < epsilon:
            return int(rng.integers(n_actions))
        row = q[s]
        best = np.flatnonzero(row == row.max())
        if random_ties and len(best) > 1:
            return int(best[rng.integers(len(best))])
        return int(best[0])

    for ep in range(episodes):
        s = start
        a = choose(s)
        t = 0
        ret = 0.0
        while True:
            s2 = nxt[s, a]
            r = rew[s, a]
            t += 1
            ret += r
            if term[s, a] >= 0:
                q[s, a] += alpha * (r - q[s, a])
                break
            a2 = choose(s2)
            q[s, a] += alpha * (r + gamma * q[s2, a2] - q[s, a])
            s, a = s2, a2
            if t >= horizon:
                break
        steps[ep] = t
        returns[ep] = ret
    return steps, returns


def run_agents(tables, start, epsilon, alpha, gamma, seed, episodes, horizon, random_ties=True):
    """Every agent in turn. ``tables``: ``(next_state, reward, terminal)`` [S, A];
    ``epsilon, alpha, gamma, seed``: arrays ``[agents]`` (scalars broadcast). Returns
    ``(steps, returns)``, each ``[agents, episodes]``."""
    nxt, rew, term = (np.asarray(t) for t in tables)
    eps, al, ga, sd = (np.atleast_1d(x) for x in
                       np.broadcast_arrays(*(np.asarray(x) for x in (epsilon, alpha, gamma, seed))))
    n = eps.shape[0]
    steps = np.zeros((n, episodes), dtype=np.int64)
    returns = np.zeros((n, episodes), dtype=np.float64)
    for i in range(n):
        steps[i], returns[i] = sarsa_agent(nxt, rew, term, int(start), float(eps[i]),
                                           float(al[i]), float(ga[i]), int(sd[i]), episodes,
                                           horizon, random_ties)
    return steps, returns


def learn(env, params, episodes, horizon, random_ties=True):
    """:func:`run_agents` for a :class:`jaxim.GridWorld` and :class:`jaxim.engine.Params`
    (only epsilon, alpha, gamma and seed are used: plain SARSA)."""
    return run_agents(env.tables(), env.start_index, params.epsilon, params.alpha, params.gamma,
                      params.seed, episodes, horizon, random_ties)
