"""A world's mechanic: what a world adds to the transition tables, declared so that the engine
carries it without knowing the world (docs/design.md §1.4).

The tables of :meth:`jaxim.envs.GridWorld.tables` hold what is a fixed function of (state,
action): moves, walls, traps, targets, the market's pick and fruit bits. A rule that needs
state of its own beyond the tabular state (the relocating target of §3.3.3, a door that opens
once a key is visited) is a :class:`Mechanic`:

* ``state``: its per-lane fields ``{name: (dtype, initial value)}``, int32 scalars per lane,
  carried across episodes and set to their initial values when a lane loads a new agent;
  ``episode_state`` names those that restart with every episode instead;
* ``step(state, transition) -> Outcome``: the hook the loop calls on every lane after the table
  lookup (:class:`Transition` in, :class:`Outcome` out: the new state, the next tabular state,
  an extra reward, the terminal and competence goal reached, and the step's events);
* the per-episode statistics it adds: ``tallies`` (each the count of one event over the
  episode, within [0, steps]) and ``marks`` (each ``fn(state)`` as the state stood during the
  episode's last step, within ``limits[name]``). Both come back as int32 ``[agents, E]``
  arrays in ``Results.extras``, by name; the loop keeps them beside its own statistics in the
  run's float type, exact for integers up to 2**24.

A world without a mechanic (``GridWorld.mechanic is None``) carries nothing and pays nothing.
"""

from __future__ import annotations

import dataclasses
from typing import Callable, NamedTuple

import numpy as np


class Transition(NamedTuple):
    """One step of the W lanes as a mechanic's hook sees it (each ``[W]``): ``s``, ``a`` the
    state and action, ``s_next``, ``reward``, ``terminal`` (-1 none) what the tables give,
    ``real`` whether the lane takes an environment step, and ``uniform(k)`` the lane's k-th
    uniform of this step reserved for the world (its own stream: the agent's draws do not
    change when the world draws)."""

    s: object
    a: object
    s_next: object
    reward: object
    terminal: object
    real: object
    uniform: Callable


class Outcome(NamedTuple):
    """What a mechanic's hook returns (each ``[W]``, ``state`` and ``events`` dicts of them):
    the new state, the next tabular state, the reward added to the table's, the terminal index
    (-1 none), the competence goal g (§3.4, -1 none) and the step's events, one per tally (an
    int or bool per lane, summed over the episode)."""

    state: dict
    s_next: object
    extra_reward: object
    terminal: object
    goal: object
    events: dict


@dataclasses.dataclass(frozen=True)
class Mechanic:
    """A world's own per-lane state, its step hook and the per-episode statistics it adds
    (the module docstring). ``key``: a hashable value that identifies the mechanic's rules
    and numbers (part of the world's ``content_key``: compiled loops and cached chunks are
    shared only between equal mechanics). ``num_goals``, ``optimal_steps``: where the
    mechanic's goals are not the world's terminals (the relocating world's goal is the
    target's cell), their number and their ``p*_g``; None keeps the world's own."""

    state: dict
    step: Callable
    key: tuple
    tallies: tuple = ()
    marks: dict = dataclasses.field(default_factory=dict)
    limits: dict = dataclasses.field(default_factory=dict)
    #: statistic name -> (units, description), for the results' attrs (GridResult.to_xarray)
    units: dict = dataclasses.field(default_factory=dict, compare=False)
    episode_state: tuple = ()
    num_goals: int | None = None
    optimal_steps: np.ndarray | None = None

    def __post_init__(self):
        if not callable(self.step):
            raise TypeError(f"a mechanic's step must be a callable (state, transition) -> "
                            f"Outcome, got {self.step!r}")
        for k, v in self.state.items():
            if not (isinstance(k, str) and k.isidentifier()) or not (
                    isinstance(v, tuple) and len(v) == 2):
                raise ValueError(f"mechanic state {k!r} must be name: (dtype, initial value), "
                                 f"got {v!r}")
        names = list(self.tallies) + list(self.marks)
        if len(set(names)) != len(names) or not all(
                isinstance(n, str) and n.isidentifier() for n in names):
            raise ValueError(f"a mechanic's statistics need distinct identifier names, got "
                             f"{names}")
        for n in self.marks:
            if n not in self.limits:
                raise ValueError(f"mark {n!r} needs its range in limits (lo, hi): the chunk "
                                 "checker refuses values outside it")
        odd = [k for k, v in self.units.items() if k not in names or not (
            isinstance(v, tuple) and len(v) == 2 and all(isinstance(t, str) for t in v))]
        if odd:
            raise ValueError(f"units names {odd}: each must be a statistic of the mechanic "
                             f"({names}) with (units, description) as two strings")
        unknown = [k for k in self.episode_state if k not in self.state]
        if unknown:
            raise ValueError(f"episode_state names {unknown}, not fields of state "
                             f"{list(self.state)}")

    @property
    def statistics(self) -> tuple:
        """The names of the per-episode statistics it adds: the tallies, then the marks."""
        return tuple(self.tallies) + tuple(self.marks)


def statistics(mechanic: Mechanic | None) -> tuple:
    """The per-episode statistics a world's mechanic adds (none without one)."""
    return () if mechanic is None else mechanic.statistics
