"""The report's folder and command line as safe as the study's: ``python -m jaxim.reproduce``
takes ``--out``'s lock, never writes through a linked ``figures/``, replaces ``reproduction.md``
only with ``--force`` (proven its own) or ``--resume`` (the same sizes), removes only the
figures it listed, and refuses bad inputs (a file as --out or --cache-dir, a malformed, foreign
or unreadable ``--use-study-results`` summary) in one line with exit 2 before anything runs."""

import json
import os
import types

import numpy as np
import pytest

from jaxim import io
from jaxim.reproduce import cli, runner, writer
from cli_run import run_main
from test_faults_links import repo_unchanged, snapshot  # noqa: F401  (a fixture)

pytestmark = pytest.mark.usefixtures("repo_unchanged")

PNG = b"\x89PNG\r\n\x1a\n" + b"\0" * 32


def _main(argv, capsys):
    return run_main(cli.main, argv, capsys)


@pytest.fixture
def fake_report(monkeypatch):
    """The report's experiments and text replaced by two figures and a header: the folder
    discipline runs for real, in a second."""
    def experiments(args, sizes, fig, run):
        for name in ("a.png", "b.png"):
            io.atomic_write(fig(name), lambda f: f.write(PNG))
        return {}, [], [], [], {}

    def write_report(path, *a, **k):
        io.atomic_text(path, writer.HEADER + "\nfake\n")

    monkeypatch.setattr(cli, "_experiments", experiments)
    monkeypatch.setattr(cli, "write_report", write_report)


QUICK = ["--quick", "--quiet"]


def test_a_report_lists_its_files_and_is_not_overwritten_unasked(tmp_path, capsys, fake_report):
    out = tmp_path / "rep"
    assert _main(QUICK + ["--out", str(out)], capsys)[0] == 0
    listed = json.load(open(out / writer.MANIFEST))["files"]
    assert set(listed) == {"reproduction.md", "figures/a.png", "figures/b.png"}
    assert not (out / io.LOCK_NAME).exists()  # released
    before = snapshot(out)
    code, err = _main(QUICK + ["--out", str(out)], capsys)
    assert code == 2 and "already holds a report" in err
    assert snapshot(out) == before


def test_force_removes_only_the_listed_unchanged_figures(tmp_path, capsys, fake_report):
    out = tmp_path / "rep"
    assert _main(QUICK + ["--out", str(out)], capsys)[0] == 0
    (out / "figures" / "ppo_intrinsic.png").write_bytes(PNG + b"mine")  # not the report's
    (out / "design.md").write_text("mine")
    assert _main(QUICK + ["--out", str(out), "--force"], capsys)[0] == 0
    assert (out / "figures" / "ppo_intrinsic.png").read_bytes() == PNG + b"mine"
    assert (out / "design.md").read_text() == "mine"
    (out / "figures" / "a.png").write_bytes(PNG + b"edited")
    before = snapshot(out)
    code, err = _main(QUICK + ["--out", str(out), "--force"], capsys)
    assert code == 2 and "'figures/a.png'" in err and "nothing was removed" in err
    assert snapshot(out) == before


def test_force_refuses_a_reproduction_md_that_is_not_the_reports(tmp_path, capsys):
    out = tmp_path / "rep"
    out.mkdir()
    (out / "reproduction.md").write_text("# my notes\n")
    code, err = _main(QUICK + ["--out", str(out), "--force"], capsys)
    assert code == 2 and "not proven the report's" in err
    assert (out / "reproduction.md").read_text() == "# my notes\n"


def test_a_report_without_manifest_under_its_header_is_replaced(tmp_path, capsys, fake_report):
    out = tmp_path / "rep"
    (out / "figures").mkdir(parents=True)
    (out / "reproduction.md").write_text(writer.HEADER + "\nold\n")
    (out / "figures" / "ppo_intrinsic.png").write_bytes(PNG)
    assert _main(QUICK + ["--out", str(out), "--force"], capsys)[0] == 0
    assert (out / "reproduction.md").read_text().endswith("fake\n")
    assert (out / "figures" / "ppo_intrinsic.png").exists()


def test_resume_replaces_a_report_of_the_same_sizes_only(tmp_path, capsys, fake_report):
    out = tmp_path / "rep"
    assert _main(QUICK + ["--out", str(out)], capsys)[0] == 0
    assert _main(QUICK + ["--out", str(out), "--resume"], capsys)[0] == 0
    before = snapshot(out)
    code, err = _main(QUICK + ["--out", str(out), "--resume", "--sens-seeds", "7"], capsys)
    assert code == 2 and "holds a report of other sizes" in err, err
    assert snapshot(out) == before


