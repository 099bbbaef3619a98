"""notebooks/explore.ipynb: stored executed (a reader on a code host sees its figures), and runs
top to bottom without an error.

The kernel is the interpreter running the tests (``sys.executable``), through a kernel spec
written for the test, so the check needs no installed ``python3`` kernel spec and never picks up
another environment's Python (a fresh ``pip install -e ".[dev]"`` is enough, as in CI).
"""

import json
import os
import re
import sys
import time
import warnings

import pytest

nbformat = pytest.importorskip("nbformat")
nbclient = pytest.importorskip("nbclient")
pytest.importorskip("ipykernel")
from jupyter_client.kernelspec import KernelSpecManager  # noqa: E402
from jupyter_client.manager import AsyncKernelManager  # noqa: E402

pytestmark = pytest.mark.early(14)

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
NOTEBOOK_DIR = os.path.join(ROOT, "notebooks")
NOTEBOOK = os.path.join(NOTEBOOK_DIR, "explore.ipynb")
CELL_TIMEOUT_S = 300
TOTAL_BUDGET_S = 90


def _read():
    with open(NOTEBOOK, encoding="utf-8") as f:
        return nbformat.read(f, as_version=4)


#: The most bytes the stored notebook may take (its figures inline as PNG).
STORED_BYTES = 2_000_000


def test_notebook_is_stored_executed_top_to_bottom():
    """Every code cell ran, in order, in one kernel, with no error; the figures are inline; no
    path of the machine that ran it leaks into the outputs."""
    nb = _read()
    nbformat.validate(nb)
    code = [c for c in nb.cells if c.cell_type == "code"]
    assert code, "the notebook has no code cells"
    assert [c.get("execution_count") for c in code] == list(range(1, len(code) + 1)), \
        "store the notebook executed top to bottom in a fresh kernel (jupyter execute --inplace)"
    outputs = [o for c in code for o in c.get("outputs", [])]
    assert not [o for o in outputs if o.output_type == "error"]
    assert sum("image/png" in o.get("data", {}) for o in outputs) >= 6
    text = "".join(o.get("text", "") for o in outputs if o.output_type == "stream")
    assert not re.search(r"(/tmp/|/home/|/root/|/work/)", text), "a local path in the outputs"
    assert os.path.getsize(NOTEBOOK) <= STORED_BYTES
    for i, cell in enumerate(nb.cells):
        assert "attachments" not in cell or not cell.attachments, f"cell {i} has attachments"


def _kernel_manager(tmp_path):
    """A kernel manager for a ``python3`` kernel spec that runs this very interpreter."""
    spec_dir = tmp_path / "kernels" / "python3"
    spec_dir.mkdir(parents=True)
    (spec_dir / "kernel.json").write_text(json.dumps({
        "argv": [sys.executable, "-m", "ipykernel_launcher", "-f", "{connection_file}"],
        "display_name": "Python 3 (test)", "language": "python"}))
    ksm = KernelSpecManager(kernel_dirs=[str(tmp_path / "kernels")], ensure_native_kernel=False)
    assert ksm.get_kernel_spec("python3").argv[0] == sys.executable
    return AsyncKernelManager(kernel_name="python3", kernel_spec_manager=ksm)


#: Smaller values of the notebook's size knobs (its first code cell) for the test: every cell
#: still runs, on about a tenth of the work (the notebook's defaults took 30 s of the suite).
TEST_SIZES = {"EPSILON_SEEDS": 10, "EPSILON_EPISODES": 10, "EPSILON_HORIZON": 300, "SEEDS": 4,
              "EPISODES": 20, "HORIZON": 300, "SWEEP_SEEDS": 2}


def _with_test_sizes(nb):
    """``nb`` with :data:`TEST_SIZES` assigned at the end of its size-knob cell, which must set
    each of them (so a renamed knob fails here instead of leaving the notebook's size)."""
    cell = next(c for c in nb.cells if c.cell_type == "code")
    for name in TEST_SIZES:
        assert re.search(rf"^{name} = ", cell.source, re.M), f"the first cell sets no {name}"
    sizes = "\n".join(f"{k} = {v!r}" for k, v in TEST_SIZES.items())
    cell.source += "\n# the test's sizes\n" + sizes
    return nb


@pytest.mark.slow
def test_notebook_runs_top_to_bottom(tmp_path):
    nb = _with_test_sizes(_read())
    start = time.perf_counter()
    client = nbclient.NotebookClient(
        nb, km=_kernel_manager(tmp_path), kernel_name="python3", timeout=CELL_TIMEOUT_S,
        allow_errors=False, resources={"metadata": {"path": NOTEBOOK_DIR}})
    # Raises CellExecutionError on the first failing cell; cleanup_kc: shut the kernel down
    # afterwards even though the client does not own its kernel manager.
    client.execute(cleanup_kc=True)
    seconds = time.perf_counter() - start
    errors = [o for c in nb.cells if c.cell_type == "code" for o in c.outputs
              if o.output_type == "error"]
    assert not errors, errors
    code = [c for c in nb.cells if c.cell_type == "code"]
    assert all(c.execution_count is not None for c in code), "a cell did not run"
    images = sum("image/png" in o.get("data", {}) for c in code for o in c.outputs)
    assert images >= 6, f"expected the notebook's figures inline, got {images} images"
    text = "".join(o.get("text", "") for c in code for o in c.outputs if o.output_type == "stream")
    for name in ("gridworld", "two-goals", "traps", "relocating", "market"):
        assert name in text, f"the BFS optima of {name} are not printed"
    if seconds > TOTAL_BUDGET_S:  # a warning, not a failure: a busy machine is slower
        warnings.warn(f"the notebook took {seconds:.0f} s, over its {TOTAL_BUDGET_S} s budget; "
                      "lower the size knobs in its first code cell")
