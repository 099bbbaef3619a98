"""What a run will cost before it starts: the memory its results and working set take, checked
against the memory available, and the agent-steps it may take (said aloud when large).

Sizes follow :class:`jaxim.engine.Results`: six 4-byte numbers per agent and episode, two
4-byte numbers per agent and state (visits, last visit), and with ``return_q`` a 4-byte Q value
per agent, state and action. While :func:`jaxim.sweep.run_agents` merges its chunks the results
exist in up to three copies (the chunks, the merged arrays, the de-duplicated copy); one call of
``max_batch`` agents holds its loop state (always with Q tables) on the device and a host copy.
"""

from __future__ import annotations

import sys

import numpy as np

from .devices import usable_cores

#: Copies of the results alive at once while chunks are merged (see the module docstring).
RESULT_COPIES = 3
#: A rough single-core engine speed for time estimates (benchmarks/RESULTS.md: 10-25 M on
#: one core of the development machine); only used to say "about how long".
STEPS_PER_CORE_S = 10e6
#: Runs whose agents x episodes x horizon reach this many agent-steps are announced.
ANNOUNCE_STEPS = 10**10


def available_memory() -> int | None:
    """``MemAvailable`` from ``/proc/meminfo`` in bytes; None where the OS does not say."""
    try:
        with open("/proc/meminfo") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    return None


def per_agent_bytes(env, episodes: int, return_q: bool) -> int:
    """Bytes of one agent's :class:`jaxim.engine.Results`."""
    q = env.num_states * env.num_actions * 4 if return_q else 0
    return episodes * 6 * 4 + env.num_states * 2 * 4 + q


#: Bytes per agent of a call's loop state beyond its results (the lane pool's bookkeeping).
LOOP_BYTES = 4096
#: What one compiled call's arrays should take at most when no ``max_batch`` is given.
CALL_BYTES = 10**9


def default_max_batch(env, episodes: int, state: int = 0) -> int:
    """Agents per compiled call so that one call's arrays (results with Q tables, loop state,
    and ``state`` bytes of intrinsic state per agent: :func:`jaxim.engine.spec.state_bytes`)
    take about :data:`CALL_BYTES`."""
    return max(64, int(CALL_BYTES // (per_agent_bytes(env, episodes, True) + LOOP_BYTES
                                      + state)))


def need(env, cfg, n_agents: int, max_batch: int | None, state: int = 0) -> tuple[int, int]:
    """``(results, working)`` bytes of a run of ``n_agents`` agents under ``cfg`` in calls of at
    most ``max_batch`` agents (None: one call), each agent with ``state`` bytes of intrinsic
    state in the loop (:func:`jaxim.engine.spec.state_bytes`)."""
    results = n_agents * per_agent_bytes(env, cfg.episodes, cfg.return_q)
    chunk = n_agents if max_batch is None else min(int(max_batch), n_agents)
    working = 2 * chunk * (per_agent_bytes(env, cfg.episodes, True) + state)
    return results, working


def gb(n: float) -> str:
    return f"{n / 1e9:.1f} GB" if n >= 1e8 else f"{n / 1e6:.1f} MB"


#: What shrinks a run, as the API spells it.
API_FIXES = ("Run fewer seeds or grid values per call, fewer episodes, or without Q tables "
             "(return_q=False) to shrink the results; a smaller max_batch shrinks the per-call "
             "working set")


def check(results: int, working: int, what: str, available: int | None = None,
          fixes: str = API_FIXES) -> None:
    """Raise ``MemoryError`` naming the sizes and the ``fixes`` if ``RESULT_COPIES`` copies of
    the results and the working set exceed the ``available`` memory (default: MemAvailable)."""
    available = available_memory() if available is None else available
    total = RESULT_COPIES * results + working
    if available is None or total <= available:
        return
    raise MemoryError(
        f"{what} would need about {gb(total)} of memory (results {gb(results)}, kept in up to "
        f"{RESULT_COPIES} copies while chunks merge, plus {gb(working)} per compiled call), but "
        f"{gb(available)} is available (MemAvailable in /proc/meminfo). {fixes}")


