"""GridWorld.step and its tables against the independent NumPy reference (tests/np_reference.py),
relocation, purity, dtypes, and a user layout end to end."""

from __future__ import annotations

from collections import Counter, deque
from functools import lru_cache
from types import SimpleNamespace

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxim
from jaxim.envs import EnvState, layouts

from np_reference import KING_MOVES, PICK, REF_MOVES, REF_WORLD_SPECS, RefWorld, read_grid

pytestmark = pytest.mark.early(13)

NAMES = ("gridworld", "two-goals", "traps", "relocating", "market")
LAYOUT_TEXT = {"gridworld": layouts.FIRST_GRID_WORLD, "two-goals": layouts.TWO_GOALS,
               "traps": layouts.TRAPS, "relocating": layouts.FIRST_GRID_WORLD,
               "market": layouts.MARKET}
N_BATCH = 8192  # random (state, action) pairs per world under jit(vmap(step))
N_SINGLE = 1000  # ... and one at a time under jit(step)


@lru_cache(maxsize=None)
def world(name, **overrides):
    """The jaxim world, its reference, and step jitted once (single and batched)."""
    env = jaxim.make(name, **overrides)
    ref = RefWorld(LAYOUT_TEXT[name], **{**REF_WORLD_SPECS[name], **overrides})
    return SimpleNamespace(env=env, ref=ref, step=jax.jit(env.step),
                           vstep=jax.jit(jax.vmap(env.step)))


def world_kw(name, relocate_every=None):
    return world(name) if relocate_every is None else world(name, relocate_every=relocate_every)


# ----------------------------------------------------------------------------- random states
def king_neighbourhood(ref, cell):
    x, y = cell
    return [(x + dx, y + dy) for dx, dy in REF_MOVES if not ref.is_wall(x + dx, y + dy)]


def random_pairs(ref, rng, n):
    """Random states (as int32 NumPy arrays) and actions, biased towards the interesting cells
    (targets, fruits, merchants, traps, walls' edges) so that every rule fires often."""
    free = ref.free_cells()
    special = [c for ch in "Tt^AOBaobS" for c in ref.cells.get(ch, [])]
    special += [c for c in free if any(ref.is_wall(c[0] + dx, c[1] + dy) for dx, dy in KING_MOVES)]
    pos = np.zeros((n, 2), np.int32)
    for i in range(n):
        if rng.random() < 0.5:
            pos[i] = free[rng.integers(len(free))]
        else:
            near = king_neighbourhood(ref, special[rng.integers(len(special))])
            pos[i] = near[rng.integers(len(near))]
    fruit = rng.integers(0, 8, n).astype(np.int32) if ref.is_market else np.zeros(n, np.int32)
    target = np.full((n, 2), -1, np.int32)
    visits = np.zeros(n, np.int32)
    if ref.relocate_every:
        cands = ref.relocation_candidates((-1, -1))  # every free cell but S
        for i in range(n):
            near = [c for c in king_neighbourhood(ref, tuple(pos[i])) if c != ref.start]
            if rng.random() < 0.5 or not near:
                target[i] = cands[rng.integers(len(cands))]
            else:
                target[i] = near[rng.integers(len(near))]
        visits = np.where(rng.random(n) < 0.5, ref.relocate_every - 1,
                          rng.integers(0, ref.relocate_every, n)).astype(np.int32)
    t = rng.integers(0, 5000, n).astype(np.int32)
    action = rng.integers(0, ref.num_actions, n).astype(np.int32)
    if ref.is_market:  # some agents on a fruit cell, half of them picking
        fruit_cells = [ref.fruit_cell(i) for i in range(3) if ref.fruit_cell(i) is not None]
        on = np.flatnonzero(rng.random(n) < 0.1)
        pos[on] = np.array(fruit_cells)[rng.integers(len(fruit_cells), size=on.size)]
        action[on[rng.random(on.size) < 0.5]] = PICK
    return dict(pos=pos, fruit=fruit, target=target, visits=visits, t=t), action


