"""Stage (b) of the study: the selection criteria, their tie rule, the final window, the
convergence test and the final-performance row, against values computed here by hand."""

import numpy as np
import pytest

import jaxim
from jaxim import engine, thesis
from jaxim.study import select
from jaxim.sweep import GridResult

pytestmark = pytest.mark.early(11)


def _results(returns, steps, terminal):
    """Synthetic engine results ``[agents, E]`` (what the selection reads, the rest zeros)."""
    returns = np.asarray(returns, np.float32)
    n, e = returns.shape
    z = np.zeros((n, e), np.float32)
    return engine.Results(returns=returns, intrinsic=z, steps=np.asarray(steps, np.int32),
                          terminal=np.asarray(terminal, np.int32), epsilon=z,
                          relocations=np.zeros((n, e), np.int32), visits=np.zeros((n, 4)),
                          last_visit=np.zeros((n, 4)), q=None)


def _grid(cells, seeds=2, episodes=10):
    """A GridResult over ``epsilon x alpha`` (gamma one value) whose cell ``(i, j)`` has the
    per-episode (return, steps, terminal) of ``cells[i][j](seed, episode)``."""
    eps, alp = len(cells), len(cells[0])
    shape = (eps, alp, 1, seeds, episodes)
    r, s, t = (np.zeros(shape) for _ in range(3))
    for idx in np.ndindex(*shape):
        r[idx], s[idx], t[idx] = cells[idx[0]][idx[1]](idx[3], idx[4])
    axes = {"epsilon": [0.01 * (i + 1) for i in range(eps)],
            "alpha": [0.25 * (j + 1) for j in range(alp)], "gamma": [0.5],
            "seed": list(range(seeds))}
    res = _results(r.reshape(-1, episodes), s.reshape(-1, episodes), t.reshape(-1, episodes))
    return GridResult(axes=axes, results=res, method="sarsa")


class _World:
    """What the criteria read of a world: the terminals' optimal steps."""

    def __init__(self, optimal):
        self.optimal = dict(optimal)
        self.terminal_names = tuple(self.optimal)
        self.relocate_every = 0

    def optimal_steps_by_name(self):
        return self.optimal


WORLD = _World({"near": 5, "far": 20})  # terminal 0 at 5 steps, terminal 1 at 20


def test_efficient_returns_by_hand():
    ret = np.array([[10.0, 10.0, 100.0, 100.0, -7.0]])
    steps = np.array([[5, 10, 20, 80, 5000]])
    term = np.array([[0, 0, 1, 1, -1]])
    got = select.efficient_returns(ret, steps, term, [5, 20])
    np.testing.assert_allclose(got, [[10.0, 5.0, 100.0, 25.0, -7.0]])
    # a negative return is not shrunk by a long episode
    np.testing.assert_allclose(select.efficient_returns([[-30.0]], [[300]], [[0]], [5]), [[-30.0]])


def test_efficient_return_prefers_learning_to_a_lucky_random_walk():
    """The market's trap: a walker that sometimes stumbles onto the far, rich terminal has the
    higher mean return; the agent that learned the near route is the efficient choice."""
    walker = lambda s, e: (100.0, 400, 1) if (s + e) % 3 == 0 else (0.0, 400, -1)  # noqa: E731
    learner = lambda s, e: (10.0, 5, 0)  # noqa: E731
    g = _grid([[walker, learner]])
    assert select.best_setting(g, criterion_name="mean-return")[0]["alpha"] == 0.25
    best, score, steps = select.best_setting(g, WORLD)
    assert best == {"epsilon": 0.01, "alpha": 0.5, "gamma": 0.5}
    assert score == pytest.approx(10.0) and steps == pytest.approx(5.0)


