"""notebooks/01_quickstart.ipynb runs from top to bottom."""

from _notebooks import images, run_notebook


def test_quickstart_notebook_runs(tmp_path):
    assert images(run_notebook("01_quickstart.ipynb", tmp_path)) >= 2
