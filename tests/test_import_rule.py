"""The import rule's laziness (docs/design.md §1.3): modules import at their top; an import
inside a function says why on its line or in the comment just above it (``# lazy: ...``, a
measured or structural reason), and the command lines start without what they do not need."""

import ast
import os
import pathlib
import subprocess
import sys

import pytest

ROOT = pathlib.Path(__file__).resolve().parent.parent
MARK = "# lazy:"

#: Modules whose function-level imports are not yet reviewed (being hardened elsewhere); each
#: is to leave this list once its imports moved up or say why they stay.
NOT_YET_REVIEWED = frozenset()


def function_level_imports(source: str) -> list[tuple[int, str]]:
    """``(line, text)`` of every import inside a function of ``source``: import statements
    and ``importlib.import_module`` / ``__import__`` calls."""
    lines, found = source.splitlines(), []

    def visit(node, inside):
        if inside and isinstance(node, (ast.Import, ast.ImportFrom)):
            found.append(node.lineno)
        if inside and isinstance(node, ast.Call):
            f = node.func
            if (f.attr if isinstance(f, ast.Attribute) else getattr(f, "id", None)) in (
                    "import_module", "__import__"):
                found.append(node.lineno)
        inner = inside or isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.Lambda))
        for child in ast.iter_child_nodes(node):
            visit(child, inner)

    visit(ast.parse(source), False)
    return [(n, lines[n - 1].strip()) for n in sorted(set(found))]


def says_why(source: str, line: int) -> bool:
    """Whether the import on ``line`` (1-based) has ``# lazy:`` on its line or in the block of
    comment lines right above it."""
    lines = source.splitlines()
    if MARK in lines[line - 1]:
        return True
    i = line - 2
    while i >= 0 and lines[i].strip().startswith("#"):
        if lines[i].strip().startswith(MARK):
            return True
        i -= 1
    return False


def unexplained(sources: dict) -> list[str]:
    return [f"{rel}:{n}: {text}" for rel, src in sorted(sources.items())
            for n, text in function_level_imports(src) if not says_why(src, n)]


def _sources() -> dict:
    return {p.relative_to(ROOT).as_posix(): p.read_text()
            for p in sorted((ROOT / "jaxim").rglob("*.py"))}


def test_every_function_level_import_says_why_it_is_lazy():
    sources = _sources()
    assert NOT_YET_REVIEWED <= set(sources), sorted(NOT_YET_REVIEWED - set(sources))
    problems = unexplained({k: v for k, v in sources.items() if k not in NOT_YET_REVIEWED})
    assert not problems, ("imports inside functions without a '# lazy: <measured reason>' "
                          "comment (docs/design.md §1.3):\n" + "\n".join(problems))


def test_the_checker_finds_an_import_without_its_reason():
    src = ("import os\n\n\ndef f():\n    import json\n\n    # lazy: measured, 1 s\n"
           "    import csv\n    x = 1  # lazy: not an import\n\n\nclass C:\n"
           "    def g(self):\n        return __import__('re')  # lazy: by name\n\n"
           "    def h(self):\n        import importlib\n        # an unrelated comment\n"
           "        return importlib.import_module('x')\n")
    assert [ln for ln, _ in function_level_imports(src)] == [5, 8, 14, 17, 19]
    assert unexplained({"m.py": src}) == ["m.py:5: import json", "m.py:17: import importlib",
                                          "m.py:19: return importlib.import_module('x')"]


PROBE = """
import contextlib, io, runpy, sys
sys.argv = {argv!r}
with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(io.StringIO()):
    try:
        runpy.run_module(sys.argv[0], run_name="__main__", alter_sys=True)
    except SystemExit as e:
        code = e.code
backend = False
if "jax" in sys.modules:
    from jax._src import xla_bridge
    backend = bool(xla_bridge._backends)
print(code, backend, *[m for m in ("jax", "matplotlib", "scipy.stats") if m in sys.modules])
"""


def _start(argv: list) -> tuple:
    out = subprocess.run([sys.executable, "-c", PROBE.format(argv=argv)], capture_output=True,
                         text=True, timeout=120, env={**os.environ, "PYTHONPATH": str(ROOT)},
                         cwd=ROOT)
    assert out.returncode == 0, out.stderr[-2000:]
    code, backend, *heavy = out.stdout.split()
    return code, backend, set(heavy)


def test_the_command_lines_start_without_what_they_do_not_need():
    """The parsers: the study's imports JAX (its method names) but starts no backend and draws
    nothing; the report's imports matplotlib (its figure module) but no JAX; neither pays for
    scipy.stats."""
    assert _start(["jaxim.study", "--help"]) == ("0", "False", {"jax"})
    assert _start(["jaxim.reproduce", "--help"]) == ("0", "False", {"matplotlib"})


@pytest.mark.slow
def test_the_value_checks_start_without_what_they_do_not_need():
    assert _start(["jaxim.study", "--scenario", "nope"]) == ("2", "False", {"jax"})
    assert _start(["jaxim.study", "--scenario", "market", "--episodes", "0"]) == (
        "2", "False", {"jax"})
    assert _start(["jaxim.reproduce", "--quick", "--study-seeds", "0"]) == (
        "2", "False", {"matplotlib"})


@pytest.mark.slow
def test_a_study_without_figures_never_imports_matplotlib(tmp_path):
    code, backend, heavy = _start(
        ["jaxim.study", "--scenario", "gridworld", "--quick", "--methods", "sarsa",
         "--episodes", "3", "--seeds", "1", "--eval-seeds", "1", "--grid",
         "epsilon=0.1;alpha=0.5;gamma=1", "--no-figures", "--quiet", "--out", str(tmp_path)])
    assert (code, backend) == ("0", "True") and "matplotlib" not in heavy
    assert (tmp_path / "summary.json").exists() and not list(tmp_path.glob("*.png"))