def test_the_final_window_is_the_last_20_percent():
    """Cell A learns late (good only in the last 20%), cell B is good only in the first 20%."""
    k = thesis.final_window(10)
    late = lambda s, e: (10.0, 5, 0) if e >= 10 - k else (0.0, 50, -1)  # noqa: E731
    early = lambda s, e: (10.0, 5, 0) if e < k else (0.0, 50, -1)  # noqa: E731
    g = _grid([[early, late]])
    for name in ("efficient-return", "final-return"):
        best, score, _ = select.best_setting(g, WORLD, name)
        assert best["alpha"] == 0.5, name
        assert score == pytest.approx(10.0)
    res = g.sel(alpha=0.5, epsilon=0.01, gamma=0.5).results
    row = select.final_performance(res, jaxim.make("gridworld"), 10)
    assert row["final_return_mean"] == pytest.approx(10.0)
    assert row["final_steps_mean"] == pytest.approx(5.0)
    assert row["last_episodes"] == k


def test_ties_go_to_fewer_steps_then_to_the_first_cell():
    slow = lambda s, e: (10.0, 12, 0)  # noqa: E731  (same final return, more steps)
    fast = lambda s, e: (10.0, 8, 0)  # noqa: E731
    g = _grid([[slow, fast], [fast, slow]])
    for name in ("final-return", "mean-return"):
        best, _, steps = select.best_setting(g, WORLD, name)
        assert (best["epsilon"], best["alpha"]) == (0.01, 0.5), name  # first of the fast cells
        assert steps == 8.0
    ranked = select.rank_settings(g, WORLD, "final-return", top=4)
    assert [(t["setting"]["epsilon"], t["setting"]["alpha"]) for t in ranked] == [
        (0.01, 0.5), (0.02, 0.25), (0.01, 0.25), (0.02, 0.5)]


def test_rank_settings_scores_and_intervals_by_hand():
    vals = {0: [1.0, 3.0], 1: [6.0, 6.0]}
    cell = lambda j: (lambda s, e: (vals[j][s], 5, 0))  # noqa: E731
    g = _grid([[cell(0), cell(1)]])
    top = select.rank_settings(g, WORLD, "final-return")
    assert [t["score"] for t in top] == [6.0, 2.0]
    assert top[0]["score_ci95"] == 0.0 and top[0]["runs"] == 2
    # Student-t with 1 degree of freedom: t_0.975 = 12.706; sd = sqrt(2), n = 2
    assert top[1]["score_ci95"] == pytest.approx(12.7062047 * np.sqrt(2) / np.sqrt(2), rel=1e-6)


def test_bad_criterion_names_the_value_and_the_allowed():
    g = _grid([[lambda s, e: (1.0, 5, 0)]])
    with pytest.raises(ValueError, match="'best'.*efficient-return, efficient-rate, final-return, mean-return"):
        select.best_setting(g, WORLD, "best")
    with pytest.raises(ValueError, match="needs the world"):
        select.best_setting(g)


@pytest.mark.parametrize("case, expected", [
    ("converged", True), ("too few at one terminal", False), ("too slow", False),
    ("time-outs", False), ("split between terminals", False)])
def test_converged_runs_by_hand(case, expected):
    e = 20  # final window: the last 4 episodes
    steps = np.full((1, e), 100)
    term = np.full((1, e), -1)
    if case == "converged":  # 4 of 4 at the near terminal, median 15 = 3 x 5
        term[0, -4:], steps[0, -4:] = 0, [5, 15, 15, 40]
    elif case == "too few at one terminal":  # 3 of 4 (75% < 80%)
        term[0, -4:], steps[0, -4:] = [0, 0, 0, -1], 5
    elif case == "too slow":  # median 16 > 15
        term[0, -4:], steps[0, -4:] = 0, [16, 16, 16, 5]
    elif case == "split between terminals":
        term[0, -4:], steps[0, -4:] = [0, 0, 1, 1], [5, 5, 20, 20]
    assert select.converged_runs(steps, term, [5, 20]).tolist() == [expected]


def test_convergence_row_has_a_wilson_interval_with_its_n():
    e = 10
    term = np.zeros((5, e), int)
    term[:2] = -1  # 3 of 5 runs converge
    res = _results(np.zeros((5, e)), np.full((5, e), 5), term)
    row = select.convergence(res, WORLD)
    assert row["converged_fraction"] == pytest.approx(0.6) and row["runs"] == 5
    assert row["converges"] is False
    lo, hi = row["converged_ci95"]
    assert 0 < lo < 0.6 < hi < 1  # Wilson 95% for 3/5: [0.231, 0.882]
    assert (lo, hi) == pytest.approx((0.2307, 0.8824), abs=1e-3)


