"""The example notebook (examples/phevlab.ipynb) runs from top to bottom in a fresh kernel:
UDDS simulated, Route 19 solved for three γ with its Pareto front drawn, campaigns/quick.yaml
run and MPGe plotted against charging frequency. The executed copy is left in the test's
temporary folder; its run time is printed."""

from __future__ import annotations

import time

import pytest

from conftest import ROOT, note


def test_the_example_notebook_runs_from_top_to_bottom(tmp_path):
    nbformat = pytest.importorskip("nbformat")
    nbclient = pytest.importorskip("nbclient")
    path = ROOT / "examples" / "phevlab.ipynb"
    notebook = nbformat.read(path, as_version=4)
    started = time.perf_counter()
    nbclient.NotebookClient(
        notebook,
        timeout=600,
        kernel_name="python3",
        resources={"metadata": {"path": str(path.parent)}},
    ).execute()
    note(f"TIMING: examples/phevlab.ipynb executed in {time.perf_counter() - started:.1f} s (kernel start included)")
    nbformat.write(notebook, tmp_path / "phevlab.executed.ipynb")
    images = [
        output
        for cell in notebook.cells
        if cell.cell_type == "code"
        for output in cell.get("outputs", [])
        if "image/png" in output.get("data", {})
    ]
    assert len(images) >= 3, "the three figures (UDDS, Pareto front, MPGe) were not drawn"
