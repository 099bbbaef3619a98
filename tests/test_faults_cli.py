"""Nothing a user has is lost or silently wrong, the CLI half: bad arguments, bad
output folders, failures mid-run, kill and resume (in-process and a real ``kill -9``), a second
run into a busy folder, and the permission bits of every file a study writes."""

import json
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from jaxim import io, study, sweep
from jaxim.study import pipeline
from test_faults import QUICK, ROOT, _chunks, _forge

# ----------------------------------------------------------------------------- the CLI
LONG = "x" * 300


@pytest.mark.parametrize("extra, needle", [
    (["--beta", "nan"], "--beta: expected a finite number, got 'nan'"),
    (["--beta=-inf"], "--beta: expected a finite number, got '-inf'"),
    (["--c", "inf"], "--c: expected a finite number"),
    (["--tau", "nan"], "--tau: expected a finite number"),
    (["--seed", "-1"], "--seed: expected an integer in [0, 2**32 - 2] (the comparison runs on "
                        "seed + 1), got -1"),
    (["--seed", str(2**32 - 1)], "got 4294967295"),  # its comparison seed would overflow
    (["--seed", str(2**70)], f"got {2**70}"),
    (["--seed", "2**70"], "got '2**70'"),
    (["--grid", "alpha=0.5;alpha=1"], "--grid gives 'alpha' twice"),
    (["--num-processes", "2"], "--num-processes and --process-id need --coordinator"),
    (["--process-id", "1"], "need --coordinator"),
])
def test_bad_input_exits_2_before_any_work(extra, needle, tmp_path, capsys):
    out = tmp_path / "o"
    with pytest.raises(SystemExit) as e:
        study.main(QUICK + extra + ["--out", str(out)])
    assert e.value.code == 2
    assert needle in capsys.readouterr().err
    assert not out.exists()


def test_distributed_from_the_environment_needs_a_scheduler(tmp_path, monkeypatch, capsys):
    monkeypatch.setenv("JAXIM_DISTRIBUTED", "1")
    for var in ("OMPI_MCA_orte_hnp_uri", "SLURM_JOB_ID"):
        monkeypatch.delenv(var, raising=False)
    with pytest.raises(SystemExit) as e:
        study.main(QUICK + ["--out", str(tmp_path / "o")])
    assert e.value.code == 2 and "JAXIM_DISTRIBUTED is set but no scheduler" in \
        capsys.readouterr().err


@pytest.mark.parametrize("name, value, needle", [
    ("beta", float("nan"), "--beta must be finite, got nan"),
    ("seed", -1, "--seed must be an integer in [0, 2**32 - 2] (the comparison runs on seed + 1), "
                 "got -1"),
    ("seed", 2**70, f"got {2**70}"), ("seed", 1.5, "got 1.5"),
])
def test_values_set_without_argparse_are_checked_too(name, value, needle, tmp_path):
    args = study.build_parser().parse_args(QUICK + ["--out", str(tmp_path / "o")])
    setattr(args, name, value)  # as a replayed --config or a script would set them
    with pytest.raises(study.StudyError) as e:
        study.check_args(args)
    assert needle in str(e.value)


