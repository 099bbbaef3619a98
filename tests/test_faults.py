"""Nothing a user has is lost or silently wrong, the API half: every chunk fault,
save/load misuse, non-finite reward, oversized run and lock case below ends in the right result
or a clear error naming the problem. The CLI half is ``test_faults_cli.py``."""

import json
import os
import re
import socket
import subprocess
import sys
import time
import warnings

import numpy as np
import pytest

import jaxim
from jaxim import budget, distributed, io, results, study, sweep
from jaxim.study import pipeline

pytestmark = [pytest.mark.xdist_group("shared-programs"), pytest.mark.early(5)]

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
GRID = dict(epsilon=[0.1], alpha=[0.5, 1.0], gamma=[0.5], seeds=3, episodes=8, horizon=150,
            max_batch=3)  # 6 agents: two chunks of 3
QUICK = ["--scenario", "gridworld", "--quick", "--methods", "sarsa", "--no-figures"]


def _grid(cache=None, **kw):
    return sweep.run_grid(jaxim.make("gridworld"), "sarsa", cache_dir=cache, **{**GRID, **kw})


@pytest.fixture(scope="module")
def reference():
    return _grid()


def _same(a, b):
    for k in results.PER_EPISODE + results.PER_AGENT:
        x, y = getattr(a, k), getattr(b, k)
        assert (x is None) == (y is None), k
        if x is not None:
            np.testing.assert_array_equal(x, y, err_msg=k)


def _chunks(folder):
    return sorted(os.path.join(folder, f) for f in os.listdir(folder) if f.endswith(".npz"))


def _rewrite(path, change):
    """Rewrite a chunk with ``change(arrays, meta)`` applied and a fresh, valid record."""
    arrays, meta = io.read_arrays(path)
    change(arrays, meta)
    io.write_arrays(path, arrays, meta)


def _tamper(path):  # change one number, keep the old record: the checksum catches it
    with np.load(path) as z:
        d = {k: z[k] for k in z.files}
    d["returns"] = d["returns"].copy()
    d["returns"][0, 0] += 1
    with open(path, "wb") as f:
        np.savez(f, **d)


def _forge(path):  # impossible numbers with a correct checksum
    def change(a, m):
        a["returns"] = np.full_like(a["returns"], 1e6)
        a["terminal"] = np.full_like(a["terminal"], 99)
    _rewrite(path, change)


def _forger(name, value):
    """One impossible number, with a correct checksum."""
    def forge(path):
        def change(a, m):
            a[name] = a[name].copy()
            a[name][0, 0] = value
        _rewrite(path, change)
    return forge


