"""docs/design.md is the design the repository cites, and it holds.

* Every ``docs/design.md §N`` cited in jaxim/, docs/, README.md, benchmarks/, tests/ and
  notebooks/ names a section that exists in docs/design.md (both ends of a range, ``§3.5-3.6``).
* Nothing there cites the old design guide (the upper-case file) or a path under ``shared/``: a user who
  clones jaxim has neither.
* The import rule of docs/design.md §1.3: every import in jaxim/ goes to a layer that the
  importer's row of the section's table allows, and no private name crosses modules.
* docs/design.md §1.4, where a new thing goes, names only what exists: every backticked dotted
  name resolves in jaxim, every backticked ``jaxim/...`` path is a file or folder.

Plain text and ``ast``, but for the §1.4 check, which imports the names it resolves.
"""

from __future__ import annotations

import ast
import re
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
DOC = ROOT / "docs" / "design.md"
SCANNED = ("jaxim", "docs", "README.md", "benchmarks", "tests", "notebooks")
TEXT_SUFFIXES = {".py", ".md", ".ipynb", ".txt", ".rst", ".toml", ".cfg", ".ini", ".json",
                 ".yaml", ".yml", ".csv"}
# This file spells out the patterns it hunts for (in the synthetic cases below).
SELF = Path(__file__).resolve()

HEADING = re.compile(r"^#{2,4}[ \t]+(\d+(?:\.\d+)*)\.?[ \t]+\S", re.M)
_NUM = r"\d+(?:\.\d+)*"
# "design.md" then, optionally, the closing of a Markdown link ("`](docs/design.md)"), then "§N",
# then more "§M" joined by a range dash or a comma: "§3.5-3.6", "§2-§3", "§3, §4".
CITATION = re.compile(
    r"design\.md[`'\"\]*)]*(?:\([^)\n]*\))?\s*§\s*(?P<first>" + _NUM + r")"
    r"(?P<more>(?:\s*(?:[-–]|,\s*(?=§))\s*§?\s*" + _NUM + r")*)")
OLD_GUIDE = re.compile(r"DESIGN\.md")  # case-sensitive: the repository's file is docs/design.md
SHARED_PATH = re.compile(r"(?:^|[\s`'\"(\[=])/?(?:[\w.-]+/)*shared/[\w.-]")


def sections(text: str) -> set[str]:
    """Section numbers of a design doc's headings (``## 3. ...``, ``### 3.1 ...``)."""
    return set(HEADING.findall(text))


def citations(text: str) -> list[tuple[int, str, list[str]]]:
    """``(line, cited text, [section numbers])`` for every design-doc citation in ``text``."""
    out = []
    for m in CITATION.finditer(text):
        numbers = [m.group("first")] + re.findall(_NUM, m.group("more"))
        out.append((text.count("\n", 0, m.start()) + 1, m.group(0), numbers))
    return out


def missing_citations(text: str, known: set[str]) -> list[tuple[int, str]]:
    """``(line, section)`` for every cited section of ``text`` that is not in ``known``."""
    return [(line, n) for line, _, numbers in citations(text) for n in numbers if n not in known]


def outside_references(text: str) -> list[str]:
    """References to the old design guide or to a path under shared/."""
    found = []
    for pattern in (OLD_GUIDE, SHARED_PATH):
        for m in pattern.finditer(text):
            line = text.count("\n", 0, m.start()) + 1
            found.append(f"line {line}: {m.group(0).strip()!r}")
    return found


def scanned_files() -> list[Path]:
    files = []
    for name in SCANNED:
        path = ROOT / name
        candidates = [path] if path.is_file() else sorted(path.rglob("*"))
        for f in candidates:
            if (f.is_file() and f.suffix in TEXT_SUFFIXES and f.resolve() != SELF
                    and not any(part.startswith(".") or part == "__pycache__"
                                for part in f.relative_to(ROOT).parts)):
                files.append(f)
    return files


def read(path: Path) -> str:
    return path.read_text(encoding="utf-8", errors="replace")


# ----------------------------------------------------------------------------- the doc itself
def test_design_doc_has_the_sections_the_repository_relies_on():
    have = sections(read(DOC))
    # §1-§5, and §3.1-§3.9 whose numbers the code cites (docs/design.md's own introduction).
    wanted = {"1", "2", "3", "4", "5"} | {f"3.{i}" for i in range(1, 10)}
    assert wanted <= have, sorted(wanted - have)
    # every subsection sits under an existing parent, and no number is used twice
    for n in have:
        assert "." not in n or n.rsplit(".", 1)[0] in have, n
    numbers = HEADING.findall(read(DOC))
    assert len(numbers) == len(set(numbers)), [n for n in numbers if numbers.count(n) > 1]