def env_state(s):
    return EnvState(pos=jnp.asarray(s["pos"]), fruit=jnp.asarray(s["fruit"]),
                    target=jnp.asarray(s["target"]), visits=jnp.asarray(s["visits"]),
                    t=jnp.asarray(s["t"]))


def compare_with_reference(w, states, actions, out):
    """Every output of ``out = step(states, actions, keys)`` (batched, NumPy) against the
    reference; returns the reference outcomes for coverage checks."""
    env, ref = w.env, w.ref
    new, reward, terminated, info = out
    names = env.terminal_names
    bad, outcomes = [], []
    for i in range(len(actions)):
        s = {k: v[i] for k, v in states.items()}
        r = ref.step(s["pos"], s["fruit"], actions[i],
                     target=s["target"] if ref.relocate_every else None, visits=s["visits"])
        outcomes.append(r)
        term = names[info.terminal[i]] if info.terminal[i] >= 0 else None
        if ref.relocate_every:
            goal = int(info.goal[i]) if info.goal[i] >= 0 else None
        else:
            goal = names[info.goal[i]] if info.goal[i] >= 0 else None
        got = dict(pos=tuple(new.pos[i].tolist()), fruit=int(new.fruit[i]),
                   reward=float(reward[i]), terminal=term, terminated=bool(terminated[i]),
                   goal=goal, visits=int(new.visits[i]), relocated=bool(info.relocated[i]),
                   t=int(new.t[i]))
        want = dict(pos=r["pos"], fruit=r["fruit"], reward=r["reward"], terminal=r["terminal"],
                    terminated=r["terminal"] is not None, goal=r["goal"], visits=r["visits"],
                    relocated=r["relocated"], t=int(s["t"]) + 1)
        new_target = tuple(new.target[i].tolist())
        if r["relocated"]:
            ok_target = new_target in r["candidates"]
            x, y = new_target
            ok_target = ok_target and ref.rows[x][y] != "#" and new_target != ref.start \
                and new_target != tuple(s["target"])
        else:
            ok_target = new_target == tuple(s["target"].tolist())
        if got != want or not ok_target:
            bad.append((i, {k: v[i].tolist() for k, v in states.items()}, int(actions[i]),
                        {k: (got[k], want[k]) for k in got if got[k] != want[k]},
                        None if ok_target else ("target", new_target)))
    assert not bad, f"{len(bad)} of {len(actions)} steps disagree with the reference, e.g. {bad[:3]}"
    return outcomes


def check_coverage(ref, outcomes, states, actions):
    """The random pairs exercised every rule of this world (else the comparison proves little)."""
    assert sum(o["reward"] < 0 for o in outcomes) > 20  # bumps (and traps)
    terms = {o["terminal"] for o in outcomes} - {None}
    assert terms == ref.terminal_names()
    if ref.relocate_every:
        assert sum(o["relocated"] for o in outcomes) > 20
        assert sum(o["terminal"] is not None and not o["relocated"] for o in outcomes) > 20
    if "^" in ref.cells:
        assert sum(ref.char(*o["pos"]) == "^" for o in outcomes) > 20
    if ref.is_market:  # picks that take a fruit
        assert sum(o["fruit"] != f for o, f in zip(outcomes, states["fruit"])) > 20


def to_numpy(tree):
    return jax.tree.map(np.asarray, tree)


# ----------------------------------------------------------------------------- 1. step vs reference
@pytest.mark.parametrize("name", NAMES)
def test_batched_step_matches_reference(name):
    w = world(name)
    rng = np.random.default_rng(NAMES.index(name))
    states, actions = random_pairs(w.ref, rng, N_BATCH)
    keys = jax.random.split(jax.random.PRNGKey(1), N_BATCH)
    out = to_numpy(w.vstep(env_state(states), jnp.asarray(actions), keys))
    outcomes = compare_with_reference(w, states, actions, out)
    check_coverage(w.ref, outcomes, states, actions)
    # Different keys draw different new targets.
    if w.ref.relocate_every:
        moved = out[3].relocated
        assert len({tuple(c) for c in out[0].target[moved].tolist()}) > 10


