"""``--force`` removes only what this project wrote: the files listed in the study's manifest
whose content still matches, verified chunks, jaxim's temporaries; anything else under a
study's name is refused by name with nothing removed, and names read from ``summary.json`` are
never trusted."""

import json
import os
import shutil

import pytest

from jaxim import io, study
from jaxim.study import folder
from test_faults import QUICK
from test_faults_links import repo_unchanged, snapshot, victim  # noqa: F401  (fixtures)

pytestmark = pytest.mark.usefixtures("repo_unchanged")

FIG = ["--scenario", "gridworld", "--quick", "--methods", "sarsa", "--max-batch", "3"]


@pytest.fixture(scope="module")
def finished(tmp_path_factory):
    out = str(tmp_path_factory.mktemp("finished") / "res")
    assert study.main(FIG + ["--out", out, "--quiet"]) == 0
    return out


def _copy(finished, tmp_path):
    out = tmp_path / "res"
    shutil.copytree(finished, out, symlinks=True)
    return out


def _force(out, capsys, extra=()):
    try:
        code = study.main(QUICK + ["--out", str(out), "--force", "--quiet", *extra])
    except SystemExit as e:
        code = e.code
    return code, capsys.readouterr().err


def test_a_study_lists_every_file_it_wrote(finished):
    listed = folder.read_manifest(finished)
    written = {os.path.relpath(os.path.join(r, n), finished).replace(os.sep, "/")
               for r, _, fs in os.walk(finished) for n in fs}
    assert written - set(listed) == {folder.MANIFEST}
    for rel, digest in listed.items():
        assert folder.sha256_file(os.path.join(finished, rel)) == digest, rel
    summary = json.load(open(os.path.join(finished, "summary.json")))
    assert set(summary["figures"]) <= set(listed)
    assert any(r.startswith("chunks/chunk-") for r in listed)


def test_force_replaces_a_finished_study(finished, tmp_path, capsys):
    out = _copy(finished, tmp_path)
    (out / "notes.txt").write_text("mine")  # not a study name: left alone
    code, err = _force(out, capsys)
    assert code == 0, err
    assert (out / "notes.txt").read_text() == "mine"
    assert not (out / "study_sarsa.png").exists()  # the old study's figure (QUICK: none)
    assert set(folder.read_manifest(str(out))) >= {"summary.json", "arrays.npz"}


@pytest.mark.parametrize("plant, name", [
    (lambda out: (out / "chunks").mkdir() or (out / "chunks" / "part1.bin").write_text("x"),
     "chunks/part1.bin"),
    (lambda out: (out / "summary.json").write_text("{}"), "summary.json"),
    (lambda out: (out / "study_notes.png").write_text("x"), "study_notes.png"),
    (lambda out: (out / "policy_mine.png").write_text("x"), "policy_mine.png"),
])
def test_force_refuses_a_foreign_file_under_a_study_name(plant, name, tmp_path, capsys):
    out = tmp_path / "res"
    out.mkdir()
    plant(out)
    before = snapshot(out)
    code, err = _force(out, capsys)
    assert code == 2 and repr(name) in err and "nothing was removed" in err, err
    assert snapshot(out) == before


def test_force_refuses_changed_files_and_keeps_everything(finished, tmp_path, capsys):
    out = _copy(finished, tmp_path)
    (out / "curves.csv").write_text("my edits\n")
    before = snapshot(out)
    code, err = _force(out, capsys)
    assert code == 2 and "'curves.csv (changed since the study wrote it)'" in err, err
    assert snapshot(out) == before


def test_names_in_summary_json_are_never_trusted(finished, tmp_path, capsys):
    out = _copy(finished, tmp_path)
    (out / "thesis.docx").write_text("years of work")
    s = json.load(open(out / "summary.json"))
    s["figures"] = ["thesis.docx", "../outside.txt"]
    (out / "summary.json").write_text(json.dumps(s))
    code, err = _force(out, capsys)  # the edited summary no longer matches its manifest entry
    assert code == 2 and "summary.json (changed" in err
    assert (out / "thesis.docx").read_text() == "years of work"


def test_a_forged_manifest_cannot_reach_outside(finished, tmp_path, victim, capsys):  # noqa: F811
    out = _copy(finished, tmp_path)
    m = json.load(open(out / folder.MANIFEST))
    m["files"]["../victim/secret.txt"] = folder.sha256_file(str(victim))
    (out / folder.MANIFEST).write_text(json.dumps(m))
    code, err = _force(out, capsys)
    assert code == 2 and "is damaged and proves nothing" in err and "nothing was removed" in err
    assert os.path.exists(victim)


def test_a_listed_file_replaced_by_a_link_is_refused(finished, tmp_path, victim, capsys):  # noqa: F811
    out = _copy(finished, tmp_path)
    os.remove(out / "curves.csv")
    os.symlink(victim, out / "curves.csv")
    code, err = _force(out, capsys)
    assert code == 2 and "curves.csv (changed" in err


def test_a_killed_study_leaves_chunks_that_verify(finished, tmp_path, capsys):
    out = _copy(finished, tmp_path)
    for name in os.listdir(out):  # what a study killed in stage (a) leaves
        if name != "chunks":
            os.remove(out / name)
    (out / "chunks" / (io.TMP_PREFIX + "abc.npz")).write_bytes(b"half")
    code, err = _force(out, capsys)
    assert code == 0, err


def test_a_chunk_that_does_not_verify_is_refused(finished, tmp_path, capsys):
    out = _copy(finished, tmp_path)
    os.remove(out / folder.MANIFEST)
    for name in os.listdir(out):
        if name != "chunks":
            os.remove(out / name)
    first = sorted(os.listdir(out / "chunks"))[0]
    (out / "chunks" / first).write_bytes(b"a user's file under a chunk's name")
    code, err = _force(out, capsys)
    assert code == 2 and f"chunks/{first}" in err


def test_leftover_temporaries_are_cleaned_and_look_alikes_kept(tmp_path):
    out = tmp_path / "res"
    (out / "chunks").mkdir(parents=True)
    (out / (io.TMP_PREFIX + "x.png")).write_bytes(b"half a figure")
    (out / "chunks" / (io.TMP_PREFIX + "y.npz")).write_bytes(b"half a chunk")
    (out / ".tmp-mydraft").write_text("mine")
    os.symlink(tmp_path, out / (io.TMP_PREFIX + "link"))
    assert folder.clean_leftovers(str(out)) == [io.TMP_PREFIX + "x.png",
                                                "chunks/" + io.TMP_PREFIX + "y.npz"]
    assert sorted(os.listdir(out)) == sorted([".tmp-mydraft", "chunks", io.TMP_PREFIX + "link"])