# ----------------------------------------------------------------------------- the checker works
def test_citation_checker_finds_a_missing_section():
    known = {"1", "3", "3.1", "3.5", "3.6"}
    good = ("see docs/design.md §3.1; [`docs/design.md`](docs/design.md) §3 and\n"
            "(docs/design.md §3.5-3.6), ``docs/design.md`` §1, design.md §3.1's reading")
    assert missing_citations(good, known) == []
    assert [c[2] for c in citations(good)] == [["3.1"], ["3"], ["3.5", "3.6"], ["1"], ["3.1"]]
    # a missing section is found, on its line; a thesis-style "§2-§9" alone is no citation
    bad = "ties (docs/design.md §3.1)\nthe schedule, docs/design.md §3.7, and §2-§9 of it"
    assert missing_citations(bad, known) == [(2, "3.7")]
    # both ends of a range, and every member of a list, must exist
    assert missing_citations("docs/design.md §3.5-3.9 and docs/design.md §1, §4", known) == [
        (1, "3.9"), (1, "4")]


def test_outside_reference_checker():
    old = "DESIGN" + ".md"  # spelled apart so a grep for citations does not find this test
    assert outside_references(f"as /{'shared'}/{old} §3 says") != []
    assert len(outside_references(f"{old} §4\nsee `{'shared'}/thesis.txt`")) == 2
    assert outside_references("docs/design.md §4 on a shared disk, 2 shared cores") == []


# ----------------------------------------------------------------------------- the repository
def test_every_citation_names_a_section_of_docs_design_md():
    known = sections(read(DOC))
    problems, count = [], 0
    for f in scanned_files():
        text = read(f)
        count += len(citations(text))
        problems += [f"{f.relative_to(ROOT)}:{line} cites docs/design.md §{n}, which has no "
                     "such section" for line, n in missing_citations(text, known)]
    assert not problems, "\n".join(problems)
    # the scan does see the repository's citations (a broken pattern would find none)
    assert count >= 20, count
    assert citations(read(ROOT / "README.md"))


def test_nothing_cites_a_design_guide_outside_the_repository():
    problems = []
    for f in scanned_files():
        problems += [f"{f.relative_to(ROOT)}: {p}" for p in outside_references(read(f))]
    assert not problems, "\n".join(problems)


# ----------------------------------------------------------------------------- the import rule
def layer_table(text: str) -> tuple[dict, dict]:
    """From docs/design.md §1.3: ``{module: layer}`` and ``{layer: allowed layers}``."""
    part = text[text.index("### 1.3"):text.index("### 1.4")]
    layer_of, allowed = {}, {}
    for row in re.findall(r"^\|\s*(\d+)\s*\|([^|]*)\|([^|]*)\|", part, re.M):
        layer = int(row[0])
        for name in re.findall(r"`(\w+)`", row[1]):
            layer_of[name] = layer
        rule = row[2].strip()
        span = re.match(r"layers? (\d+)(?:-(\d+))?", rule)
        if rule.startswith("nothing"):
            allowed[layer] = set()
        elif span:
            lo, hi = int(span.group(1)), int(span.group(2) or span.group(1))
            allowed[layer] = set(range(lo, hi + 1))
        else:
            raise AssertionError(f"§1.3 row {layer}: cannot read {rule!r}")
    return layer_of, allowed


def imports_in(source: str, rel: str) -> list[tuple[int, str, str]]:
    """``(line, imported jaxim module, name)`` for every import of jaxim in ``source``, the text
    of the module at ``rel`` (e.g. ``"jaxim/study/outputs.py"``); ``name`` is the imported name
    of ``from X import name``, else ''."""
    parts = rel.removesuffix(".py").split("/")
    package = parts[:-1]  # a module's package; for __init__.py the package itself
    out = []
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Import):
            out += [(node.lineno, a.name, "") for a in node.names
                    if a.name.split(".")[0] == "jaxim"]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package[:len(package) - node.level + 1]
                target = ".".join(base + ([node.module] if node.module else []))
            else:
                target = node.module or ""
            if target.split(".")[0] == "jaxim":
                out += [(node.lineno, target, a.name) for a in node.names]
    return out


def component(dotted: str, name: str, modules: set) -> str:
    """The top-level part of jaxim an import lands in ('' for the package root itself)."""
    parts = dotted.split(".")[1:]
    if parts:
        return parts[0]
    return name if name in modules else ""  # from jaxim import x: a module, or a root name


def layer_problems(sources: dict, layer_of: dict, allowed: dict) -> list[str]:
    """Every import in ``sources`` ({"jaxim/...py": text}) that breaks the rule of §1.3."""
    on_disk = {p.name.removesuffix(".py") for p in (ROOT / "jaxim").iterdir()}
    modules = set(layer_of) | on_disk
    problems = []
    for rel, source in sorted(sources.items()):
        own = rel.split("/")[1].removesuffix(".py")
        if own in ("__init__", "__main__"):
            continue  # the package root re-exports and stands outside the layers
        if own not in layer_of:
            problems.append(f"{rel}: '{own}' has no row in docs/design.md §1.3")
            continue
        for line, target, name in imports_in(source, rel):
            comp = component(target, name, modules)
            where = f"{rel}:{line} imports {target}{' ' + name if name else ''}"
            if comp in ("", own):
                continue
            if name.startswith("_") and not name.startswith("__"):
                problems.append(f"{where}: a private name of another module")
            if comp not in layer_of:
                problems.append(f"{where}: '{comp}' has no row in docs/design.md §1.3")
            elif layer_of[comp] not in allowed[layer_of[own]]:
                problems.append(f"{where}: layer {layer_of[own]} may not import layer "
                                f"{layer_of[comp]} (docs/design.md §1.3)")
    return problems


