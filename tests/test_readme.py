"""The README's examples, run as written (in a scratch folder, paths into the checkout).

The Python block runs in a new interpreter; the `wither` commands through the command's own
entry point (`wither_cli.main`, which `wither` and `python -m wither_cli` call) in this process,
in float32 as a user's process runs them (this process's float64 is switched off around them):
a new process per command cost ~3 s of imports each (the exit status of a real `wither`
process: tests/test_cli.py).

Run here: the Python block and each `wither` command, except those that take many minutes, which
other tests and `make demo` run with the same flags: the skin-shell runs and their renders
(`make demo`'s raisin; a shorter grape in tests/test_shell_cli.py) and the silhouette fit
(tests/test_fit_cli.py, on a coarser pear mesh); and `wither photos`, whose inputs are a
person's own photos (tests/test_photos_fit.py runs it on rendered ones).
"""

import json
import re
import shlex
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from conftest import jax_config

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


def _run(cmd, capsys):
    """Run one README command; returns (exit status, what it wrote to stderr)."""
    from wither_cli import main

    args = [str(ROOT / a) if a.startswith("data_synthetic/") else a for a in shlex.split(cmd)]
    with jax_config(jax_enable_x64=False):  # as in a `wither` process (the conftest turns float64 on)
        status = main(args[1:])
    return status, capsys.readouterr().err


def test_the_python_example_runs(tmp_path):
    (code,) = [b for b in _blocks("python") if "import wither_jax" in b]
    r = subprocess.run([sys.executable, "-c", code + "\nassert curve.observables.mass_kg.shape == (31,), curve.observables.mass_kg.shape  # day 0 to day 30\n"],
                       cwd=tmp_path, capture_output=True, text=True)
    assert r.returncode == 0, r.stderr


def test_the_commands_run_in_order(tmp_path, monkeypatch, capsys):
    commands = _commands()
    assert any(c.startswith("wither simulate") for c in commands) and any(c.startswith("wither render") for c in commands)
    monkeypatch.chdir(tmp_path)
    for cmd in commands:
        if cmd.startswith("wither render") and not (tmp_path / shlex.split(cmd)[2]).is_dir():
            pytest.fail(f"README renders a run no example made: {cmd}")
        status, err = _run(cmd, capsys)
        assert status == 0, f"{cmd}\n{err[-2000:]}"
    assert (tmp_path / "fits" / "ks" / "fit.json").is_file()
    summary = json.loads((tmp_path / "runs" / "plum" / "summary.json").read_text())
    frames = np.load(tmp_path / "runs" / "plum" / "frames.npz")
    # JAX's default integers are 32-bit only with float64 off (int64 here otherwise, measured).
    assert summary["inputs"]["dtype"] == "float32" and frames["step"].dtype == np.int32