@pytest.mark.parametrize("name", NAMES)
def test_single_jitted_step_matches_reference(name):
    w = world(name)
    rng = np.random.default_rng(7 + NAMES.index(name))
    states, actions = random_pairs(w.ref, rng, N_SINGLE)
    keys = np.asarray(jax.random.split(jax.random.PRNGKey(2), N_SINGLE))
    outs = [jax.device_get(w.step(EnvState(**{k: v[i] for k, v in states.items()}),
                                  actions[i], keys[i]))
            for i in range(N_SINGLE)]
    out = jax.tree.map(lambda *xs: np.stack(xs), *outs)
    outcomes = compare_with_reference(w, states, actions, out)
    check_coverage(w.ref, outcomes, states, actions)


@pytest.mark.slow
def test_unjitted_vmap_matches_jitted():
    w = world("market")
    states, actions = random_pairs(w.ref, np.random.default_rng(3), 64)
    keys = jax.random.split(jax.random.PRNGKey(3), 64)
    a = to_numpy(jax.vmap(w.env.step)(env_state(states), jnp.asarray(actions), keys))
    b = to_numpy(w.vstep(env_state(states), jnp.asarray(actions), keys))
    jax.tree.map(np.testing.assert_array_equal, a, b)
    compare_with_reference(w, states, actions, a)


def test_relocate_every_3_step_matches_reference():
    w = world_kw("relocating", 3)
    states, actions = random_pairs(w.ref, np.random.default_rng(4), 4096)
    keys = jax.random.split(jax.random.PRNGKey(4), 4096)
    out = to_numpy(w.vstep(env_state(states), jnp.asarray(actions), keys))
    outcomes = compare_with_reference(w, states, actions, out)
    check_coverage(w.ref, outcomes, states, actions)


# ----------------------------------------------------------------------------- 2. tables
@pytest.mark.parametrize("name", [n if i == 0 else pytest.param(n, marks=pytest.mark.slow)
                                  for i, n in enumerate(NAMES)])
def test_tables_match_reference_exhaustively(name):
    w = world(name)
    env, ref = w.env, w.ref
    nxt, rew, term = env.tables()
    shape = (ref.num_states, ref.num_actions)
    assert env.num_states == ref.num_states and env.num_actions == ref.num_actions
    assert nxt.shape == rew.shape == term.shape == shape
    rnxt, rrew, rterm = ref.tables()
    # Every state the agent can occupy (the agent is never on a wall cell).
    occupiable = np.array([not ref.is_wall(*ref.unindex(s)[0]) for s in range(ref.num_states)])
    names = np.array(env.terminal_names + (None,), dtype=object)
    np.testing.assert_array_equal(nxt[occupiable], rnxt[occupiable])
    np.testing.assert_array_equal(rew[occupiable], rrew[occupiable])
    got_term = names[np.where(term < 0, len(env.terminal_names), term)]
    mism = np.argwhere((got_term != rterm) & occupiable[:, None])
    assert mism.size == 0, f"terminal differs at (state, action) {mism[:5].tolist()}"
    assert ((nxt >= 0) & (nxt < ref.num_states)).all()
    assert set(env.terminal_names) == ref.terminal_names()


def test_state_index_layout():
    for name in ("gridworld", "market"):
        env = world(name).env
        idx = np.arange(env.num_states)
        st = env.state_from_index(jnp.asarray(idx))
        pos, fruit = np.asarray(st.pos), np.asarray(st.fruit)
        k = 8 if name == "market" else 1
        np.testing.assert_array_equal((pos[:, 0] * env.width + pos[:, 1]) * k + fruit, idx)
        np.testing.assert_array_equal(np.asarray(env.state_index(st)), idx)
        s0 = env.reset()
        assert env.start_index == int(env.state_index(s0))


