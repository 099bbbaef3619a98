"""The Gymnasium adapter (jaxim.gym): Gymnasium's own env checker on every world, the adapter's
trajectories against GridWorld.step run by hand with the same keys, time-outs, seeding,
episode-vs-world resets in the relocating world, registration, and the optional import."""

from __future__ import annotations

import importlib
import subprocess
import sys
import warnings

import jax
import numpy as np
import pytest

gymnasium = pytest.importorskip("gymnasium")
from gymnasium.utils.env_checker import check_env  # noqa: E402

import jaxim  # noqa: E402
from jaxim.gym import ENV_IDS, JaximEnv, key_for_seed, register_envs  # noqa: E402

NAMES = ("gridworld", "two-goals", "traps", "relocating", "market")
# A small relocating world where random actions reach (and move) the target often.
SMALL = "S...\n....\n...T"


@pytest.mark.parametrize("name", NAMES)
def test_check_env_passes_without_warnings(name):
    register_envs()
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        # Through gymnasium.make so the env has a spec and the checker also tries render modes.
        env = gymnasium.make(f"jaxim/{name}-v0", horizon=50).unwrapped
        check_env(env)
        check_env(JaximEnv(name, horizon=50, render_mode="ansi"), skip_render_check=True)
    assert [str(w.message) for w in caught] == []


def hand_rollout(world, seed, actions, horizon):
    """The adapter's documented rules, by hand: key = key_for_seed(seed); each step splits it
    once and gives the second half to world.step (not jitted); a plain reset restarts."""
    key = key_for_seed(seed)
    state = world.reset()
    out = []
    for a in actions:
        key, sub = jax.random.split(key)
        state, r, term, info = world.step(state, a, sub)
        trunc = not bool(term) and int(state.t) >= horizon
        out.append((int(world.state_index(state)), float(r), bool(term), trunc,
                    bool(info.relocated)))
        if bool(term) or trunc:
            state = world.restart(state)
    return out


def adapter_rollout(env, seed, actions):
    env.reset(seed=seed)
    out = []
    for a in actions:
        obs, r, term, trunc, info = env.step(a)
        out.append((obs, r, term, trunc, info["relocated"]))
        if term or trunc:
            env.reset()
    return out


@pytest.mark.parametrize("world", [
    jaxim.make("market"),
    pytest.param(jaxim.make("two-goals"), marks=pytest.mark.slow),
    pytest.param(jaxim.make_from_layout(SMALL, relocate_every=1), marks=pytest.mark.slow),
], ids=["market", "two-goals", "small-relocating"])
def test_trajectory_equals_direct_jax_steps(world):
    rng = np.random.default_rng(7)
    actions = [int(a) for a in rng.integers(0, world.num_actions, 150)]
    env = JaximEnv(world, horizon=40)
    got = adapter_rollout(env, 11, actions)
    want = hand_rollout(world, 11, actions, horizon=40)
    assert got == want
    assert any(t[2] or t[3] for t in got)  # episodes ended and were restarted on the way
    if world.relocate_every:
        assert sum(t[4] for t in got) >= 3  # the keys were used for several relocations


def test_truncation_at_horizon():
    env = JaximEnv("gridworld", horizon=3)
    obs, info = env.reset(seed=0)
    results = [env.step(0) for _ in range(3)]  # wait on S: never terminal
    assert [(te, tr) for _, _, te, tr, _ in results] == [(False, False)] * 2 + [(False, True)]
    assert results[-1][4]["steps"] == 3 and results[-1][0] == obs
    with pytest.raises(RuntimeError, match="reset"):
        env.step(0)
    env.reset()
    assert env.step(0)[3] is False


def test_terminal_info_names_the_terminal():
    world = jaxim.make_from_layout("S.t\n..T", target_rewards={"T": 5.0, "t": 1.0})
    env = JaximEnv(world)
    env.reset(seed=0)
    east = world.action_names.index("east")
    env.step(east)
    obs, r, term, trunc, info = env.step(east)
    assert (r, term, trunc, info["terminal"]) == (1.0, True, False, "T1")


