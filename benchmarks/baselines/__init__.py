"""Baselines for the throughput benchmark: the same SARSA workload written the usual ways.

* :mod:`.numpy_loop`: plain Python + NumPy, one agent after another (how thesis experiments are
  usually written);
* :mod:`.numba_loop`: the same loop compiled by numba's ``@njit`` (numba imported lazily).

Both take the world's transition tables from :meth:`jaxim.envs.grid.GridWorld.tables`, so the
rules are the engine's, and return per-agent per-episode ``steps`` and ``returns`` arrays
``[agents, episodes]``.
"""
