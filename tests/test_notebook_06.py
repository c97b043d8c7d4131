"""notebooks/06_photos.ipynb runs from top to bottom: board, synthetic photos, calibration, masks,
rest mesh, the joint fit (Ks within 5 % of the truth)."""

import re

import pytest

from _notebooks import images, run_notebook


@pytest.mark.slow
def test_photos_notebook_runs(tmp_path):
    outputs = run_notebook("06_photos.ipynb", tmp_path, timeout=1500)
    assert images(outputs) >= 5
    text = "".join(o.get("text", "") for o in outputs)
    ks, truth = (float(v) for v in re.search(r"ks = ([0-9.]+) .*truth ([0-9.]+)\)", text).groups())
    assert abs(ks / truth - 1) < 0.05, text
