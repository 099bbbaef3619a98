"""The fast edit loop: ``pytest -m "not slow"``.

Tests mark themselves ``@pytest.mark.slow`` when they take more than a few seconds. Tests that
use a fixture running whole studies or reports are slow by that fixture, and the few long tests
written before the marker existed are named here, so the fast subset stays under 90 s while
still touching every module.
"""

import pytest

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
}


def pytest_collection_modifyitems(config, items):
    for item in items:
        name = getattr(item, "originalname", None) or item.name.split("[")[0]
        if name in SLOW_TESTS or SLOW_FIXTURES & set(getattr(item, "fixturenames", ())):
            item.add_marker(pytest.mark.slow)
