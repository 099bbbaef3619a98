"""Every ```python block of docs/api.md runs, each in a fresh namespace, so the reference stays
true as the code changes."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

DOC = Path(__file__).resolve().parent.parent / "docs" / "api.md"
BLOCK = re.compile(r"^```python\n(.*?)^```", re.S | re.M)


def blocks():
    text = DOC.read_text()
    found = []
    for m in BLOCK.finditer(text):
        line = text.count("\n", 0, m.start()) + 2  # first code line, 1-based
        heading = [h for h in re.findall(r"^## (.*)$", text[:m.start()], re.M)][-1:]
        found.append(pytest.param(m.group(1), line,
                                  id=f"line{line}-{heading[0].split(':')[0] if heading else ''}"))
    return found


def test_doc_has_examples():
    assert len(blocks()) >= 7


@pytest.mark.parametrize("code,line", blocks())
def test_doc_example_runs(code, line, capsys):
    if "jaxim.gym" in code:
        pytest.importorskip("gymnasium")
    # Compile against the doc's own line numbers so a failure points into docs/api.md.
    compiled = compile("\n" * (line - 1) + code, str(DOC), "exec")
    exec(compiled, {"__name__": "__docs__"})
