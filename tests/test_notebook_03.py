"""notebooks/03_fit_silhouettes.ipynb runs from top to bottom (the stored 96^2 pear targets)."""

import re

import pytest

from _notebooks import images, run_notebook


@pytest.mark.slow  # ~50 s; make test fits the same masks through the CLI (tests/test_fit_cli.py)
def test_fit_silhouettes_notebook_runs(tmp_path):
    outputs = run_notebook("03_fit_silhouettes.ipynb", tmp_path, timeout=600)
    assert images(outputs) >= 3
    text = "".join(o.get("text", "") for o in outputs)
    ks = float(re.search(r"ks = ([0-9.]+)", text).group(1))
    assert abs(ks / 80.0 - 1) < 0.05, text  # Ks within 5 % of the truth