def test_a_linked_figures_folder_is_refused(tmp_path, capsys, fake_report):
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    out = tmp_path / "rep"
    out.mkdir()
    os.symlink(elsewhere, out / "figures")
    code, err = _main(QUICK + ["--out", str(out)], capsys)
    assert code == 2 and "is a symlink" in err
    assert os.listdir(elsewhere) == []


def test_a_held_folder_is_refused(tmp_path, capsys, fake_report):
    out = tmp_path / "rep"
    out.mkdir()
    with io.FolderLock(str(out)):
        code, err = _main(QUICK + ["--out", str(out)], capsys)
    assert code == 2 and "in use" in err
    assert not (out / "reproduction.md").exists()


@pytest.mark.parametrize("argv, needle", [
    (["--out", "{file}"], "is not a folder"),
    (["--cache-dir", "{file}"], "--cache-dir"),
    (["--out", ""], "--out is empty"),
    (["--force", "--resume"], "exclude each other"),
])
def test_bad_folders_are_one_line_exit_2(tmp_path, capsys, monkeypatch, argv, needle):
    monkeypatch.chdir(tmp_path)  # an empty --out must not mean the current folder
    f = tmp_path / "file"
    f.write_text("x")
    argv = [a.replace("{file}", str(f)) for a in argv]
    code, err = _main(QUICK + argv + ([] if "--out" in argv else ["--out", str(tmp_path / "o")]),
                      capsys)
    assert code == 2 and needle in err and len(err.strip().splitlines()) == 2, err


# ----------------------------------------------------------------------------- --use-study-results
GOOD = {"scenario": "gridworld", "world": "w", "arguments": {"params": "study", "layout": None},
        "sizes": {"seeds": 2, "horizon": 150},
        "chosen_settings": {"sarsa": {"epsilon": 0.1, "alpha": 0.5, "gamma": 0.5}}}


def _setting(value):
    return {**GOOD, "chosen_settings": {"sarsa": {**GOOD["chosen_settings"]["sarsa"],
                                                  "epsilon": value}}}


@pytest.mark.parametrize("content, needle", [
    (json.dumps(_setting("abc")), "numbers in [0, 1]"),
    (json.dumps(_setting(float("nan"))), "NaN is not JSON"),
    (json.dumps(_setting(5)), "numbers in [0, 1]"),
    (json.dumps({**GOOD, "chosen_settings": {"sarsa": 5}}), "numbers in [0, 1]"),
    ("[1, 2]", "JSON list"),
    ("[" * 100000, "nests"),
    (json.dumps({**GOOD, "scenario": "market"}), "not of the thesis's 'gridworld' world"),
    (json.dumps({**GOOD, "arguments": {"params": "thesis"}}), "--params thesis"),
    ("fifo", "not a regular file"),
    ("dev-zero", "not a regular file"),
], ids=["epsilon-abc", "epsilon-nan", "epsilon-5", "setting-int", "top-list", "deep",
        "market-under-gridworld", "params-thesis", "fifo", "dev-zero"])
def test_a_bad_study_summary_is_one_line_exit_2(tmp_path, capsys, content, needle):
    folder = tmp_path / "results" / "gridworld"
    folder.mkdir(parents=True)
    path = folder / "summary.json"
    if content == "fifo":
        os.mkfifo(path)
    elif content == "dev-zero":
        os.symlink("/dev/zero", path)
    else:
        path.write_text(content)
    code, err = _main(QUICK + ["--use-study-results", "--results-dir", str(tmp_path / "results"),
                               "--out", str(tmp_path / "o")], capsys)
    assert code == 2 and "summary.json" in err and needle in err, err
    assert not (tmp_path / "o").exists()


def test_a_reshaped_study_array_is_refused(tmp_path):
    folder = tmp_path / "results" / "traps"
    folder.mkdir(parents=True)
    io.write_arrays(str(folder / "arrays.npz"),
                    {"study_sarsa_returns": np.zeros((2, 3), np.float32)}, {})
    args = types.SimpleNamespace(results_dir=str(tmp_path / "results"))
    loaded = {"parameter_study": {"sarsa": {"grid": {"epsilon": [0.1], "alpha": [0.5, 1.0],
                                                     "gamma": [0.5]}}}}
    with pytest.raises(ValueError, match="does not fit the grid"):
        runner._traps_study_from_results(args, loaded)
