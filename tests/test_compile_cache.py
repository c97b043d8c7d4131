"""The command line's persistent compilation cache: where it lives, that a second run loads from it,
and that what it loads gives the same numbers."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

from wither_cli._compile_cache import cache_folder

MESH = Path(__file__).resolve().parent.parent / "data_synthetic" / "meshes" / "sphere_r35mm_1k.node"


def test_the_cache_folder_follows_the_environment(monkeypatch, tmp_path):
    monkeypatch.delenv("WITHER_JAX_CACHE", raising=False)
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    assert cache_folder() == tmp_path / "xdg" / "wither-jax" / "xla"
    monkeypatch.delenv("XDG_CACHE_HOME")
    monkeypatch.setenv("HOME", str(tmp_path / "home"))
    assert cache_folder() == tmp_path / "home" / ".cache" / "wither-jax" / "xla"
    monkeypatch.setenv("WITHER_JAX_CACHE", str(tmp_path / "mine"))
    assert cache_folder() == tmp_path / "mine"
    for off in ("off", "OFF", "0", "no"):
        monkeypatch.setenv("WITHER_JAX_CACHE", off)
        assert cache_folder() is None


def _simulate(out: Path, env: dict) -> subprocess.CompletedProcess:
    args = ["simulate", "--mesh", str(MESH), "--days", "2", "--save-every", "12", "--quiet", "--out", str(out)]
    return subprocess.run([sys.executable, "-m", "wither_cli", *args], capture_output=True, text=True, timeout=300, env=env)


def test_a_second_run_loads_its_programs_and_gives_the_same_numbers(tmp_path):
    env = {k: v for k, v in os.environ.items() if not k.startswith("JAX_")}  # not the test suite's own cache
    env["WITHER_JAX_CACHE"] = str(tmp_path / "cache")
    first = _simulate(tmp_path / "a", env)
    assert first.returncode == 0, first.stderr
    entries = {p.name for p in (tmp_path / "cache").iterdir()}
    assert len(entries) >= 5  # the rollout's programs and the set-up's
    second = _simulate(tmp_path / "b", env)
    assert second.returncode == 0, second.stderr
    after = {p.name for p in (tmp_path / "cache").iterdir()}
    # Nothing new was compiled: every program the second run needed was in the cache.
    assert after - entries == set()
    a = json.loads((tmp_path / "a" / "summary.json").read_text())["final"]
    b = json.loads((tmp_path / "b" / "summary.json").read_text())["final"]
    assert a == b


def test_an_unwritable_cache_folder_leaves_the_cache_off(tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("not a folder")
    env = {k: v for k, v in os.environ.items() if not k.startswith("JAX_")}
    env["WITHER_JAX_CACHE"] = str(blocker / "cache")
    code = ("import jax; from wither_cli._compile_cache import enable_compile_cache; "
            "print(enable_compile_cache(), repr(jax.config.jax_compilation_cache_dir))")
    run = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120, env=env)
    assert run.returncode == 0, run.stderr
    assert run.stdout.split() == ["None", "None"] or run.stdout.split() == ["None", "''"]
    assert blocker.read_text() == "not a folder"
