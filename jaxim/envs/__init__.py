"""Grid worlds: layouts, the pure step, a world's mechanic, the registry (built from the world
modules of :mod:`jaxim.envs.worlds`).

The names below come from their submodules on first use (PEP 562), so that reading a layout
(:mod:`jaxim.envs.layouts`, NumPy only) does not import JAX; the step and the registry do.
"""

from __future__ import annotations

import importlib

_NAMES = {
    "grid": ("NO_TERMINAL", "EnvState", "GridWorld", "StepInfo"),
    "layouts": ("ACTION_NAMES", "LEGEND", "MOVES", "Layout", "parse_layout"),
    "mechanic": ("Mechanic", "Outcome", "Transition"),
    "registry": ("NAMES", "WORLDS", "make", "make_from_layout", "register_world"),
}
_MODULE_OF = {name: module for module, names in _NAMES.items() for name in names}

__all__ = sorted(_MODULE_OF)


def __getattr__(name: str):
    if name not in _MODULE_OF:
        raise AttributeError(f"module 'jaxim.envs' has no attribute {name!r}")
    # lazy: the front door of the worlds (PEP 562): reading a layout imports no JAX, the step
    # and the registry do (tests/test_worlds.py checks)
    value = getattr(importlib.import_module(f".{_MODULE_OF[name]}", __name__), name)
    globals()[name] = value
    return value


def __dir__():
    return sorted(set(globals()) | set(_MODULE_OF))
