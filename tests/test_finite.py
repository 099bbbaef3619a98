"""No NaN, no inf: every method of METHODS on the market and every intrinsic reward on every
named world, with extreme per-agent numbers (greedy and all-random agents, alpha 0 and 1, gamma
0 and 1, c from -1e4 to +100, count bonuses up to 10), every output finite and in range.

The TD rules and the schedules see the world only through Q's shape and the rewards, so they
run on the richest world (the market: several goals, traps, pick and fruit bits); the intrinsic
rewards index goals (IM, CM, CPM) or states (count), so they run on every world: 24 loops
instead of the 40 of every pair.

16 agents, 5 episodes: the agent slots and the episode capacity of the quick studies and the
quick report, so in the worker that runs them first (the ``shared-programs`` group below)
18 of the 24 loops are compiled already; run alone, this module compiles all 24.
"""

from __future__ import annotations

import numpy as np
import pytest

import jaxim
from jaxim import thesis
from jaxim.engine import METHODS, Config, learn, make_params, resolve_method

pytestmark = [pytest.mark.xdist_group("shared-programs"), pytest.mark.early(6)]

H, E = 300, 5
#: (world, method) pairs, as the module's docstring says.
PAIRS = tuple(("market", m) for m in METHODS) + tuple(
    (w, m) for w in thesis.SCENARIOS if w != "market"
    for m in METHODS if METHODS[m].intrinsic != "none")


def _params():
    """Eight settings, each with two seeds."""
    return make_params(16, epsilon=np.tile([0.0, 0.1, 0.3, 1.0, 0.5, 0.05, 0.2, 1.0], 2),
                       alpha=np.tile([0.5, 1.0, 0.1, 0.5, 1.0, 0.0, 0.9, 1.0], 2),
                       gamma=np.tile([0.5, 1.0, 0.9, 0.0, 0.99, 0.5, 1.0, 1.0], 2),
                       c=np.tile([-100.0, -200.0, -100.0, 100.0, -1.0, -100.0, -1e4, -100.0], 2),
                       beta=np.tile([0.1, 1.0, 0.1, 0.5, 0.1, 0.1, 2.0, 10.0], 2),
                       seed=np.arange(16) + 77)


@pytest.mark.slow
@pytest.mark.parametrize("world", sorted({w for w, _ in PAIRS}))
def test_no_nan_or_inf_anywhere(world):
    params = _params()
    env = jaxim.make(world)
    for m in [m for w, m in PAIRS if w == world]:
        r = learn(env, Config(method=resolve_method(m), episodes=E, horizon=H), params)
        for f in ("returns", "intrinsic", "epsilon", "q"):
            assert np.isfinite(getattr(r, f)).all(), (world, m, f)
        assert ((r.steps >= 1) & (r.steps <= H)).all(), (world, m)
        assert ((r.terminal >= -1) & (r.terminal < env.num_terminals)).all(), (world, m)
        assert (r.terminal[r.steps < H] >= 0).all(), (world, m)
        assert r.q.shape == (16, env.num_states, env.num_actions)
        np.testing.assert_array_equal(r.visits.sum(1), r.steps.sum(1) + E)
        if METHODS[m].intrinsic == "none":
            assert (r.intrinsic == 0).all()
        if world == "relocating":
            assert (r.relocations == 0).all()  # 5 episodes < 10 visits
