"""Every entry point as safe as the study: ``--force`` trusts no name a manifest lists outside
the study's own, ``--resume`` refuses another study, and the one safe reader refuses deep JSON,
NaN and Infinity, FIFOs, devices, links out of the folder and zip bombs with a
:class:`jaxim.io.FileCheckError` naming the file, so resume and ``--force`` set such a file
aside instead of stopping."""

import contextlib
import hashlib
import json
import os
import shutil
import signal
import tracemalloc
import zipfile

import numpy as np
import pytest

from jaxim import io, results, study, sweep
from jaxim.study import folder
from cli_run import run_main
from test_faults import QUICK, _chunks, _grid, _same, reference  # noqa: F401
from test_faults_links import repo_unchanged, snapshot  # noqa: F401  (fixtures)

pytestmark = pytest.mark.usefixtures("repo_unchanged")

DEEP = "[" * 100000
FIG = ["--scenario", "gridworld", "--quick", "--methods", "sarsa", "--max-batch", "3"]


def _main(argv, capsys):
    return run_main(study.main, argv, capsys)


@pytest.fixture(scope="module")
def finished(tmp_path_factory):
    out = str(tmp_path_factory.mktemp("entry") / "res")
    assert study.main(FIG + ["--out", out, "--quiet"]) == 0
    return out


@contextlib.contextmanager
def _deadline(seconds):
    """A read that blocks (a FIFO) fails the test instead of hanging the suite."""
    def ring(*_):
        raise TimeoutError(f"still reading after {seconds} s")

    previous = signal.signal(signal.SIGALRM, ring)
    signal.alarm(seconds)
    try:
        yield
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, previous)


def _copy(finished, tmp_path):
    out = tmp_path / "res"
    shutil.copytree(finished, out, symlinks=True)
    return out


