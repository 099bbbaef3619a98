"""Scenario 3, the relocating world (thesis §3.3.3): the first grid world whose target T0
(+10) moves to a uniformly drawn free cell after every ``relocate_every`` = 10 visits
(docs/design.md §3.3). The move is this world's :class:`~jaxim.envs.mechanic.Mechanic`: the
target and its visit count are per-lane state, the relocations and the target's cell are
per-episode statistics, and the competence goal is the target's cell."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
from jax import lax

from ... import thesis
from ..mechanic import Mechanic, Outcome
from . import gridworld

NAME = "relocating"
LAYOUT = gridworld.LAYOUT
#: the thesis's period (§3.3.3, §4.2; docs/design.md §3.3 for why 10, not the captions' 5)
KWARGS = dict(target_rewards={"T": 10.0}, relocate_every=thesis.RELOCATE_EVERY)
DESCRIPTION = "scenario 3 (§3.3.3): the first grid world, T0 = +10 moves every 10 visits"
#: how the report\'s figures name it (its thesis.Scenario record\'s label)
LABEL = thesis.scenario(NAME).label
SENTENCES = gridworld.SENTENCES + ("the target moves every 10 visits (§3.3.3, §4.2)",)
VARIANTS = gridworld.VARIANTS
#: the layout's sentences are the first grid world's (the period is no fact of the layout)
CONSTRAINTS = gridworld.CONSTRAINTS
sample_layouts = gridworld.sample_layouts
features = gridworld.features


def candidates(walls: np.ndarray, start: tuple) -> tuple[np.ndarray, np.ndarray]:
    """The cells a target may move to (§3.3.3: free cells other than S; the current target is
    excluded at draw time) as ``[n, 2]``, and each flat cell's index among them (0 for cells
    that are none): the current target's index in O(1)."""
    free = ~np.asarray(walls, bool)
    free[tuple(start)] = False
    cells = np.argwhere(free).astype(np.int32)
    width = walls.shape[1]
    index = np.zeros(walls.size, np.int32)
    index[cells[:, 0] * width + cells[:, 1]] = np.arange(len(cells), dtype=np.int32)
    return cells, index


def visit_target(cells, index, width: int, every: int, visits, target, hit, u):
    """The relocation rule of §3.3.3, once for the readable step and the engine: counts a visit
    when ``hit``; after ``every`` visits moves ``target`` (int [2]) to a cell drawn uniformly,
    by the uniform number ``u`` in [0, 1), among ``cells`` other than the current target.
    Returns ``(visits, target, relocated)``."""
    visits = visits + hit.astype(jnp.int32)
    relocated = visits >= every
    cells = jnp.asarray(cells)
    n = cells.shape[0]
    # the target's index among the candidates, by one gather from its flat cell (O(1), not a
    # search over every candidate); the target is always a candidate
    current = jnp.asarray(index)[target[0] * width + target[1]]
    k = jnp.minimum((u * (n - 1)).astype(jnp.int32), n - 2)
    k = k + (k >= current)
    target = jnp.where(relocated, cells[k], target)
    return jnp.where(relocated, 0, visits), target, relocated


def mechanic(world) -> Mechanic:
    """The moving target of a world built with ``relocate_every`` (a
    :class:`~jaxim.envs.GridWorld` whose one terminal is ``T``)."""
    every, width = world.relocate_every, world.width
    reward = float(world.terminal_rewards[0])
    cells, index = world.relocation_cells, world.relocation_index
    t0 = tuple(int(v) for v in world.initial_target)

    def step(state, tr):
        target = jnp.stack([state["target_r"], state["target_c"]], axis=-1)
        tcell = state["target_r"] * width + state["target_c"]
        hit = (tr.s_next == tcell) & tr.real
        # A target moves once per `every` visits: the relocation (its draw included) runs only
        # in the iterations where some lane's does (docs/design.md §4.5); the others only count
        # the visit. Same numbers either way.
        counted = state["tvisits"] + hit.astype(jnp.int32)
        moved = counted >= every

        def relocate(_):
            move = jax.vmap(lambda v, t, h, u: visit_target(cells, index, width, every, v, t, h, u))
            return move(state["tvisits"], target, hit, tr.uniform(0))

        tvisits, target, relocated = lax.cond(jnp.any(moved), relocate,
                                              lambda _: (counted, target, moved), None)
        return Outcome(state=dict(target_r=target[:, 0], target_c=target[:, 1], tvisits=tvisits),
                       s_next=tr.s_next, extra_reward=jnp.where(hit, reward, 0.0),
                       terminal=jnp.where(hit, 0, -1), goal=jnp.where(hit, tcell, -1),
                       events={"relocations": relocated})

    return Mechanic(
        state=dict(target_r=(np.int32, t0[0]), target_c=(np.int32, t0[1]),
                   tvisits=(np.int32, 0)),
        step=step, key=(NAME, every), tallies=("relocations",),
        marks={"target_cell": lambda state: state["target_r"] * width + state["target_c"]},
        units={"relocations": ("count", "target relocations in the episode"),
               "target_cell": ("cell index", "the target's cell, x * width + y, at the "
                                             "episode's end")},
        limits={"target_cell": (0, world.num_cells)})
