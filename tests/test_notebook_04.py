"""notebooks/04_skin_and_rendering.ipynb runs from top to bottom (in < 60 s on 2 cores)."""

from pathlib import Path

import nbformat
from nbclient import NotebookClient

NOTEBOOK = Path(__file__).resolve().parents[1] / "notebooks" / "04_skin_and_rendering.ipynb"


def test_skin_and_rendering_notebook_runs(tmp_path):
    nb = nbformat.read(NOTEBOOK, as_version=4)
    # kernel "python3": the kernelspec in the venv's prefix; jupyter_client runs its "python" as this interpreter.
    NotebookClient(nb, kernel_name="python3", timeout=300, resources={"metadata": {"path": str(tmp_path)}}).execute()
    errors = [o for c in nb.cells if c.cell_type == "code" for o in c.get("outputs", []) if o.get("output_type") == "error"]
    assert not errors
    images = [o for c in nb.cells if c.cell_type == "code" for o in c.get("outputs", []) if "image/png" in o.get("data", {})]
    assert len(images) >= 4
