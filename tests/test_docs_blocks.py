"""Every code block of README.md and docs/*.md runs as a reader would paste it: each ```python
block on its own (a fresh namespace, in a scratch folder), and a file's blocks one after the
other in one namespace (a later block must not be broken by an earlier one's names). A shell
block's commands are checked without running them: a jaxim command line is parsed and checked
by the tool's own parser, an extra that ``pip install`` names exists, a file a command runs is
there. docs/api.md's blocks each run on their own in tests/test_docs.py; here they run in
order. An untagged block is a picture or a command; a picture is listed in PICTURES."""

from __future__ import annotations

import re
import shlex
from pathlib import Path

import pytest

pytestmark = [pytest.mark.xdist_group("shared-programs")]

ROOT = Path(__file__).resolve().parent.parent
FILES = [ROOT / "README.md"] + sorted((ROOT / "docs").glob("*.md"))
FENCE = re.compile(r"^```(\w*)\n(.*?)^```", re.S | re.M)
#: Untagged blocks that are pictures, not commands: (file, their first line).
PICTURES = {("README.md", "gridworld  (Fig 3.1)  T0 = +10 [19]           two-goals (scenario 1)  "
                          "T0 = +100 [19], T1 = +10 [4]"),
            ("design.md", "jaxim/"),
            ("design.md", "layout text ──> envs ──────────────┐             thesis, stats, io, "
                          "devices, rng,"),
            ("design.md", "first grid world (Fig 3.1), also scenario 3        two goals "
                          "(scenario 1, Fig 3.4)"),
            ("design.md", "traps (scenario 2, Fig 3.6)                        the market "
                          "(scenario 4, Fig 3.20)")}


def _blocks(path: Path):
    text = path.read_text()
    for m in FENCE.finditer(text):
        yield m.group(1), m.group(2), text.count("\n", 0, m.start()) + 2


def python_blocks(skip_api=True):
    found = []
    for path in FILES:
        if skip_api and path.name == "api.md":
            continue
        for lang, code, line in (b for b in _blocks(path) if b[0] == "python"):
            found.append(pytest.param(path, code, line, id=f"{path.name}:{line}",
                                      marks=pytest.mark.slow))  # each compiles its loops
    return found


def shell_blocks():
    found = []
    for path in FILES:
        for lang, code, line in _blocks(path):
            first = code.split("\n", 1)[0].rstrip()
            if lang in ("bash", "sh", "shell") or (lang == "" and
                                                   (path.name, first) not in PICTURES):
                found.append(pytest.param(path, code, line, id=f"{path.name}:{line}"))
    return found


def _skip_for(code):
    for needle, module in (("jaxim.gymnax", "gymnax"), ("to_dataframe", "pandas"),
                           ("to_xarray", "xarray"), ("jaxim.gym.", "gymnasium")):
        if needle in code:
            pytest.importorskip(module)


@pytest.fixture
def scratch(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)  # a block may write files (res.save("cpm.npz"))
    return tmp_path


def _run(path, code, line, namespace):
    exec(compile("\n" * (line - 1) + code, str(path), "exec"), namespace)


@pytest.mark.parametrize("path,code,line", python_blocks())
def test_a_python_block_runs_on_its_own(path, code, line, scratch, capsys):
    _skip_for(code)
    _run(path, code, line, {"__name__": "__docs__"})


@pytest.mark.slow
@pytest.mark.parametrize("name", [p.name for p in FILES
                                  if any(b[0] == "python" for b in _blocks(p))])
def test_a_files_python_blocks_run_in_order_in_one_namespace(name, scratch, capsys):
    from jaxim import engine
    from jaxim.engine import rules

    path = next(p for p in FILES if p.name == name)
    blocks = [b for b in _blocks(path) if b[0] == "python"]
    for _, code, _ in blocks:
        _skip_for(code)
    methods, intrinsics = dict(engine.METHODS), dict(rules.INTRINSIC_RULES)
    namespace = {"__name__": "__docs__"}
    try:
        for _, code, line in blocks:
            _run(path, code, line, namespace)
    finally:  # a block that registers a method leaves no trace for later tests
        engine.METHODS.clear()
        engine.METHODS.update(methods)
        rules.INTRINSIC_RULES.clear()
        rules.INTRINSIC_RULES.update(intrinsics)


