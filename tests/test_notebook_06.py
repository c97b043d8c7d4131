"""notebooks/06_photos.ipynb runs from top to bottom: board, synthetic photos, calibration, masks,
rest mesh, the joint fit, its pictures. Checked from what it prints: the board reprojects to
under half a pixel (measured 0.075 px), the visual hull holds the fruit, by less than 15 %
(measured +9.6 % from 6 views), and the refined surface is smaller than the hull but not
smaller than the fruit. (How close its Ks comes: tests/test_photos_fit.py and
benchmarks/bench_photos.py.)"""

import re

import pytest

from _notebooks import images, run_notebook


@pytest.mark.slow
def test_photos_notebook_runs(tmp_path):
    outputs = run_notebook("06_photos.ipynb", tmp_path, timeout=1500)
    assert images(outputs) >= 5
    text = "".join(o.get("text", "") for o in outputs)
    rms = float(re.search(r"reprojection RMS ([0-9.]+) px", text).group(1))
    assert rms < 0.5, text
    hull, refined, truth = (float(v) for v in re.search(r"hull ([0-9.]+) ml, refined ([0-9.]+) ml \(truth ([0-9.]+) ml\)", text).groups())
    assert 1.0 < hull / truth < 1.15 and 1.0 < refined / truth < hull / truth, text
    ks, lo, hi = (float(v) for v in re.search(r"ks = ([0-9.]+) +\(95 % CI ([0-9.]+) \.\. ([0-9.]+);", text).groups())
    assert 0 < lo < ks < hi, text
