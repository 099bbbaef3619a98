"""Bit identity through an engine change: save every method x world's outputs before it, compare
after it, byte for byte.

    python -m benchmarks.snapshot save /tmp/snap    # before the change
    python -m benchmarks.snapshot cmp /tmp/snap     # after it: names every run that differs

Small sizes (a 2 x 3 x 2 grid x 2 seeds, 6 episodes, horizon 300) on several lane counts (7 and 64
for SARSA, IM and CPM, 16 for the others), every output array (returns, intrinsic returns, steps,
terminals, epsilons, relocations, visits, last visits, Q tables). Exit status 1 if any differs.
"""

from __future__ import annotations

import os
import sys

import numpy as np

import jaxim
from jaxim import engine
from jaxim.sweep import grid_params

WORLDS = ("gridworld", "two-goals", "traps", "relocating", "market")
FIELDS = ("returns", "intrinsic", "steps", "terminal", "epsilon", "relocations", "visits",
          "last_visit", "q")


def runs():
    """``(name, bytes)`` of every run."""
    params, _ = grid_params((0.01, 0.1), (0.0, 0.5, 1.0), (0.5, 1.0), 2)
    for w in WORLDS:
        env = jaxim.make(w)
        for m in sorted(engine.METHODS):
            for lanes in ((7, 64) if m in ("sarsa", "cpm", "im") else (16,)):
                cfg = engine.Config(method=engine.METHODS[m], episodes=6, horizon=300,
                                    lanes=lanes, return_q=True)
                r = engine.learn(env, cfg, params)
                yield f"{w}_{m}_{lanes}", b"".join(
                    np.ascontiguousarray(_field(r, f)).tobytes() for f in FIELDS)


def _field(r, name):
    """An output array; a statistic a world's mechanic does not add reads as the zeros every
    world once carried (so snapshots saved before the mechanic interface still compare)."""
    if name in ("relocations",) and name not in r.extras:
        return np.zeros(r.steps.shape, np.int32)
    return getattr(r, name)


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    if len(argv) != 2 or argv[0] not in ("save", "cmp"):
        print(__doc__, file=sys.stderr)
        return 2
    mode, folder = argv
    os.makedirs(folder, exist_ok=True)
    n = bad = 0
    for name, blob in runs():
        n += 1
        path = os.path.join(folder, name + ".bin")
        if mode == "save":
            with open(path, "wb") as f:
                f.write(blob)
        else:
            with open(path, "rb") as f:
                same = f.read() == blob
            if not same:
                bad += 1
                print("DIFF", name)
    print(f"{mode}: {n} runs" + ("" if mode == "save" else f", {bad} differ"))
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