def _reduced_study(tmp_path, scenario, select_name, episodes):
    """A reduced study (a 2 x 2 x 3 grid around the default study's trap, 3 seeds) of SARSA,
    TDE and CM; returns the summary and the comparison's saved arrays."""
    import json

    from jaxim import study

    out = tmp_path / f"{scenario}-{select_name}"
    args = study.build_parser().parse_args([
        "--scenario", scenario, "--methods", "sarsa,tde,cm", "--seeds", "3",
        "--eval-seeds", "5", "--episodes", str(episodes), "--horizon", "1000",
        "--grid", "epsilon=0.0001,0.01;alpha=0.25,0.5;gamma=0,0.25,0.5",
        "--select", select_name, "--no-figures", "--out", str(out)])
    study.run(args, study.Progress(quiet=True))
    with open(out / "summary.json") as f:
        summary = json.load(f)
    with np.load(out / "arrays.npz") as z:
        arrays = {k: z[k] for k in z.files}
    return summary, arrays


@pytest.mark.slow
@pytest.mark.parametrize("scenario, episodes", [("market", 300), ("two-goals", 200)])
def test_chosen_settings_converge_on_a_reduced_study(tmp_path, scenario, episodes):
    """On a reduced study the agents chosen by the default criterion
    converge (the convergence test recomputed from the saved arrays); in the market the old
    mean-return criterion picks agents that do not (so this test can fail)."""
    env = jaxim.make(scenario)
    opt = select.reference_steps(env)
    summary, z = _reduced_study(tmp_path, scenario, "efficient-return", episodes)
    assert summary["selection"]["criterion"] == "efficient-return"
    for m in ("sarsa", "tde", "cm"):
        ok = select.converged_runs(z[f"compare_{m}_steps"], z[f"compare_{m}_terminal"], opt)
        assert ok.mean() >= select.CONVERGED_SEEDS, (m, summary["chosen_settings"][m])
        assert summary["final_performance"][m]["converges"]
    if scenario == "market":
        summary, z = _reduced_study(tmp_path, scenario, "mean-return", episodes)
        ok = select.converged_runs(z["compare_sarsa_steps"], z["compare_sarsa_terminal"], opt)
        assert ok.mean() < select.CONVERGED_SEEDS


class _Relocating:
    """What the criteria read of a relocating world: a near cell (p* = 5, the initial target)
    and a far one (p* = 30); cells are flat indices."""

    relocate_every = 10
    terminal_names = ("T0",)
    optimal_steps = np.array([0, 5, 30])  # cell 0: S, cell 1: near, cell 2: far
    NEAR, FAR = 1, 2

    def optimal_steps_by_name(self):
        return {"T0": 5}


def _relocating_grid(seeds=3, episodes=10):
    """Two settings on a relocating world whose target alternates near / far every episode:
    "lucky" reaches the near target in 5 steps and times out at the far one; "learner" needs
    10 steps (2 x p*) near and 40 (1.33 x p*) far."""
    lucky = {_Relocating.NEAR: (10.0, 5, 0), _Relocating.FAR: (0.0, 5000, -1)}
    learner = {_Relocating.NEAR: (10.0, 10, 0), _Relocating.FAR: (10.0, 40, 0)}
    r, s, t, c = (np.zeros((2, seeds, episodes)) for _ in range(4))
    for i, cell in enumerate((lucky, learner)):
        for e in range(episodes):
            tc = _Relocating.NEAR if e % 2 == 0 else _Relocating.FAR
            r[i, :, e], s[i, :, e], t[i, :, e] = cell[tc]
            c[i, :, e] = tc
    n = 2 * seeds
    z = np.zeros((n, episodes), np.float32)
    res = engine.Results(returns=r.reshape(n, -1).astype(np.float32), intrinsic=z,
                         steps=s.reshape(n, -1).astype(np.int32),
                         terminal=t.reshape(n, -1).astype(np.int32), epsilon=z,
                         relocations=np.zeros((n, episodes), np.int32), visits=np.zeros((n, 3)),
                         last_visit=np.zeros((n, 3)), q=None,
                         target_cell=c.reshape(n, -1).astype(np.int32))
    axes = {"epsilon": [0.01], "alpha": [0.25, 0.5], "gamma": [0.5], "seed": list(range(seeds))}
    return GridResult(axes=axes, results=res, method="sarsa")


