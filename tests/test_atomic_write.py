"""`wither_jax.atomic_write`: the one way the packages replace a file."""

from __future__ import annotations

import ast
import os
import stat
from pathlib import Path

import numpy as np
import pytest
import wither_jax as wj

ROOT = Path(__file__).resolve().parents[1]


def _mode(path: Path) -> int:
    return stat.S_IMODE(path.stat().st_mode)


def test_bytes_text_and_a_writer_land_whole_with_a_plain_files_permissions(tmp_path):
    plain = tmp_path / "plain.txt"
    plain.write_text("x")  # what open() gives under this process's umask
    wj.atomic_write(tmp_path / "a.bin", b"\x00\x01")
    wj.atomic_write(tmp_path / "b.txt", "één\n")
    wj.atomic_write(tmp_path / "c.npz", lambda p: np.savez(p, x=np.arange(3)))  # savez appends .npz unless the name ends so
    assert (tmp_path / "a.bin").read_bytes() == b"\x00\x01"
    assert (tmp_path / "b.txt").read_bytes() == "één\n".encode()
    assert np.load(tmp_path / "c.npz")["x"].tolist() == [0, 1, 2]
    assert {_mode(tmp_path / n) for n in ("a.bin", "b.txt", "c.npz")} == {_mode(plain)}
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.bin", "b.txt", "c.npz", "plain.txt"]  # no temporary left


def test_a_failed_write_leaves_the_old_file_and_no_temporary(tmp_path):
    target = tmp_path / "fit.json"
    target.write_text("old")

    def fail(p):
        p.write_text("half")
        raise RuntimeError("disk full")

    with pytest.raises(RuntimeError, match="disk full"):
        wj.atomic_write(target, fail)
    assert target.read_text() == "old" and os.listdir(tmp_path) == ["fit.json"]


def test_the_mode_follows_the_umask(tmp_path):
    old = os.umask(0o077)
    try:
        wj.atomic_write(tmp_path / "private.txt", "x")
    finally:
        os.umask(old)
    assert _mode(tmp_path / "private.txt") == 0o600


def test_no_other_module_replaces_a_file_itself():
    """Every writer goes through atomic_write: no other module of the packages renames a temporary
    over a file or makes one (``os.replace``, ``os.rename``, ``tempfile.mkstemp``). The skin shell's
    modules are their owner's (wither_jax/shell) and are left out."""
    calls = {("os", "replace"), ("os", "rename"), ("tempfile", "mkstemp"), ("tempfile", "NamedTemporaryFile")}
    bad = []
    for pkg in ("wither_jax", "fitting", "wither_cli"):
        for path in sorted((ROOT / pkg).rglob("*.py")):
            rel = path.relative_to(ROOT)
            if rel.as_posix() == "wither_jax/_atomic.py" or rel.parts[:2] == ("wither_jax", "shell"):
                continue
            for n in ast.walk(ast.parse(path.read_text())):
                if isinstance(n, ast.Attribute) and isinstance(n.value, ast.Name) and (n.value.id, n.attr) in calls:
                    bad.append(f"{rel}:{n.lineno} {n.value.id}.{n.attr}")
    assert bad == []
