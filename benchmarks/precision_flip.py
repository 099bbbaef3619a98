"""Why F2c at the Fig 3.17 setting depends on the float type: a measurement, not a guess.

CPM on two goals at epsilon 0.001, alpha 0.75, gamma 0.5 (``thesis.FIG317_SETTING``), float32
against float64 on the same random stream (docs/design.md §4.5: the uniforms, their scaling
into actions and TDE's epsilon stay float32 in both, so two runs of one seed take the same
actions until a comparison of Q values comes out differently). The script prints:

1. From the engine, per seed: the first episode whose (terminal, steps) differ between the two
   precisions, how many seeds diverge at all, and F2c's verdict in each precision.
2. From the NumPy reference learner (``tests/np_sarsa.py``, checked here against the engine
   episode by episode), two agents of one seed in lockstep, one per precision: the first loop
   step where their actions differ (episode, step, state, the two actions), the Q row there in
   both precisions, its greedy maximisers in each, and which quantity rounds differently: a tie
   that exists in one precision only (two entries equal in float32 that differ in float64 by
   less than a float32 unit in the last place), or an order flip of two near-equal values; and
   for the entries concerned, their last update's parts (external reward, CPM's intrinsic
   reward and window mean, the bootstrap, the TD target) in both precisions.
3. The same classification for every traced seed: how often each cause starts the divergence.

Run from the repository root::

    python -m benchmarks.precision_flip --seeds 100 --trace-seeds 100   # the full measurement
    python -m benchmarks.precision_flip --seeds 20 --trace-seeds 5      # a small one
"""

from __future__ import annotations

import argparse
import os
import sys
from collections import Counter, defaultdict, deque

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))),
                                "tests"))
import np_sarsa  # noqa: E402  (the independent reference learner of the tests)

from jaxim import make, sweep, thesis  # noqa: E402
from jaxim.reproduce.rules import rule_rise_and_fall  # noqa: E402
from jaxim.reproduce.runner import COMPARISON_SEED  # noqa: E402

WORLD, METHOD = "two-goals", "cpm"


def engine_runs(seeds: int, episodes: int, horizon: int):
    """``{precision: Results}`` of the engine at the Fig 3.17 setting, ``seeds`` seeds."""
    env = make(WORLD)
    e, a, g = thesis.FIG317_SETTING
    out = {}
    for p in ("float32", "float64"):
        out[p] = sweep.run_grid(env, METHOD, epsilon=[e], alpha=[a], gamma=[g], c=[thesis.C],
                                seeds=seeds, episodes=episodes, horizon=horizon,
                                seed=COMPARISON_SEED, precision=p, return_q=False).results
    return env, out


def first_divergent_episode(r32, r64) -> np.ndarray:
    """Per seed, the first episode whose terminal or steps differ (-1: none)."""
    diff = (r32.terminal != r64.terminal) | (r32.steps != r64.steps)
    return np.where(diff.any(axis=1), diff.argmax(axis=1), -1)


class Agent:
    """One CPM-SARSA agent of ``np_sarsa.run_agent`` (constant epsilon, random ties, no
    relocation), advanced one loop step at a time so that two of them can run in lockstep. It
    records each (s, a)'s last update: (external r, r_i, CPM window mean, bootstrap, target)."""

    def __init__(self, world, seed, F, epsilon, alpha, gamma, c, theta, horizon, ftz=True):
        self.w, self.H = world, horizon
        tiny = np.finfo(F).tiny
        # XLA:CPU flushes subnormal results to zero (and reads subnormal inputs as zero);
        # ``ftz`` does the same after every operation, so that the learner is the engine's
        self.F = (lambda x: F(0) if abs(F(x)) < tiny else F(x)) if ftz else F
        self.eps, self.alpha, self.gamma, self.c = F(epsilon), F(alpha), F(gamma), F(c)
        self.stream = np_sarsa.CounterStream(int(seed))
        self.Q = np.zeros((world.num_states, world.num_actions), F)
        self.ftype = F
        self.hist = defaultdict(lambda: deque(maxlen=theta))
        self.last = {}
        self.e, self.t, self.s = 0, 0, world.start
        self.episodes = []  # (terminal, steps)
        self.a = self.pick(world.start, self.stream.next())

    def pick(self, s, u):
        return np_sarsa.choose(list(self.Q[s]), self.eps, u, True)

    def step(self):
        """One environment step and its update (as run_agent); returns the action chosen next."""
        F, w = self.F, self.w
        u = self.stream.next()
        s, a = self.s, self.a
        s2, r, tid = w.step(s, a)
        self.t += 1
        term = tid >= 0
        trunc = not term and self.t >= self.H
        ri, mean = F(0), None
        if term:
            lg = np_sarsa.misachievement(w.optimal[tid], self.t)
            prev = self.hist[tid]
            if prev:
                mean = F(F(sum(prev)) / F(len(prev)))
                ri = np_sarsa.guarded(self.c, F(mean - lg), F)
            prev.append(lg)
        s_next = w.start if term else s2
        a2 = self.pick(s_next, u)
        r_total = F(r + ri)
        boot = None if term else self.Q[s_next][a2]
        target = r_total if term else F(r_total + F(self.gamma * boot))
        self.Q[s, a] = F(self.Q[s, a] + F(self.alpha * F(target - self.Q[s, a])))
        self.last[(s, a)] = dict(episode=self.e, step=self.t, r=float(r), r_i=float(ri),
                                 window_mean=None if mean is None else float(mean),
                                 bootstrap=None if boot is None else float(boot),
                                 target=float(target))
        if term or trunc:
            self.episodes.append((tid if term else -1, self.t))
            self.e, self.t, self.s = self.e + 1, 0, w.start
            self.a = self.pick(w.start, self.stream.next()) if trunc else a2
        else:
            self.s, self.a = s2, a2
        return self.a


