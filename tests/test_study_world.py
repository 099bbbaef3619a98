"""The study beyond the thesis's worlds: --layout FILE, --rewards, --config replay, --quiet,
--version, and the provenance summary.json records."""

import json
import os

import numpy as np
import pytest

from jaxim import study
from jaxim.study import world

pytestmark = [pytest.mark.xdist_group("shared-programs"), pytest.mark.early(3)]

LAYOUT = """name: corridor
rewards: T=100, t=5
episodes: 12

S.....#..T
......#...
..t.......
"""

FAST = ["--quick", "--methods", "sarsa", "--no-figures"]


def _write(tmp_path, text=LAYOUT, name="corridor.txt"):
    path = tmp_path / name
    path.write_text(text)
    return str(path)


def test_read_layout_file_parses_header_and_grid(tmp_path):
    w, name, episodes = world.load_layout_world(_write(tmp_path))
    assert name == "corridor" and episodes == 12
    assert w.terminal_names == ("T0", "T1")
    assert w.terminal_rewards.tolist() == [100.0, 5.0]
    w2, _, _ = world.load_layout_world(_write(tmp_path), rewards="t=7")
    assert w2.terminal_rewards.tolist() == [100.0, 7.0]  # the command line wins
    assert w.layout.shape == (3, 10)


@pytest.mark.parametrize("text, match", [
    ("colour: red\n\nS.T\n", "unknown header key 'colour'"),
    ("rewards: T=abc\n\nS.T\n", "not a number"),
    ("rewards: T=nan\n\nS.T\n", "must be finite"),
    ("rewards: T=1, T=2\n\nS.T\n", "given twice"),
    ("episodes: 0\n\nS.T\n", "out of range"),
    ("name: x\n", "holds no grid"),
    ("S.X\n", "--layout"),
])
def test_bad_layout_files_are_named(tmp_path, text, match):
    with pytest.raises(world.WorldFileError, match=match):
        world.load_layout_world(_write(tmp_path, text, "bad.txt"))


def test_a_layout_runs_as_a_study_and_records_its_provenance(tmp_path, capsys):
    out = str(tmp_path / "res")
    assert study.main(["--layout", _write(tmp_path), "--out", out] + FAST) == 0
    printed = capsys.readouterr().out
    assert "final performance, corridor" in printed
    with open(os.path.join(out, "summary.json")) as f:
        s = json.load(f)
    assert s["scenario"] == "corridor"
    assert set(s["final_performance"]["sarsa"]["terminal_fractions"]) == {"T0", "T1", "time-out"}
    prov = s["provenance"]
    assert prov["argv"][:2] == ["--layout", _write(tmp_path)]
    assert prov["utc"].endswith("+00:00")
    for k in ("jax", "jaxlib", "numpy", "jaxim"):
        assert prov["versions"][k]
    assert prov["git_commit"] is None or len(prov["git_commit"].split("+")[0]) == 40


@pytest.mark.slow
def test_config_replays_a_study_bit_for_bit_and_quiet_prints_nothing(tmp_path, capsys):
    first = str(tmp_path / "first")
    assert study.main(["--scenario", "two-goals", "--out", first, "--seed", "7"] + FAST) == 0
    capsys.readouterr()
    again = str(tmp_path / "again")
    assert study.main(["--config", os.path.join(first, "summary.json"), "--out", again,
                       "--quiet"]) == 0
    captured = capsys.readouterr()
    assert captured.out == "" and captured.err == ""
    with open(os.path.join(again, "summary.json")) as f:
        s = json.load(f)
    assert s["arguments"]["seed"] == 7 and s["scenario"] == "two-goals"
    with np.load(os.path.join(first, "arrays.npz")) as a, \
            np.load(os.path.join(again, "arrays.npz")) as b:
        for k in a.files:
            np.testing.assert_array_equal(a[k], b[k], err_msg=k)
    # a flag on the command line wins over the recorded one
    third = str(tmp_path / "third")
    assert study.main(["--config", os.path.join(first, "summary.json"), "--out", third,
                       "--seed", "8", "--quiet"]) == 0
    with open(os.path.join(third, "summary.json")) as f:
        assert json.load(f)["arguments"]["seed"] == 8


@pytest.mark.parametrize("argv, match", [
    (["--scenario", "market", "--rewards", "T=1"], "--rewards applies only to a --layout"),
    (["--layout", "LAYOUT", "--params", "thesis"], "--params thesis needs"),
    (["--layout", "LAYOUT", "--relocate-every", "5"], "relocate-every"),
    (["--layout", "MISSING"], "cannot be read"),
    (["--config", "MISSING"], "is not a summary.json"),
    (["--scenario", "market", "--layout", "LAYOUT"], "not allowed with"),
    ([], "one of the arguments --scenario --layout is required"),
])
def test_bad_world_arguments_are_argparse_errors(tmp_path, capsys, argv, match):
    argv = [a.replace("LAYOUT", _write(tmp_path)).replace("MISSING", str(tmp_path / "nope"))
            for a in argv]
    with pytest.raises(SystemExit) as e:
        study.main(argv + ["--out", str(tmp_path / "o")] + FAST)
    assert e.value.code == 2
    assert match in capsys.readouterr().err


def test_version(capsys):
    import jaxim

    with pytest.raises(SystemExit) as e:
        study.main(["--version"])
    assert e.value.code == 0
    assert capsys.readouterr().out.strip() == f"jaxim {jaxim.__version__}"


@pytest.mark.slow
def test_a_registered_figure_is_one_entry_and_a_study_file(tmp_path, monkeypatch):
    from jaxim import plots
    from jaxim.study import outputs

    monkeypatch.setattr(outputs, "FIGURES", dict(outputs.FIGURES))
    drawn = {}

    def final_steps(ctx, path):
        import matplotlib.pyplot as plt

        fig, ax = plt.subplots()
        for m, r in ctx.compare.items():
            ax.plot(r.steps.mean(axis=0), label=m)
            drawn[m] = r.steps.mean(axis=0)
        ax.legend()
        plots.save_figure(fig, path("final_steps.png"))

    outputs.register_figure("final-steps", final_steps)
    with pytest.raises(ValueError, match="exists already"):
        outputs.register_figure("final-steps", final_steps)
    out = tmp_path / "res"
    args = ["--scenario", "two-goals", "--quick", "--methods", "sarsa", "--out", str(out)]
    assert study.main(args) == 0
    with open(out / "summary.json") as f:
        s = json.load(f)
    assert "final_steps.png" in s["figures"] and (out / "final_steps.png").stat().st_size > 0
    with np.load(out / "arrays.npz") as z:
        np.testing.assert_allclose(drawn["sarsa"], z["compare_sarsa_steps"].mean(axis=0))
    # the file is the study's own: --force replaces it, with the built-in figures
    monkeypatch.setattr(outputs, "FIGURES", {k: v for k, v in outputs.FIGURES.items()
                                             if k != "final-steps"})
    assert study.main(args + ["--force"]) == 0
    assert not (out / "final_steps.png").exists() and (out / "layout.png").exists()
