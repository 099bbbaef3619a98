"""The learning engine (jaxim.engine) against the independent NumPy learner of tests/np_sarsa.py,
hand formulas for the intrinsic rewards, and the engine's promises: the same seed gives the same
numbers whatever the batch, lane count, chunking or device count; refilled lanes stay busy; the
relocating target moves every ``relocate_every``-th visit; bad inputs are
refused with a message naming the parameter, the value and the allowed range.

Compiles are the cost here (about a second each): the engine caches compiled loops by (world
content, Config, slots, devices), so the tests share a few module-level Configs and agent counts.
The 2-host-device run is a subprocess started at the top of the module (XLA_FLAGS must be set
before jax is imported); ``python tests/test_engine.py devices OUT.npz`` runs it. The NaN sweep
is tests/test_finite.py.
"""

from __future__ import annotations

import dataclasses
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import jaxim
from jaxim import engine
from jaxim.engine import METHODS, Config, learn, make_params, resolve_method, validate_config

import np_sarsa
from np_sarsa import CounterStream, NumpyStream, RefWorld

pytestmark = pytest.mark.early(8)

HERE = Path(__file__).resolve()
PER_EPISODE = ("returns", "intrinsic", "steps", "terminal", "epsilon", "relocations",
               "target_cell")
PER_STATE = ("visits", "last_visit")
FIELDS = PER_EPISODE + PER_STATE + ("q",)
#: the relocating world's extras, and what the NumPy reference gives for them in other worlds
EXTRA_DEFAULTS = {"relocations": 0, "target_cell": -1}


def _get(res, f):
    """A field of engine Results; a relocating extra that a world without the mechanic lacks
    reads as the reference's value for such a world (no move, no target)."""
    if f in EXTRA_DEFAULTS and f not in res.extras:
        return np.full(res.steps.shape, EXTRA_DEFAULTS[f], np.int32)
    return getattr(res, f)
Q_TOL = dict(rtol=1e-6, atol=1e-6)

# ----------------------------------------------------------------------------- worlds, configs
# Two goals (T1 = +1 near, T0 = +10 behind a wall), king moves on 3 x 4: p* = (3, 2).
TWO = jaxim.make_from_layout("S.t.\n.#..\n...T", target_rewards={"T": 10.0, "t": 1.0})
# A relocating target (every 2nd visit) on 3 x 4.
RELOC = jaxim.make_from_layout("S...\n.#..\n...T", relocate_every=2)
# A tiny market: pick the apple (+10 at its merchant), with a trap on the way.
MARKET = jaxim.make_from_layout("S.A\n.^.\na..")
# A corridor with a far target, for the lane-refilling test: a random walker (9 actions, 6 of
# them bumps) rarely gets through in 200 steps, a learner soon does it in 11.
FAR = jaxim.make_from_layout("S..........T")

N = 24  # agents of the shared runs (every shared Config is compiled for this many slots)
BASE = Config(episodes=8, horizon=30)
RELOC_CFG = Config(episodes=12, horizon=40)


def cfg_for(method, base=BASE, **kw):
    return dataclasses.replace(base, method=resolve_method(method), **kw)


def sweep_params(n=N, seed0=11):
    """Varied per-agent numbers; two greedy agents (eps 0: still random ties), one eps-1 agent."""
    i = np.arange(n)
    eps = np.round(np.linspace(0.0, 0.6, n), 3)
    eps[0] = eps[1] = 0.0
    eps[-1] = 1.0
    return make_params(n, epsilon=eps, alpha=np.array([1.0, 0.5, 0.25, 0.8])[i % 4],
                       gamma=np.array([0.9, 0.5, 0.99, 0.0, 1.0])[i % 5],
                       c=np.array([-100.0, -200.0, 50.0])[i % 3], beta=np.array([0.1, 1.0])[i % 2],
                       seed=seed0 + 7919 * i)


PARAMS = sweep_params()

_REF_WORLDS: dict = {}


def take(params, idx):
    """The per-agent numbers of the agents ``idx``."""
    return type(params)(*(np.asarray(p)[idx] for p in params))


def ref_world(env):
    if id(env) not in _REF_WORLDS:
        _REF_WORLDS[id(env)] = (env, RefWorld(env))
    return _REF_WORLDS[id(env)][1]


