"""notebooks/02_fit_volume_curve.ipynb runs from top to bottom (small sizes, < 60 s)."""

from _notebooks import images, run_notebook


def test_fit_volume_curve_notebook_runs(tmp_path):
    outputs = run_notebook("02_fit_volume_curve.ipynb", tmp_path, timeout=300)
    assert images(outputs) >= 1
    text = "".join(o.get("text", "") for o in outputs)
    assert "Ks = " in text and "identifiability" in text
