"""Figures of a killed study: the ones it had started to draw are still its own (listed in its
manifest before drawing, so ``--force`` clears them), and the jobs folders its killed workers
left in the temporary directory are removed by the next run, only those jaxim made and whose
owner process is gone."""

import json
import os
import subprocess
import sys
import tempfile

import pytest

from jaxim import study
from jaxim.plots import parallel
from jaxim.study import folder
from test_faults import QUICK
from test_faults_links import repo_unchanged, snapshot  # noqa: F401  (fixtures)

pytestmark = pytest.mark.usefixtures("repo_unchanged")

FIG = ["--scenario", "gridworld", "--quick", "--methods", "sarsa", "--max-batch", "3"]


def _dead_pid() -> int:
    p = subprocess.Popen([sys.executable, "-c", "pass"])
    p.wait()
    return p.pid


def _jobs_folder(root, name, owner: str | None, extra=()):
    f = root / (parallel.FOLDER_PREFIX + name)
    f.mkdir()
    if owner is not None:
        (f / parallel.OWNER).write_text(owner)
    for n in ("jobs.pkl", "0.taken", *extra):
        (f / n).write_bytes(b"x")
    return f


@pytest.fixture
def sleeper():
    p = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"])
    yield p.pid
    p.kill()
    p.wait()


def test_only_jaxim_jobs_folders_of_dead_processes_are_removed(tmp_path, sleeper):
    tag = parallel.OWNER_TAG
    dead = _jobs_folder(tmp_path, "dead", f"{tag} {_dead_pid()}\n")
    alive = _jobs_folder(tmp_path, "alive", f"{tag} {sleeper}\n")
    mine = _jobs_folder(tmp_path, "self", f"{tag} {os.getpid()}\n")
    unmarked = _jobs_folder(tmp_path, "unmarked", None)
    other = _jobs_folder(tmp_path, "other", f"someone's notes {_dead_pid()}\n")
    with_user_file = _jobs_folder(tmp_path, "user", f"{tag} {_dead_pid()}\n", ["mine.txt"])
    target = _jobs_folder(tmp_path, "target", f"{tag} {_dead_pid()}\n")
    link = tmp_path / (parallel.FOLDER_PREFIX + "link")
    os.symlink(target, link)
    os.rename(target, tmp_path / "elsewhere")
    os.symlink(tmp_path / "elsewhere", target)  # a link under a jobs folder's name
    kept = {f: snapshot(f) for f in (alive, mine, unmarked, other, tmp_path / "elsewhere")}
    assert parallel.remove_stale_folders(str(tmp_path)) == [str(dead)]
    assert not dead.exists()
    for f, before in kept.items():
        assert snapshot(f) == before, f
    assert os.listdir(with_user_file) == ["mine.txt"]  # jaxim's files go, the user's stays
    assert os.path.islink(link) and os.path.islink(target)


def test_the_next_draw_removes_a_killed_draws_folder_and_leaves_none(tmp_path, monkeypatch):
    root = tmp_path / "tmp"
    root.mkdir()
    monkeypatch.setattr(tempfile, "tempdir", str(root))
    _jobs_folder(root, "killed", f"{parallel.OWNER_TAG} {_dead_pid()}\n")
    made = [str(tmp_path / f"d{i}") for i in range(3)]
    parallel.draw_all([("os", "makedirs", (d,), {}) for d in made], workers=2)
    assert all(os.path.isdir(d) for d in made)
    assert os.listdir(root) == []


@pytest.fixture
def killed_while_drawing(tmp_path, monkeypatch):
    """A figure study stopped after its first figure (the rest never drawn)."""
    draw_all = parallel.draw_all

    def first_then_stop(jobs, workers):
        draw_all(jobs[:1], 1)
        raise KeyboardInterrupt

    out = tmp_path / "res"
    monkeypatch.setattr(parallel, "draw_all", first_then_stop)
    with pytest.raises(SystemExit) as e:
        study.main(FIG + ["--out", str(out), "--quiet"])
    assert e.value.code == 130
    monkeypatch.setattr(parallel, "draw_all", draw_all)
    return out


def test_a_killed_study_lists_its_figures_before_drawing(killed_while_drawing):
    out = killed_while_drawing
    intended = folder.read_intended(str(out))
    drawn = [n for n in os.listdir(out) if n.endswith(".png")]
    assert len(drawn) == 1 and set(drawn) < set(intended)
    assert {"layout.png", "comparison.png"} <= set(intended)
    assert not (out / "summary.json").exists()


def test_force_clears_a_killed_studys_figures(killed_while_drawing, capsys):
    out = killed_while_drawing
    (out / "notes.png").write_bytes(b"mine")  # not a study name: left alone
    code = study.main(QUICK + ["--out", str(out), "--force", "--quiet"])
    assert code == 0, capsys.readouterr().err
    assert sorted(n for n in os.listdir(out) if n.endswith(".png")) == ["notes.png"]


def test_an_intended_name_holding_no_png_is_refused(killed_while_drawing, capsys):
    out = killed_while_drawing
    (out / "comparison.png").write_text("a user's file under a figure's name")
    before = snapshot(out)
    with pytest.raises(SystemExit) as e:
        study.main(QUICK + ["--out", str(out), "--force", "--quiet"])
    err = capsys.readouterr().err
    assert e.value.code == 2 and "'comparison.png'" in err and "nothing was removed" in err
    assert snapshot(out) == before


@pytest.mark.parametrize("name", ["thesis.docx", "../outside.png", "notes.png", "summary.json"])
def test_a_manifest_intending_other_names_is_not_trusted(killed_while_drawing, name, capsys):
    out = killed_while_drawing
    m = json.load(open(out / folder.MANIFEST))
    m["intended"].append(name)
    (out / folder.MANIFEST).write_text(json.dumps(m))
    with pytest.raises(SystemExit) as e:
        study.main(QUICK + ["--out", str(out), "--force", "--quiet"])
    err = capsys.readouterr().err
    assert e.value.code == 2 and "damaged and proves nothing" in err
    assert "nothing was removed" in err