def reference(env, cfg: Config, params, make_stream=CounterStream, **overrides):
    """The NumPy learner on the same world, settings and per-agent numbers."""
    m = cfg.method
    kw = dict(episodes=cfg.episodes, horizon=cfg.horizon, td=m.td, schedule=m.schedule,
              intrinsic=m.intrinsic, theta=cfg.theta, tau=cfg.tau, epsilon0=cfg.epsilon0,
              band=cfg.band, random_ties=cfg.random_ties)
    kw.update(overrides)
    return np_sarsa.run_batch(ref_world(env), params.seed, make_stream, epsilon=params.epsilon,
                              alpha=params.alpha, gamma=params.gamma, c=params.c,
                              beta=params.beta, **kw)


def assert_results_equal(a, b, q=True):
    """Two Results, field by field, bit for bit."""
    for f in FIELDS if q else FIELDS[:-1]:
        np.testing.assert_array_equal(_get(a, f), _get(b, f), err_msg=f)


def assert_matches_reference(res, ref):
    """Every per-episode and per-state output exactly; Q to float32 rounding (the engine adds the
    update as an increment, ``Q += (Q + alpha (T - Q)) - Q``, which can differ in the last bit)."""
    for f in PER_EPISODE + PER_STATE:
        np.testing.assert_array_equal(_get(res, f), ref[f], err_msg=f)
    np.testing.assert_allclose(res.q, ref["q"], **Q_TOL)


# ----------------------------------------------------------------------------- shared runs
_RUNS: dict = {}


def run(env, cfg, params=PARAMS, **kw):
    """learn(), memoised on (world, config, params identity, options)."""
    key = (id(env), cfg, id(params), tuple(sorted(kw.items())))
    if key not in _RUNS:
        _RUNS[key] = (params, learn(env, cfg, params, **kw))
    return _RUNS[key][1]


