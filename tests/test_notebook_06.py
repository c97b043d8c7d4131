"""notebooks/06_photos.ipynb runs from top to bottom: board, synthetic photos, calibration, masks,
rest mesh, the joint fit, its pictures. (How close its Ks comes: tests/test_photos_fit.py and
benchmarks/bench_photos.py; issue 14 is open on it.)"""

import re

import pytest

from _notebooks import images, run_notebook


@pytest.mark.slow
def test_photos_notebook_runs(tmp_path):
    outputs = run_notebook("06_photos.ipynb", tmp_path, timeout=1500)
    assert images(outputs) >= 5
    text = "".join(o.get("text", "") for o in outputs)
    ks, lo, hi = (float(v) for v in re.search(r"ks = ([0-9.]+) +\(95 % CI ([0-9.]+) \.\. ([0-9.]+);", text).groups())
    assert 0 < lo < ks < hi, text
