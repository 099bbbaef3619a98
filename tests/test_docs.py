"""Every ```python block of docs/api.md runs, each in a fresh namespace, so the reference stays
true as the code changes."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

pytestmark = [pytest.mark.xdist_group("shared-programs"), pytest.mark.early(4)]

DOC = Path(__file__).resolve().parent.parent / "docs" / "api.md"
BLOCK = re.compile(r"^```python\n(.*?)^```", re.S | re.M)


def blocks():
    text = DOC.read_text()
    found = []
    for m in BLOCK.finditer(text):
        line = text.count("\n", 0, m.start()) + 2  # first code line, 1-based
        heading = [h for h in re.findall(r"^## (.*)$", text[:m.start()], re.M)][-1:]
        found.append(pytest.param(m.group(1), line,
                                  id=f"line{line}-{heading[0].split(':')[0] if heading else ''}",
                                  marks=pytest.mark.slow if found else ()))  # first one fast
    return found


def test_doc_has_examples():
    assert len(blocks()) >= 7


@pytest.fixture
def registries():
    """An example that registers a method or an intrinsic reward leaves no trace for the tests
    that run after it (they iterate over every registered method)."""
    from jaxim import engine
    from jaxim.engine import rules

    methods, intrinsics = dict(engine.METHODS), dict(rules.INTRINSIC_RULES)
    yield
    engine.METHODS.clear()
    engine.METHODS.update(methods)
    rules.INTRINSIC_RULES.clear()
    rules.INTRINSIC_RULES.update(intrinsics)


@pytest.mark.parametrize("code,line", blocks())
def test_doc_example_runs(code, line, capsys, registries):
    if "jaxim.gym." in code or "jaxim.gym import" in code:
        pytest.importorskip("gymnasium")
    if "jaxim.gymnax" in code:
        pytest.importorskip("gymnax")
    if "to_dataframe" in code:
        pytest.importorskip("pandas")
    if "to_xarray" in code:
        pytest.importorskip("xarray")
    # Compile against the doc's own line numbers so a failure points into docs/api.md.
    compiled = compile("\n" * (line - 1) + code, str(DOC), "exec")
    exec(compiled, {"__name__": "__docs__"})


def _try_nodes(code):
    import ast

    return [n for n in ast.walk(ast.parse(code)) if isinstance(n, ast.Try)]


def test_examples_that_expect_an_error_assert_it():
    """A ``try: ... except E: print(err)`` example passes when nothing raises; every ``try`` in
    the doc must fail when the error does not come (an ``else: raise``) and check what it says
    (an ``assert`` in the handler)."""
    import ast

    tries = [(line, t) for code, line in (b.values for b in blocks()) for t in _try_nodes(code)]
    assert tries, "the doc shows no error examples any more; drop this test"
    for line, t in tries:
        where = f"docs/api.md line {line + t.lineno - 1}"
        assert any(isinstance(n, ast.Raise) for n in t.orelse), f"{where}: no else: raise"
        for h in t.handlers:
            assert any(isinstance(n, ast.Assert) for n in ast.walk(h)), f"{where}: no assert"


def test_the_error_check_catches_the_old_pattern():
    import ast

    (t,) = _try_nodes("try:\n    f()\nexcept ValueError as err:\n    print(err)\n")
    assert not any(isinstance(n, ast.Raise) for n in t.orelse)
