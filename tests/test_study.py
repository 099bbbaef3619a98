"""The study CLI: --quick runs of every scenario, resume after an interruption, bad input."""

import json
import os

import numpy as np
import pytest

from jaxim import study, thesis
from jaxim.study import select

pytestmark = [pytest.mark.xdist_group("shared-programs"), pytest.mark.early(2)]

SCENARIOS = study.SCENARIOS


def _files(out):
    return set(os.listdir(out))


@pytest.fixture(scope="module")
def quick_runs(tmp_path_factory):
    """A quick study of every world. The figures are drawn where their code differs: the
    relocating world (one-panel figures and the relocation figure) and the market (a policy
    panel per fruit-bit combination). The other worlds' figures run the same code (the traps'
    cells are drawn by test_plots); each costs 10 s of figures, so they run --no-figures."""
    outs = {}
    for sc in SCENARIOS:
        out = str(tmp_path_factory.mktemp(sc) / "res")
        extra = [] if sc in FIGURE_WORLDS else ["--no-figures"]
        assert study.main(["--scenario", sc, "--quick", "--out", out, *extra]) == 0
        outs[sc] = out
    return outs


FIGURE_WORLDS = ("relocating", "market")


@pytest.mark.slow
@pytest.mark.parametrize("scenario", SCENARIOS)
def test_quick_study_writes_every_file(quick_runs, scenario):
    out = quick_runs[scenario]
    files = _files(out)
    methods = ["sarsa", "tde", "im", "cm", "cpm"]
    expected = {"summary.json", "curves.csv", "arrays.npz"}
    figures = {"comparison.png", "layout.png"} | {f"study_{m}.png" for m in methods}
    figures |= {f"visits_{m}.png" for m in methods} | {f"policy_{m}.png" for m in methods}
    if scenario == "relocating":
        figures.add("relocations.png")
    if scenario in FIGURE_WORLDS:
        expected |= figures
        with open(os.path.join(out, "summary.json")) as f:
            assert set(json.load(f)["figures"]) == figures
    else:
        assert not [f for f in files if f.endswith(".png")]
    assert expected <= files, expected - files
    assert not [f for f in files if f.startswith(".tmp-")]
    for f in expected:
        assert os.path.getsize(os.path.join(out, f)) > 0, f


@pytest.mark.slow
@pytest.mark.parametrize("scenario", SCENARIOS)
def test_quick_summary_makes_sense(quick_runs, scenario):
    import jaxim

    out = quick_runs[scenario]
    with open(os.path.join(out, "summary.json")) as f:
        s = json.load(f)
    env = jaxim.make(scenario)
    assert set(s["final_performance"]) == {"sarsa", "tde", "im", "cm", "cpm"}
    horizon = s["sizes"]["horizon"]
    r_max = float(env.terminal_rewards.max())
    for m, row in s["final_performance"].items():
        fr = row["terminal_fractions"]
        assert set(fr) == set(env.terminal_names) | {"time-out"}
        assert all(0.0 <= v <= 1.0 for v in fr.values())
        assert abs(sum(fr.values()) - 1.0) < 1e-9
        # an episode earns at most the largest reward and loses at most 1 per step
        assert -horizon <= row["final_return_mean"] <= r_max
        assert 1 <= row["final_steps_mean"] <= horizon
        assert row["final_return_ci95"] >= 0
        if scenario == "relocating":
            assert 0 <= row["relocations_mean"] <= s["sizes"]["episodes"]
    for m, d in s["parameter_study"].items():
        assert 0 < d["useful_fraction"] <= 1
        for k in ("epsilon", "alpha", "gamma"):
            assert 0 <= d["best"][k] <= 1
    assert s["selection"]["criterion"] == select.DEFAULT_CRITERION == "efficient-rate"
    with np.load(os.path.join(out, "arrays.npz")) as z:
        ret = z["compare_sarsa_returns"]
        assert ret.shape == (s["sizes"]["eval_seeds"], s["sizes"]["episodes"])
        assert np.isfinite(z["compare_cpm_intrinsic"]).all()
    # the chosen setting is the best of the saved study arrays, the default criterion recomputed
    # here by hand: over the last 20% of episodes, the mean return G times min(1, the optimal
    # steps of the terminals reached / all steps spent, time-outs included) (G itself where the
    # mean G < 0), mean over seeds
    opt = list(s["optimal_steps"].values())
    with np.load(os.path.join(out, "arrays.npz")) as z:
        r, st, te = (z[f"study_sarsa_{k}"] for k in ("returns", "steps", "terminal"))
    k = thesis.final_window(r.shape[-1])
    score = np.zeros(r.shape[:-2])
    for idx in np.ndindex(*score.shape):
        per_seed = []
        for i in range(r.shape[-2]):
            final = range(r.shape[-1] - k, r.shape[-1])
            g = np.mean([r[idx][i, e] for e in final])
            optimal = sum(opt[te[idx][i, e]] for e in final if te[idx][i, e] >= 0)
            spent = sum(st[idx][i, e] for e in final)
            per_seed.append(g if g < 0 else g * min(1.0, optimal / max(spent, 1)))
        score[idx] = np.mean(per_seed)
    best = s["parameter_study"]["sarsa"]["best"]
    g = s["parameter_study"]["sarsa"]["grid"]
    at = (g["epsilon"].index(best["epsilon"]), g["alpha"].index(best["alpha"]),
          g["gamma"].index(best["gamma"]))
    assert np.isclose(score[at], score.max(), rtol=0, atol=1e-9)
    assert np.isclose(s["parameter_study"]["sarsa"]["best_score"], score[at])
    top = s["parameter_study"]["sarsa"]["top5"]
    assert top[0]["setting"] == best and len(top) == min(5, score.size)
    assert [t["score"] for t in top] == sorted((t["score"] for t in top), reverse=True)


