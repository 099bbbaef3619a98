"""An independent plain-Python/NumPy reference learner, for the engine's tests.

Written from the thesis (§1.2, Alg. 1-6, §3.3.5) and docs/design.md §3-§4, not from ``jaxim.engine``:
one agent at a time, one episode at a time, with ordinary Python control flow, so that it is
obviously right rather than fast. It reads the world only through its transition tables
(``env.tables()``: next state, reward, terminal per (state, action), which ``tests/test_envs.py``
checks against its own reference) and the layout (walls, start, width, relocation period,
terminal rewards); the BFS optimum ``p*_g`` is recomputed here. Nothing else of jaxim is used:
the random numbers, epsilon-greedy, the TD rules, the epsilon schedule and the intrinsic rewards
are all re-implemented below.

Semantics (docs/design.md §3, §4; the engine module docstring):

* Q starts at 0. Epsilon-greedy (Alg. 3): with uniforms (u0, u1, u2) drawn for one loop step,
  ``u0 < epsilon`` explores with action ``floor(u1 * A)``; else the ``floor(u1 * n_ties)``-th
  maximiser of Q(s, .) in index order (``random_ties``), or the first maximiser.
* An episode starts on S. The agent draws a fresh triple of uniforms for every loop step of its
  life: for every environment step, and for each "restart" step that only chooses the first
  action at S (the agent's very first step, and the step after a time-out). After a terminal, the
  next episode's first action is chosen at S in the same step, with the next episode's epsilon.
* SARSA (Alg. 2) target ``r + r_i + gamma * Q(s', a')`` with ``a'`` chosen at ``s'`` before the
  update; Q-learning ``max_a Q(s', a)``; expected SARSA the epsilon-greedy expectation at s'. A
  step into a terminal does not bootstrap; a time-out at the horizon does (truncation).
* TDE (§3.3.5, docs/design.md §3.7): ``epsilon0`` for e < E/4, then
  ``epsilon0 * exp(-(e - E/4) / (tau * E))``.
* Intrinsic rewards on reaching a terminal g (§3.4): ``l_g = |p*_g - p_g|`` (0 when within the
  ``band``), p_g the actions taken this episode; IM ``c / l_g`` (c if 0); CM ``-c / l_g`` (-c if
  0); CPM ``c / (mean_l - l_g)`` (c if 0) with mean_l over the previous <= theta visits to g
  (no previous visit: 0). The count bonus ``-beta * log(1 + n(s'))`` on every step, n(s') the
  earlier steps into s'. ``"terminal-bonus"`` (a user rule registered in the registry test):
  ``r_i = c`` on every step into a terminal.
* Relocating world (§3.3.3): the target is the extra part of the state. A step onto it ends the
  episode with reward ``terminal_rewards[0]``; every ``relocate_every``-th visit moves it to the
  ``floor(u2 * m)``-th of the m free cells (row-major) other than S and the current target. The
  competence goal is the target's cell; its p*_g is the BFS distance from S to that cell.
* Results per episode: external return, intrinsic return, steps, terminal index (-1: time-out),
  epsilon of the episode, relocations, the target's cell (-1 without one). Per state: visits
  (every step's arrival, plus each episode's start on S) and the last episode the state was
  occupied.

Arithmetic is float32 (``np.float32`` scalars) like the engine's, so that Q tables agree to
rounding and, in practice, bit for bit. ``float_type=np.float64`` does the learning arithmetic
(Q, the returns, the intrinsic rewards and CPM's mean, the per-agent numbers) in float64, as
the engine's ``Config(precision="float64")`` does; the uniforms, their scaling into actions and
cells, TDE's epsilon and the misachievement (an integer) stay float32 there as in the engine.
"""

from __future__ import annotations

import math
from collections import defaultdict, deque

import numpy as np

F = np.float32
_M32 = 0xFFFFFFFF
_GOLDEN = 0x9E3779B9


# ----------------------------------------------------------------------------- random numbers
def mix32(x: int) -> int:
    """Chris Wellons' lowbias32 hash on Python ints (mod 2**32)."""
    x &= _M32
    x ^= x >> 16
    x = (x * 0x7FEB352D) & _M32
    x ^= x >> 15
    x = (x * 0x846CA68B) & _M32
    return x ^ (x >> 16)


def stream_key(seed: int) -> int:
    """An agent's key from its seed (the documented derivation of ``jaxim.rng.seed_key``)."""
    return mix32((mix32((int(seed) & _M32) ^ 0x5BD1E995) + _GOLDEN) & _M32)


def counter_uniforms(key: int, counter: int, n: int = 3) -> list:
    """The ``n`` uniforms of step ``counter`` of the stream ``key``, as exact float32 values
    (24-bit multiples of 2**-24)."""
    h = mix32(key ^ mix32((int(counter) * _GOLDEN + 0x27D4EB2F) & _M32))
    return [F((mix32((h + (((j + 1) * 0x632BE5AB) & _M32)) & _M32) >> 8) * 2.0 ** -24)
            for j in range(n)]