def ulp32(x: float) -> float:
    return float(np.spacing(np.float32(abs(x)) if x else np.float32(1e-30)))


def classify(q32, q64) -> tuple:
    """Why the greedy choice differs on one Q row: ``(cause, ties32, ties64)``."""
    t32 = np_sarsa.greedy_actions(list(q32))
    t64 = np_sarsa.greedy_actions(list(q64))
    if len(t32) > len(t64) and all(q32[b] == 0 and abs(float(q64[b])) < 1e-30 for b in t32):
        cause = ("underflow tie: tied at exactly 0 in float32, non-zero below 1e-30 in float64 "
                 "(values near float32's smallest normal, 1.18e-38, flushed to 0)")
    elif len(t32) > len(t64):
        cause = "tie in float32 only"
    elif len(t64) > len(t32):
        cause = "tie in float64 only"
    elif t32 != t64:
        cause = "order of two near-equal values"
    else:
        cause = "same maximisers (the exploration draw differs)"
    return cause, t32, t64


def _kw(horizon, ftz):
    e, a, g = thesis.FIG317_SETTING
    return dict(epsilon=e, alpha=a, gamma=g, c=thesis.C, theta=thesis.THETA, horizon=horizon,
                ftz=ftz)


def run_alone(world, seed, F, episodes, horizon, ftz=True) -> np.ndarray:
    """``[episodes, 2]``: (terminal, steps) of one agent's whole life."""
    A = Agent(world, seed, F, **_kw(horizon, ftz))
    while A.e < episodes:
        A.step()
    return np.array(A.episodes[:episodes])


def lockstep(world, seed, episodes, horizon, explain=False, ftz=True):
    """Run the two precisions of one seed until their actions differ; the facts there."""
    A32 = Agent(world, seed, np.float32, **_kw(horizon, ftz))
    A64 = Agent(world, seed, np.float64, **_kw(horizon, ftz))
    if A32.a != A64.a:
        return dict(episode=0, step=0, cause="first action")
    while A32.e < episodes:
        s, e_, t = A32.s if A32.t else world.start, A32.e, A32.t
        a32, a64 = A32.step(), A64.step()
        if a32 != a64:
            s_at = A32.s
            q32, q64 = A32.Q[s_at].copy(), A64.Q[s_at].copy()
            cause, t32, t64 = classify(q32, q64)
            spread = max(abs(float(q64[b]) - float(q32[b])) for b in t32)
            out = dict(episode=A32.e, step=A32.t, state=s_at, actions=(a32, a64), cause=cause,
                       q32=q32, q64=q64, ties32=t32, ties64=t64, spread=spread)
            if explain:
                involved = sorted(set(t32) | set(t64))
                out["updates"] = {b: (A32.last.get((s_at, b)), A64.last.get((s_at, b)))
                                  for b in involved}
            return out
        del s, e_, t
    return None


