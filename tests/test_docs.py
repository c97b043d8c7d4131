"""The documentation site: `mkdocs build --strict` (the notebooks unexecuted: `make docs` runs them),
and its API pages list every public name of wither_jax and fitting."""

from __future__ import annotations

import importlib
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def _reexports(module: str) -> list[str]:
    """The names the site's hook (docs/hooks.py, loaded from its file) gives the page of ``module``."""
    import importlib.util

    spec = importlib.util.spec_from_file_location("wither_docs_hooks", ROOT / "docs" / "hooks.py")
    hooks = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(hooks)
    return hooks.public_reexports(module)


@pytest.fixture(scope="module")
def site(tmp_path_factory):
    pytest.importorskip("mkdocs")
    out = tmp_path_factory.mktemp("site")
    env = {**os.environ, "NO_MKDOCS_2_WARNING": "1", "WITHER_DOCS_EXECUTE": "false"}
    r = subprocess.run([sys.executable, "-m", "mkdocs", "build", "--strict", "-q", "-d", str(out)], cwd=ROOT, env=env,
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stdout + r.stderr
    return out


def _anchors(site: Path, page: str) -> set[str]:
    return set(re.findall(r'id="([\w.]+)"', (site / "api" / page / "index.html").read_text()))


def test_every_public_name_of_wither_jax_has_its_entry(site):
    ids = _anchors(site, "wither_jax")
    for module in ("wither_jax", "wither_jax.batch", "wither_jax.skin", "wither_jax.shell"):
        names = _reexports(module)
        assert names and [n for n in names if f"{module}.{n}" not in ids] == [], module


def test_every_public_name_of_fitting_has_its_entry(site):
    import fitting

    ids = _anchors(site, "fitting")
    subpackages = ("fitting.curves", "fitting.silhouettes", "fitting.photos", "fitting.parameters", "fitting.solvers")
    for module in subpackages:
        names = importlib.import_module(module).__all__
        assert [n for n in names if f"{module}.{n}" not in ids] == [], module
    assert [n for n in fitting.__all__ if not any(f"{m}.{n}" in ids for m in subpackages)] == []


def test_the_guides_and_notebooks_are_pages(site):
    for page in ("model", "fitting", "photos", "batch", "rendering", "skin_shell", "fruit_presets", "validation"):
        assert (site / page / "index.html").is_file(), page
    assert len(list((site / "notebooks").glob("*/index.html"))) == len(list((ROOT / "notebooks").glob("*.ipynb"))) == 6