def test_seed_reproducible_including_relocations():
    rng = np.random.default_rng(3)
    actions = [int(a) for a in rng.integers(0, 9, 200)]

    def run(seed):
        env = JaximEnv(jaxim.make_from_layout(SMALL, relocate_every=1), horizon=25)
        return adapter_rollout(env, seed, actions), env.reset()[1]["target"]

    a, b, c = run(5), run(5), run(6)
    assert a == b
    assert sum(t[4] for t in a[0]) >= 3
    assert a != c  # another seed, other relocations


def test_relocating_target_persists_across_episodes_unless_new_world():
    world = jaxim.make_from_layout(SMALL, relocate_every=1)
    env = JaximEnv(world, horizon=100)
    env.reset(seed=0)
    initial = tuple(int(v) for v in world.initial_target)
    # Walk S (0,0) -> T (2,3): south-east twice then east.
    se, east = world.action_names.index("south-east"), world.action_names.index("east")
    for a in (se, se):
        env.step(a)
    obs, r, term, trunc, info = env.step(east)
    assert term and info["terminal"] == "T0" and info["relocated"]
    moved = info["target"]
    assert moved != initial
    assert env.reset()[1]["target"] == moved  # a new episode, same world
    assert env.reset(options={"new_world": True})[1]["target"] == initial
    env.step(se)
    assert env.reset(seed=0)[1]["target"] == initial


def test_ansi_render_draws_agent_and_moved_target():
    world = jaxim.make_from_layout(SMALL, relocate_every=1)
    env = JaximEnv(world, render_mode="ansi")
    env.reset(seed=0)
    text = env.render()
    assert text.splitlines()[:3] == ["@...", "....", "...T"]
    se, east = world.action_names.index("south-east"), world.action_names.index("east")
    for a in (se, se, east):
        *_, info = env.step(a)
    x, y = info["target"]
    rows = env.render().splitlines()
    assert rows[x][y] == "T" and rows[2][3] == "@"
    assert sum(row.count("T") for row in rows[:3]) == 1
    market = JaximEnv("market", render_mode="ansi")
    market.reset(seed=0)
    assert "holding: nothing" in market.render()


def test_bad_arguments():
    with pytest.raises(ValueError, match="horizon"):
        JaximEnv("gridworld", horizon=0)
    with pytest.raises(ValueError, match="render_mode"):
        JaximEnv("gridworld", render_mode="human")
    with pytest.raises(ValueError, match="unknown world"):
        JaximEnv("nope")
    env = JaximEnv("gridworld")
    with pytest.raises(RuntimeError, match="reset"):
        env.step(0)
    env.reset(seed=0)
    with pytest.raises(ValueError, match="not in Discrete"):
        env.step(9)  # pick exists only in the market
    with pytest.raises(ValueError, match="new_world"):
        env.reset(options={"bogus": 1})


def test_register_envs_and_gymnasium_make():
    ids = register_envs()
    assert ids == ENV_IDS == tuple(f"jaxim/{n}-v0" for n in NAMES)
    assert register_envs() == ids  # idempotent, no re-registration warnings
    env = gymnasium.make("jaxim/relocating-v0", horizon=20, relocate_every=1)
    assert env.unwrapped.world.relocate_every == 1 and env.unwrapped.horizon == 20
    obs, _ = env.reset(seed=1)
    assert env.observation_space.n == 100 and env.action_space.n == 9
    assert obs == env.unwrapped.world.start_index
    vec = gymnasium.make_vec("jaxim/market-v0", num_envs=2, vectorization_mode="sync")
    obs, _ = vec.reset(seed=0)
    assert obs.shape == (2,) and vec.single_action_space.n == 10
    vec.close()


def test_import_without_gymnasium_names_the_extra(monkeypatch):
    monkeypatch.setitem(sys.modules, "gymnasium", None)  # makes `import gymnasium` fail
    monkeypatch.delitem(sys.modules, "jaxim.gym")
    with pytest.raises(ImportError, match=r'pip install "jaxim\[gym\]"'):
        importlib.import_module("jaxim.gym")


@pytest.mark.slow
def test_importing_jaxim_does_not_import_gymnasium():
    code = "import sys, jaxim; assert 'gymnasium' not in sys.modules and 'jaxim.gym' not in sys.modules"
    subprocess.run([sys.executable, "-c", code], check=True)
