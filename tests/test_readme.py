"""The README's examples, run as written (in a scratch folder, paths into the checkout).

Run here: the Python block and each `wither` command, except those that take many minutes, which
other tests and `make demo` run with the same flags: the skin-shell runs and their renders
(`make demo`'s raisin; a shorter grape in tests/test_shell_cli.py) and the silhouette fit
(tests/test_fit_cli.py, on a coarser pear mesh); and `wither photos`, whose inputs are a
person's own photos (tests/test_photos_fit.py runs it on rendered ones).
"""

import os
import re
import shlex
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
README = (ROOT / "README.md").read_text()
SLOW = ("--skin shell", "--silhouettes", "wither photos ")


def _blocks(lang):
    return re.findall(rf"```{lang}\n(.*?)```", README, flags=re.S)


def _commands():
    """The README's `wither` commands, less the slow ones and the renders of their runs."""
    out, skipped = [], set()
    for block in _blocks("bash"):
        for cmd in block.replace("\\\n", " ").splitlines():
            cmd = cmd.split("#")[0].strip()
            if not cmd.startswith("wither "):
                continue
            words = shlex.split(cmd)
            made = words[words.index("--out") + 1] if "--out" in words else None
            if any(s in cmd for s in SLOW) or (words[1] == "render" and words[2] in skipped):
                skipped.add(made)
                continue
            out.append(cmd)
    return out


def _run(cmd, cwd):
    env = dict(os.environ, PYOPENGL_PLATFORM="egl")
    args = shlex.split(cmd)
    args = [str(ROOT / a) if a.startswith("data_synthetic/") else a for a in args]
    return subprocess.run([sys.executable, "-m", "wither_cli", *args[1:]], cwd=cwd, env=env, capture_output=True, text=True)


def test_the_python_example_runs(tmp_path):
    (code,) = [b for b in _blocks("python") if "import wither_jax" in b]
    r = subprocess.run([sys.executable, "-c", code + "\nassert curve.observables.mass_kg.shape == (31,), curve.observables.mass_kg.shape  # day 0 to day 30\n"],
                       cwd=tmp_path, capture_output=True, text=True)
    assert r.returncode == 0, r.stderr


def test_the_commands_run_in_order(tmp_path):
    commands = _commands()
    assert any(c.startswith("wither simulate") for c in commands) and any(c.startswith("wither render") for c in commands)
    for cmd in commands:
        if cmd.startswith("wither render") and not (tmp_path / shlex.split(cmd)[2]).is_dir():
            pytest.fail(f"README renders a run no example made: {cmd}")
        r = _run(cmd, tmp_path)
        assert r.returncode == 0, f"{cmd}\n{r.stderr[-2000:]}"
    assert (tmp_path / "fits" / "ks" / "fit.json").is_file()