# ----------------------------------------------------------------------------- reset / restart
@pytest.mark.parametrize("name", NAMES)
def test_reset(name):
    w = world(name)
    s = to_numpy(w.env.reset(jax.random.PRNGKey(0)))
    assert tuple(s.pos.tolist()) == w.ref.start
    assert int(s.fruit) == 0 and int(s.visits) == 0 and int(s.t) == 0
    expect = w.ref.initial_target if w.ref.relocate_every else (-1, -1)
    assert tuple(s.target.tolist()) == tuple(expect)


def test_restart_keeps_the_moving_target():
    env = world("relocating").env
    s = env.reset()._replace(pos=jnp.array([3, 3], jnp.int32), fruit=jnp.int32(0),
                             target=jnp.array([2, 5], jnp.int32), visits=jnp.int32(4),
                             t=jnp.int32(17))
    r = to_numpy(env.restart(s))
    assert tuple(r.pos.tolist()) == env.start and int(r.t) == 0
    assert tuple(r.target.tolist()) == (2, 5) and int(r.visits) == 4


# ----------------------------------------------------------------------------- 4. relocation
def approach(ref, target):
    """A free neighbour of ``target`` and the action that enters ``target`` from it."""
    for a, (dx, dy) in enumerate(REF_MOVES):
        if a == 0:
            continue
        p = (target[0] - dx, target[1] - dy)
        if not ref.is_wall(*p) and p != tuple(target):
            return p, a
    raise AssertionError(f"no way into {target}")


@pytest.mark.parametrize("every", [10, 3])
def test_target_moves_after_n_visits(every):
    w = world_kw("relocating", None if every == 10 else every)
    env, ref = w.env, w.ref
    assert env.relocate_every == every
    s = env.reset()
    target = ref.initial_target
    assert tuple(np.asarray(s.target).tolist()) == target
    key = jax.random.PRNGKey(5)
    for _ in range(4):  # four relocations in a row
        for v in range(every):
            p, a = approach(ref, target)
            key, sub = jax.random.split(key)
            s = env.restart(s)._replace(pos=jnp.asarray(p, jnp.int32))
            s, r, done, info = w.step(s, a, sub)
            assert bool(done) and float(r) == 10.0
            assert int(info.goal) == target[0] * ref.w + target[1]
            if v < every - 1:
                assert not bool(info.relocated) and int(s.visits) == v + 1
                assert tuple(np.asarray(s.target).tolist()) == target
        assert bool(info.relocated) and int(s.visits) == 0
        new = tuple(np.asarray(s.target).tolist())
        assert new in ref.relocation_candidates(target)
        assert not ref.is_wall(*new) and new != ref.start and new != target
        # The old cell is now an ordinary cell, the new one ends the episode.
        p, a = approach(ref, target)
        _, r, done, _ = w.step(env.restart(s)._replace(pos=jnp.asarray(p, jnp.int32)), a, key)
        expect = ref.step(p, 0, a, target=new, visits=0)
        assert bool(done) == (expect["terminal"] is not None) and float(r) == expect["reward"]
        p, a = approach(ref, new)
        _, _, done, _ = w.step(env.restart(s)._replace(pos=jnp.asarray(p, jnp.int32)), a, key)
        assert bool(done)
        target = new


def relocation_draws(w, old_target, keys):
    """The new target after the visit that triggers relocation, for each key."""
    env, ref = w.env, w.ref
    p, a = approach(ref, old_target)
    n = keys.shape[0]
    s = EnvState(pos=jnp.tile(jnp.asarray(p, jnp.int32), (n, 1)), fruit=jnp.zeros(n, jnp.int32),
                 target=jnp.tile(jnp.asarray(old_target, jnp.int32), (n, 1)),
                 visits=jnp.full(n, ref.relocate_every - 1, jnp.int32), t=jnp.zeros(n, jnp.int32))
    new, _, done, info = w.vstep(s, jnp.full(n, a, jnp.int32), keys)
    assert np.asarray(done).all() and np.asarray(info.relocated).all()
    return [tuple(c) for c in np.asarray(new.target).tolist()]