def check_fits(env, cfg, n_agents: int, max_batch: int | None, what: str,
               state: int = 0) -> None:
    """:func:`check` for one run."""
    results, working = need(env, cfg, n_agents, max_batch, state)
    check(results, working, f"{what}: {n_agents:,} agents x {cfg.episodes:,} episodes")


def max_agent_steps(cfg, n_agents: int) -> int:
    """The most agent-steps a run can take: every episode running to the horizon."""
    return n_agents * cfg.episodes * cfg.horizon


def describe_steps(steps: int, cost: float = 1.0) -> str:
    """``steps`` agent-steps in words, with the time they may take at ``cost`` plain steps'
    work each (:func:`jaxim.engine.spec.step_cost`)."""
    cores = usable_cores()
    secs = steps * cost / (STEPS_PER_CORE_S * cores)
    when = f"{secs / 3600:.1f} h" if secs >= 3600 else f"{secs / 60:.1f} min"
    return (f"at most {steps:.3g} agent-steps (agents x episodes x horizon; agents that learn "
            f"to reach a goal take far fewer), at most about {when} on {cores} cores at "
            f"~{STEPS_PER_CORE_S / 1e6:g} M agent-steps/s a core")


def predicted_steps(pilot_steps, episodes: int, tail: float = 0.2):
    """Each pilot agent's agent-steps over ``episodes`` episodes from its ``[agents, e]`` pilot
    steps (its first ``e`` episodes): the pilot's own steps, and every later episode at the mean
    of the pilot's last ``tail`` of its episodes. Agents that learn take fewer steps per
    episode as they go, so this errs long, never by more than the pilot's last episodes do."""
    steps = np.asarray(pilot_steps, np.float64)
    e = steps.shape[1]
    k = max(1, int(np.ceil(tail * e)))
    return steps.sum(axis=1) + max(int(episodes) - e, 0) * steps[:, -k:].mean(axis=1)


def stage_seconds(steps: float, longest: float, per_step: float, per_iteration: float) -> float:
    """A call's seconds from its predicted agent-``steps`` and its ``longest`` agent's: the busy
    pool's ``per_step`` seconds an agent-step, or, where the longest agent alone takes longer
    (its steps are loop iterations one after another), ``per_iteration`` seconds each."""
    return max(steps * per_step, longest * per_iteration)


def announce(env, cfg, n_agents: int, stream=None, cost: float = 1.0) -> None:
    """Say how long a large run may take (``ANNOUNCE_STEPS`` plain agent-steps' work or more,
    at ``cost`` plain steps a step)."""
    steps = max_agent_steps(cfg, n_agents)
    if steps * cost >= ANNOUNCE_STEPS:
        print(f"note: {n_agents:,} agents in {env.name}: {describe_steps(steps, cost)}",
              file=stream or sys.stderr, flush=True)


def bootstrap_bytes(n: int) -> int:
    """What :func:`jaxim.stats.bootstrap_interval` holds at once for ``n`` values at its default
    repetitions (:func:`jaxim.stats.bootstrap_bytes`: linear in n, its batches bounded)."""
    # lazy: jaxim.stats imports scipy.special (~0.5 s, -X importtime), and the study's command
    # line imports this module for its value checks, before any run
    from .stats import bootstrap_bytes as stats_bootstrap_bytes

    return int(stats_bootstrap_bytes(n))


def check_evaluation(eval_seeds: int, held: int = 0, available: int | None = None) -> None:
    """Raise ``MemoryError`` if the comparison's statistics over ``eval_seeds`` runs per
    method (a bootstrap interval of the final steps), beside the ``held`` bytes of results,
    would not fit in ``available`` memory (default: MemAvailable), before any agent runs."""
    available = available_memory() if available is None else available
    need_b = bootstrap_bytes(eval_seeds)
    if available is not None and held > available:
        return  # the results alone do not fit: the run's own check (check) says so, in full
    if available is not None and need_b + held > available:
        raise MemoryError(f"the comparison's bootstrap interval over {eval_seeds:,} runs per "
                          f"method would need about {gb(need_b)} of memory beside the "
                          f"{gb(held)} of results it is computed from, but {gb(available)} is "
                          "available (MemAvailable in /proc/meminfo); run fewer --eval-seeds")