class CounterStream:
    """The engine's per-agent counter stream, re-implemented: one triple per loop step."""

    def __init__(self, seed: int):
        self.key = stream_key(seed)
        self.counter = 0

    def next(self):
        u = counter_uniforms(self.key, self.counter, 3)
        self.counter += 1
        return u


class NumpyStream:
    """An independent stream from NumPy's own generator (for statistical comparisons)."""

    def __init__(self, seed: int):
        self.gen = np.random.default_rng(seed)
        self.counter = 0

    def next(self):
        self.counter += 1
        return [F(v) for v in self.gen.random(3)]


# ----------------------------------------------------------------------------- the world
class RefWorld:
    """A jaxim world seen through its tables, plus what the learner needs to know about it."""

    def __init__(self, env):
        nxt, rew, term = env.tables()
        self.nxt = np.array(nxt, dtype=np.int64)
        self.rew = np.array(rew, dtype=np.float32)
        self.term = np.array(term, dtype=np.int64)
        self.num_states, self.num_actions = self.nxt.shape
        width = env.layout.walls.shape[1]
        fruit_states = self.num_states // env.layout.walls.size
        sx, sy = env.layout.start
        self.start = (sx * width + sy) * fruit_states
        self.terminal_rewards = np.array(env.terminal_rewards, dtype=np.float32)
        self.relocate_every = int(env.relocate_every or 0)
        walls = np.asarray(env.layout.walls)
        # Relocation candidates: free cells other than S, row-major flat cell indices.
        self.free_cells = [x * width + y for x in range(walls.shape[0])
                           for y in range(walls.shape[1])
                           if not walls[x, y] and (x, y) != (sx, sy)]
        if self.relocate_every:
            tx, ty = env.layout.targets["T"]
            self.initial_target = tx * width + ty
        else:
            self.initial_target = -1
        self.optimal = self._bfs()

    def _bfs(self):
        """p*_g: fewest actions from S ending in goal g (terminals absorb). In the relocating
        world the goal is a cell and p* its BFS distance (the tables carry no target there)."""
        depth = np.full(self.num_states, -1, dtype=np.int64)
        depth[self.start] = 0
        queue = deque([self.start])
        n_goals = int(self.term.max()) + 1
        best = np.full(max(n_goals, 0), -1, dtype=np.int64)
        while queue:
            s = queue.popleft()
            for a in range(self.num_actions):
                g = self.term[s, a]
                if g >= 0:
                    if best[g] < 0:
                        best[g] = depth[s] + 1
                    continue
                s2 = self.nxt[s, a]
                if depth[s2] < 0:
                    depth[s2] = depth[s] + 1
                    queue.append(s2)
        if self.relocate_every:
            return np.maximum(depth, 0)
        return best

    def step(self, s, a):
        return int(self.nxt[s, a]), F(self.rew[s, a]), int(self.term[s, a])


# ----------------------------------------------------------------------------- the rules
def tde(e, episodes, tau=0.1, epsilon0=0.5):
    """TDE epsilon of episode ``e`` (docs/design.md §3.7), float32."""
    quarter = episodes / 4.0
    if e < quarter:
        return F(epsilon0)
    return F(epsilon0 * math.exp(-(e - quarter) / (tau * episodes)))


def greedy_actions(qrow, random_ties=True):
    m = max(qrow)
    ties = [a for a, v in enumerate(qrow) if v == m]
    return ties if random_ties else ties[:1]


def choose(qrow, eps, u, random_ties=True):
    """Alg. 3 with the uniforms u = (u0, u1, ...)."""
    n_actions = len(qrow)
    if u[0] < eps:
        return min(int(F(u[1]) * F(n_actions)), n_actions - 1)
    ties = greedy_actions(qrow, random_ties)
    return ties[min(int(F(u[1]) * F(len(ties))), len(ties) - 1)]


def expected_value(qrow, eps, random_ties=True, ft=F):
    """sum_a pi(a|s) Q(s, a) under epsilon-greedy: each action with eps / A, the greedy part
    (1 - eps) on maximisers, all of which have the value max Q (so the tie rule drops out):
    eps * mean Q + (1 - eps) * max Q, in ``ft`` in the engine's order of operations."""
    del random_ties
    F = ft
    total = F(0)
    for v in qrow:
        total = F(total + F(v))
    mean = F(total / F(len(qrow)))
    return F(F(F(eps) * mean) + F(F(F(1) - F(eps)) * F(max(qrow))))


def misachievement(optimal, steps, band=0.0):
    l = abs(float(optimal) - float(steps))
    return F(0.0 if l <= band else l)


def guarded(c, d, ft=F):
    return ft(c) if d == 0 else ft(ft(c) / ft(d))


