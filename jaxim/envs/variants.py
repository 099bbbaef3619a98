"""Other reconstructions of the thesis's worlds: layouts that satisfy every sentence the thesis
gives about a world as well as the default one does (docs/design.md §2.5).

The thesis's layout figures are images its text lost; :mod:`jaxim.envs.layouts` holds one
reconstruction per world from the sentences. Where the sentences leave a choice open (which end
of a wall is open, which columns the walls and the trap band take, which row S is on, where
exactly the apple and its merchant stand in the east), a variant here makes it differently, so
a verdict can be checked on more than one reading. Each variant lists the sentences it keeps;
``tests/test_variants.py`` checks each by BFS.
"""

from __future__ import annotations

from . import worlds
from .grid import GridWorld
from .registry import WORLDS

#: The sentences a reconstruction of each world must keep (docs/design.md §2.3), and each
#: world's variants {variant name: (layout text, what it changes)} ("default" is the
#: registry's own), as the world modules of jaxim.envs.worlds give them.
SENTENCES = {m.NAME: m.SENTENCES for m in worlds.modules()}
VARIANTS = {m.NAME: m.VARIANTS for m in worlds.modules()}


def names(world: str) -> tuple:
    """The variant names of ``world`` (not counting the default layout)."""
    return tuple(VARIANTS.get(world, {}))


def make_variant(world: str, variant: str, **overrides) -> GridWorld:
    """``jaxim.make(world)`` with the layout of ``variant`` (same rewards and options; keyword
    overrides as :func:`jaxim.make`). ``variant = "default"``: the registry's layout."""
    if world not in WORLDS:
        raise ValueError(f"unknown world {world!r}; valid names: {', '.join(WORLDS)}")
    text, kwargs, _ = WORLDS[world]
    if variant != "default":
        if variant not in VARIANTS.get(world, {}):
            raise ValueError(f"unknown variant {variant!r} of {world!r}; variants: "
                             f"{', '.join(names(world)) or 'none'}")
        text = VARIANTS[world][variant][0]
    return GridWorld(text, name=f"{world}[{variant}]", **{**kwargs, **overrides})