def test_layer_table_reading():
    text = ("### 1.3\n| layer | modules | may |\n|---|---|---|\n| 0 | `a`, `b` | nothing |\n"
            "| 1 | `c` | layer 0 (why) |\n| 2 | `d` | layers 0-2 |\n### 1.4\n")
    assert layer_table(text) == ({"a": 0, "b": 0, "c": 1, "d": 2},
                                 {0: set(), 1: {0}, 2: {0, 1, 2}})


def test_import_checker_finds_each_kind_of_breach():
    layer_of, allowed = layer_table(read(DOC))
    fine = {
        "jaxim/engine/core.py": "from .. import rng, thesis\nfrom ..agents.td import sarsa_target\n"
                                "from . import lanes\n",
        "jaxim/study/outputs.py": "def f():\n    from .. import __version__, plots\n",
        "jaxim/sweep.py": "import jaxim.engine\nfrom .results import GridResult\n",
        "jaxim/__init__.py": "from .reproduce import anything\n",
    }
    assert layer_problems(fine, layer_of, allowed) == []
    bad = {
        "jaxim/engine/core.py": "from ..sweep import run_grid\n",            # upward
        "jaxim/plots/extra.py": "def f():\n    from .. import engine\n",      # plots: 0-1 only
        "jaxim/thesis.py": "from . import stats\n",                             # thesis: nothing
        "jaxim/study/select.py": "from ..engine import _positive_int\n",        # private name
        "jaxim/newthing.py": "x = 1\n",                                         # no row
    }
    problems = layer_problems(bad, layer_of, allowed)
    assert [p.split(":")[0] for p in problems] == sorted(bad), problems


def test_imports_follow_the_layers_of_section_1_3():
    layer_of, allowed = layer_table(read(DOC))
    sources = {str(f.relative_to(ROOT)): read(f) for f in (ROOT / "jaxim").rglob("*.py")}
    assert len(sources) > 10
    problems = layer_problems(sources, layer_of, allowed)
    assert not problems, "\n".join(problems)


# ----------------------------------------------------------------------------- where things go
DOTTED = re.compile(r"^(jaxim\.\w+(?:\.\w+)*|[A-Za-z_]\w*(?:\.\w+)+)(?:\(.*\))?$")


def where_things_go(text: str) -> tuple[list, list]:
    """From docs/design.md §1.4: the dotted code names (``jaxim.`` dropped) and the ``jaxim/``
    paths it cites in backticks. Commands, file names and bare words are neither."""
    part = text[text.index("### 1.4"):text.index("## 2.")]
    names, paths = [], []
    for code in re.findall(r"`([^`]+)`", part):
        if code.startswith("jaxim/"):
            paths.append(code)
        elif " " not in code.split("(")[0] and (m := DOTTED.match(code)) \
                and not re.search(r"\.(py|md|txt|json|png|csv)$", code):
            names.append(m.group(1).removeprefix("jaxim."))
    return names, paths


def resolves(name: str) -> bool:
    """``engine.rules.TD_TARGETS`` names a module of jaxim and attributes within it."""
    import importlib

    parts = name.split(".")
    for i in range(len(parts), -1, -1):
        try:
            obj = importlib.import_module(".".join(["jaxim", *parts[:i]]))
        except ModuleNotFoundError:
            continue
        try:
            for attr in parts[i:]:
                obj = getattr(obj, attr)
        except AttributeError:
            return False
        return True
    return False


def test_where_a_new_thing_goes_names_what_exists():
    names, paths = where_things_go(read(DOC))
    assert len(names) >= 10 and len(paths) >= 5, (names, paths)  # the parser sees the list
    assert not [n for n in names if not resolves(n)], [n for n in names if not resolves(n)]
    assert not [p for p in paths if not (ROOT / p).exists()]


def test_the_name_check_finds_a_name_that_is_gone():
    text = ("### 1.4 Where\n- edit `engine._local_loop`, `jaxim.engine.rules.TD_TARGETS`, "
            "`plots._METHOD_COLOURS`, `run_grid(env, \"m\")`, `jaxim.sweep.run_grid(env, ...)`,"
            " `python -m jaxim.study --layout FILE`, `--methods m`, `jaxim/nothing.py`, "
            "`jaxim/agents/td.py`\n## 2. Next\n")
    names, paths = where_things_go(text)
    assert names == ["engine._local_loop", "engine.rules.TD_TARGETS", "plots._METHOD_COLOURS",
                     "sweep.run_grid"]
    assert [n for n in names if not resolves(n)] == ["engine._local_loop", "plots._METHOD_COLOURS"]
    assert [p for p in paths if not (ROOT / p).exists()] == ["jaxim/nothing.py"]
