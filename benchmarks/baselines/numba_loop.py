"""SARSA, one agent after another, compiled by numba's ``@njit``: the fast single-core baseline.

The same rules as :mod:`.numpy_loop` (see its docstring) on the same tables, as one compiled loop
over agents. Each agent seeds numba's own Mersenne Twister with its seed (``np.random.seed``
inside the compiled code), so the streams differ from both the NumPy loop's and the engine's:
results agree in distribution, not bit for bit.

numba is optional (``pip install numba``, or the ``dev`` extra): it is imported on first use.
:func:`available` says whether it can be; :func:`run_agents` raises :class:`NumbaUnavailable`
(an ``ImportError``) when it cannot.
"""

from __future__ import annotations

import numpy as np


class NumbaUnavailable(ImportError):
    """numba is not installed (or does not import)."""


_KERNEL = None


def available() -> bool:
    try:
        import numba  # noqa: F401
    except Exception:
        return False
    return True


def version() -> str | None:
    try:
        import numba
    except Exception:
        return None
    return numba.__version__


def _choose(q, s, epsilon, random_ties):
    """Alg. 3 at state ``s``: epsilon-greedy, ties among maximisers broken uniformly."""
    n_actions = q.shape[1]
    if np.random.random() < epsilon:
        return np.random.randint(0, n_actions)
    m = q[s, 0]
    for b in range(1, n_actions):
        if q[s, b] > m:
            m = q[s, b]
    if not random_ties:
        for b in range(n_actions):
            if q[s, b] == m:
                return b
    n_ties = 0
    for b in range(n_actions):
        if q[s, b] == m:
            n_ties += 1
    k = 0 if n_ties == 1 else np.random.randint(0, n_ties)
    for b in range(n_actions):
        if q[s, b] == m:
            if k == 0:
                return b
            k -= 1
    return n_actions - 1  # not reached


def _run(nxt, rew, term, start, epsilon, alpha, gamma, seed, episodes, horizon, random_ties,
         steps, returns):
    """All agents in turn (compiled by :func:`_kernel`; ``_choose_jit`` is resolved then)."""
    n_states, n_actions = nxt.shape
    q = np.zeros((n_states, n_actions), dtype=np.float64)
    for i in range(epsilon.shape[0]):
        np.random.seed(seed[i])
        q[:, :] = 0.0
        eps, al, ga = epsilon[i], alpha[i], gamma[i]
        for ep in range(episodes):
            s = start
            a = _choose_jit(q, s, eps, random_ties)
            t = 0
            ret = 0.0
            while True:
                s2 = nxt[s, a]
                r = rew[s, a]
                t += 1
                ret += r
                if term[s, a] >= 0:
                    q[s, a] += al * (r - q[s, a])
                    break
                a2 = _choose_jit(q, s2, eps, random_ties)
                q[s, a] += al * (r + ga * q[s2, a2] - q[s, a])
                s = s2
                a = a2
                if t >= horizon:
                    break
            steps[i, ep] = t
            returns[i, ep] = ret


_choose_jit = None


def _kernel():
    """The compiled loop; numba is imported here, on first use. ``cache=True``: the machine code
    is kept in ``__pycache__`` so later processes skip most of the compile."""
    global _KERNEL, _choose_jit
    if _KERNEL is not None:
        return _KERNEL
    try:
        from numba import njit
    except Exception as e:  # pragma: no cover - depends on the environment
        raise NumbaUnavailable(f"numba is not available ({e}); pip install numba") from e
    _choose_jit = njit(cache=True, nogil=True)(_choose)
    _KERNEL = njit(cache=True, nogil=True)(_run)
    return _KERNEL


def run_agents(tables, start, epsilon, alpha, gamma, seed, episodes, horizon, random_ties=True):
    """Every agent in turn, compiled. Arguments and result as :func:`.numpy_loop.run_agents`.
    The first call compiles (about a second or two)."""
    kernel = _kernel()
    nxt, rew, term = tables
    nxt = np.ascontiguousarray(nxt, dtype=np.int64)
    rew = np.ascontiguousarray(rew, dtype=np.float64)
    term = np.ascontiguousarray(term, dtype=np.int64)
    eps, al, ga, sd = (np.atleast_1d(x) for x in
                       np.broadcast_arrays(*(np.asarray(x) for x in (epsilon, alpha, gamma, seed))))
    n = eps.shape[0]
    steps = np.zeros((n, episodes), dtype=np.int64)
    returns = np.zeros((n, episodes), dtype=np.float64)
    kernel(nxt, rew, term, int(start), np.ascontiguousarray(eps, dtype=np.float64),
           np.ascontiguousarray(al, dtype=np.float64), np.ascontiguousarray(ga, dtype=np.float64),
           np.ascontiguousarray(sd, dtype=np.int64), int(episodes), int(horizon),
           bool(random_ties), steps, returns)
    return steps, returns


def learn(env, params, episodes, horizon, random_ties=True):
    """:func:`run_agents` for a :class:`jaxim.GridWorld` and :class:`jaxim.engine.Params`."""
    return run_agents(env.tables(), env.start_index, params.epsilon, params.alpha, params.gamma,
                      params.seed, episodes, horizon, random_ties)
