"""jaxim: thousands of tabular RL agents with competence-based intrinsic motivation, in JAX.

``import jaxim`` is light and changes nothing: its submodules (``jaxim.engine``,
``jaxim.envs``, ...) and the names below are imported when first used (PEP 562), so a program
that only draws figures or reads the thesis's facts never imports JAX, and JAX's configuration
is left to the user. The engine chooses the CPU device layout when a run first asks for its
devices (:mod:`jaxim.devices`).
"""

from __future__ import annotations

import importlib

__version__ = "0.1.0"

#: The submodules and subpackages, imported on first use.
SUBMODULES = ("agents", "budget", "devices", "distributed", "engine", "envs", "gym", "gymnax",
              "io", "plots", "reproduce", "results", "rng", "stats", "study", "sweep", "thesis")
#: Names re-exported from a submodule, imported on first use.
_NAMES = {"GridWorld": "envs", "make": "envs", "make_from_layout": "envs"}

__all__ = ["GridWorld", "make", "make_from_layout", "__version__"]


def __getattr__(name: str):
    if name not in _NAMES and name not in SUBMODULES:
        raise AttributeError(f"module 'jaxim' has no attribute {name!r}")
    # lazy: the package's front door (PEP 562): import jaxim imports no JAX and leaves its
    # configuration to the user (tests/test_devices.py checks)
    value = importlib.import_module(f".{_NAMES.get(name, name)}", __name__)
    if name in _NAMES:
        value = getattr(value, name)
    globals()[name] = value  # later lookups skip this function
    return value


def __dir__():
    return sorted(set(globals()) | set(_NAMES) | set(SUBMODULES))