def _truncate(path):
    size = os.path.getsize(path)
    with open(path, "r+b") as f:
        f.truncate(size // 2)


def _garbage(path):
    with open(path, "wb") as f:
        f.write(np.random.default_rng(0).bytes(3000))


def _empty(path):
    open(path, "wb").close()


def _drop_field(path):
    _rewrite(path, lambda a, m: a.pop("steps"))


def _drop_q(path):  # a valid Results file without Q tables where the call wants them
    def change(a, m):
        a.pop("q")
        m["has_q"] = False
    _rewrite(path, change)


def _drop_member(path):  # an array gone from the file, its record kept
    with np.load(path) as z:
        d = {k: z[k] for k in z.files if k != "steps"}
    with open(path, "wb") as f:
        np.savez(f, **d)


def _other_seeds(path):
    _rewrite(path, lambda a, m: a.__setitem__("param_seed", a["param_seed"] + 1))


def _no_record(path):  # an old-format chunk (plain savez of the Results)
    res = sweep.load_results(path)
    with open(path, "wb") as f:
        np.savez(f, **{k: getattr(res, k) for k in results.PER_EPISODE + results.PER_AGENT
                       if getattr(res, k) is not None})


def _swap(path, other):
    tmp = path + ".swap"
    os.replace(path, tmp)
    os.replace(other, path)
    os.replace(tmp, other)


FAULTS = {"tampered": (_tamper, "checksum does not match"),
          "forged": (_forge, "outside [1, horizon=150]|terminal indices|returns beyond"),
          "truncated": (_truncate, "it is truncated or damaged"),
          "garbage": (_garbage, "its bytes are no .npz archive"),
          "empty": (_empty, "it is empty"), "missing field": (_drop_field, "['steps']"),
          "missing member": (_drop_member, "arrays missing ['steps']"),
          "q dropped": (_drop_q, "Q tables missing against the config"),
          "other seeds": (_other_seeds, "other agents' seed"),
          "no record": (_no_record, "has no jaxim record"),
          "forged return": (_forger("returns", 1e6), "returns beyond what this world"),
          "forged terminal": (_forger("terminal", 99), "terminal indices outside [-1, 1)"),
          "forged steps": (_forger("steps", 0), "steps outside [1, horizon=150]"),
          "forged visits": (_forger("visits", 10**6), "visit counts do not add up"),
          "forged epsilon": (_forger("epsilon", 2.0), "epsilon outside [0, 1]"),
          "forged last visit": (_forger("last_visit", 99), "visit records out of range")}


@pytest.mark.slow
def test_a_chunk_of_another_world_is_not_used(tmp_path, reference):
    """Same agents, same config, same shapes (the relocating world is the first grid world
    with a moving target): only the fingerprint tells the chunks apart."""
    ours, theirs = str(tmp_path / "ours"), str(tmp_path / "theirs")
    _grid(ours)
    sweep.run_grid(jaxim.make("relocating"), "sarsa", cache_dir=theirs, **GRID)
    def agents(f):
        a = io.read_arrays(f)[0]
        return b"".join(a[k].tobytes() for k in sorted(a) if k.startswith("param_"))

    by_agents = {agents(f): f for f in _chunks(theirs)}
    for f in _chunks(ours):  # each of our chunks replaced by the other world's, same agents
        os.replace(by_agents[agents(f)], f)
    with pytest.warns(sweep.ChunkRejected, match="records fingerprint"):
        _same(_grid(ours), reference)


@pytest.mark.parametrize("fault", list(FAULTS) + ["swapped"])
def test_a_bad_chunk_is_named_set_aside_and_recomputed(fault, tmp_path, reference):
    cache = str(tmp_path / "chunks")
    _grid(cache)
    files = _chunks(cache)
    assert len(files) == 2
    if fault == "swapped":
        _swap(*files)
        needle = "records fingerprint"
    else:
        change, needle = FAULTS[fault]
        change(files[0])
    with pytest.warns(sweep.ChunkRejected) as record:
        again = _grid(cache)
    _same(again, reference)  # never used: the result is the right one
    msgs = [str(w.message) for w in record if issubclass(w.category, sweep.ChunkRejected)]
    assert any(files[0] in m for m in msgs), msgs
    import re
    assert any(re.search(needle if fault == "forged" else re.escape(needle), m) for m in msgs)
    assert os.path.exists(files[0] + ".rejected")  # kept for inspection, not deleted
    with warnings.catch_warnings():
        warnings.simplefilter("error", sweep.ChunkRejected)
        _same(_grid(cache), reference)  # the recomputed chunks verify


def test_strict_refuses_and_leaves_the_file(tmp_path):
    cache = str(tmp_path / "chunks")
    _grid(cache)
    path = _chunks(cache)[0]
    _tamper(path)
    before = open(path, "rb").read()
    with warnings.catch_warnings():
        warnings.simplefilter("error", sweep.ChunkRejected)
        with pytest.raises(sweep.ChunkRejected, match="checksum"):
            _grid(cache)
    assert open(path, "rb").read() == before


@pytest.mark.filterwarnings("error::jaxim.sweep.ChunkRejected")  # each call finds its own file
def test_a_chunk_cached_without_q_does_not_serve_a_call_with_q(tmp_path):
    cache = str(tmp_path / "chunks")
    without = _grid(cache, return_q=False)
    assert without.q is None
    with_q = _grid(cache, return_q=True)
    assert with_q.q is not None
    np.testing.assert_array_equal(with_q.q, _grid(return_q=True).q)
    np.testing.assert_array_equal(without.returns, with_q.returns)
    assert _grid(cache, return_q=False).q is None  # each call finds its own chunks


def test_save_results_refuses_what_it_cannot_round_trip(tmp_path, reference):
    with pytest.raises(TypeError, match=r"got a GridResult: save its \.results"):
        sweep.save_results(str(tmp_path / "g.npz"), reference)
    with pytest.raises(TypeError, match="got dict"):
        sweep.save_results(str(tmp_path / "d.npz"), {"returns": reference.returns})
    broken = reference.results.take(np.arange(2))
    broken.steps = None
    with pytest.raises(ValueError, match="Results.steps is None"):
        sweep.save_results(str(tmp_path / "b.npz"), broken)
    assert not os.listdir(tmp_path)


def test_load_results_round_trips_or_names_the_file(tmp_path, reference):
    for q in (True, False):
        res = reference.results.take(np.arange(6))
        if not q:
            res.q = None
        path = str(tmp_path / f"r{q}.npz")
        sweep.save_results(path, res)
        back = sweep.load_results(path)
        assert (back.q is None) == (not q)
        assert (back.useful_steps, back.lane_steps) == (res.useful_steps, res.lane_steps)
        for k in results.PER_EPISODE + ("visits", "last_visit"):
            np.testing.assert_array_equal(getattr(back, k), getattr(res, k))
    plain = str(tmp_path / "arrays.npz")
    np.savez(plain, returns=reference.returns)
    with pytest.raises(io.FileCheckError, match=f"{plain}: has no jaxim record"):
        sweep.load_results(plain)
    with pytest.raises(io.FileCheckError, match="does not exist"):
        sweep.load_results(str(tmp_path / "nope.npz"))
    path = str(tmp_path / "partial.npz")
    io.write_arrays(path, {"returns": reference.returns}, {"kind": "results"})
    with pytest.raises(io.FileCheckError, match=r"arrays \['intrinsic'"):
        sweep.load_results(path)


@pytest.mark.parametrize("kw, needle", [
    (dict(target_rewards={"T": float("nan")}), "target_rewards['T'] must be a finite number"),
    (dict(wall_reward=float("inf")), "wall_reward must be a finite number, got inf"),
    (dict(trap_reward=-float("inf")), "trap_reward must be a finite number, got -inf"),
    (dict(trap_reward="x"), "trap_reward must be a finite number, got 'x'"),
])
def test_non_finite_rewards_are_refused(kw, needle):
    with pytest.raises(ValueError) as e:
        jaxim.make("traps", **kw)
    assert needle in str(e.value)


def test_non_finite_fruit_reward_is_refused():
    with pytest.raises(ValueError, match=r"fruit_rewards\[1\] must be a finite number"):
        jaxim.make("market", fruit_rewards=(10.0, float("nan"), 100.0))


def test_a_run_too_big_for_memory_fails_fast(monkeypatch):
    monkeypatch.setattr(budget, "available_memory", lambda: 23 * 10**9)  # the machine
    t0 = time.monotonic()
    with pytest.raises(MemoryError) as e:
        sweep.run_grid(jaxim.make("market"), "sarsa", seeds=10**6)
    assert time.monotonic() - t0 < 10
    msg = str(e.value)
    # 10**6 agents x (100 episodes x 24 B + 800 states x 8 B + 800 x 10 x 4 B of Q) = 40.8 GB,
    # three copies while merging and one call of every agent (2 x 10**6 x 40.8 kB) = 204 GB
    assert "this run: 1,000,000 agents x 100 episodes would need about 204.0 GB" in msg
    assert "results 40.8 GB" in msg
    assert "23.0 GB is available" in msg and "fewer seeds" in msg and "max_batch" in msg


def test_memory_check_counts_results_and_working_set():
    env = jaxim.make("gridworld")  # 100 states x 9 actions
    cfg = jaxim.engine.Config(episodes=10, return_q=False)
    res, work = budget.need(env, cfg, 50, max_batch=20)
    assert res == 50 * (10 * 24 + 100 * 8)
    assert work == 2 * 20 * (10 * 24 + 100 * 8 + 100 * 9 * 4)
    budget.check(res, work, "x", available=3 * res + work)  # just fits
    with pytest.raises(MemoryError, match="x would need about"):
        budget.check(res, work, "x", available=3 * res + work - 1)


def test_large_runs_announce_their_agent_steps(capsys):
    env = jaxim.make("gridworld")
    budget.announce(env, jaxim.engine.Config(episodes=1000, horizon=5000), 2000)
    err = capsys.readouterr().err
    assert "2,000 agents in gridworld: at most 1e+10 agent-steps" in err and "cores" in err
    budget.announce(env, jaxim.engine.Config(episodes=10, horizon=100), 10)
    assert capsys.readouterr().err == ""


# ----------------------------------------------------------------------------- the lock
def test_lock_excludes_a_second_holder_and_names_the_first(tmp_path):
    folder = str(tmp_path / "out")
    with io.FolderLock(folder, command="first study"):
        holder = io.lock_holder(folder)
        assert holder["pid"] == os.getpid() and holder["host"] == socket.gethostname()
        mode = os.stat(os.path.join(folder, io.LOCK_NAME)).st_mode & 0o777
        assert mode == 0o666 & ~io.umask()
        with pytest.raises(io.FolderLocked, match=f"process {os.getpid()} on host .*first study"):
            io.FolderLock(folder).__enter__()
    assert io.lock_holder(folder) is None
    assert not os.path.exists(os.path.join(folder, io.LOCK_NAME))


def test_a_stale_lock_is_taken_over_saying_so(tmp_path, capsys):
    folder = tmp_path / "out"
    folder.mkdir()
    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()
    (folder / io.LOCK_NAME).write_text(json.dumps({"pid": dead.pid, "host": socket.gethostname(),
                                                   "since": "then", "command": "old"}))
    assert io.lock_holder(str(folder)) is None
    with io.FolderLock(str(folder)):
        pass
    assert f"taking over the lock on {str(folder)!r} left by process {dead.pid}" in \
        capsys.readouterr().err


def test_without_flock_the_pid_decides(tmp_path, monkeypatch, capsys):
    import errno
    import fcntl

    def no_flock(*a):
        raise OSError(errno.ENOLCK, "no locks on this disk")

    monkeypatch.setattr(fcntl, "flock", no_flock)
    folder = tmp_path / "out"
    with io.FolderLock(str(folder), command="first"):
        with pytest.raises(io.FolderLocked, match="remove .*jaxim.lock if that process is gone"):
            io.FolderLock(str(folder)).__enter__()
    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()
    (folder / io.LOCK_NAME).write_text(json.dumps({"pid": dead.pid, "host": socket.gethostname()}))
    with io.FolderLock(str(folder)):
        assert io.lock_holder(str(folder))["pid"] == os.getpid()
    assert f"left by process {dead.pid}" in capsys.readouterr().err
    (folder / io.LOCK_NAME).write_text(json.dumps({"pid": 1, "host": "elsewhere"}))
    with pytest.raises(io.FolderLocked, match="host elsewhere"):  # cannot tell: refuse
        io.FolderLock(str(folder)).__enter__()


def test_a_second_study_into_a_locked_folder_stops_at_once(tmp_path, capsys):
    out = str(tmp_path / "out")
    with io.FolderLock(out, command="another study"):
        t0 = time.monotonic()
        with pytest.raises(SystemExit) as e:
            study.main(QUICK + ["--out", out, "--force"])
        assert e.value.code == 2 and time.monotonic() - t0 < 5
        assert "is in use by another study" in capsys.readouterr().err
        # a lock taken between the check and the run: the run itself refuses
        args = study.build_parser().parse_args(QUICK + ["--out", out])
        with pytest.raises(io.FolderLocked, match="another study"):
            pipeline.run(args)
    assert os.listdir(out) == []  # the refused runs wrote nothing


def test_processes_with_different_arguments_are_named():
    a = {"scenario": "market", "seeds": 2, "out": "r"}
    b = {"scenario": "gridworld", "seeds": 2, "out": "r"}
    gathered = np.stack([distributed.argument_hashes(a), distributed.argument_hashes(b)])
    distributed.check_same_arguments(a, gathered=gathered[:1])
    with pytest.raises(ValueError, match=r"different arguments: --scenario \(processes \[1\]"):
        distributed.check_same_arguments(a, gathered=gathered)
    with pytest.raises(ValueError, match="this one has --scenario 'gridworld'"):
        distributed.check_same_arguments(b, gathered=gathered)
    other = np.stack([distributed.argument_hashes(a), distributed.argument_hashes({"x": 1})])
    with pytest.raises(ValueError, match="different versions"):
        distributed.check_same_arguments(a, gathered=other)


def test_cluster_detection():
    assert distributed.detected_cluster({}) is None
    assert distributed.detected_cluster({"OMPI_MCA_orte_hnp_uri": "x"}) == "Open MPI"
    assert distributed.detected_cluster({"SLURM_JOB_ID": "1"}) is None  # not a full step


@pytest.mark.parametrize("mask", [0o022, 0o027, 0o002])
def test_written_files_get_the_umask_mode(tmp_path, mask, reference):
    old = os.umask(mask)
    try:
        assert io.umask() == mask
        io.atomic_text(str(tmp_path / "a.txt"), "x")
        sweep.save_results(str(tmp_path / "r.npz"), reference.results)
        with io.FolderLock(str(tmp_path / "locked")):
            lock_mode = os.stat(tmp_path / "locked" / io.LOCK_NAME).st_mode & 0o777
    finally:
        os.umask(old)
    for name in ("a.txt", "r.npz"):
        assert os.stat(tmp_path / name).st_mode & 0o777 == 0o666 & ~mask, name
    assert lock_mode == 0o666 & ~mask


def test_engine_learn_checks_memory_before_compiling(monkeypatch):
    monkeypatch.setattr(budget, "available_memory", lambda: 23 * 10**9)
    params = jaxim.engine.make_params(10**6, seed=np.arange(10**6) % 2**32)
    t0 = time.monotonic()
    with pytest.raises(MemoryError, match=r"this learn call: 1,000,000 agents x 100 episodes "
                                          r"would need about 204\.0 GB.*23\.0 GB is available"):
        jaxim.engine.learn(jaxim.make("market"), jaxim.engine.Config(), params)
    assert time.monotonic() - t0 < 10


@pytest.mark.parametrize("seed", [-1, 2**32, 1.5, True, "3"])
def test_a_bad_base_seed_is_named_before_any_work(seed):
    with pytest.raises(ValueError, match=r"base seed must be an integer in \[0, 2\*\*32 - 1\], "
                                         rf"got {re.escape(repr(seed))}"):
        sweep.run_grid(jaxim.make("gridworld"), "sarsa", seeds=2, episodes=2, seed=seed)


def test_make_params_names_the_bad_value_as_a_plain_number():
    with pytest.raises(ValueError, match=r"alpha must be in \[0, 1\], got 1\.5$"):
        jaxim.engine.make_params(3, alpha=[0.5, 1.5, 0.2])
    with pytest.raises(ValueError, match=r"beta must be finite, got inf$"):
        jaxim.engine.make_params(2, beta=[0.1, float("inf")])
    with pytest.raises(ValueError, match=r"seed must be integers in \[0, 2\*\*32\), got -4$"):
        jaxim.engine.make_params(3, seed=[1, -4, 2])
