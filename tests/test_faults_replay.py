"""``--config`` replays only what it may, checked like the command line; Ctrl-C is one line and
exit 130; a distributed start that cannot work (a doubled --process-id, a lone process 0, a
process count that differs, a port in use) ends in a Python error naming the process and the
fix, within the timeout, before JAX's runtime could abort."""

import json
import socket
import threading
import time

import pytest

from jaxim import distributed, study
from jaxim.study import pipeline
from test_faults import QUICK
from test_faults_links import repo_unchanged, victim  # noqa: F401  (fixtures)

pytestmark = pytest.mark.usefixtures("repo_unchanged")

FAST = QUICK + ["--max-batch", "3"]


@pytest.fixture(scope="module")
def recorded(tmp_path_factory):
    """A finished quick study's summary.json, to tamper with."""
    out = tmp_path_factory.mktemp("rec") / "res"
    assert study.main(FAST + ["--out", str(out), "--quiet"]) == 0
    return json.loads((out / "summary.json").read_text())


def _config(tmp_path, summary, **changes):
    s = json.loads(json.dumps(summary))
    s["arguments"].update(changes)
    path = tmp_path / "summary.json"
    path.write_text(json.dumps(s))
    return str(path)


def _fails(argv, capsys):
    with pytest.raises(SystemExit) as e:
        study.main(argv)
    err = capsys.readouterr().err
    assert "Traceback" not in err and len(err.strip().splitlines()) <= 2, err
    return e.value.code, err


@pytest.mark.parametrize("changes, needle", [
    ({"seeds": -5}, "records --seeds -5: expected a positive integer"),
    ({"episodes": 0}, "records --episodes 0: expected a positive integer"),
    ({"grid": {"epsilon": [5]}}, "--grid epsilon value 5.0 is outside [0, 1]"),
    ({"select": "bogus"}, "records --select 'bogus': select 'bogus' is not one of"),
    ({"beta": 1e39}, "records --beta 1e+39: expected a number within +-3.4e38"),
    ({"seed": 2**32 - 1}, "records --seed 4294967295"),
    ({"no_figures": "yes"}, "no_figures 'yes' is not true or false"),
    ({"methods": "sarsa"}, "methods 'sarsa' is not a list of method names"),
    ({"colour": "red"}, "records unknown arguments ['colour']"),
])
def test_a_replayed_value_is_checked_like_a_typed_one(changes, needle, recorded, tmp_path,
                                                      capsys, monkeypatch):
    monkeypatch.setattr(pipeline, "run", lambda *a, **k: pytest.fail("the study ran"))
    code, err = _fails(["--config", _config(tmp_path, recorded, **changes),
                        "--out", str(tmp_path / "o")], capsys)
    assert code == 2 and needle in err, err


def test_process_and_network_settings_are_never_replayed(recorded, tmp_path, monkeypatch):
    seen = {}
    monkeypatch.setattr(pipeline, "run", lambda args, **k: seen.update(vars(args)))
    path = _config(tmp_path, recorded, coordinator="evil.example:1", num_processes=2,
                   process_id=1, out="/somewhere/else", force=True)
    assert study.main(["--config", path, "--out", str(tmp_path / "o")]) == 0
    assert seen["coordinator"] is None and seen["num_processes"] is None
    assert seen["process_id"] is None and not seen["force"]
    assert seen["out"] == str(tmp_path / "o")
    assert seen["seeds"] == recorded["arguments"]["seeds"]  # the rest is replayed


def test_a_recorded_layout_is_read_only_when_the_command_line_names_it(recorded, tmp_path,
                                                                        capsys, victim):  # noqa: F811
    path = _config(tmp_path, recorded, layout=str(victim), scenario=None)
    code, err = _fails(["--config", path, "--out", str(tmp_path / "o")], capsys)
    assert code == 2 and "a layout file is read only when the command line names it" in err
    assert "another user's file" not in err  # nothing of it echoed


@pytest.mark.parametrize("text, needle", [
    ('{"arguments": {"c": NaN}}', "NaN is not JSON"),
    ('{"arguments": [1]}', "records its arguments as something other than an object"),
    ("\xff\xfe", "is not UTF-8 text"),
])
def test_a_config_that_is_no_strict_summary_is_refused(text, needle, tmp_path, capsys):
    path = tmp_path / "s.json"
    path.write_bytes(text.encode("latin-1"))
    code, err = _fails(["--config", str(path), "--out", str(tmp_path / "o")], capsys)
    assert code == 2 and needle in err, err


def test_ctrl_c_is_one_line_and_exit_130(tmp_path, capsys, monkeypatch):
    def interrupted(*a, **k):
        raise KeyboardInterrupt

    monkeypatch.setattr(pipeline, "run", interrupted)
    with pytest.raises(SystemExit) as e:
        study.main(FAST + ["--out", str(tmp_path / "o")])
    assert e.value.code == 130
    assert capsys.readouterr().err == "python -m jaxim.study: stopped; --resume continues\n"


def test_an_unforeseen_error_is_one_line(tmp_path, capsys, monkeypatch):
    def broken(*a, **k):
        raise KeyError("deep inside")

    monkeypatch.setattr(pipeline, "run", broken)
    code, err = _fails(FAST + ["--out", str(tmp_path / "o")], capsys)
    assert code == 1 and "KeyError: 'deep inside' (unexpected; JAXIM_TRACEBACK=1" in err


# ----------------------------------------------------------------------------- the roll call
def _port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _together(calls, timeout_s):
    """Run ``roll_call(addr, n, id)`` for each ``(n, id)`` in threads; their errors by index."""
    addr = f"127.0.0.1:{_port()}"
    errors = {}

    def one(i, n, pid):
        try:
            distributed.roll_call(addr, n, pid, timeout_s)
        except RuntimeError as e:
            errors[i] = str(e)

    threads = [threading.Thread(target=one, args=(i, n, pid)) for i, (n, pid) in
               enumerate(calls)]
    for i, t in enumerate(threads):
        t.start()
        if i == 0:
            time.sleep(0.3)  # process 0 first, as a user would start it
    for t in threads:
        t.join(timeout_s + 10)
    assert not any(t.is_alive() for t in threads), "a roll call hung"
    return errors


def test_a_full_roll_call_passes():
    assert _together([(3, 0), (3, 2), (3, 1)], 10) == {}


def test_a_doubled_process_id_is_named_on_every_process():
    errors = _together([(3, 0), (3, 1), (3, 1)], 10)
    assert set(errors) == {0, 1, 2}
    for e in errors.values():
        assert "two processes were given --process-id 1" in e and "own --process-id" in e


def test_a_lone_process_0_gives_up_within_its_timeout():
    t0 = time.monotonic()
    errors = _together([(2, 0)], 2)
    assert time.monotonic() - t0 < 6
    assert "process 0 waited in vain for processes [1] of 2" in errors[0]


def test_a_different_process_count_is_named():
    errors = _together([(2, 0), (3, 1)], 10)
    assert "given --num-processes 3, process 0 2" in errors[1]


def test_a_port_in_use_is_named():
    with socket.socket() as s:
        s.bind(("", 0))
        s.listen(1)
        port = s.getsockname()[1]
        with pytest.raises(RuntimeError, match=f"process 0 cannot listen on port {port}"):
            distributed.roll_call(f"127.0.0.1:{port}", 2, 0, 2)
