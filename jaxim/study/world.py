"""Which world a study runs: one of the thesis's by ``--scenario``, or any ASCII layout by
``--layout FILE``.

A layout file is the grid (legend in :mod:`jaxim.envs.layouts`), optionally preceded by header
lines ``key: value`` (a grid never contains ``:``)::

    name: corridor
    rewards: T=100, t=10
    episodes: 150

    S...#..T
    ....#...
    ........

Header keys: ``name``, ``rewards`` (``T``/``t`` for targets, ``apple``/``orange``/``banana`` for
the market's fruits), ``episodes``, ``relocate-every``, ``wall-reward``, ``trap-reward``.
``--rewards`` on the command line overrides the file's rewards.
"""

from __future__ import annotations

import math
import os

import numpy as np

from .. import envs, thesis
from ..io import FileCheckError, read_text

FLOAT32_MAX = float(np.finfo(np.float32).max)
HEADER_KEYS = ("name", "rewards", "episodes", "relocate-every", "wall-reward", "trap-reward")
REWARD_KEYS = ("T", "t", "apple", "orange", "banana")
#: Episodes per run for a user's layout that names none (the thesis's scenarios 1-3 use 200).
DEFAULT_LAYOUT_EPISODES = 200
#: The largest layout file read, and the most cells of its grid: building a world's tables and
#: shortest paths takes about 3 s at 256 x 256 cells (13 s at 500 x 500), before any agent runs;
#: a larger grid is refused before any of that is built (``jaxim.envs.make_from_layout`` in
#: Python takes any size).
MAX_LAYOUT_BYTES = 1 << 20
MAX_LAYOUT_CELLS = 256 * 256


class WorldFileError(ValueError):
    """A layout file or ``--rewards`` value that cannot be read; the message names it."""


def parse_rewards(text: str, where: str = "--rewards") -> dict:
    """``"T=100, t=10"`` -> ``{"T": 100.0, "t": 10.0}``, finite numbers only."""
    out = {}
    for part in text.split(","):
        if not part.strip():
            continue
        key, sep, value = part.partition("=")
        key = key.strip()
        if not sep or key not in REWARD_KEYS:
            raise WorldFileError(f"{where}: {part.strip()!r} is not KEY=VALUE with KEY one of "
                                 f"{', '.join(REWARD_KEYS)}")
        if key in out:
            raise WorldFileError(f"{where}: reward {key!r} is given twice")
        try:
            v = float(value)
        except ValueError:
            raise WorldFileError(f"{where}: reward {key}={value.strip()!r} is not a number")
        if not math.isfinite(v):
            raise WorldFileError(f"{where}: reward {key}={v} must be finite")
        if abs(v) > FLOAT32_MAX:
            raise WorldFileError(f"{where}: reward {key}={value.strip()} must be within +-3.4e38 "
                                 "(the engine computes in float32)")
        out[key] = v
    return out


def read_layout_file(path: str) -> tuple[dict, str]:
    """The header (``{key: text}``) and the grid text of a layout file."""
    try:
        lines = read_text(path, MAX_LAYOUT_BYTES, "--layout").splitlines()
    except FileCheckError as e:
        raise WorldFileError(f"--layout {path!r}: {e.reason}") from None
    header, grid = {}, []
    for i, line in enumerate(lines, 1):
        if not grid and ":" in line:
            key, _, value = line.partition(":")
            key = key.strip().lower()
            if key not in HEADER_KEYS:
                raise WorldFileError(f"--layout {path!r} line {i}: unknown header key {key!r}; "
                                     f"allowed: {', '.join(HEADER_KEYS)}")
            header[key] = value.strip()
        elif line.strip() or grid:
            grid.append(line)
    if not "".join(grid).strip():
        raise WorldFileError(f"--layout {path!r} holds no grid")
    cells = len(grid) * max(len(line) for line in grid)
    if cells > MAX_LAYOUT_CELLS:
        raise WorldFileError(f"--layout {path!r}: its grid is {len(grid)} x "
                             f"{max(len(line) for line in grid)} = {cells:,} cells; the study "
                             f"builds at most {MAX_LAYOUT_CELLS:,} (256 x 256)")
    return header, "\n".join(grid)


def _header_number(header, key, path, kind):
    if key not in header:
        return None
    try:
        v = kind(header[key])
    except ValueError:
        raise WorldFileError(f"--layout {path!r}: {key} {header[key]!r} is not a "
                             f"{'whole number' if kind is int else 'number'}")
    if (kind is int and not 1 <= v <= 2**31 - 1) or (
            kind is float and not (math.isfinite(v) and abs(v) <= FLOAT32_MAX)):
        raise WorldFileError(f"--layout {path!r}: {key} {header[key]!r} is out of range")
    return v


def load_layout_world(path: str, rewards: str | None = None):
    """``(world, name, episodes or None)`` from a layout file (see the module docstring)."""
    header, grid = read_layout_file(path)
    given = parse_rewards(header.get("rewards", ""), f"--layout {path!r} rewards")
    given.update(parse_rewards(rewards or ""))
    kwargs = {"target_rewards": {k: given[k] for k in ("T", "t") if k in given}}
    fruits = dict(zip(("apple", "orange", "banana"), (10.0, 50.0, 100.0)))
    fruits.update({k: given[k] for k in fruits if k in given})
    kwargs["fruit_rewards"] = tuple(fruits.values())
    every = _header_number(header, "relocate-every", path, int)
    if every is not None:
        kwargs["relocate_every"] = every
    for key, arg in (("wall-reward", "wall_reward"), ("trap-reward", "trap_reward")):
        v = _header_number(header, key, path, float)
        if v is not None:
            kwargs[arg] = v
    name = header.get("name") or os.path.splitext(os.path.basename(path))[0] or "custom"
    try:
        world = envs.make_from_layout(grid, name=name, **kwargs)
    except ValueError as e:
        raise WorldFileError(f"--layout {path!r}: {e}")
    return world, name, _header_number(header, "episodes", path, int)


def resolve_world(args):
    """``(world, label, default episodes)`` for parsed study arguments."""
    if getattr(args, "layout", None):
        world, name, episodes = load_layout_world(args.layout, args.rewards)
        return world, name, episodes or DEFAULT_LAYOUT_EPISODES
    kw = {}
    if args.relocate_every is not None:
        kw["relocate_every"] = args.relocate_every
    return envs.make(args.scenario, **kw), args.scenario, thesis.scenario(args.scenario).episodes