def _extras() -> set:
    import tomllib

    return set(tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
               ["optional-dependencies"])


def _check_command(words: list, where: str) -> None:
    """One shell command of a doc, checked without running it."""
    if words[:3] == ["python", "-m", "jaxim.study"]:
        from jaxim.study.args import build_parser
        from jaxim.study.cli import check_args
        from jaxim.study.replay import config_argv

        parser = build_parser()
        args = parser.parse_args(config_argv(parser, words[3:]))
        args.out = args.out or "results/x"
        check_args(args)
    elif words[:3] == ["python", "-m", "jaxim.reproduce"]:
        from jaxim.reproduce.cli import build_parser
        from jaxim.reproduce.sizes import sizes_from_args

        sizes_from_args(build_parser().parse_args(words[3:]))
    elif words[:3] == ["python", "-m", "pytest"] or words[:2] == ["jupyter", "execute"]:
        paths = words[3:] if words[0] == "python" else words[2:]
        assert all((ROOT / w).exists() for w in paths if not w.startswith("-")), where
    elif words[:1] == ["python"] and words[1].endswith(".py"):
        script = (ROOT / words[1]).read_text()
        assert (ROOT / words[1]).is_file(), where
        for w in words[2:]:
            if w.startswith("--"):
                assert f'"{w.split("=")[0]}"' in script, f"{where}: {words[1]} has no {w}"
    elif words[:3] == ["python", "-m", "venv"] or words[:2] == [".", ".venv/bin/activate"]:
        pass  # the virtual environment, made and entered
    elif words[:3] == ["pip", "install", "-e"]:
        extras = re.fullmatch(r"\.(?:\[(.*)\])?", words[3]).group(1) or ""
        assert set(filter(None, extras.split(","))) <= _extras(), where
    elif words[:1] == ["mutmut"]:
        assert "mutation" in _extras() and "[mutmut]" in (ROOT / "setup.cfg").read_text(), where
    else:
        raise AssertionError(f"{where}: no check for the command {' '.join(words)!r}; add one")


@pytest.mark.parametrize("path,code,line", shell_blocks())
def test_a_shell_blocks_commands_are_ones_the_tools_accept(path, code, line, scratch):
    for k, raw in enumerate(code.splitlines()):
        for text in raw.split(" #")[0].split("&&"):
            text = text.strip().rstrip("&").strip()
            if text:
                _check_command(shlex.split(text), f"{path.name} line {line + k}")


def test_run_grid_given_a_gymnax_env_names_it_readably():
    """The README's gymnax block names its environment ``genv``; pasted before a block that
    runs ``run_grid(env, ...)``, an ``env`` reassigned to a gymnax one is named in the error."""
    pytest.importorskip("gymnax")
    import jaxim.gymnax
    from jaxim.sweep import run_grid

    genv, _ = jaxim.gymnax.make("market")
    assert repr(genv) == ("GridEnv('market', 800 states, 10 actions, horizon 5000, "
                          "observation='index')")
    with pytest.raises(TypeError, match=r"GridEnv\('market'"):
        run_grid(genv, "sarsa")


#: Docs whose numbers would be copied by hand (design.md quotes measurements with the command
#: that measures each; reproduction.md is generated).
PROSE = ("README.md", "api.md", "ppo.md", "mutation.md")
STALE = re.compile(r"\b\d+(?:\.\d+)?\s?(?:s|ms|sec|seconds|min|minutes|h|hours)\b(?![-\w])"
                   r"|\b\d[\d,]*\s+tests\b", re.I)


def test_readme_and_docs_copy_no_timing_or_count_by_hand():
    """Timings and test counts go stale the day after they are copied: the README and the
    docs link benchmarks/RESULTS.md, or name the command, instead (code blocks aside)."""
    found = []
    for path in FILES:
        if path.name not in PROSE:
            continue
        text = FENCE.sub("", path.read_text())
        text = re.sub(r"`[^`]*`", "", text)  # options and values in code spans
        found += [f"{path.name}: {m.group(0)!r}" for m in STALE.finditer(text)]
    assert not found, found
