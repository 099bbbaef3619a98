"""How the suite is run (docs/design.md §5.3).

The tests choose themselves; this file names none of them:

- ``pytest -m "not slow"`` is the fast edit loop. A test that takes more than a few seconds,
  or uses a fixture that runs whole studies or reports, carries ``@pytest.mark.slow`` where it
  is defined; a parametrised test whose first case runs the same code path as the others marks
  the other cases (``pytest.param(..., marks=pytest.mark.slow)``).
- Under ``pytest -n`` (pytest-xdist, ``--dist loadgroup``) each module goes whole to one worker,
  so its module fixtures run once. Modules that run the same compiled programs name one group,
  ``pytestmark = pytest.mark.xdist_group("shared-programs")``, and share a worker, which compiles
  each program once, as one process would; every other module is a group of its own.
- The longest modules mark themselves ``pytest.mark.early(rank)`` and start first, lowest rank
  first, so that the workers end together.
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
# it; keeping them off it too changed nothing measurable (7m09 with, 7m10 without).
import jax  # noqa: E402,F401

_XLA_CACHE = None
if "JAX_COMPILATION_CACHE_DIR" not in os.environ:
    _XLA_CACHE = tempfile.mkdtemp(prefix="jaxim-tests-xla-cache-")
    os.environ.update(JAX_COMPILATION_CACHE_DIR=_XLA_CACHE,
                      JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS="0",
                      JAX_PERSISTENT_CACHE_MIN_ENTRY_SIZE_BYTES="0")

# The test process runs on the CPU layout a user's first run gets (one XLA device per usable
# core, docs/design.md §4.9), chosen here, before a test module can start JAX's backend.
from jaxim import devices  # noqa: E402

devices.configure_cpu_devices(announce=False)


def pytest_sessionfinish(session, exitstatus):
    if _XLA_CACHE is not None:
        shutil.rmtree(_XLA_CACHE, ignore_errors=True)

def pytest_configure(config):
    config.addinivalue_line("markers", "early(rank): the module starts before the modules of a "
                            "higher rank and before the unmarked ones (the longest first, so that "
                            "the xdist workers end together)")


def _rank(item):
    mark = item.get_closest_marker("early")
    return (0, mark.args[0]) if mark else (1, 0)


def pytest_collection_modifyitems(config, items):
    items.sort(key=_rank)  # stable: a module's tests keep their order, unmarked modules theirs
    for item in items:
        if item.get_closest_marker("xdist_group") is None:  # a module is a group of its own
            module = getattr(item, "module", None)
            item.add_marker(pytest.mark.xdist_group(
                module.__name__.rpartition(".")[2] if module else item.nodeid.split("::")[0]))
