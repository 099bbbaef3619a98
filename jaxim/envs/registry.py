"""The thesis's five worlds by name, and user layouts (docs/design.md §2)."""

from __future__ import annotations

from . import worlds
from .grid import GridWorld

#: name -> (layout text, keyword arguments of GridWorld, description), built from the world
#: modules of jaxim.envs.worlds (one module per world); register_world adds entries
WORLDS = {m.NAME: (m.LAYOUT, dict(m.KWARGS), m.DESCRIPTION) for m in worlds.modules()}

NAMES = tuple(WORLDS)


def register_world(name: str, layout: str, description: str = "", **kwargs) -> None:
    """Add a world under ``name`` so ``jaxim.make(name)`` builds it: the one place a new world
    is added. ``layout`` is its text (legend in :mod:`jaxim.envs.layouts`), ``kwargs`` go to
    :class:`GridWorld` (``target_rewards``, ``fruit_rewards``, ``relocate_every``, ``mechanic``
    (:mod:`jaxim.envs.mechanic`), ...). The layout is checked now, so a bad one fails here,
    naming the problem.

    >>> register_world("corridor", "S...T", target_rewards={"T": 1.0})
    >>> make("corridor").optimal_steps.tolist()
    [4]
    """
    if not isinstance(name, str) or not name.strip():
        raise ValueError(f"a world needs a non-empty name, got {name!r}")
    if name in WORLDS:
        raise ValueError(f"a world named {name!r} exists already; names taken: "
                         f"{', '.join(WORLDS)}")
    GridWorld(layout, name=name, **kwargs)  # validate before registering
    WORLDS[name] = (layout, dict(kwargs), description)


def make(name: str, **overrides) -> GridWorld:
    """One of the thesis's worlds by name: ``gridworld``, ``two-goals``, ``traps``,
    ``relocating``, ``market``. Keyword overrides go to :class:`GridWorld`, e.g.
    ``make("relocating", relocate_every=5)``.

    >>> make("market").num_states
    800
    """
    if name not in WORLDS:
        raise ValueError(f"unknown world {name!r}; valid names: {', '.join(WORLDS)}")
    text, kwargs, _ = WORLDS[name]
    return GridWorld(text, name=name, **{**kwargs, **overrides})


def make_from_layout(text: str, name: str = "custom", **kwargs) -> GridWorld:
    """A world from your own layout text (legend in :mod:`jaxim.envs.layouts`). Bad layouts
    raise ``ValueError`` naming the row and column. Keyword arguments go to :class:`GridWorld`.

    >>> make_from_layout("S..T", target_rewards={"T": 1.0}).optimal_steps.tolist()
    [3]
    """
    return GridWorld(text, name=name, **kwargs)
