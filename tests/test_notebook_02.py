"""notebooks/02_fit_volume_curve.ipynb runs from top to bottom (small sizes, < 60 s)."""

import pytest
from _notebooks import images, run_notebook


# make validate: its two fits are the README's `wither fit ... --fit ks` (tests/test_readme.py)
# and tests/test_fit_cli.py's Ks-and-D fit of the same curve, both in make test.
@pytest.mark.slow
def test_fit_volume_curve_notebook_runs(tmp_path):
    outputs = run_notebook("02_fit_volume_curve.ipynb", tmp_path, timeout=300)
    assert images(outputs) >= 1
    text = "".join(o.get("text", "") for o in outputs)
    assert "Ks = " in text and "identifiability" in text
