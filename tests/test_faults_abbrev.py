"""Every command line of jaxim and of benchmarks/ refuses abbreviated flags: argparse's default
would take ``--epis 5`` as ``--episodes 5`` (and ``--world x`` as ``--worlds x``), so a typo runs
a different study than the one asked for, silently, and a flag added later changes what an old
command means."""

import argparse

import pytest

from benchmarks import ab, ablations, lane_width, processes, throughput
from jaxim import study
from jaxim.reproduce import cli as reproduce_cli


def _example_main(argv):
    """examples/ppo_intrinsic.py's command line (skipped without its flax and optax)."""
    pytest.importorskip("flax")
    pytest.importorskip("optax")
    from test_ppo_example import load

    return load().main(argv)


class Parsed(Exception):
    """Raised in place of running anything once a command line parsed."""


@pytest.fixture
def stop_after_parse(monkeypatch):
    original = argparse.ArgumentParser.parse_args

    def parse_then_stop(self, *args, **kwargs):
        ns = original(self, *args, **kwargs)
        raise Parsed(ns)

    monkeypatch.setattr(argparse.ArgumentParser, "parse_args", parse_then_stop)


@pytest.mark.parametrize("main, abbreviated, full", [
    (study.main, ["--scenario", "gridworld", "--epis", "5"],
     ["--scenario", "gridworld", "--episodes", "5"]),
    (study.main, ["--scenario", "market", "--met", "sarsa"],
     ["--scenario", "market", "--methods", "sarsa"]),
    (study.main, ["--scenario", "gridworld", "--no-fig"], ["--scenario", "gridworld", "--no-figures"]),
    (reproduce_cli.main, ["--sens", "5"], ["--sens-seeds", "5"]),
    (reproduce_cli.main, ["--use-study"], ["--use-study-results"]),
    (ab.main, ["a=.", "--worl", "market"], ["a=.", "--world", "market"]),
    (ablations.main, ["methods", "--world", "market"], ["methods", "--worlds", "market"]),
    (lane_width.main, ["--width", "32"], ["--widths", "32"]),
    (processes.main, ["--proc", "2"], ["--processes", "2"]),
    (throughput.main, ["--quic"], ["--quick"]),
    (_example_main, ["--see", "2"], ["--seeds", "2"]),
])
def test_an_abbreviated_flag_is_an_error_naming_it(main, abbreviated, full, stop_after_parse,
                                                   capsys):
    with pytest.raises(Parsed):  # the full spelling parses: the flag exists
        main(full)
    with pytest.raises(SystemExit) as e:
        main(abbreviated)
    assert e.value.code == 2
    flag = next(a for a, b in zip(abbreviated, full) if a != b)
    assert f"unrecognized arguments: {flag}" in capsys.readouterr().err