def _sha(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


# ----------------------------------------------------------------------------- --force
def test_force_never_removes_a_name_only_a_manifest_lists(tmp_path, capsys):
    out = tmp_path / "res"
    out.mkdir()
    (out / "important.txt").write_text("years of work")
    (out / "empty.keep").write_bytes(b"")
    (out / folder.MANIFEST).write_text(json.dumps({"format": folder.MANIFEST_FORMAT, "files": {
        "important.txt": _sha(b"years of work"), "empty.keep": _sha(b"")}}))
    code, err = _main(QUICK + ["--out", str(out), "--force", "--quiet"], capsys)
    assert code == 0, err
    assert (out / "important.txt").read_text() == "years of work"
    assert (out / "empty.keep").exists()


def test_force_takes_the_figures_a_no_figures_resume_left(finished, tmp_path, capsys):
    out = _copy(finished, tmp_path)
    assert any(n.endswith(".png") for n in os.listdir(out))
    code, err = _main(FIG + ["--out", str(out), "--resume", "--no-figures", "--quiet"], capsys)
    assert code == 0, err
    code, err = _main(FIG + ["--out", str(out), "--force", "--quiet"], capsys)
    assert code == 0, err


def test_a_deep_manifest_is_set_aside_not_a_traceback(finished, tmp_path, capsys):
    out = _copy(finished, tmp_path)
    (out / folder.MANIFEST).write_text(DEEP)
    code, err = _main(QUICK + ["--out", str(out), "--force", "--quiet"], capsys)
    assert code == 2 and "damaged and proves nothing" in err and "nothing was removed" in err
    (out / "summary.json").unlink()
    for n in os.listdir(out):
        if n.endswith((".png", ".csv", ".npz")):
            (out / n).unlink()
    code, err = _main(QUICK + ["--out", str(out), "--force", "--quiet"], capsys)
    assert code == 0, err  # chunks verify on their own; the manifest is set aside
    assert (out / (folder.MANIFEST + ".rejected")).read_text() == DEEP


# ----------------------------------------------------------------------------- --resume
@pytest.mark.parametrize("change, needle", [
    (["--scenario", "market"], "scenario 'gridworld' (asked: 'market')"),
    (["--seeds", "3"], "seeds 2 (asked: 3)"),
    (["--methods", "sarsa,cm"], "methods ['sarsa'] (asked: ['sarsa', 'cm'])"),
    (["--seed", "7"], "study_base_seed 0 (asked: 7)"),
])
def test_resume_refuses_another_study_naming_the_difference(finished, tmp_path, capsys,
                                                            change, needle):
    out = _copy(finished, tmp_path)
    before = snapshot(out)
    argv = FIG + ["--out", str(out), "--resume", "--quiet"]
    i = argv.index(change[0]) if change[0] in argv else None
    if i is not None:
        argv[i + 1] = change[1]
    else:
        argv += change
    code, err = _main(argv, capsys)
    assert code == 2 and "holds another study" in err and needle in err, err
    assert snapshot(out) == before


def test_resume_sets_a_damaged_summary_aside(finished, tmp_path, capsys):
    out = _copy(finished, tmp_path)
    (out / "summary.json").write_text(DEEP)
    code, err = _main(FIG + ["--out", str(out), "--resume", "--quiet", "--no-figures"], capsys)
    assert code == 0 and "set aside" in err, err
    assert (out / "summary.json.rejected").read_text() == DEEP
    assert json.load(open(out / "summary.json"))["scenario"] == "gridworld"


# ----------------------------------------------------------------------------- --config, lock
def test_a_deep_config_is_one_line(tmp_path, capsys):
    cfg = tmp_path / "summary.json"
    cfg.write_text(DEEP)
    code, err = _main(["--config", str(cfg), "--out", str(tmp_path / "o")], capsys)
    assert code == 2 and "nests" in err and len(err.strip().splitlines()) <= 2, err


def test_a_deep_stale_lock_is_taken_over(tmp_path):
    (tmp_path / io.LOCK_NAME).write_text(DEEP)
    assert io.lock_holder(str(tmp_path)) is None
    with io.FolderLock(str(tmp_path)):
        assert io.lock_holder(str(tmp_path))["pid"] == os.getpid()


# ----------------------------------------------------------------------------- array files
def _rerecord(path, edit):
    """Rewrite the array file ``path`` with its record's JSON text replaced by ``edit(text)``
    (arrays and checksum kept)."""
    with np.load(path) as z:
        entries = {k: z[k] for k in z.files}
    entries[io.RECORD] = np.array(edit(str(entries[io.RECORD])))
    np.savez(path, **entries)


def _meta(change):
    def edit(text):
        record = json.loads(text)
        change(record["meta"])
        return json.dumps(record)  # allow_nan: what jaxim never writes
    return edit


@pytest.mark.parametrize("edit, needle", [
    (lambda text: DEEP, "nests"),
    (_meta(lambda m: m.update(useful_steps=float("inf"))), "Infinity is not JSON"),
    (_meta(lambda m: m.update(hmac="\u00e9")), "hmac is not a SHA-256"),
])
def test_a_chunk_record_that_is_no_strict_json_is_set_aside(tmp_path, reference, edit, needle):
    cache = str(tmp_path / "c")
    _grid(cache)
    path = _chunks(cache)[0]
    _rerecord(path, edit)
    with pytest.raises(io.FileCheckError, match=needle):
        io.read_arrays(path)
    assert not folder.is_jaxim_chunk(path)
    with pytest.warns(sweep.ChunkRejected, match=needle):
        _same(_grid(cache), reference)
    assert os.path.exists(path + ".rejected")


def test_a_keyed_chunk_with_a_non_ascii_hmac_is_set_aside(tmp_path, reference, monkeypatch):
    monkeypatch.setenv(sweep.CHUNK_KEY_ENV, "secret")
    monkeypatch.delenv(sweep.CHUNK_KEY_FILE_ENV, raising=False)
    cache = str(tmp_path / "c")
    _grid(cache)
    path = _chunks(cache)[0]
    _rerecord(path, _meta(lambda m: m.update(hmac="\u00e9")))
    with pytest.warns(sweep.ChunkRejected, match="hmac"):
        _same(_grid(cache), reference)


def test_a_zip_bomb_is_refused_before_it_is_inflated(tmp_path, reference):
    path = str(tmp_path / "bomb.npz")
    reference.save(path)
    with zipfile.ZipFile(path, "a", zipfile.ZIP_DEFLATED) as zf:
        header = np.lib.format.header_data_from_array_1_0(np.zeros(1, np.uint8))
        header["shape"] = (64 << 20,)
        with zf.open("bomb.npy", "w", force_zip64=True) as f:
            np.lib.format.write_array_header_1_0(f, header)
            block = bytes(1 << 20)
            for _ in range(64):
                f.write(block)
    assert os.path.getsize(path) < (2 << 20)
    tracemalloc.start()
    try:
        with pytest.raises(io.FileCheckError, match=r"unexpected \['bomb'\]"):
            io.read_arrays(path)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert peak < (16 << 20), peak


def test_a_deep_grid_result_record_is_a_file_check_error(tmp_path, reference):
    cache = str(tmp_path / "c")
    _grid(cache)
    path = _chunks(cache)[0]
    _rerecord(path, lambda text: DEEP)
    with pytest.raises(io.FileCheckError, match="nests"):
        results.GridResult.load(path)


# ----------------------------------------------------------------------------- load_study
@pytest.mark.parametrize("kind", ["fifo", "dev-zero", "outside", "deep", "list"])
def test_load_study_reads_no_fifo_device_or_link_out(finished, tmp_path, kind):
    out = _copy(finished, tmp_path)
    summary = out / "summary.json"
    summary.unlink()
    if kind == "fifo":
        os.mkfifo(summary)
    elif kind == "dev-zero":
        os.symlink("/dev/zero", summary)
    elif kind == "outside":
        (tmp_path / "elsewhere.json").write_text("{}")
        os.symlink(tmp_path / "elsewhere.json", summary)
    else:
        summary.write_text(DEEP if kind == "deep" else "[1, 2]")
    with _deadline(20), pytest.raises(io.FileCheckError, match="summary.json"):
        results.load_study(str(out))