@pytest.mark.slow
@pytest.mark.parametrize("every", [10, 3])
@pytest.mark.parametrize("old_target", [(0, 0), (4, 19), (2, 10)])
def test_relocation_is_uniform_over_valid_cells(every, old_target):
    w = world_kw("relocating", None if every == 10 else every)
    cands = w.ref.relocation_candidates(old_target)
    assert len(cands) == 90  # 100 cells, 8 walls, S, the old target
    n = 100 * len(cands)
    keys = jax.random.split(jax.random.PRNGKey(11 + every), n)
    draws = relocation_draws(w, old_target, keys)
    assert set(draws) <= set(cands)
    tally = Counter(draws)
    counts = np.array([tally[c] for c in cands])
    assert (counts > 0).all()
    expected = n / len(cands)
    chi2 = float(((counts - expected) ** 2 / expected).sum())
    dof = len(cands) - 1
    assert chi2 < dof + 6 * np.sqrt(2 * dof), (chi2, counts)
    # Same key, same draw; and the draws really depend on the key.
    assert relocation_draws(w, old_target, keys[:50]) == draws[:50]
    other = relocation_draws(w, old_target, jax.random.split(jax.random.PRNGKey(999), 50))
    assert other != draws[:50] and len(set(other)) > 1


def test_visit_target_maps_u_uniformly():
    """visit_target's documented contract: the uniform number u in [0, 1) picks the new cell
    uniformly among the free cells other than S and the current target."""
    w = world("relocating")
    env, ref = w.env, w.ref
    batched = jax.jit(jax.vmap(env.visit_target))
    single = jax.jit(env.visit_target)
    for old in [(0, 0), (4, 19), (2, 10), (1, 15)]:
        cands = ref.relocation_candidates(old)
        m = 50 * len(cands)
        u = jnp.asarray((np.arange(m) + 0.5) / m, jnp.float32)
        n = u.shape[0]
        visits, target, relocated = batched(
            jnp.full(n, ref.relocate_every - 1, jnp.int32),
            jnp.tile(jnp.asarray(old, jnp.int32), (n, 1)), jnp.ones(n, bool), u)
        assert np.asarray(relocated).all() and (np.asarray(visits) == 0).all()
        cells = [tuple(c) for c in np.asarray(target).tolist()]
        assert set(cells) <= set(cands)
        tally = Counter(cells)
        counts = np.array([tally[c] for c in cands])
        assert counts.min() >= 45 and counts.max() <= 55, counts
        for edge in (0.0, float(np.nextafter(np.float32(1), np.float32(0)))):
            _, t, _ = single(jnp.int32(ref.relocate_every - 1),
                                       jnp.asarray(old, jnp.int32), jnp.bool_(True),
                                       jnp.float32(edge))
            assert tuple(np.asarray(t).tolist()) in cands
        # No hit: nothing changes; a hit before the last visit only counts.
        v, t, rel = single(jnp.int32(3), jnp.asarray(old, jnp.int32), jnp.bool_(False),
                                     jnp.float32(0.5))
        assert int(v) == 3 and tuple(np.asarray(t).tolist()) == old and not bool(rel)
        v, t, rel = single(jnp.int32(3), jnp.asarray(old, jnp.int32), jnp.bool_(True),
                                     jnp.float32(0.5))
        assert int(v) == 4 and tuple(np.asarray(t).tolist()) == old and not bool(rel)


# ----------------------------------------------------------------------------- 6. purity
@pytest.mark.parametrize("name", [n if i == 0 else pytest.param(n, marks=pytest.mark.slow)
                                  for i, n in enumerate(NAMES)])
