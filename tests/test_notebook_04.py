"""notebooks/04_skin_and_rendering.ipynb runs from top to bottom (in < 60 s on 2 cores)."""

from _notebooks import images, run_notebook


def test_skin_and_rendering_notebook_runs(tmp_path):
    assert images(run_notebook("04_skin_and_rendering.ipynb", tmp_path, timeout=300)) >= 4