def _cell(env, s):
    width = env.layout.walls.shape[1]
    return divmod(int(s), width)


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--seeds", type=int, default=20, help="engine seeds (default 20)")
    p.add_argument("--trace-seeds", type=int, default=5,
                   help="seeds traced step by step with the reference learner (default 5)")
    p.add_argument("--episodes", type=int, default=thesis.scenario(WORLD).episodes)
    p.add_argument("--horizon", type=int, default=thesis.HORIZON)
    p.add_argument("--check-seeds", type=int, default=3,
                   help="traced seeds whose whole reference runs are compared with the engine's, "
                        "episode by episode (default 3)")
    p.add_argument("--no-ftz", action="store_true", help="the reference keeps subnormal "
                   "numbers (IEEE gradual underflow) instead of flushing them as XLA:CPU does")
    args = p.parse_args(argv)
    if args.trace_seeds > args.seeds:
        p.error(f"--trace-seeds must be at most --seeds ({args.seeds}), got {args.trace_seeds}")

    env, res = engine_runs(args.seeds, args.episodes, args.horizon)
    first = first_divergent_episode(res["float32"], res["float64"])
    div = first[first >= 0]
    print(f"setting: {WORLD}, {METHOD.upper()}, (epsilon, alpha, gamma) = "
          f"{thesis.FIG317_SETTING}, c = {thesis.C:g}, {args.episodes} episodes, horizon "
          f"{args.horizon}, base seed {COMPARISON_SEED}")
    print(f"engine: {div.size} of {args.seeds} seeds diverge between float32 and float64; "
          f"first divergent episode: median {np.median(div) if div.size else float('nan'):.0f}, "
          f"min {div.min() if div.size else -1}, max {div.max() if div.size else -1}")
    t0 = env.terminal_names.index("T0")
    for prec, r in res.items():
        j = rule_rise_and_fall(r.terminal == t0)
        print(f"F2c in {prec}: {j.verdict} — {j.reason}")

    world = np_sarsa.RefWorld(env)
    agent = sweep.agent_seeds(COMPARISON_SEED, args.seeds)
    causes = Counter()
    shown = False
    for i in range(args.trace_seeds):
        same = {}
        for F, p in ((np.float32, "float32"), (np.float64, "float64")) if i < args.check_seeds \
                else ():
            ref = run_alone(world, agent[i], F, args.episodes, args.horizon, ftz=not args.no_ftz)
            eng = np.stack([res[p].terminal[i], res[p].steps[i]], axis=1)
            same[p] = bool(np.array_equal(ref, eng))
        same = ", ".join(f"{p} {yes}" for p, yes in same.items()) or "not checked"
        fact = lockstep(world, agent[i], args.episodes, args.horizon, explain=not shown,
                        ftz=not args.no_ftz)
        if fact is None:
            causes["no divergence"] += 1
            print(f"seed {i}: reference = engine, episode by episode: {same}; no divergence")
            continue
        causes[fact["cause"]] += 1
        print(f"seed {i}: reference = engine, episode by episode: {same}; reference float32 and "
              f"float64 first differ at episode {fact['episode']}, step {fact['step']}, cell "
              f"{_cell(env, fact.get('state', world.start))} (the engine's first divergent "
              f"episode: {first[i]}): {fact['cause']}"
              + (f"; largest |Q64 - Q32| over the float32-tied entries {fact['spread']:.3g}"
                 if "spread" in fact else ""))
        if not shown and "q32" in fact:
            shown = True
            print(f"  actions: float32 {fact['actions'][0]}, float64 {fact['actions'][1]}")
            print("  Q row float32: " + " ".join(f"{v:.9g}" for v in fact["q32"]))
            print("  Q row float64: " + " ".join(f"{v:.17g}" for v in fact["q64"]))
            print(f"  greedy maximisers: float32 {fact['ties32']}, float64 {fact['ties64']}")
            m = max(fact["ties32"] + fact["ties64"], key=lambda b: fact["q64"][b])
            for b in sorted(set(fact["ties32"]) | set(fact["ties64"])):
                d = float(fact["q64"][b]) - float(fact["q64"][m])
                print(f"  action {b}: Q64 - max Q64 = {d:.3g} (float32 ulp at this value "
                      f"{ulp32(float(fact['q32'][b])):.3g})")
            for b, (u32, u64) in fact["updates"].items():
                if u32 is None and u64 is None:
                    continue
                print(f"  last update of (s, {b}): float32 {u32}")
                print(f"  {' ' * len(f'last update of (s, {b}): ')}float64 {u64}")
    print("causes of the first divergence over the traced seeds: "
          + ", ".join(f"{k} {v}" for k, v in causes.most_common()))


if __name__ == "__main__":
    main()