def test_step_is_pure(name):
    w = world(name)
    states, actions = random_pairs(w.ref, np.random.default_rng(21), 6)
    if w.ref.relocate_every:  # the first three steps hit the target and draw a new one
        states["visits"][:] = w.ref.relocate_every - 1
        for i in range(3):
            states["pos"][i], actions[i] = approach(w.ref, tuple(states["target"][i].tolist()))
    keys = jax.random.split(jax.random.PRNGKey(21), 6)
    drew = 0
    for i in range(6):
        s = EnvState(**{k: jnp.asarray(v[i]) for k, v in states.items()})
        a1 = to_numpy(w.step(s, actions[i], keys[i]))
        a2 = to_numpy(w.step(s, actions[i], keys[i]))
        b = to_numpy(w.env.step(s, actions[i], keys[i]))  # not jitted
        jax.tree.map(np.testing.assert_array_equal, a1, a2)
        jax.tree.map(np.testing.assert_array_equal, a1, b)
        # the input state is untouched
        for k, v in states.items():
            np.testing.assert_array_equal(np.asarray(getattr(s, k)), v[i])
        drew += bool(a1[3].relocated)
    assert drew >= (3 if w.ref.relocate_every else 0)


def test_typed_keys_work_and_are_pure():
    w = world("relocating")
    p, a = approach(w.ref, w.ref.initial_target)
    s = w.env.reset()._replace(pos=jnp.asarray(p, jnp.int32), visits=jnp.int32(9))
    k = jax.random.key(3)
    x = to_numpy(w.step(s, a, k))
    y = to_numpy(w.env.step(s, a, k))
    jax.tree.map(np.testing.assert_array_equal, x, y)
    assert bool(x[3].relocated)


# ----------------------------------------------------------------------------- dtypes
@pytest.mark.parametrize("name", NAMES)
def test_step_keeps_state_dtypes(name):
    """EnvState is documented as int32 leaves; step must return the same types (x32 and x64), so
    the state can be a lax.scan / while_loop carry."""
    w = world(name)
    s = w.env.reset()
    assert all(leaf.dtype == jnp.int32 for leaf in s)
    a = PICK if w.ref.is_market else 1
    new, r, done, info = w.step(s, a, jax.random.PRNGKey(0))
    assert [x.dtype for x in new] == [x.dtype for x in s]
    assert [x.shape for x in new] == [x.shape for x in s]
    assert jnp.issubdtype(r.dtype, jnp.floating) and done.dtype == jnp.bool_
    assert jnp.issubdtype(info.terminal.dtype, jnp.integer)
    assert jnp.issubdtype(info.goal.dtype, jnp.integer) and info.relocated.dtype == jnp.bool_


@pytest.mark.parametrize("name", NAMES)
def test_scan_rollout(name):
    """A jitted lax.scan over steps (state as carry), checked step by step by the reference."""
    w = world(name)
    env, ref = w.env, w.ref
    n = 200
    actions = np.random.default_rng(5).integers(0, env.num_actions, n).astype(np.int32)
    keys = jax.random.split(jax.random.PRNGKey(5), n)

    def body(s, xs):
        a, k = xs
        s2, r, done, info = env.step(s, a, k)
        nxt = jax.tree.map(lambda a, b: jnp.where(done, a, b), env.restart(s2), s2)
        return nxt, (s2.pos, r, done)

    _, (pos, r, done) = jax.jit(lambda s: jax.lax.scan(body, s, (jnp.asarray(actions), keys)))(
        env.reset())
    pos, r, done = np.asarray(pos), np.asarray(r), np.asarray(done)
    p, fruit, target, visits = ref.start, 0, ref.initial_target, 0
    for i in range(n):
        o = ref.step(p, fruit, actions[i], target=target, visits=visits)
        assert float(r[i]) == o["reward"] and bool(done[i]) == (o["terminal"] is not None)
        if o["relocated"]:
            break  # the new target is the key's draw; stop comparing here
        assert tuple(pos[i].tolist()) == o["pos"]
        p, fruit, visits = o["pos"], o["fruit"], o["visits"]
        if o["terminal"] is not None:
            p, fruit = ref.start, 0