# ----------------------------------------------------------------------------- background jobs
def _spawn(out, *args, env=None):
    """``python tests/test_engine.py JOB OUT ARGS...`` in the background, importing the same
    jaxim as this process."""
    root = str(Path(jaxim.__file__).resolve().parent.parent)
    path = os.pathsep.join([root] + [p for p in [os.environ.get("PYTHONPATH")] if p])
    proc = subprocess.Popen([sys.executable, str(HERE), args[0], str(out), *args[1:]],
                            env={**os.environ, "PYTHONPATH": path, **(env or {})},
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    return proc, out


@pytest.fixture(scope="module", autouse=True)
def background(request, tmp_path_factory):
    """Start the subprocess jobs that the selected tests need, first thing."""
    tmp = tmp_path_factory.mktemp("engine-jobs")
    selected = {item.originalname for item in request.session.items
                if getattr(item, "module", None) is sys.modules[__name__]}
    jobs = {}
    if "test_two_devices_equal_one" in selected:
        flags = (os.environ.get("XLA_FLAGS", "") + " --xla_force_host_platform_device_count=2")
        jobs["devices"] = _spawn(tmp / "devices.npz", "devices",
                                 env={"XLA_FLAGS": flags.strip()})
    yield jobs
    for proc, _ in jobs.values():
        if proc.poll() is None:
            proc.kill()
            proc.wait()


def finish(job):
    proc, out = job
    log, _ = proc.communicate(timeout=600)
    assert proc.returncode == 0, log
    with np.load(out, allow_pickle=False) as z:
        return {k: z[k] for k in z.files}


# ============================================================================= the reference
def test_reference_rng_is_jaxims_rng():
    import jax.numpy as jnp
    from jaxim import rng

    for seed in (0, 1, 11, 12345, 2**31 + 3, 2**32 - 1):
        key = np_sarsa.stream_key(seed)
        assert key == int(rng.seed_key(np.uint32(seed)))
        ctrs = np.array([0, 1, 2, 7, 1000, 2**31 + 5, 2**32 - 1], np.uint32)
        got = np.asarray(rng.uniforms(jnp.uint32(key), jnp.asarray(ctrs), 3))
        want = np.array([np_sarsa.counter_uniforms(key, int(c), 3) for c in ctrs], np.float32)
        np.testing.assert_array_equal(got, want)
        for j in range(3):  # one uniform alone (the relocation draw) is the same number
            one = np.asarray(rng.uniform(jnp.uint32(key), jnp.asarray(ctrs), j))
            np.testing.assert_array_equal(one, want[:, j])
    u = np.array([np_sarsa.counter_uniforms(np_sarsa.stream_key(5), c, 3) for c in range(2000)])
    assert 0.0 <= u.min() and u.max() < 1.0 and abs(u.mean() - 0.5) < 0.02


@pytest.mark.parametrize("env", [TWO, pytest.param(RELOC, marks=pytest.mark.slow),
                                 pytest.param(MARKET, marks=pytest.mark.slow)],
                         ids=["two", "reloc", "market"])
def test_reference_bfs_is_the_worlds_optimum(env):
    np.testing.assert_array_equal(ref_world(env).optimal, env.optimal_steps)


def test_reference_bfs_known_values():
    assert ref_world(TWO).optimal.tolist() == [3, 2]          # T0 round the wall, T1 two east
    assert ref_world(MARKET).optimal.tolist() == [5]          # 2 to A, pick, 2 to a


# ============================================================================= SARSA & co
@pytest.mark.parametrize("method", [m if i == 0 else pytest.param(m, marks=pytest.mark.slow)
                                    for i, m in enumerate(METHODS)])
def test_engine_equals_reference_with_the_same_random_stream(method):
    """Every method of METHODS, exploring with the re-implemented counter stream: per-episode
    returns, intrinsic returns, steps, terminals, epsilons, visits identical; Q to rounding."""
    cfg = cfg_for(method)
    res = run(TWO, cfg)
    assert_matches_reference(res, reference(TWO, cfg, PARAMS))
    # the runs exercise what they should: both goals, time-outs, and learning
    assert {-1, 0, 1} <= set(np.unique(res.terminal))
    assert (res.q != 0).any()


def test_greedy_agents_equal_reference_exactly():
    """epsilon = 0 in a deterministic world: only the tie-breaks draw random numbers."""
    cfg = cfg_for("sarsa")
    res = run(TWO, cfg)
    greedy = np.flatnonzero(PARAMS.epsilon == 0)
    assert greedy.size >= 2
    ref = reference(TWO, cfg, take(PARAMS, greedy))
    assert_matches_reference(res.take(greedy), ref)
    assert (res.terminal[greedy] >= 0).any()


@pytest.mark.slow
def test_first_index_greedy_is_deterministic_and_equals_reference():
    """epsilon = 0, first-index argmax: no randomness at all, so every seed gives the same life;
    the count bonus makes the agent leave S (plain SARSA would wait there for ever)."""
    cfg = cfg_for("count", random_ties=False)
    params = make_params(N, epsilon=0.0, alpha=0.5, gamma=0.9, beta=0.5, seed=np.arange(N) * 31)
    res = run(TWO, cfg, params)
    for f in FIELDS:
        v = _get(res, f)
        assert (v == v[:1]).all(), f
    assert_matches_reference(res, reference(TWO, cfg, params))
    assert (res.terminal >= 0).any() and (res.q != 0).any()


def test_time_out_bootstraps():
    """A time-out is truncation: the reference that (wrongly) stops bootstrapping there disagrees
    with the engine, the right one agrees."""
    cfg = cfg_for("sarsa")
    res = run(TWO, cfg)
    timed_out = (res.terminal == -1).any(axis=1) & (PARAMS.gamma > 0) & (PARAMS.alpha > 0)
    assert timed_out.sum() >= 3
    wrong = reference(TWO, cfg, PARAMS, bootstrap_timeout=False)
    right = reference(TWO, cfg, PARAMS)
    dq = np.abs(wrong["q"] - res.q).max(axis=(1, 2))
    assert (dq[timed_out] > 1e-3).any()
    np.testing.assert_allclose(res.q, right["q"], **Q_TOL)
    assert (res.steps[res.terminal == -1] == cfg.horizon).all()
    assert (res.steps[res.terminal >= 0] <= cfg.horizon).all()


@pytest.mark.slow
def test_tde_epsilon_per_episode():
    cfg = cfg_for("tde")
    res = run(TWO, cfg)
    E = cfg.episodes
    want = [0.5 if e < E / 4 else 0.5 * np.exp(-(e - E / 4) / (0.1 * E)) for e in range(E)]
    np.testing.assert_allclose(res.epsilon, np.broadcast_to(want, res.epsilon.shape), rtol=1e-6)
    np.testing.assert_allclose(run(TWO, cfg_for("sarsa")).epsilon,
                               np.broadcast_to(PARAMS.epsilon[:, None], res.epsilon.shape))


def _loop_compiles(thunk) -> tuple:
    """``(durations, result)``: the learning loops compiled while ``thunk()`` runs, and what it
    returned."""
    import jax.monitoring

    compiled = []

    def listen(event, duration, **kw):
        if event == "/jax/core/compile/backend_compile_duration" and kw.get("fun_name") == "jit(run)":
            compiled.append(duration)

    jax.monitoring.register_event_duration_secs_listener(listen)
    try:
        return compiled, thunk()
    finally:
        jax.monitoring.unregister_event_duration_listener(listen)


@pytest.mark.parametrize("method,others", [
    ("tde", [dict(episodes=5, horizon=20), dict(episodes=13, horizon=45),
             dict(tau=0.5, epsilon0=0.3), dict(tau=0.05, epsilon0=0.9, return_q=False)]),
    ("im", [dict(return_q=False, horizon=30)]),
], ids=["tde", "im"])
def test_run_values_share_one_compile(method, others):
    """Runs that differ only in ``spec.RUN_VALUES`` (episodes within one capacity, horizon, TDE's
    tau and epsilon0) or in ``return_q`` reuse one compiled loop, and each equals the
    NumPy reference for its own numbers (TDE: E, tau and epsilon0 enter its schedule)."""
    run(TWO, cfg_for(method))  # compiled here, or shared with an earlier test
    cfgs = [cfg_for(method, **kw) for kw in others]
    compiled, results = _loop_compiles(lambda: [learn(TWO, cfg, PARAMS) for cfg in cfgs])
    assert compiled == []
    for cfg, res in zip(cfgs, results):
        assert res.returns.shape == (N, cfg.episodes)
        assert (res.q is None) == (not cfg.return_q)
        ref = reference(TWO, cfg, PARAMS)
        # TDE's epsilon to float32 rounding (XLA's exp against NumPy's, as in
        # test_tde_epsilon_per_episode); every decision it drove, exactly
        np.testing.assert_allclose(res.epsilon, ref["epsilon"], rtol=1e-6)
        for f in [f for f in PER_EPISODE + PER_STATE if f != "epsilon"]:
            np.testing.assert_array_equal(_get(res, f), ref[f], err_msg=f)
        if cfg.return_q:
            np.testing.assert_allclose(res.q, ref["q"], **Q_TOL)
    if method == "tde":
        assert (results[1].terminal == -1).any() and (results[1].steps <= 45).all()
        assert results[2].epsilon[:, 0].tolist() == [np.float32(0.3)] * N


@pytest.mark.parametrize("method", ["sarsa", "cpm"])
def test_worlds_of_one_shape_share_one_compile(method):
    """A world of TWO's shape (states, actions, goals) with other walls, another start and
    other rewards runs in TWO's compiled loop (its table, optimal steps and start come as
    values: GridWorld.loop_key), and its numbers are its own: the NumPy reference's on it, not
    TWO's. A world with a mechanic keeps a loop of its own content."""
    other = jaxim.make_from_layout(".t.S\n..#.\n.T..", target_rewards={"T": 4.0, "t": 2.0})
    assert other.loop_key == TWO.loop_key and other.content_key != TWO.content_key
    cfg = cfg_for(method)
    mine = run(TWO, cfg)  # compiled here, or shared with an earlier test
    compiled, res = _loop_compiles(lambda: learn(other, cfg, PARAMS))
    assert compiled == []
    assert_matches_reference(res, reference(other, cfg, PARAMS))
    assert not np.array_equal(res.returns, mine.returns)
    moved = jaxim.make_from_layout("S..T\n.#..\n....", relocate_every=2)
    assert moved.loop_key != RELOC.loop_key and moved.loop_key[0] == "content"


def test_a_rule_that_reads_a_run_value_from_the_config_fails_when_traced():
    """The compiled loop's config holds ``spec.RUN_VALUES`` as None: a rule reading the episode
    count from it fails loudly instead of using a stale number."""
    from jaxim.engine import rules

    def stale(step, state, cfg):
        return step.misachievement / cfg.episodes, state

    rules.INTRINSIC_RULES["stale_episodes"] = rules.Intrinsic(stale)
    try:
        cfg = Config(method=engine.Method("sarsa", "constant", "stale_episodes"), episodes=2,
                     horizon=10)
        with pytest.raises(TypeError):
            learn(TWO, cfg, make_params(2, seed=[0, 1]))
    finally:
        del rules.INTRINSIC_RULES["stale_episodes"]


def test_episode_capacity_holds_e_with_under_a_quarter_spare():
    from jaxim.engine.spec import episode_capacity

    caps = np.array([episode_capacity(e) for e in range(1, 20001)])
    e = np.arange(1, 20001)
    assert (caps >= e).all() and (caps[:16] == 16).all()
    assert (caps[16:] < 1.25 * e[16:]).all() and (np.diff(caps) >= 0).all()
    assert len(set(caps[:16].tolist() + [episode_capacity(8), episode_capacity(12)])) == 1


@pytest.mark.slow
@pytest.mark.parametrize("method", ["sarsa", "cpm"])
def test_relocating_world_equals_reference(method):
    cfg = cfg_for(method, RELOC_CFG)
    params = sweep_params(seed0=5)
    res = run(RELOC, cfg, params)
    assert_matches_reference(res, reference(RELOC, cfg, params))
    assert res.relocations.sum() > 0


@pytest.mark.slow
def test_market_equals_reference():
    cfg = cfg_for("sarsa")
    res = run(MARKET, cfg)
    assert_matches_reference(res, reference(MARKET, cfg, PARAMS))
    assert (res.terminal == 0).any() and (res.returns < 0).any()


def test_visit_counts_and_last_visits():
    cfg = cfg_for("sarsa")
    res = run(TWO, cfg)
    E, start = cfg.episodes, TWO.start_index
    # each episode's start on S, plus one arrival per step
    np.testing.assert_array_equal(res.visits.sum(axis=1), res.steps.sum(axis=1) + E)
    assert (res.visits[:, start] >= E).all() and (res.last_visit[:, start] == E - 1).all()
    assert ((res.visits > 0) == (res.last_visit >= 0)).all()
    assert res.last_visit.max() <= E - 1 and res.last_visit.min() >= -1
    # the last episode's terminal cell was visited in the last terminal episode
    for i in range(N):
        ends = np.flatnonzero(res.terminal[i] == 0)
        if ends.size:
            assert res.last_visit[i, 2 * 4 + 3] == ends[-1]  # T0 at (2, 3)


@pytest.mark.slow
def test_learning_curves_agree_with_reference_statistically():
    """Mean steps per episode over 400 seeds: jaxim (its counter stream) against the reference
    driven by NumPy's own generator (other seeds). Per block of 2 episodes the two means must
    agree within 4 standard errors of their difference; as a check that the bound has power, a
    reference that does not learn (alpha = 0; 100 seeds are plenty for a difference this size,
    and its long episodes are most of the test's time) must fall outside it."""
    n, cfg = 400, cfg_for("sarsa")
    jx = learn_big().steps[:n].astype(np.float64)
    ref_params = take(_BIG_PARAMS, np.arange(n))._replace(seed=np.arange(n) + 10**6)
    npr = reference(TWO, cfg, ref_params, NumpyStream)["steps"].astype(np.float64)

    def blocks(x):
        return x.reshape(x.shape[0], -1, 2).mean(axis=2)  # [seeds, blocks]

    def z(a, b):
        a, b = blocks(a), blocks(b)
        se = np.sqrt(a.var(axis=0, ddof=1) / a.shape[0] + b.var(axis=0, ddof=1) / b.shape[0])
        return (a.mean(axis=0) - b.mean(axis=0)) / se

    assert np.abs(z(jx, npr)).max() < 4.0, (blocks(jx).mean(0), blocks(npr).mean(0))
    # the curves do go down (learning), so the comparison is not vacuous
    assert blocks(jx).mean(0)[-1] < 0.7 * blocks(jx).mean(0)[0], blocks(jx).mean(0)
    frozen = take(ref_params, np.arange(100))._replace(alpha=np.zeros(100, np.float32))
    no_learning = reference(TWO, cfg, frozen, NumpyStream)["steps"].astype(np.float64)
    assert np.abs(z(jx, no_learning)).max() > 4.0


# ============================================================================= intrinsic rewards
def expected_intrinsic(res, env, params, kind, theta=10, band=0.0):
    """The hand formulas of Alg. 4-6 applied to each episode's (p*_g, p_g)."""
    opt = env.optimal_steps
    out = np.zeros(res.steps.shape, np.float64)
    guard = np.zeros(res.steps.shape, bool)  # where the "c if the denominator is 0" case fired
    for i in range(res.num_agents):
        c = float(params.c[i])
        history = {}
        for e in range(res.steps.shape[1]):
            g = res.terminal[i, e]
            if g < 0:
                continue
            lg = abs(float(opt[g]) - float(res.steps[i, e]))
            lg = 0.0 if lg <= band else lg
            if kind == "im":
                out[i, e] = c if lg == 0 else c / lg
                guard[i, e] = lg == 0
            elif kind == "cm":
                out[i, e] = -c if lg == 0 else -c / lg
                guard[i, e] = lg == 0
            else:
                prev = history.setdefault(g, [])
                if prev:
                    window = prev[-theta:]
                    d = sum(window) / len(window) - lg
                    out[i, e] = c if d == 0 else c / d
                    guard[i, e] = d == 0
                prev.append(lg)
    return out, guard


@pytest.mark.parametrize("kind", ["im", pytest.param("cm", marks=pytest.mark.slow),
                                  pytest.param("cpm", marks=pytest.mark.slow)])
def test_intrinsic_per_episode_is_the_hand_formula(kind):
    res = run(TWO, cfg_for(kind))
    want, guard = expected_intrinsic(res, TWO, PARAMS, kind)
    np.testing.assert_allclose(res.intrinsic, want, rtol=1e-6, atol=1e-6)
    assert (res.intrinsic[res.terminal < 0] == 0).all()
    # the special cases occur: l_g = 0 (an optimal episode) / CPM's zero difference, first visit
    assert guard.any()
    lg = np.abs(TWO.optimal_steps[np.maximum(res.terminal, 0)] - res.steps)
    assert ((res.terminal >= 0) & (lg == 0)).any()
    if kind == "cpm":
        for i in range(N):
            for g in (0, 1):
                hits = np.flatnonzero(res.terminal[i] == g)
                if hits.size:
                    assert res.intrinsic[i, hits[0]] == 0.0


@pytest.mark.slow
def test_cpm_window_theta_3():
    """CPM's mean over the previous <= theta = 3 misachievements of the same goal."""
    cfg = cfg_for("cpm", theta=3)
    params = sweep_params(seed0=3)
    res = run(TWO, cfg, params)
    want, guard = expected_intrinsic(res, TWO, params, "cpm", theta=3)
    np.testing.assert_allclose(res.intrinsic, want, rtol=1e-6, atol=1e-6)
    # some goal was reached more than theta + 1 times, so the window did slide
    assert max(np.sum(res.terminal[i] == g) for i in range(N) for g in (0, 1)) > 4
    assert_matches_reference(res, reference(TWO, cfg, params))
    # ... and the zero-difference case (c) happened
    assert guard.any()
    # the window matters: with theta = 10 the same episodes would have had other rewards
    want10, _ = expected_intrinsic(res, TWO, params, "cpm", theta=10)
    assert not np.allclose(want10, want)


@pytest.mark.slow
def test_ranged_misachievement_band():
    cfg = cfg_for("im", band=1.0)
    res = run(TWO, cfg)
    want, _ = expected_intrinsic(res, TWO, PARAMS, "im", band=1.0)
    np.testing.assert_allclose(res.intrinsic, want, rtol=1e-6, atol=1e-6)
    lg = np.abs(TWO.optimal_steps[np.maximum(res.terminal, 0)] - res.steps)
    in_band = (res.terminal >= 0) & (lg == 1)
    assert in_band.any()  # one step over the optimum counts as full competence: c
    np.testing.assert_array_equal(res.intrinsic[in_band],
                                  np.broadcast_to(PARAMS.c[:, None], lg.shape)[in_band])
    assert_matches_reference(res, reference(TWO, cfg, PARAMS))


def test_returns_are_external_only():
    """Reported returns exclude r_i (docs/design.md §3.5): IM and SARSA agents that happen to follow
    the same path get the same return."""
    res = run(TWO, cfg_for("im"))
    rewards = {0: 10.0, 1: 1.0, -1: 0.0}
    # a trajectory's external return = terminal reward + bumps (<= 0), never the -100 / l_g
    for i in range(N):
        for e in range(BASE.episodes):
            assert res.returns[i, e] <= rewards[int(res.terminal[i, e])]
            assert res.returns[i, e] >= rewards[int(res.terminal[i, e])] - res.steps[i, e]


# ============================================================================= same seed, same numbers
def test_two_runs_are_bit_identical():
    cfg = cfg_for("cpm")
    a = learn(TWO, cfg, PARAMS)
    b = learn(TWO, cfg, PARAMS)
    assert_results_equal(a, b)
    assert (a.useful_steps, a.lane_steps) == (b.useful_steps, b.lane_steps)


BIG = 1001  # an agent and 1000 others


def big_batch_params():
    """400 agents with the settings of the statistical test, then 601 with varied settings."""
    rng = np.random.default_rng(2024)
    n2 = BIG - 400
    eps = np.concatenate([np.full(400, 0.1), rng.choice([0.0, 0.05, 0.3, 1.0], n2)])
    alpha = np.concatenate([np.full(400, 0.5), rng.choice([0.0, 0.1, 0.5, 1.0], n2)])
    gamma = np.concatenate([np.full(400, 0.9), rng.choice([0.0, 0.5, 0.99], n2)])
    seed = np.concatenate([np.arange(400), rng.integers(400, 2**32, n2)])
    return make_params(BIG, epsilon=eps, alpha=alpha, gamma=gamma, seed=seed.astype(np.uint64))


_BIG_PARAMS = big_batch_params()


def learn_big():
    return run(TWO, cfg_for("sarsa"), _BIG_PARAMS)


@pytest.mark.slow
@pytest.mark.parametrize("i", [0, 399, 400, 613, BIG - 1])
def test_agent_alone_equals_agent_in_a_batch_of_1000_others(i):
    res = learn_big()
    alone = learn(TWO, cfg_for("sarsa"), take(_BIG_PARAMS, [i]))
    assert_results_equal(alone, res.take([i]))


@pytest.mark.parametrize("lanes", [1, pytest.param(7, marks=pytest.mark.slow)])
def test_lane_count_does_not_change_results(lanes):
    cfg = cfg_for("cpm")
    assert_results_equal(run(TWO, dataclasses.replace(cfg, lanes=lanes)), run(TWO, cfg))
    assert cfg.lanes == 512


@pytest.mark.slow
def test_max_batch_chunking_does_not_change_results():
    cfg = cfg_for("cpm")
    chunked = learn(TWO, cfg, PARAMS, max_batch=10)  # 10 + 10 + 4 (padded) agents
    assert_results_equal(chunked, run(TWO, cfg))
    assert chunked.useful_steps == run(TWO, cfg).useful_steps


def test_queue_order_does_not_change_results():
    cfg = cfg_for("cpm")
    perm = np.random.default_rng(1).permutation(N)
    shuffled = learn(TWO, cfg, take(PARAMS, perm))
    assert_results_equal(shuffled, run(TWO, cfg).take(perm))


@pytest.mark.slow
def test_learned_order_puts_the_long_agents_first_and_changes_no_result():
    """pilot_order learns from a short pilot that the epsilon-1 agents (time-outs towards a far
    target) are the long ones and queues them first, which keeps the lanes busier; the natural,
    a shuffled and the learned order give bit-identical results."""
    cfg = Config(episodes=30, horizon=200, lanes=4)  # a pilot of 3 episodes
    params = make_params(30, epsilon=np.r_[np.zeros(24), np.ones(6)], alpha=0.5, gamma=0.9,
                         seed=np.arange(30))  # the long agents come last in the natural order
    devices = engine.default_devices()
    order = engine.pilot_order(FAR, cfg, params, devices, min_agents=0)
    assert set(order[:6].tolist()) == set(range(24, 30)), order
    natural = learn(FAR, cfg, params, order=np.arange(30))
    learned = learn(FAR, cfg, params, order=order)
    assert learned.useful_fraction > natural.useful_fraction
    for res in (learned, learn(FAR, cfg, params, order=np.random.default_rng(3).permutation(30))):
        assert_results_equal(res, natural)
    # one agent per setting: nothing to learn from, so the natural order
    single = make_params(4, epsilon=[0.0, 0.1, 0.2, 0.3], seed=np.arange(4))
    np.testing.assert_array_equal(engine.pilot_order(FAR, cfg, single, devices, min_agents=0),
                                  np.arange(4))
    with pytest.raises(ValueError, match="permutation of the 30 agents"):
        learn(FAR, cfg, params, order=np.zeros(30, int))


@pytest.mark.slow
def test_two_devices_equal_one(background):
    """The same batch split over 2 XLA host devices (a subprocess: XLA_FLAGS must be set before
    jax is imported) gives bit-identical results."""
    out = finish(background["devices"])
    assert int(out["num_devices"]) == 2
    import jax

    one = run(TWO, cfg_for("cpm"), devices=tuple(jax.devices()[:1]))  # 2 here (conftest)
    for f in FIELDS:
        np.testing.assert_array_equal(out[f], _get(one, f), err_msg=f)


def _devices_job(path):
    import jax

    devices = jax.devices()
    res = learn(TWO, cfg_for("cpm"), PARAMS, devices=devices)
    np.savez(path, num_devices=len(devices), **{f: _get(res, f) for f in FIELDS})


@pytest.mark.slow
def test_engine_runs_with_jax_enable_x64():
    """Under ``jax.enable_x64`` (docs/design.md §5: the engine must not depend on 64-bit mode)
    every count the loop carries stays int32 (``jnp.sum(..., dtype=jnp.int32)``; an int64 sum
    would make ``lax.while_loop`` refuse the carry), and the numbers equal the 32-bit run's."""
    import jax

    cfg = cfg_for("cpm")
    with jax.enable_x64(True):
        res = learn(TWO, cfg, PARAMS)
    assert_results_equal(res, run(TWO, cfg))


# ============================================================================= lanes stay busy
@pytest.mark.slow
def test_lane_refilling_keeps_lanes_busy():
    """4 agents that time out nearly every episode (epsilon 1 towards a far target) among 400
    quick learners, 32 lanes: the long agents are queued first and the other lanes keep
    refilling, so most of the loop does work, where a lane per agent (no refilling) would have
    wasted most of it."""
    cfg = Config(episodes=20, horizon=200, lanes=32)
    params = make_params(404, epsilon=np.r_[np.ones(4), np.zeros(400)], alpha=0.5, gamma=0.9,
                         seed=np.arange(404))
    res = learn(FAR, cfg, params)
    assert (res.terminal[:4] == -1).mean() > 0.6
    assert res.steps[:4].sum(axis=1).min() > 3 * res.steps[4:].sum(axis=1).mean()
    assert res.useful_fraction >= 0.8, res.useful_fraction
    assert res.useful_steps == res.agent_steps
    # one lane per agent: the loop runs at least as long as the longest agent's life
    no_refill = res.agent_steps / (params.seed.size * res.steps.sum(axis=1).max())
    assert no_refill < 0.5, no_refill


# ============================================================================= relocation
@pytest.mark.parametrize("method", ["sarsa", pytest.param("cpm", marks=pytest.mark.slow)])
def test_relocations_every_kth_visit(method):
    res = run(RELOC, cfg_for(method, RELOC_CFG), sweep_params(seed0=5))
    k = RELOC.relocate_every
    hits = res.terminal >= 0
    cum = np.cumsum(hits, axis=1)
    np.testing.assert_array_equal(res.relocations, (hits & (cum % k == 0)).astype(np.int32))
    np.testing.assert_array_equal(res.relocations.sum(axis=1), hits.sum(axis=1) // k)
    assert (res.relocations.sum(axis=1) >= 2).any()


# ============================================================================= inputs
@pytest.mark.parametrize("kw, name, value, allowed", [
    (dict(epsilon=1.5), "epsilon", "1.5", "[0, 1]"),
    (dict(alpha=-0.1), "alpha", "-0.1", "[0, 1]"),
    (dict(gamma=2), "gamma", "2", "[0, 1]"),
    (dict(epsilon=[0.1, np.nan]), "epsilon", "nan", "[0, 1]"),
    (dict(seed=-1), "seed", "-1", "[0, 2**32)"),
    (dict(seed=2**32), "seed", "4294967296", "[0, 2**32)"),
    (dict(seed=0.5), "seed", "0.5", "[0, 2**32)"),
    (dict(c=np.inf), "c", "inf", "finite"),
])
def test_bad_params_are_refused_with_a_clear_message(kw, name, value, allowed):
    with pytest.raises(ValueError) as err:
        make_params(**kw)
    msg = str(err.value)
    assert name in msg and value in msg and allowed in msg, msg


@pytest.mark.parametrize("field, value", [("episodes", 0), ("horizon", 0), ("theta", 0),
                                          ("lanes", 0), ("episodes", -3), ("horizon", 2.5),
                                          ("lanes", True)])
def test_bad_config_is_refused_with_a_clear_message(field, value):
    cfg = dataclasses.replace(Config(), **{field: value})
    for call in (lambda: validate_config(cfg), lambda: learn(TWO, cfg, make_params(1))):
        with pytest.raises(ValueError) as err:
            call()
        msg = str(err.value)
        assert field in msg and repr(value) in msg and "positive integer" in msg, msg


@pytest.mark.parametrize("field, value, allowed", [("tau", 0.0, "positive"),
                                                   ("epsilon0", 1.5, "[0, 1]"),
                                                   ("band", -1.0, "non-negative")])
def test_bad_float_config(field, value, allowed):
    with pytest.raises(ValueError, match=field) as err:
        validate_config(dataclasses.replace(Config(), **{field: value}))
    assert repr(value) in str(err.value) and allowed in str(err.value)


def test_unknown_method_lists_the_valid_ones():
    with pytest.raises(ValueError) as err:
        resolve_method("nope")
    msg = str(err.value)
    assert "'nope'" in msg and all(name in msg for name in METHODS), msg
    with pytest.raises(ValueError, match="qlearning"):
        resolve_method("im", td_rule="q")
    assert resolve_method("im", td_rule="qlearning").td == "qlearning"
    with pytest.raises(ValueError, match="intrinsic"):
        validate_config(Config(method=engine.Method(intrinsic="curiosity")))


def test_other_bad_calls():
    with pytest.raises(ValueError, match="max_batch"):
        learn(TWO, BASE, make_params(1), max_batch=0)
    with pytest.raises(TypeError):
        learn(TWO, BASE, dict(epsilon=0.1))
    with pytest.raises(ValueError, match="3 values"):
        make_params(epsilon=[0.1, 0.2], seed=[1, 2, 3])


if __name__ == "__main__":
    job, path, *rest = sys.argv[1:]
    {"devices": _devices_job}[job](path, *rest)
