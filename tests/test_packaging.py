"""What the wheel holds: the three packages, not the checkout's synthetic data (read from the build files)."""

from __future__ import annotations

import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def test_the_wheel_holds_the_three_packages_only():
    find = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]["packages"]["find"]
    assert find["include"] == ["wither_jax*", "fitting*", "wither_cli*"]


def test_data_synthetic_is_a_development_package_of_its_own_with_every_subpackage():
    """`make install` installs it beside wither-jax; its pyproject names each package folder."""
    doc = tomllib.loads((ROOT / "data_synthetic" / "pyproject.toml").read_text())
    folders = sorted(".".join(("data_synthetic",) + p.parent.relative_to(ROOT / "data_synthetic").parts)
                     for p in (ROOT / "data_synthetic").rglob("__init__.py"))
    assert sorted(doc["tool"]["setuptools"]["packages"]) == folders == ["data_synthetic", "data_synthetic.peers"]
    assert doc["tool"]["setuptools"]["package-dir"] == {"data_synthetic": "."}
    assert "-e ./data_synthetic" in (ROOT / "Makefile").read_text()
