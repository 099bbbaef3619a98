"""A world jaxim does not have, defined entirely here: a door that opens once a key cell is
visited. Its mechanic (jaxim.envs.mechanic) is its only code; it runs through run_grid and a
quick study with no file under jaxim/ changed, and its extras equal a NumPy loop's
(docs/design.md §1.4)."""

from collections import deque

import jax.numpy as jnp
import numpy as np
import pytest

import jaxim
from jaxim import engine
from jaxim.envs.mechanic import Mechanic, Outcome
from jaxim.study.experiment import run_study
from jaxim.study.spec import Sizes, StudySpec
from jaxim.sweep import agent_seeds, run_grid

from np_sarsa import CounterStream, RefWorld, run_agent

# The wall at column 3 has one gap, the door at (2, 3); the key lies at (0, 2),
# one step off the shortest way (6 steps without the door, 7 with it).
LAYOUT = """
S..#..T
...#...
.......
"""
KEY, DOOR = (0, 2), (2, 3)
WIDTH = 7
STATS = ("keys", "door_bumps")


def key_and_door(world) -> Mechanic:
    """The door is shut (a bump: -1, the agent stays) until this episode's agent has visited
    the key cell; the key is lost at the episode's end. Statistics: ``keys`` (1 in an episode
    where the key was found), ``door_bumps`` (steps shut out), ``had_key`` (whether the agent
    held the key during the episode's last step)."""
    key, door = KEY[0] * WIDTH + KEY[1], DOOR[0] * WIDTH + DOOR[1]

    def step(state, tr):
        shut = (tr.s_next == door) & (state["has_key"] == 0) & tr.real
        s_next = jnp.where(shut, tr.s, tr.s_next)
        found = (s_next == key) & (state["has_key"] == 0) & tr.real
        return Outcome(state={"has_key": jnp.where(found, 1, state["has_key"])},
                       s_next=s_next, extra_reward=jnp.where(shut, world.wall_reward, 0.0),
                       terminal=tr.terminal, goal=tr.terminal,
                       events={"keys": found, "door_bumps": shut})

    return Mechanic(state={"has_key": (np.int32, 0)}, step=step, key=("key-and-door", key, door),
                    tallies=STATS, marks={"had_key": lambda s: s["has_key"]},
                    limits={"had_key": (0, 2)}, episode_state=("has_key",),
                    optimal_steps=np.array([_bfs_steps(world)], np.int32))


def _bfs_steps(world) -> int:
    """p*_T0 over (cell, has key): king moves, the door shut without the key."""
    walls = world.layout.walls
    start = (world.start, 0)
    depth = {start: 0}
    queue = deque([start])
    while queue:
        (x, y), k = node = queue.popleft()
        for dx in (-1, 0, 1):
            for dy in (-1, 0, 1):
                c = (x + dx, y + dy)
                if (dx, dy) == (0, 0) or not (0 <= c[0] < 3 and 0 <= c[1] < WIDTH) \
                        or walls[c] or (c == DOOR and not k):
                    continue
                if world.layout.targets["T"] == c:
                    return depth[node] + 1
                nxt = (c, k or c == KEY)
                if nxt not in depth:
                    depth[nxt] = depth[node] + 1
                    queue.append(nxt)
    raise AssertionError("T unreachable")


def make_world():
    return jaxim.make_from_layout(LAYOUT, name="key-and-door", target_rewards={"T": 10.0},
                                  mechanic=key_and_door)


class DoorWorld(RefWorld):
    """The NumPy reference's world with the door: a per-episode key, the shut door a bump,
    every step's events and the key held before it recorded."""

    def __init__(self, env, horizon):
        super().__init__(env)
        self.horizon, self.has_key, self.t, self.log = horizon, 0, 0, []
        self.optimal = np.array([_bfs_steps(env)])

    def step(self, s, a):
        s2, r, tid = super().step(s, a)
        before = self.has_key
        shut = s2 == DOOR[0] * WIDTH + DOOR[1] and not self.has_key
        if shut:
            s2, r = s, np.float32(r - 1.0)
        found = s2 == KEY[0] * WIDTH + KEY[1] and not self.has_key
        self.has_key |= found
        self.log.append((int(found), int(shut), before))
        self.t += 1
        if tid >= 0 or self.t >= self.horizon:  # the episode ends: the key is lost
            self.has_key, self.t = 0, 0
        return s2, r, tid


