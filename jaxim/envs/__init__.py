"""Grid worlds: layouts, the pure step, the registry."""

from .grid import NO_TERMINAL, EnvState, GridWorld, StepInfo
from .layouts import ACTION_NAMES, LEGEND, MOVES, Layout, parse_layout
from .registry import NAMES, WORLDS, make, make_from_layout, register_world

__all__ = ["ACTION_NAMES", "EnvState", "GridWorld", "LEGEND", "Layout", "MOVES", "NAMES",
           "NO_TERMINAL", "StepInfo", "WORLDS", "make", "make_from_layout", "parse_layout",
           "register_world"]