def run_agent(world: RefWorld, stream, *, episodes, horizon, epsilon=0.1, alpha=0.5, gamma=0.5,
              c=-100.0, beta=0.1, td="sarsa", schedule="constant", intrinsic="none", theta=10,
              tau=0.1, epsilon0=0.5, band=0.0, random_ties=True, bootstrap_timeout=True,
              float_type=np.float32):
    """One agent's whole learning life. ``stream.next()`` gives the uniforms of one loop step.
    ``bootstrap_timeout=False`` is a deliberately wrong variant (a time-out treated as a
    terminal), for checking that the tests can tell the difference. ``float_type``: the
    learning arithmetic's float type (the module docstring)."""
    F = float_type
    E, H = int(episodes), int(horizon)
    S, A = world.num_states, world.num_actions
    eps_c, alpha, gamma, c, beta = F(epsilon), F(alpha), F(gamma), F(c), F(beta)
    Q = np.zeros((S, A), F)
    out = dict(returns=np.zeros(E, F), intrinsic=np.zeros(E, F),
               steps=np.zeros(E, np.int32), terminal=np.zeros(E, np.int32),
               epsilon=np.zeros(E, F), relocations=np.zeros(E, np.int32),
               target_cell=np.full(E, -1, np.int32))
    arrivals = np.zeros(S, np.int64)      # steps into each state (the count bonus's n)
    last = np.full(S, -1, np.int64)
    history = defaultdict(lambda: deque(maxlen=theta))  # CPM: l_g of the previous visits to g
    target, tvisits = world.initial_target, 0

    def eps_of(e):
        return tde(e, E, tau, epsilon0) if schedule == "tde" else eps_c

    def pick(s, e, u):
        return choose(list(Q[s]), eps_of(e), u, random_ties)

    a = pick(world.start, 0, stream.next())   # the agent's first loop step: choose at S
    for e in range(E):
        s, t = world.start, 0
        ret, iret, nreloc = F(0), F(0), 0
        episode_target = target  # the target stands still within an episode
        while True:
            u = stream.next()
            s2, r, tid = world.step(s, a)
            goal = tid
            if world.relocate_every:
                tid = goal = -1
                if s2 == target:
                    tid, goal = 0, target
                    r = F(r + world.terminal_rewards[0])
                    tvisits += 1
                    if tvisits >= world.relocate_every:
                        cands = [cell for cell in world.free_cells if cell != target]
                        u2 = np.float32(u[2]) * np.float32(len(cands))
                        target = cands[min(int(u2), len(cands) - 1)]
                        tvisits = 0
                        nreloc += 1
            t += 1
            terminated = tid >= 0
            truncated = not terminated and t >= H

            ri = F(0)
            if terminated and intrinsic in ("im", "cm", "cpm"):
                lg = misachievement(world.optimal[goal], t, band)
                if intrinsic == "im":
                    ri = guarded(c, lg, F)
                elif intrinsic == "cm":
                    ri = guarded(-c, lg, F)
                else:
                    prev = history[goal]
                    if prev:
                        mean = F(F(sum(prev)) / F(len(prev)))
                        ri = guarded(c, F(mean - lg), F)
                    prev.append(lg)
            elif intrinsic == "count":
                ri = F(-beta * F(np.log1p(F(arrivals[s2]))))
            elif terminated and intrinsic == "terminal-bonus":   # tests/test_registry.py's rule
                ri = c
            arrivals[s2] += 1
            last[s2] = e

            s_next, e_next = (world.start, e + 1) if terminated else (s2, e)
            a2 = pick(s_next, e_next, u)
            r_total = F(r + ri)
            if terminated or (truncated and not bootstrap_timeout):
                target_v = r_total
            else:
                row = list(Q[s_next])
                if td == "sarsa":
                    boot = row[a2]
                elif td == "qlearning":
                    boot = max(row)
                else:
                    boot = expected_value(row, eps_of(e_next), random_ties, F)
                target_v = F(r_total + F(gamma * boot))
            Q[s, a] = F(Q[s, a] + F(alpha * F(target_v - Q[s, a])))
            ret, iret = F(ret + r), F(iret + ri)

            if terminated or truncated:
                out["returns"][e], out["intrinsic"][e], out["steps"][e] = ret, iret, t
                out["terminal"][e] = tid if terminated else -1
                out["epsilon"][e] = eps_of(e)
                out["relocations"][e] = nreloc
                out["target_cell"][e] = episode_target
                if truncated and e + 1 < E:   # a restart step: choose the first action at S
                    a = pick(world.start, e + 1, stream.next())
                else:
                    a = a2
                break
            s, a = s2, a2

    arrivals[world.start] += E
    last[world.start] = E - 1
    out.update(visits=arrivals.astype(np.int32), last_visit=last.astype(np.int32), q=Q)
    return out


def run_batch(world: RefWorld, seeds, make_stream=CounterStream, *, epsilon=0.1, alpha=0.5,
              gamma=0.5, c=-100.0, beta=0.1, float_type=np.float32, **kwargs):
    """``run_agent`` for each seed (per-agent numbers may be arrays, taken as ``float_type``),
    results stacked."""
    seeds = np.atleast_1d(seeds)
    n = seeds.shape[0]
    per = {k: np.broadcast_to(np.asarray(v, float_type), (n,))
           for k, v in dict(epsilon=epsilon, alpha=alpha, gamma=gamma, c=c, beta=beta).items()}
    runs = [run_agent(world, make_stream(int(seeds[i])), **{k: v[i] for k, v in per.items()},
                      float_type=float_type, **kwargs) for i in range(n)]
    return {k: np.stack([r[k] for r in runs]) for k in runs[0]}
