"""notebooks/05_batch_sweep.ipynb runs from top to bottom (in < 60 s on 2 cores)."""

from _notebooks import images, run_notebook


def test_batch_sweep_notebook_runs(tmp_path):
    assert images(run_notebook("05_batch_sweep.ipynb", tmp_path, timeout=120)) == 1
