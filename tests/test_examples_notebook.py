"""The worked notebook (examples/explore_sweep.ipynb) runs from top to bottom, executed by
nbclient in a fresh kernel with the repository root as its working directory: its own asserts
(the best point under the margin is the lowest ISE among the kept cells) must hold."""

from __future__ import annotations

from pathlib import Path

import nbformat
from nbclient import NotebookClient

ROOT = Path(__file__).resolve().parent.parent


def test_the_worked_notebook_runs():
    nb = nbformat.read(ROOT / "examples" / "explore_sweep.ipynb", as_version=4)
    NotebookClient(nb, timeout=600, kernel_name="python3",
                   resources={"metadata": {"path": str(ROOT)}}).execute()  # fmt: skip
    outputs = [o for c in nb.cells if c.cell_type == "code" for o in c.get("outputs", [])]
    assert not [o for o in outputs if o.get("output_type") == "error"]
    text = "".join(o.get("text", "") for o in outputs if o.get("output_type") == "stream")
    assert "e-modification: best" in text and "sigma: best" in text
    assert any("image/png" in o.get("data", {}) for o in outputs), "no figure was drawn"
