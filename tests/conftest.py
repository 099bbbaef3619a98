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

# The suite's time is mostly XLA compiling learning loops, so the suite keeps its programs where
# the tools keep theirs (jaxim.compile_cache: JAXIM_COMPILE_CACHE, else ~/.cache/jaxim/xla) and a
# second run loads them instead of compiling: this process, the xdist workers (who inherit the
# setting) and the interpreters the tests start (benchmark workers, distributed processes,
# killed and resumed studies, the notebook's kernel) alike. JAXIM_COMPILE_CACHE=off gives the
# run an empty folder of its own, removed at the end: a clean run that compiles every program
# once. A user's own JAX setting (JAX_COMPILATION_CACHE_DIR) is left as it is. JAX reads the
# setting when it is imported, so it is made first.
from jaxim import compile_cache  # noqa: E402  (imports no JAX)

_XLA_CACHE = None  # the run's own folder, removed at the end
if "JAX_COMPILATION_CACHE_DIR" not in os.environ:
    _folder = (compile_cache.resolve(None)[0] if os.environ.get(compile_cache.ENV)
               else compile_cache.default_folder())
    if _folder is not None:
        try:
            os.makedirs(_folder, mode=0o700, exist_ok=True)
        except OSError:  # no cache folder to be had: a clean run, as with 'off'
            _folder = None
    if _folder is None:
        _folder = _XLA_CACHE = tempfile.mkdtemp(prefix="jaxim-tests-xla-cache-")
    os.environ.update(JAX_COMPILATION_CACHE_DIR=_folder,
                      JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS="0",
                      JAX_PERSISTENT_CACHE_MIN_ENTRY_SIZE_BYTES="0")
import jax  # noqa: E402,F401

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
