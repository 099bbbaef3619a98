"""benchmarks/precision_flip.py's pieces: the cause it names for a differing greedy choice, the
flush of subnormal results its reference agent applies (as XLA:CPU does), and its agent against
the reference learner it re-steps (tests/np_sarsa.py) where no subnormal number arises."""

import numpy as np

import np_sarsa
from benchmarks import precision_flip as pf
from jaxim import make, thesis


def test_classify_names_the_cause():
    z = np.zeros(4, np.float32)
    q64 = np.array([0, 0, 9e-39, 0], np.float64)
    cause, t32, t64 = pf.classify(z, q64)
    assert cause.startswith("underflow tie") and t32 == [0, 1, 2, 3] and t64 == [2]
    big = np.array([0, 0, 1e-3, 0], np.float64)  # a real tie broken in float64: not underflow
    assert pf.classify(z, big)[0] == "tie in float32 only"
    q32 = np.array([1.0, 2.0, 0.0, 0.0], np.float32)
    assert pf.classify(q32, np.array([2.0, 1.0, 0, 0]))[0] == "order of two near-equal values"
    assert pf.classify(q32, q32.astype(np.float64))[0].startswith("same maximisers")


def test_the_agent_flushes_subnormal_results_and_matches_the_reference_otherwise():
    world = np_sarsa.RefWorld(make("two-goals"))
    a = pf.Agent(world, 7, np.float32, epsilon=0.1, alpha=0.5, gamma=0.5, c=thesis.C, theta=10,
                 horizon=200)
    assert a.F(1e-39) == 0 and a.F(2e-38) == np.float32(2e-38)
    b = pf.Agent(world, 7, np.float32, epsilon=0.1, alpha=0.5, gamma=0.5, c=thesis.C, theta=10,
                 horizon=200, ftz=False)
    assert b.F(1e-39) != 0
    # the first episodes at the Fig 3.17 setting: no value near 1e-38 yet, so the flushing
    # agent equals the reference learner
    e, al, g = thesis.FIG317_SETTING
    got = pf.run_alone(world, 7, np.float32, 4, 5000, ftz=True)
    ref = np_sarsa.run_agent(world, np_sarsa.CounterStream(7), episodes=4, horizon=5000,
                             epsilon=e, alpha=al, gamma=g, c=thesis.C, intrinsic="cpm",
                             theta=thesis.THETA)
    np.testing.assert_array_equal(got[:, 0], ref["terminal"])
    np.testing.assert_array_equal(got[:, 1], ref["steps"])
