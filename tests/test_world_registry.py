"""A new world is one registry entry: register_world, then jaxim.make and run_grid use it."""

import numpy as np
import pytest

import jaxim
from jaxim.envs import registry
from jaxim.sweep import run_grid


@pytest.fixture
def clean_registry(monkeypatch):
    monkeypatch.setattr(registry, "WORLDS", dict(registry.WORLDS))


@pytest.mark.slow
def test_registered_world_is_made_and_learned(clean_registry):
    registry.register_world("corridor", "S..#\n...T", "a small test world",
                            target_rewards={"T": 5.0})
    env = jaxim.make("corridor")
    assert env.name == "corridor" and env.terminal_rewards.tolist() == [5.0]
    assert env.optimal_steps.tolist() == [3]  # S (0,0) -> (1,1) -> (1,2) -> T (1,3)
    res = run_grid(env, "sarsa", epsilon=[0.01], alpha=[0.5], gamma=[0.9], seeds=4,
                   episodes=30, horizon=200)
    assert np.median(res.steps[..., -5:]) <= 6  # it learns the short path
    assert res.returns[..., -1].max() == 5.0


def test_bad_registrations_fail_naming_the_problem(clean_registry):
    with pytest.raises(ValueError, match="exists already"):
        registry.register_world("market", "S.T")
    with pytest.raises(ValueError, match="non-empty name"):
        registry.register_world("", "S.T")
    with pytest.raises(ValueError):  # the layout is checked at registration
        registry.register_world("broken", "S.X")
    assert "broken" not in registry.WORLDS
    with pytest.raises(ValueError, match="corridor2"):
        jaxim.make("corridor2")
