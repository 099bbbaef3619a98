"""SARSA (optionally with incompetence motivation), compiled by numba: the fast baselines.

The same rules as :mod:`.numpy_loop` (see its docstring) on the same tables, one agent's whole
life per call of a compiled kernel, run over the agents

* one after another (``threads="serial"``: the single-threaded loop), or
* with ``numba.prange`` over agents (``threads="all"``: every core numba is given; agents are
  handed out one at a time, so short and long agents balance over the threads).

Each agent seeds numba's Mersenne Twister with its seed (``np.random.seed`` inside the compiled
code) before its first step and draws from it alone. numba keeps one generator per thread, and an
agent runs start to finish on one thread, so the ``prange`` loop gives exactly the serial loop's
numbers (``tests/test_benchmarks.py`` checks it). The streams differ from the NumPy loop's and
the engine's: results agree with those in distribution, not bit for bit.

Incompetence motivation (``intrinsic="im"``, thesis §3.4, Alg. 4), as the engine does it: on a
step into terminal g after p_g steps of the episode, ``l_g = |p*_g - p_g|`` (``optimal`` is the
world's BFS ``p*``, :attr:`jaxim.GridWorld.optimal_steps`) and ``r_i = c / l_g`` (``c`` if
``l_g = 0``) is added to that step's reward in the update; ``returns`` stay external.

numba is optional (``pip install numba``, or the ``dev`` extra): it is imported on first use.
:func:`available` says whether it can be; :func:`run_agents` raises :class:`NumbaUnavailable`
(an ``ImportError``) when it cannot.
"""

from __future__ import annotations

import numpy as np

INTRINSICS = ("none", "im")
THREADS = ("serial", "all")


class NumbaUnavailable(ImportError):
    """numba is not installed (or does not import)."""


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


def _agent(nxt, rew, term, start, optimal, im, c, eps, al, ga, seed, episodes, horizon,
           random_ties, steps, returns):
    """One agent's learning life (Alg. 2 with Alg. 3; Alg. 4 when ``im``), into its rows of
    ``steps`` and ``returns``. ``_choose_jit`` is resolved when :func:`_kernels` compiles it."""
    q = np.zeros(nxt.shape, dtype=np.float64)
    np.random.seed(seed)
    for ep in range(episodes):
        s = start
        a = _choose_jit(q, s, eps, random_ties)
        t = 0
        ret = 0.0
        while True:
            s2 = nxt[s, a]
            r = rew[s, a]
            g = term[s, a]
            t += 1
            ret += r
            if g >= 0:
                if im:  # Alg. 4: r_i = c / l_g, c where l_g = 0
                    lg = abs(optimal[g] - t)
                    r += c if lg == 0 else c / lg
                q[s, a] += al * (r - q[s, a])
                break
            a2 = _choose_jit(q, s2, eps, random_ties)
            q[s, a] += al * (r + ga * q[s2, a2] - q[s, a])
            s = s2
            a = a2
            if t >= horizon:
                break
        steps[ep] = t
        returns[ep] = ret


def _serial(nxt, rew, term, start, optimal, im, c, epsilon, alpha, gamma, seed, episodes,
            horizon, random_ties, steps, returns):
    for i in range(epsilon.shape[0]):
        _agent_jit(nxt, rew, term, start, optimal, im, c[i], epsilon[i], alpha[i], gamma[i],
                   seed[i], episodes, horizon, random_ties, steps[i], returns[i])


def _parallel(nxt, rew, term, start, optimal, im, c, epsilon, alpha, gamma, seed, episodes,
              horizon, random_ties, steps, returns):
    for i in _prange(epsilon.shape[0]):
        _agent_jit(nxt, rew, term, start, optimal, im, c[i], epsilon[i], alpha[i], gamma[i],
                   seed[i], episodes, horizon, random_ties, steps[i], returns[i])


_choose_jit = _agent_jit = _prange = None
_KERNELS: dict = {}


def _kernels() -> dict:
    """The compiled loops, ``{"serial": ..., "all": ...}``; numba is imported here, on first use.
    ``cache=True``: the machine code is kept in ``__pycache__`` so later processes skip most of
    the compile."""
    global _choose_jit, _agent_jit, _prange
    if _KERNELS:
        return _KERNELS
    try:
        from numba import njit, prange
    except Exception as e:  # pragma: no cover - depends on the environment
        raise NumbaUnavailable(f"numba is not available ({e}); pip install numba") from e
    _prange = prange
    _choose_jit = njit(cache=True, nogil=True)(_choose)
    _agent_jit = njit(cache=True, nogil=True)(_agent)
    _KERNELS["serial"] = njit(cache=True, nogil=True)(_serial)
    _KERNELS["all"] = njit(cache=True, nogil=True, parallel=True)(_parallel)
    return _KERNELS


def run_agents(tables, start, epsilon, alpha, gamma, seed, episodes, horizon, random_ties=True,
               *, intrinsic="none", optimal=None, c=-100.0, threads="serial", chunksize=1):
    """Every agent, compiled. Arguments and result as :func:`.numpy_loop.run_agents`, plus
    ``intrinsic`` (``"none"`` or ``"im"``; IM needs ``optimal``, the world's ``p*`` per
    terminal, and ``c``, a scalar or one per agent) and ``threads`` (``"serial"`` or ``"all"``; with ``"all"``, ``chunksize`` agents are
    handed to a thread at a time, 0 for numba's static split into one block per thread).
    The first call in a process compiles or loads the cached machine code (a second or two)."""
    if intrinsic not in INTRINSICS:
        raise ValueError(f"intrinsic must be one of {INTRINSICS}, got {intrinsic!r}")
    if threads not in THREADS:
        raise ValueError(f"threads must be one of {THREADS}, got {threads!r}")
    if intrinsic == "im" and optimal is None:
        raise ValueError("intrinsic='im' needs optimal (the world's optimal_steps)")
    kernel = _kernels()[threads]
    nxt, rew, term = tables
    nxt = np.ascontiguousarray(nxt, dtype=np.int64)
    rew = np.ascontiguousarray(rew, dtype=np.float64)
    term = np.ascontiguousarray(term, dtype=np.int64)
    opt = np.ascontiguousarray(np.zeros(1) if optimal is None else optimal, dtype=np.float64)
    eps, al, ga, sd, cc = (np.ascontiguousarray(np.atleast_1d(x)) for x in np.broadcast_arrays(
        *(np.asarray(x) for x in (epsilon, alpha, gamma, seed, c))))
    n = eps.shape[0]
    steps = np.zeros((n, episodes), dtype=np.int64)
    returns = np.zeros((n, episodes), dtype=np.float64)
    args = (nxt, rew, term, int(start), opt, intrinsic == "im", cc.astype(np.float64),
            eps.astype(np.float64), al.astype(np.float64), ga.astype(np.float64),
            sd.astype(np.int64), int(episodes), int(horizon), bool(random_ties), steps, returns)
    if threads == "all":
        import numba

        with numba.parallel_chunksize(chunksize):
            kernel(*args)
    else:
        kernel(*args)
    return steps, returns


def learn(env, params, episodes, horizon, random_ties=True, *, intrinsic="none",
          threads="serial"):
    """:func:`run_agents` for a :class:`jaxim.GridWorld` and :class:`jaxim.engine.Params`."""
    return run_agents(env.tables(), env.start_index, params.epsilon, params.alpha, params.gamma,
                      params.seed, episodes, horizon, random_ties, intrinsic=intrinsic,
                      optimal=env.optimal_steps if intrinsic == "im" else None, c=params.c,
                      threads=threads)
