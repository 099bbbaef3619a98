"""The thesis's five worlds, one module each (docs/design.md §2): its layout, rewards
(``KWARGS`` of :class:`~jaxim.envs.GridWorld`), description and figure label, the sentences of
the thesis it must keep, with their sources, its layout variants (docs/design.md §2.5) and,
where it has one, its mechanic. :mod:`jaxim.envs.registry` is built from them.

Nothing is imported here, so reading one world's layout (``worlds.gridworld.LAYOUT``) imports
no JAX; :func:`modules` imports all five, in the thesis's order.
"""

from __future__ import annotations

import importlib

#: The world modules, in the thesis's order (Fig 3.1, scenarios 1-4).
MODULES = ("gridworld", "two_goals", "traps", "relocating", "market")


def modules() -> tuple:
    """The five world modules, imported, in the thesis's order."""
    # lazy: the relocating world's mechanic imports jax (~0.8 s, -X importtime); reading another
    # world's layout stays free of it (tests/test_worlds.py checks)
    return tuple(importlib.import_module(f".{m}", __name__) for m in MODULES)