# ----------------------------------------------------------------------------- 7. a user layout
CUSTOM = """
S..#....
.^.#.#t.
.^...#..
...^.#T.
"""


def bfs_path(rows, start, goal, absorbing):
    h, w = len(rows), len(rows[0])
    parent = {start: None}
    queue = deque([start])
    while queue:
        c = queue.popleft()
        if c == goal:
            break
        if c in absorbing and c != start:
            continue
        for a, (dx, dy) in enumerate(REF_MOVES):
            n = (c[0] + dx, c[1] + dy)
            if a and 0 <= n[0] < h and 0 <= n[1] < w and rows[n[0]][n[1]] != "#" \
                    and n not in parent:
                parent[n] = (c, a)
                queue.append(n)
    path = []
    c = goal
    while parent[c] is not None:
        c, a = parent[c]
        path.append(a)
    return path[::-1]


def test_custom_layout_end_to_end():
    env = jaxim.make_from_layout(CUSTOM, name="mine", target_rewards={"T": 5.0, "t": 2.0})
    ref = RefWorld(CUSTOM, target_rewards={"T": 5.0, "t": 2.0})
    rows = read_grid(CUSTOM)
    assert env.name == "mine" and (env.height, env.width) == (4, 8)
    t0, t1 = ref.cells["T"][0], ref.cells["t"][0]
    paths = {"T0": bfs_path(rows, ref.start, t0, {t0, t1}),
             "T1": bfs_path(rows, ref.start, t1, {t0, t1})}
    assert env.optimal_steps_by_name() == {k: len(v) for k, v in paths.items()}
    step = jax.jit(env.step)
    for name, path in paths.items():
        s, total, ref_pos, ref_total = env.reset(), 0.0, ref.start, 0.0
        for i, a in enumerate(path):
            s, r, done, info = step(s, a, jax.random.PRNGKey(i))
            o = ref.step(ref_pos, 0, a)
            ref_pos, ref_total, total = o["pos"], ref_total + o["reward"], total + float(r)
            assert tuple(np.asarray(s.pos).tolist()) == ref_pos
            assert bool(done) == (i == len(path) - 1)
        assert env.terminal_names[int(info.terminal)] == name
        assert total == ref_total
    # the whole table, too
    nxt, rew, _ = env.tables()
    rnxt, rrew, _ = ref.tables()
    free = np.array([not ref.is_wall(*ref.unindex(s)[0]) for s in range(ref.num_states)])
    np.testing.assert_array_equal(nxt[free], rnxt[free])
    np.testing.assert_array_equal(rew[free], rrew[free])


@pytest.mark.slow
def test_custom_market_end_to_end():
    text = "A..S\n.#.a\nOo.."
    env = jaxim.make_from_layout(text, fruit_rewards=(1.0, 2.0, 3.0))
    ref = RefWorld(text, fruit_rewards=(1.0, 2.0, 3.0))
    assert env.is_market and env.num_actions == 10 and env.num_states == 12 * 8
    # apple: 3 west, pick, back east to a at (1,3): max(1, 3) = 3 -> 7; orange: S(0,3) to O(2,0)
    # is 3, pick, east to o(2,1) is 1 -> 5.
    assert env.optimal_steps_by_name() == {"apple": 7, "orange": 5}
    step = jax.jit(env.step)
    s = env.reset()
    plan = [7, 7, 3, PICK, 4]  # SW, SW, W -> O(2,0); pick; east -> o
    p, fruit, total = ref.start, 0, 0.0
    for i, a in enumerate(plan):
        s, r, done, info = step(s, a, jax.random.PRNGKey(0))
        o = ref.step(p, fruit, a)
        p, fruit = o["pos"], o["fruit"]
        assert tuple(np.asarray(s.pos).tolist()) == p and int(s.fruit) == fruit
        assert float(r) == o["reward"] and bool(done) == (o["terminal"] is not None)
    assert bool(done) and env.terminal_names[int(info.terminal)] == "orange" and float(r) == 2.0