def test_relocating_world_is_judged_against_each_episodes_own_target():
    """Measured against the initial (near) target's optimum for every episode, the lucky agent,
    which times out at every far target, scores higher than the agent that reaches every target
    near its optimum; measured against each episode's own target, the learner wins, and it is
    the one that converges."""
    g = _relocating_grid()
    env = _Relocating()
    last = select.final_slice(10)
    old = select.efficient_returns(g.returns[..., last], g.steps[..., last],
                                   g.terminal[..., last], select.reference_steps(env))
    old_cell = old.mean(axis=(-1, -2)).ravel()  # per alpha
    assert old_cell[0] > old_cell[1]  # the old criterion would pick the lucky agent
    best, score, _ = select.best_setting(g, env, "efficient-return")
    assert best["alpha"] == 0.5
    # learner, final window (episodes 8, 9): near 10 * 5/10, far 10 * 30/40
    assert score == pytest.approx((5.0 + 7.5) / 2)
    p = select.episode_optimum(env, g.terminal, g.target_cell)
    assert p[0, 0, 0, 0, :2].tolist() == [5.0, 30.0]
    lucky, learner = (g.sel(alpha=a).results for a in (0.25, 0.5))
    assert select.convergence(learner, env)["converges"]
    assert not select.convergence(lucky, env)["converges"]
    # judged against the initial target, the learner's far episodes (8 x p*) look unconverged
    assert not select.converged_runs(learner.steps, learner.terminal,
                                     select.reference_steps(env)).any()
    with pytest.raises(ValueError, match="target cells"):
        select.episode_optimum(env, g.terminal, None)


def test_efficient_rate_counts_the_steps_time_outs_spend():
    """efficient-rate on the relocating grid by hand (final window: episodes 8 near, 9 far):
    lucky: mean G 5, optimal steps of what it reached 5, steps spent 5 + 5000; learner: mean G
    10, (5 + 30) / (10 + 40)."""
    g = _relocating_grid()
    score, _ = select.cell_scores(g, _Relocating(), "efficient-rate")
    np.testing.assert_allclose(score[0, :, 0].mean(axis=-1), [5 * 5 / 5005, 10 * 35 / 50])
    assert select.best_setting(g, _Relocating(), "efficient-rate")[0]["alpha"] == 0.5


def test_the_engine_records_each_episodes_target_cell():
    """Results.target_cell: the initial target until the first move, then where the target went
    (its optimum is the BFS distance, never 0 for a reached target); absent in other worlds
    (a world without the relocating mechanic has no such statistic)."""
    env = jaxim.make_from_layout("S...\n.#..\n...T", relocate_every=2)
    params, _ = jaxim.sweep.grid_params((0.1,), (0.5,), (0.5,), 3)
    res = engine.learn(env, engine.Config(method=engine.METHODS["sarsa"], episodes=12,
                                          horizon=200), params)
    t0 = env.initial_target[0] * env.width + env.initial_target[1]
    assert (res.target_cell[:, 0] == t0).all()
    moved = res.relocations[:, :-1] > 0
    changed = res.target_cell[:, 1:] != res.target_cell[:, :-1]
    np.testing.assert_array_equal(changed, moved)
    assert moved.any()
    reached = res.terminal >= 0
    assert (res.steps[reached] >= env.optimal_steps[res.target_cell[reached]]).all()
    assert (env.optimal_steps[res.target_cell] > 0).all()
    two = jaxim.make("two-goals")
    r2 = engine.learn(two, engine.Config(method=engine.METHODS["sarsa"], episodes=3,
                                         horizon=50), params)
    assert "target_cell" not in r2.extras