def reference(env, seeds, episodes, horizon, **kw):
    out = {k: [] for k in ("returns", "steps", "terminal", "intrinsic") + STATS + ("had_key",)}
    for seed in seeds:
        world = DoorWorld(env, horizon)
        res = run_agent(world, CounterStream(int(seed)), episodes=episodes, horizon=horizon,
                        **kw)
        log = np.array(world.log)
        ends = np.cumsum(res["steps"])
        for k in ("returns", "steps", "terminal", "intrinsic"):
            out[k].append(res[k])
        out["keys"].append(np.add.reduceat(log[:, 0], ends - res["steps"]))
        out["door_bumps"].append(np.add.reduceat(log[:, 1], ends - res["steps"]))
        out["had_key"].append(log[ends - 1, 2])
    return {k: np.stack(v) for k, v in out.items()}


def test_the_world_declares_its_mechanic():
    env = make_world()
    assert env.mechanic.statistics == ("keys", "door_bumps", "had_key")
    assert env.optimal_steps.tolist() == [_bfs_steps(env)] == [7]  # the mechanic's p*
    plain = jaxim.make_from_layout(LAYOUT, target_rewards={"T": 10.0})
    assert plain.optimal_steps.tolist() == [6] and plain.mechanic is None
    assert env.content_key != plain.content_key  # no shared compile or chunk


@pytest.mark.parametrize("method, kw", [("sarsa", {}), ("im", {"intrinsic": "im"})])
def test_run_grid_gives_the_numpy_loops_extras(method, kw):
    env = make_world()
    E, H, seeds = 10, 120, 4
    g = run_grid(env, method, epsilon=[0.2], alpha=[0.5], gamma=[0.9], seeds=seeds,
                 episodes=E, horizon=H)
    ref = reference(env, agent_seeds(0, seeds), E, H, epsilon=0.2, alpha=0.5, gamma=0.9, **kw)
    r = g.results
    assert set(r.extras) == {"keys", "door_bumps", "had_key"}
    for k in ("returns", "steps", "terminal", "intrinsic", "keys", "door_bumps", "had_key"):
        np.testing.assert_array_equal(getattr(r, k), ref[k], err_msg=k)
    assert r.keys.sum() > 0 and r.door_bumps.sum() > 0 and (r.terminal >= 0).any()
    # the door opens only with the key: an episode that reached T0 found the key first
    assert (r.keys[r.terminal >= 0] == 1).all()


@pytest.mark.slow
def test_a_quick_study_runs_the_new_world():
    sizes = Sizes.quick().replace(episodes=10, horizon=120)
    result = run_study(StudySpec(world=make_world(), name="key-and-door",
                                 methods=("sarsa", "cpm"), sizes=sizes))
    for m in ("sarsa", "cpm"):
        assert result.grids[m].keys.shape == result.grids[m].returns.shape
        assert set(result.compare[m].extras) == {"keys", "door_bumps", "had_key"}
        assert result.compare[m].steps.shape == (sizes.eval_seeds, 10)


def test_register_world_makes_it_a_named_world(monkeypatch):
    from jaxim.envs import registry

    monkeypatch.setattr(registry, "WORLDS", dict(registry.WORLDS))
    jaxim.envs.register_world("key-and-door", LAYOUT, "a door that opens once the key is "
                              "visited", target_rewards={"T": 10.0}, mechanic=key_and_door)
    env = jaxim.make("key-and-door")
    assert env.mechanic.statistics == ("keys", "door_bumps", "had_key")
    assert env.content_key == make_world().content_key
    with pytest.raises(TypeError, match="mechanic must be a callable"):
        jaxim.make_from_layout(LAYOUT, mechanic="door")
    with pytest.raises(ValueError, match="relocate_every or a mechanic, not both"):
        jaxim.make_from_layout("S..T", relocate_every=2, mechanic=key_and_door)


def test_a_hook_that_breaks_its_declaration_is_named():
    def wrong(world):
        good = key_and_door(world)

        def step(state, tr):
            return good.step(state, tr)._replace(events={"keys": tr.real})  # no door_bumps

        return Mechanic(state=good.state, step=step, key=("wrong",), tallies=good.tallies)

    env = jaxim.make_from_layout(LAYOUT, target_rewards={"T": 10.0}, mechanic=wrong)
    with pytest.raises(ValueError, match=r"events for its tallies \['keys', 'door_bumps'\]"):
        engine.learn(env, engine.Config(episodes=2, horizon=20), engine.make_params(2))


def test_the_gymnax_view_refuses_a_world_whose_mechanic_it_cannot_run():
    pytest.importorskip("gymnax")
    from jaxim import gymnax as jg

    with pytest.raises(ValueError, match="has a mechanic of its own, which only the engine"):
        jg.make(make_world())