@pytest.mark.slow
@pytest.mark.parametrize("scenario", SCENARIOS)
def test_stage_accounting_is_the_work_done(quick_runs, scenario):
    """Each parameter-study stage counts the steps it ran (an alpha = 0 agent once, not once
    per gamma), so its useful fraction is agent_steps / lane_steps; and benchmarks.queues'
    lane-pool simulation, fed the saved arrays, gives the engine's lane_steps exactly (a quick
    study is too small for the learned order: the queue is in its natural order)."""
    from benchmarks import queues

    out = quick_runs[scenario]
    with open(os.path.join(out, "summary.json")) as f:
        s = json.load(f)
    agents = queues.study_agents(out)
    stages = {t["method"]: t for t in s["stages"] if t["stage"] == "study"}
    assert set(agents) == set(stages) == set(s["parameter_study"])
    for m, t in stages.items():
        assert t["agent_steps"] == agents[m]["steps"] == s["parameter_study"][m]["agent_steps"]
        assert t["useful_fraction"] == pytest.approx(t["agent_steps"] / t["lane_steps"])
        assert queues.lane_steps(agents[m]["iters"], s["devices"]) == t["lane_steps"], m


@pytest.mark.slow
def test_a_stage_counts_an_alpha_0_agent_once(tmp_path):
    """With alpha = 0 in the grid, the agents of the other gammas are copies (sweep runs one):
    the stage counts the steps run, which the saved arrays (copies included) exceed, and the
    lane-pool simulation finds them and the engine's lane_steps."""
    from benchmarks import queues

    out = str(tmp_path / "o")
    assert study.main(["--scenario", "gridworld", "--quick", "--methods", "sarsa",
                       "--grid", "epsilon=0.1;alpha=0,0.5;gamma=0.5,1", "--no-figures",
                       "--out", out, "--quiet"]) == 0
    with open(os.path.join(out, "summary.json")) as f:
        s = json.load(f)
    t = s["stages"][0]
    with np.load(os.path.join(out, "arrays.npz")) as z:
        st = z["study_sarsa_steps"].astype(np.int64)  # [epsilon, alpha, gamma, seed, episode]
    assert t["agent_steps"] == st.sum() - st[:, 0, 1].sum() < st.sum()
    agents = queues.study_agents(out)["sarsa"]
    assert agents["steps"] == t["agent_steps"]
    assert queues.lane_steps(agents["iters"], s["devices"]) == t["lane_steps"]
    # the stage table counts them as the progress line does: run and copied
    assert (t["agents"], t["ran"], t["copied"]) == (8, 6, 2)
    # load_study gives the provenance run_grid gave: the world's name, base seed, config
    import jaxim
    from jaxim.results import load_study
    from jaxim.sweep import run_grid

    back = load_study(out)
    env = jaxim.make("gridworld")
    grid = run_grid(env, "sarsa", epsilon=[0.1], alpha=[0, 0.5], gamma=[0.5, 1], seeds=2,
                    episodes=8, horizon=150, seed=0, return_q=False)
    got = back["study"]["sarsa"]
    assert (got.world, got.seed, got.layout) == (grid.world, grid.seed, grid.layout) \
        == ("gridworld", 0, env.layout.text)
    assert got.config == json.loads(json.dumps(grid.config)) and got.versions == grid.versions
    assert back["compare"]["sarsa"].seed == 1 and back["compare"]["sarsa"].world == "gridworld"


class _Killed(Exception):
    pass


def _kill_after(n):
    def after_chunk(done):
        if done >= n:
            raise _Killed(done)
    return after_chunk


def test_resume_after_interruption_is_bit_identical(tmp_path):
    args = ["--scenario", "gridworld", "--quick", "--methods", "sarsa,cpm", "--no-figures",
            "--max-batch", "5"]
    full = str(tmp_path / "full")
    assert study.main(args + ["--out", full]) == 0
    cut = str(tmp_path / "cut")
    parsed = study.build_parser().parse_args(args + ["--out", cut])
    with pytest.raises(_Killed):
        study.run(parsed, after_chunk=_kill_after(2))
    assert not os.path.exists(os.path.join(cut, "summary.json"))
    kept = os.listdir(os.path.join(cut, "chunks"))
    assert len(kept) == 2
    # without --resume the folder is protected
    with pytest.raises(SystemExit) as e:
        study.main(args + ["--out", cut])
    assert e.value.code == 2
    mtimes = {f: os.path.getmtime(os.path.join(cut, "chunks", f)) for f in kept}
    assert study.main(args + ["--out", cut, "--resume"]) == 0
    for f, t in mtimes.items():  # finished chunks were reused, not redone
        assert os.path.getmtime(os.path.join(cut, "chunks", f)) == t
    with np.load(os.path.join(full, "arrays.npz")) as a, np.load(os.path.join(cut, "arrays.npz")) as b:
        assert set(a.files) == set(b.files)
        for k in a.files:
            np.testing.assert_array_equal(a[k], b[k], err_msg=k)


