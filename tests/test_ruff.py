"""The code is pyflakes-clean: ``ruff check`` (configured in pyproject.toml: F, less F722) exits 0.

ruff is a test dependency (``pip install -e '.[test]'``); without it this fails, it does not skip.
"""

import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PATHS = ("wither_jax", "fitting", "wither_cli", "tests", "benchmarks", "notebooks", "data_synthetic")


def test_ruff_check_passes():
    proc = subprocess.run([sys.executable, "-m", "ruff", "check", "--no-cache", "--output-format", "concise", *PATHS],
                          cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, f"ruff check found problems:\n{proc.stdout}{proc.stderr}"
