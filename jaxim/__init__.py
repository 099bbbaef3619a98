"""jaxim: thousands of tabular RL agents with competence-based intrinsic motivation, in JAX."""

from .envs import GridWorld, make, make_from_layout

__version__ = "0.1.0"
__all__ = ["GridWorld", "make", "make_from_layout", "__version__"]