@pytest.mark.parametrize("out, needle", [
    ("", "--out is empty"), ("  ", "--out is empty"),
    (LONG, "folder name of 300 bytes"),
    ("/".join(["y" * 200] * 21), "choose a shorter --out"),
])
def test_bad_out_exits_2(out, needle, tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    with pytest.raises(SystemExit) as e:
        study.main(QUICK + ["--out", out])
    assert e.value.code == 2 and needle in capsys.readouterr().err
    assert os.listdir(tmp_path) == []


def test_chunks_that_are_not_a_writable_folder_exit_2(tmp_path, capsys):
    out = tmp_path / "o"
    out.mkdir()
    (out / "chunks").write_text("not a folder")
    with pytest.raises(SystemExit) as e:
        study.main(QUICK + ["--out", str(out), "--resume"])
    assert e.value.code == 2 and "is not a writable folder" in capsys.readouterr().err


@pytest.mark.skipif(os.geteuid() == 0, reason="root writes into read-only folders")
def test_read_only_chunks_exit_2(tmp_path, capsys):
    out = tmp_path / "o"
    (out / "chunks").mkdir(parents=True)
    os.chmod(out / "chunks", 0o555)
    try:
        with pytest.raises(SystemExit) as e:
            study.main(QUICK + ["--out", str(out), "--resume"])
        assert e.value.code == 2 and "is not a writable folder" in capsys.readouterr().err
    finally:
        os.chmod(out / "chunks", 0o755)


def test_a_study_too_big_for_memory_exits_2_before_any_work(tmp_path, capsys):
    out = tmp_path / "o"
    with pytest.raises(SystemExit) as e:
        study.main(QUICK + ["--episodes", "1000000000", "--horizon", "1", "--out", str(out)])
    assert e.value.code == 2
    err = capsys.readouterr().err
    # 2 x 2 x 2 grid x 2 seeds in the study + 3 in the comparison
    assert "this study (19 agents x 1,000,000,000 episodes) would need about" in err
    assert "--max-batch" in err and "fewer --seeds" in err
    assert not out.exists()


from test_study import _Killed, _kill_after  # noqa: E402  (one kill simulation for both files)


ARGS = QUICK + ["--max-batch", "3"]


@pytest.fixture(scope="module")
def full_run(tmp_path_factory):
    out = str(tmp_path_factory.mktemp("full") / "res")
    assert study.main(ARGS + ["--out", out]) == 0
    return out


def _assert_same_arrays(a, b):
    with np.load(os.path.join(a, "arrays.npz")) as x, np.load(os.path.join(b, "arrays.npz")) as y:
        assert set(x.files) == set(y.files)
        for k in x.files:
            np.testing.assert_array_equal(x[k], y[k], err_msg=k)


def test_failed_run_leaves_no_empty_chunks_folder(tmp_path, monkeypatch, full_run):
    out = tmp_path / "o"

    def boom(*a, **k):
        raise RuntimeError("device lost")

    monkeypatch.setattr(sweep, "run_grid", boom)
    with pytest.raises(RuntimeError, match="device lost"):
        pipeline.run(study.build_parser().parse_args(ARGS + ["--out", str(out)]))
    assert os.listdir(out) == []  # no chunks/, no lock
    monkeypatch.undo()
    (out / "chunks").mkdir()  # as an older version left it: it does not block the next run
    assert study.main(ARGS + ["--out", str(out)]) == 0
    _assert_same_arrays(full_run, str(out))


def test_a_write_that_fails_mid_run_is_an_error_and_resumable(tmp_path, capsys, full_run,
                                                             monkeypatch):
    import errno

    out = tmp_path / "o"
    write = io.atomic_write

    def full_disk(path, fn):  # the disk fills up when the arrays are written
        if path.endswith("arrays.npz"):
            raise OSError(errno.ENOSPC, "No space left on device", path)
        write(path, fn)

    monkeypatch.setattr(io, "atomic_write", full_disk)
    with pytest.raises(SystemExit) as e:
        study.main(ARGS + ["--out", str(out)])
    assert e.value.code == 1
    err = capsys.readouterr().err
    assert "error: cannot write" in err and "arrays.npz" in err and "--resume" in err
    assert not (out / "summary.json").exists() and not (out / io.LOCK_NAME).exists()
    assert _chunks(str(out / "chunks"))  # the finished chunks stay for --resume
    monkeypatch.setattr(io, "atomic_write", write)
    assert study.main(ARGS + ["--out", str(out), "--resume", "--quiet"]) == 0


def test_a_fresh_study_never_overwrites_files_under_its_names(tmp_path, capsys):
    out = tmp_path / "o"
    (out / "arrays.npz").mkdir(parents=True)  # a user's folder where the study writes a file
    (out / "arrays.npz" / "mine.txt").write_text("keep")
    (out / "curves.csv").write_text("my curves")
    with pytest.raises(SystemExit) as e:
        study.main(ARGS + ["--out", str(out)])
    err = capsys.readouterr().err
    assert e.value.code == 2 and "'arrays.npz', 'curves.csv'" in err and "overwrite" in err
    assert (out / "arrays.npz" / "mine.txt").read_text() == "keep"
    assert (out / "curves.csv").read_text() == "my curves"


def test_quick_with_explicit_sizes_keeps_them_and_says_so(tmp_path, capsys, full_run):
    out = tmp_path / "o"
    assert study.main(ARGS + ["--seeds", "3", "--eval-seeds", "4", "--out", str(out)]) == 0
    err = capsys.readouterr().err
    assert "--quick with explicit --seeds, --eval-seeds: the explicit values win" in err
    # the bound, (3 x 8 + 4) agents x 8 x 150, beside the record's estimate where one exists
    assert any(ln.startswith("== estimate: ") and "at most 3.36e+04 agent-steps" in ln
               for ln in err.splitlines()), err
    s = json.loads((out / "summary.json").read_text())
    assert (s["sizes"]["seeds"], s["sizes"]["eval_seeds"]) == (3, 4)
    assert s["sizes"]["episodes"] == study.QUICK["episodes"]
    with np.load(out / "arrays.npz") as z:
        assert z["study_sarsa_returns"].shape[-2] == 3 and z["compare_sarsa_returns"].shape[0] == 4


def test_sizes_explicit_flags_win_over_quick_and_the_thesis():
    from jaxim import thesis
    from jaxim.study.cli import resolve_sizes

    parse = study.build_parser().parse_args
    sizes, notes = resolve_sizes(parse(["--scenario", "market"]), episodes=300, eval_seeds=20)
    assert (sizes["seeds"], sizes["episodes"], sizes["horizon"], sizes["eval_seeds"]) == (
        thesis.STUDY_SEEDS, 300, thesis.HORIZON, 20) and notes == []
    assert sizes["grid"] == thesis.study_grid()
    sizes, notes = resolve_sizes(parse(["--scenario", "market", "--quick", "--horizon", "7000",
                                        "--grid", "alpha=0.25"]), episodes=300, eval_seeds=20)
    assert sizes["horizon"] == 7000 and sizes["seeds"] == study.QUICK["seeds"]
    assert sizes["grid"]["alpha"] == [0.25]
    assert sizes["grid"]["gamma"] == study.QUICK["grid"]["gamma"]
    assert notes == [f"--quick: {study.cli.QUICK_TEXT}",
                     "--quick with explicit --horizon, --grid: the explicit values win"]


def test_force_on_a_foreign_folder_deletes_nothing(tmp_path):
    out = tmp_path / "mine"
    out.mkdir()
    (out / "thesis.tex").write_text("keep")
    (out / io.LOCK_NAME).write_text("{}")  # a stale lock does not make it a study folder
    with pytest.raises(SystemExit) as e:
        study.main(QUICK + ["--out", str(out), "--force"])
    assert e.value.code == 2
    assert sorted(os.listdir(out)) == sorted(["thesis.tex", io.LOCK_NAME])


def test_resume_after_a_kill_with_a_tampered_chunk(tmp_path, full_run, capsys):
    cut = str(tmp_path / "cut")
    with pytest.raises(_Killed):
        pipeline.run(study.build_parser().parse_args(ARGS + ["--out", cut]),
                     after_chunk=_kill_after(2))
    assert not os.path.exists(os.path.join(cut, io.LOCK_NAME))  # released on the way out
    files = _chunks(os.path.join(cut, "chunks"))
    assert len(files) == 2
    _forge(files[0])
    before = open(files[0], "rb").read()
    with pytest.raises(SystemExit) as e:  # --strict: stop, leave the file
        study.main(ARGS + ["--out", cut, "--resume", "--strict"])
    assert e.value.code == 1
    err = capsys.readouterr().err
    assert f"chunk {files[0]} does not verify" in err and "--strict stops here" in err
    assert open(files[0], "rb").read() == before
    assert study.main(ARGS + ["--out", cut, "--resume"]) == 0
    assert f"warning: chunk {files[0]} is not used: " in capsys.readouterr().err
    _assert_same_arrays(full_run, cut)


def _files_and_modes(out):
    found = {}
    for root, dirs, files in os.walk(out):
        for n in dirs + files:
            p = os.path.join(root, n)
            found[os.path.relpath(p, out)] = os.stat(p).st_mode & 0o777
    return found


@pytest.mark.slow
def test_every_file_a_study_writes_gets_the_umask_mode(tmp_path):
    out = tmp_path / "o"
    old = os.umask(0o027)
    try:
        assert io.umask() == 0o027
        assert study.main(["--scenario", "relocating", "--quick", "--methods", "sarsa",
                           "--out", str(out)]) == 0
    finally:
        os.umask(old)
    modes = _files_and_modes(out)
    names = set(modes)
    assert {"summary.json", "curves.csv", "arrays.npz", "layout.png", "comparison.png",
            "study_sarsa.png", "visits_sarsa.png", "policy_sarsa.png", "relocations.png",
            "chunks"} <= names
    assert any(n.startswith("chunks/chunk-") for n in names)
    for n, mode in modes.items():
        want = 0o750 if os.path.isdir(out / n) else 0o640
        assert mode == want, (n, oct(mode))


def _env():
    env = {k: v for k, v in os.environ.items() if k not in ("XLA_FLAGS", "JAX_NUM_CPU_DEVICES")}
    env["JAX_PLATFORMS"] = "cpu"
    env["PYTHONPATH"] = ROOT + os.pathsep + env.get("PYTHONPATH", "")
    return env


def _study_proc(args, slow=False):
    """The study CLI in a subprocess; ``slow``: through ``pipeline.run`` with a pause after
    every chunk, so that a test can act while it runs."""
    if slow:
        code = ("import sys, time; from jaxim import study; from jaxim.study import pipeline; "
                "pipeline.run(study.build_parser().parse_args(sys.argv[1:]), "
                "after_chunk=lambda n: time.sleep(1.5))")
        cmd = [sys.executable, "-c", code, *args]
    else:
        cmd = [sys.executable, "-m", "jaxim.study", *args]
    return subprocess.Popen(cmd, env=_env(), cwd=ROOT, stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True)


def _wait_for(pred, timeout=120):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if pred():
            return True
        time.sleep(0.05)
    return False


SLOW_ARGS = QUICK + ["--max-batch", "2"]


@pytest.mark.slow
def test_kill_9_then_resume_is_bit_identical_and_a_second_run_is_refused(tmp_path):
    full = str(tmp_path / "full")
    assert study.main(SLOW_ARGS + ["--out", full]) == 0
    cut = str(tmp_path / "cut")
    chunks = os.path.join(cut, "chunks")
    p = _study_proc(SLOW_ARGS + ["--out", cut], slow=True)
    try:
        assert _wait_for(lambda: os.path.isdir(chunks) and len(os.listdir(chunks)) >= 1)
        second = _study_proc(SLOW_ARGS + ["--out", cut, "--resume"])
        out2, _ = second.communicate(timeout=120)
        assert second.returncode == 2 and "is in use by another study" in out2, out2[-2000:]
        assert p.poll() is None, "the first run ended before the kill"
        os.kill(p.pid, signal.SIGKILL)
        p.wait(timeout=30)
    finally:
        if p.poll() is None:
            p.kill()
    assert not os.path.exists(os.path.join(cut, "summary.json"))
    assert os.path.exists(os.path.join(cut, io.LOCK_NAME))  # left behind by the killed run
    kept = {f: os.path.getmtime(os.path.join(chunks, f)) for f in os.listdir(chunks)
            if f.startswith("chunk-")}
    assert kept
    r = _study_proc(SLOW_ARGS + ["--out", cut, "--resume"])
    out, _ = r.communicate(timeout=300)
    assert r.returncode == 0, out[-3000:]
    assert "taking over the lock" in out
    for f, t in kept.items():
        assert os.path.getmtime(os.path.join(chunks, f)) == t
    _assert_same_arrays(full, cut)


# ----------------------------------------------------------------------------- help and errors
@pytest.mark.parametrize("module", ["study", "reproduce"])
def test_every_option_has_help_in_groups_with_examples(module, capsys):
    from jaxim.reproduce import cli as reproduce_cli

    parser = study.build_parser() if module == "study" else reproduce_cli.build_parser()
    undocumented = [a.option_strings for a in parser._actions
                    if a.option_strings and not (a.help or "").strip()]
    assert undocumented == []
    with pytest.raises(SystemExit):
        parser.parse_args(["--help"])
    text = capsys.readouterr().out
    groups = text.count(":\n  --")  # a group's title, then its first option
    assert "examples:\n" in text and groups >= (6 if module == "study" else 2), groups
    if module == "study":
        for flag in ("--num-processes N", "--process-id I", "--coordinator HOST:PORT"):
            assert flag in text
        assert study.cli.QUICK_TEXT.split(",")[0] in text


@pytest.mark.parametrize("argv", [["--scenario", "nope"], ["--scenario", "gridworld",
                                                            "--seeds", "x"], []])
def test_errors_are_two_lines_without_the_usage_block(argv, capsys):
    with pytest.raises(SystemExit) as e:
        study.main(argv)
    err = capsys.readouterr().err
    assert e.value.code == 2 and "usage:" not in err and len(err.strip().splitlines()) == 2, err
    assert err.startswith("python -m jaxim.study: error: ")


def test_quick_says_its_sizes_when_run(tmp_path, capsys, full_run):
    out = tmp_path / "o"
    assert study.main(ARGS + ["--out", str(out)]) == 0
    assert f"== --quick: {study.cli.QUICK_TEXT}" in capsys.readouterr().err


def test_the_report_goes_to_results_unless_told(monkeypatch):
    from jaxim.reproduce import cli as reproduce_cli

    assert reproduce_cli.build_parser().parse_args([]).out == os.path.join("results",
                                                                           "reproduction")
    assert reproduce_cli.build_parser().parse_args(["--out", "docs"]).out == "docs"
