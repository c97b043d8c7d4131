"""Execute a notebook of notebooks/ with nbclient and collect its errors."""

import os
from pathlib import Path

import nbformat
from nbclient import NotebookClient

NOTEBOOKS = Path(__file__).resolve().parents[1] / "notebooks"


def run_notebook(name: str, workdir: Path, timeout: int = 600) -> list[dict]:
    """Run ``notebooks/<name>`` in ``workdir`` (kernel ``python3``: this interpreter).

    Returns:
        The outputs of its code cells; raises if a cell fails.
    """
    nb = nbformat.read(NOTEBOOKS / name, as_version=4)
    # The kernel inherits our environment; a forced non-inline backend would hide the plots.
    os.environ.pop("MPLBACKEND", None)
    NotebookClient(nb, kernel_name="python3", timeout=timeout, resources={"metadata": {"path": str(workdir)}}).execute()
    outputs = [o for c in nb.cells if c.cell_type == "code" for o in c.get("outputs", [])]
    assert not [o for o in outputs if o.get("output_type") == "error"]
    return outputs


def images(outputs: list[dict]) -> int:
    """How many PNG images the outputs show."""
    return sum("image/png" in o.get("data", {}) for o in outputs)
