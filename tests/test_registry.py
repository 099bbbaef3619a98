"""A user-defined intrinsic reward is one pure function registered once: it
then runs through ``engine.learn``, ``sweep.run_grid`` and the study's ``--methods``, exactly as
the NumPy reference learner computes it; bad registrations are refused with clear errors."""

from __future__ import annotations

import json

import jax.numpy as jnp
import numpy as np
import pytest

import jaxim
from jaxim import engine, study, sweep
from jaxim.engine import rules

import np_sarsa

WORLD = jaxim.make_from_layout("S.t.\n.#..\n...T", target_rewards={"T": 10.0, "t": 1.0})


def terminal_bonus(step, state, cfg):
    """r_i = c on a step into a terminal (the engine zeroes it elsewhere)."""
    return step.c, state


def goal_novelty_state(env, cfg):
    return {"n": ((env.num_goals,), jnp.int32)}


def goal_novelty(step, state, cfg):
    """r_i = c / (1 + earlier visits to the goal reached): per-agent state, declared once."""
    g = jnp.maximum(step.goal, 0)
    n_prev = state["n"][step.agent, g]
    return step.c / (1 + n_prev).astype(jnp.float32), {"n": state["n"].at[step.write, g].add(1)}


@pytest.fixture(scope="module", autouse=True)
def registered():
    engine.register_intrinsic("terminal_bonus", terminal_bonus)
    engine.register_intrinsic("goal_novelty", goal_novelty, state=goal_novelty_state)
    engine.register_method("bonus", engine.Method("sarsa", "constant", "terminal_bonus"))
    engine.register_method("novelty", engine.Method(intrinsic="goal_novelty"))
    yield
    for name in ("bonus", "novelty"):
        engine.METHODS.pop(name)
    for name in ("terminal_bonus", "goal_novelty"):
        rules.INTRINSIC_RULES.pop(name)


GRID = dict(epsilon=[0.1, 0.4], alpha=[0.5], gamma=[0.9], c=[5.0, -2.0], seeds=3, episodes=6,
            horizon=40, seed=4)


def test_registered_reward_through_run_grid_equals_the_numpy_reference():
    res = sweep.run_grid(WORLD, "bonus", lanes=5, **GRID)
    assert res.method == "bonus" and res.returns.shape == (2, 1, 1, 2, 3, 6)
    params, _ = sweep.grid_params(GRID["epsilon"], GRID["alpha"], GRID["gamma"], GRID["seeds"],
                                  GRID["seed"], GRID["c"])
    ref = np_sarsa.run_batch(np_sarsa.RefWorld(WORLD), params.seed, epsilon=params.epsilon,
                             alpha=params.alpha, gamma=params.gamma, c=params.c,
                             episodes=GRID["episodes"], horizon=GRID["horizon"],
                             intrinsic="terminal-bonus")
    for f in ("returns", "intrinsic", "steps", "terminal", "visits", "last_visit"):
        np.testing.assert_array_equal(getattr(res.results, f), ref[f], err_msg=f)
    np.testing.assert_allclose(res.results.q, ref["q"], rtol=1e-6, atol=1e-6)
    # the hand formula too: c in every episode that reached a terminal, 0 after a time-out
    want = np.where(res.results.terminal >= 0, params.c[:, None], 0.0)
    np.testing.assert_array_equal(res.results.intrinsic, want)
    # and it changed the learning: plain SARSA on the same agents differs
    plain = sweep.run_grid(WORLD, "sarsa", lanes=5, **GRID)
    assert not np.array_equal(plain.results.q, res.results.q)


@pytest.mark.slow
def test_per_agent_state_of_a_registered_reward_is_kept_across_episodes_and_lanes():
    cfg = engine.Config(method=engine.METHODS["novelty"], episodes=8, horizon=40, lanes=3)
    params = engine.make_params(7, epsilon=0.2, alpha=0.5, gamma=0.9, c=6.0,
                                seed=np.arange(7) + 30)
    res = engine.learn(WORLD, cfg, params, max_batch=5)
    term = res.terminal
    assert (term >= 0).sum() > 2 * len(term)  # goals are revisited, so the count matters
    for i in range(len(term)):
        seen = {}
        for e, g in enumerate(term[i]):
            if g < 0:
                assert res.intrinsic[i, e] == 0.0
                continue
            k = seen.get(g, 0)
            assert res.intrinsic[i, e] == np.float32(6.0) / np.float32(1 + k), (i, e)
            seen[g] = k + 1
    # an agent alone gets what it gets in the batch
    alone = engine.learn(WORLD, cfg, engine.make_params(epsilon=0.2, alpha=0.5, gamma=0.9,
                                                        c=6.0, seed=33))
    np.testing.assert_array_equal(alone.intrinsic[0], res.intrinsic[3])


@pytest.mark.slow
def test_registered_method_runs_as_a_study(tmp_path):
    out = tmp_path / "o"
    assert study.main(["--scenario", "two-goals", "--quick", "--methods", "sarsa,bonus",
                       "--no-figures", "--out", str(out)]) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert set(summary["final_performance"]) == {"sarsa", "bonus"}
    assert "bonus" in summary["parameter_study"]


@pytest.mark.parametrize("call, exc, words", [
    (lambda: engine.register_intrinsic("im", terminal_bonus), ValueError,
     ["'im'", "already registered"]),
    (lambda: engine.register_intrinsic("my bonus", terminal_bonus), ValueError,
     ["identifier", "'my bonus'"]),
    (lambda: engine.register_intrinsic("x1", 3.0), TypeError, ["callable", "3.0"]),
    (lambda: engine.register_intrinsic("x2", terminal_bonus, state={"n": 1}), TypeError,
     ["state", "callable"]),
    (lambda: engine.register_intrinsic("x3", terminal_bonus, every_step="yes"), TypeError,
     ["every_step", "'yes'"]),
    (lambda: engine.register_method("sarsa", engine.Method()), ValueError,
     ["'sarsa'", "already registered"]),
    (lambda: engine.register_method("a,b", engine.Method()), ValueError, ["commas", "'a,b'"]),
    (lambda: engine.register_method("nope", engine.Method(intrinsic="nope")), ValueError,
     ["intrinsic", "'nope'", "terminal_bonus"]),
    (lambda: engine.register_method("nope", "sarsa"), TypeError, ["Method", "'sarsa'"]),
])
def test_bad_registrations_are_refused_clearly(call, exc, words):
    with pytest.raises(exc) as info:
        call()
    for w in words:
        assert w in str(info.value)
    assert "nope" not in engine.METHODS and not {"x1", "x2", "x3"} & set(engine.INTRINSICS)


def test_a_bad_state_declaration_is_refused_before_compiling():
    engine.register_intrinsic("bad_state", terminal_bonus, state=lambda env, cfg: [1, 2])
    try:
        cfg = engine.Config(method=engine.Method(intrinsic="bad_state"), episodes=2, horizon=5)
        with pytest.raises(TypeError, match="dict"):
            engine.learn(WORLD, cfg, engine.make_params(2, seed=[1, 2]))
    finally:
        rules.INTRINSIC_RULES.pop("bad_state")