@pytest.mark.parametrize("argv, needle", [
    (["--scenario", "nope"], "invalid choice: 'nope'"),
    (["--scenario", "market", "--methods", "sarsa,bogus"], "unknown method 'bogus'"),
    (["--scenario", "market", "--seeds", "0"], "positive integer, got 0"),
    (["--scenario", "market", "--episodes", "-3"], "positive integer, got -3"),
    (["--scenario", "market", "--horizon", "x"], "positive integer, got 'x'"),
    (["--scenario", "market", "--grid", "alpha=0.5,1.5"], "alpha value 1.5 is outside [0, 1]"),
    (["--scenario", "market", "--grid", "delta=0.5"], "'delta' is unknown"),
    (["--scenario", "market", "--theta", "0"], "positive integer, got 0"),
    (["--scenario", "market", "--tau", "-1"], "--tau must be a positive number"),
    (["--scenario", "traps", "--relocate-every", "5"], "--relocate-every applies only"),
])
def test_bad_input_exits_2_naming_the_value(argv, needle, capsys, tmp_path):
    with pytest.raises(SystemExit) as e:
        study.main(argv + ["--out", str(tmp_path / "o")])
    assert e.value.code == 2
    assert needle in capsys.readouterr().err
    assert not os.path.exists(tmp_path / "o")


def test_unwritable_out_exits_2(tmp_path, capsys):
    blocker = tmp_path / "file"
    blocker.write_text("x")
    with pytest.raises(SystemExit) as e:
        study.main(["--scenario", "gridworld", "--quick", "--out", str(blocker / "sub")])
    assert e.value.code == 2
    assert "not writable" in capsys.readouterr().err


def test_thesis_params_are_published_values():
    # spot checks against the text: §3.5.3 IM market, §3.3.2 SARSA traps, §3.4.2 CM two goals
    assert thesis.published_setting("market", "im")[:3] == (0.001, 0.75, 0.25)
    assert thesis.published_setting("traps", "sarsa")[:3] == (0.1, 0.5, 1.0)
    assert thesis.published_setting("two-goals", "cm")[:3] == (0.01, 0.5, 0.25)
    e, a, g, note = thesis.published_setting("two-goals", "tde")
    assert note.startswith("not published") and (a, g) == (0.5, 0.5)


@pytest.mark.slow
def test_params_thesis_skips_the_study(tmp_path):
    out = str(tmp_path / "t")
    assert study.main(["--scenario", "traps", "--quick", "--params", "thesis", "--methods",
                       "sarsa,tde", "--no-figures", "--out", out]) == 0
    with open(os.path.join(out, "summary.json")) as f:
        s = json.load(f)
    assert s["parameter_study"] == {}
    assert s["chosen_settings"]["sarsa"]["gamma"] == 1.0


def test_force_refuses_a_folder_without_study_results(tmp_path):
    out = tmp_path / "thesis"
    (out / ".git").mkdir(parents=True)
    (out / "thesis.tex").write_text("my thesis")
    with pytest.raises(SystemExit) as e:
        study.main(["--scenario", "two-goals", "--quick", "--out", str(out), "--force"])
    assert e.value.code == 2
    assert (out / "thesis.tex").read_text() == "my thesis" and (out / ".git").is_dir()


def test_force_refuses_the_current_directory_and_its_parents(tmp_path, monkeypatch):
    sub = tmp_path / "a" / "b"
    sub.mkdir(parents=True)
    (tmp_path / "a" / "keep.txt").write_text("x")
    monkeypatch.chdir(sub)
    for out in (".", "..", str(tmp_path)):
        with pytest.raises(SystemExit) as e:
            study.main(["--scenario", "two-goals", "--quick", "--out", out, "--force"])
        assert e.value.code == 2
    assert (tmp_path / "a" / "keep.txt").exists() and sub.is_dir()


def test_force_replaces_only_the_study_own_files(tmp_path):
    out = tmp_path / "res"
    args = ["--scenario", "gridworld", "--quick", "--out", str(out), "--no-figures",
            "--methods", "sarsa"]
    assert study.main(args) == 0
    (out / "notes.txt").write_text("mine")
    (out / "plot_mine.png").write_bytes(b"png")
    assert study.main(args + ["--force"]) == 0
    assert (out / "notes.txt").read_text() == "mine"
    assert (out / "plot_mine.png").read_bytes() == b"png"
    assert (out / "summary.json").exists()
