"""The fast edit loop: ``pytest -m "not slow"``.

Tests mark themselves ``@pytest.mark.slow`` when they take more than a few seconds. Tests that
use a fixture running whole studies or reports are slow by that fixture, and the few long tests
written before the marker existed are named here, so the fast subset stays under 90 s while
still touching every module.
"""

import os
import shutil
import tempfile

import pytest

# One XLA compilation cache for the interpreters the tests start (the benchmark's workers,
# distributed processes, killed and resumed studies, the notebook's kernel, the background
# runs), so that they compile each program once, not once per process. It starts empty (a clean
# run compiles everything once) and is removed at the end; a user's own cache setting is left as
# it is. JAX reads the setting when it is imported, so importing it first keeps this process off
# the cache (in a serial run its programs never repeat: engine.compiled caches them, and writing
# each entry cost 7% of the fast subset's time). The xdist workers inherit the setting and use
# it; keeping them off it too changed nothing measurable (7m09 with, 7m10 without, 2026-12-18).
import jax  # noqa: E402,F401

_XLA_CACHE = None
if "JAX_COMPILATION_CACHE_DIR" not in os.environ:
    _XLA_CACHE = tempfile.mkdtemp(prefix="jaxim-tests-xla-cache-")
    os.environ.update(JAX_COMPILATION_CACHE_DIR=_XLA_CACHE,
                      JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS="0",
                      JAX_PERSISTENT_CACHE_MIN_ENTRY_SIZE_BYTES="0")


def pytest_sessionfinish(session, exitstatus):
    if _XLA_CACHE is not None:
        shutil.rmtree(_XLA_CACHE, ignore_errors=True)

#: Fixtures that run whole quick studies or the quick report (tens of seconds each).
SLOW_FIXTURES = {"quick_runs", "quick_report"}
#: Long tests, by function name (measured with ``pytest --durations=30`` on 2 cores).
SLOW_TESTS = {
    "test_notebook_runs_top_to_bottom",
    "test_numpy_loop_learns_like_jaxim",
    "test_two_process_quick_study_equals_one",
    "test_two_processes_equal_one",
    "test_learning_curves_agree_with_reference_statistically",
    "test_quick_benchmark_writes_a_sane_report",
    "test_unreachable_coordinator_fails_fast_and_clearly",
    # each 2.5-14 s on 2 cores; the fast subset keeps a cheaper test of the same module
    "test_agent_alone_equals_agent_in_a_batch_of_1000_others",
    "test_a_registered_figure_is_one_entry_and_a_study_file",
    "test_step_auto_resets_into_the_same_world_under_jit_and_vmap",
    "test_unjitted_vmap_matches_jitted",
    "test_lane_refilling_keeps_lanes_busy",
    "test_loops_agree_exactly_on_a_deterministic_agent",
    "test_cpm_window_theta_3",
    "test_market_equals_reference",
    "test_params_vmap_over_relocation_period_matches_worlds_built_with_it",
    "test_registered_world_is_made_and_learned",
    "test_params_thesis_skips_the_study",
    "test_ranged_misachievement_band",
    "test_config_replays_a_study_bit_for_bit_and_quiet_prints_nothing",
    "test_learned_order_puts_the_long_agents_first_and_changes_no_result",
    "test_first_index_greedy_is_deterministic_and_equals_reference",
    "test_per_agent_state_of_a_registered_reward_is_kept_across_episodes_and_lanes",
    "test_use_study_results_reads_the_chosen_settings_and_the_traps_study",
    "test_importing_jaxim_does_not_import_gymnasium",
    "test_market_bfs_on_a_small_market",
    "test_custom_market_end_to_end",
    "test_a_chunk_of_another_world_is_not_used",
    "test_no_nan_or_inf_anywhere",
    "test_engine_runs_with_jax_enable_x64",
    "test_max_batch_chunking_does_not_change_results",
    "test_tde_epsilon_per_episode",
    # 2.5-5 s each on the slowed machine of 2026-12-17 (fast subset 133 s); the modules keep
    # faster tests of the same code (the relocation index, the relocate-every-3 step, the
    # engine against the reference, the device probe)
    "test_lane_pool_simulation_is_the_engine",
    "test_relocating_world_equals_reference",
    "test_relocation_is_uniform_over_valid_cells",
    "test_two_devices_equal_one",
    # 2026-12-18: a fresh interpreter that imports JAX halfway (the figure worker's own entry)
    "test_a_worker_draws_without_importing_jax_yet_a_figure_can_use_all_of_jaxim",
}
#: Parametrised families whose first case stays in the fast subset and the rest are slow: the
#: first case exercises the same code path, the others widen it (methods, worlds, sizes).
FIRST_CASE_ONLY = {
    "test_engine_equals_reference_with_the_same_random_stream",
    "test_lane_count_does_not_change_results",
    "test_reference_bfs_is_the_worlds_optimum",
    "test_trajectory_equals_direct_jax_steps",
    "test_step_is_pure",
    "test_step_env_matches_gridworld_step_on_every_state_action",
    "test_params_vmap_over_rewards_matches_worlds_built_with_them",
    "test_doc_example_runs",
    "test_closed_form_expected_sarsa_equals_the_policy_expectation",
    "test_tables_match_reference_exhaustively",
    "test_relocations_every_kth_visit",
    "test_intrinsic_per_episode_is_the_hand_formula",
}


#: Modules that run the same compiled programs (the thesis's worlds and methods at quick sizes:
#: the quick report, the quick studies, the docs' examples, the chunk-file tests, then the NaN
#: sweep, which runs 18 of its 24 loops at the same sizes, and the results tests, 2 of 3):
#: ``pytest -n``
#: (pytest-xdist, ``--dist loadgroup``) gives them to one worker, which compiles each program
#: once, as one process would. Every other module is a group of its own (its module fixtures
#: run once).
SHARED_PROGRAMS = ("test_reproduce", "test_study", "test_study_world", "test_docs", "test_faults",
                   "test_finite", "test_results")
#: Then the longest modules (CPU seconds with the subprocesses they start, 2 cores, 2026-12-18),
#: so that the workers end together; a module not named keeps its place after these.
LONGEST_FIRST = SHARED_PROGRAMS + ("test_engine", "test_benchmarks", "test_distributed",
                                   "test_select", "test_gymnax", "test_envs", "test_notebook")


def _module(item) -> str:
    return item.module.__name__.rpartition(".")[2] if getattr(item, "module", None) else ""


def _module_rank(item):
    name = _module(item)
    return LONGEST_FIRST.index(name) if name in LONGEST_FIRST else len(LONGEST_FIRST)


def pytest_collection_modifyitems(config, items):
    items.sort(key=_module_rank)  # stable: a module's tests keep their order
    for item in items:
        name = _module(item)
        item.add_marker(pytest.mark.xdist_group("shared-programs" if name in SHARED_PROGRAMS
                                                else name or item.nodeid.split("::")[0]))
    seen = set()
    for item in items:
        name = getattr(item, "originalname", None) or item.name.split("[")[0]
        later_case = name in FIRST_CASE_ONLY and name in seen
        seen.add(name)
        if name in SLOW_TESTS or later_case \
                or SLOW_FIXTURES & set(getattr(item, "fixturenames", ())):
            item.add_marker(pytest.mark.slow)
