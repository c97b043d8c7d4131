"""The `wither` CLI: outputs of simulate/mesh, and bad input -> one line, exit 2."""

import csv
import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import trimesh

import wither_jax as wj

from conftest import MESHES
from wither_cli import main

ROOT = Path(__file__).resolve().parents[1]


def _wither(*args):
    """Run the CLI in a subprocess, as a user would (no x64 flag from conftest)."""
    return subprocess.run([sys.executable, "-m", "wither_cli", *args], capture_output=True, text=True, timeout=300)


def test_simulate_writes_a_complete_run(tmp_path):
    out = tmp_path / "run"
    r = _wither("simulate", "--steps", "48", "--save-every", "12", "--out", str(out), "--quiet")
    assert r.returncode == 0, r.stderr
    for name in ("curve.csv", "summary.json", "frames.npz", "surface_final.obj", "surface_final.ply", "surface_rest.obj", "curves.png"):
        assert (out / name).is_file(), name
    rows = list(csv.DictReader((out / "curve.csv").read_text().splitlines()))
    assert [int(r["step"]) for r in rows] == [0, 12, 24, 36, 48]
    assert {"step", "time_s", "volume_m3", "water_fraction", "mass_kg", "inverted_tets"} <= set(rows[0])
    assert float(rows[-1]["mass_kg"]) < float(rows[0]["mass_kg"])
    summary = json.loads((out / "summary.json").read_text())
    assert summary["inputs"]["steps"] == 48 and summary["fruit"]["name"] == "apple"
    assert summary["ms_per_step"] > 0 and "jax" in summary["versions"]
    frames = np.load(out / "frames.npz")
    assert frames["positions"].shape[0] == 5 and frames["phi"].shape[1] == frames["tets"].shape[0]
    # The water-implied volume follows from the curve as documented.
    wf, v = float(rows[-1]["water_fraction"]), float(rows[-1]["volume_m3"])
    implied = summary["mesh"]["volume_m3"] * (1 - summary["inputs"]["shrinkage"] * (1 - wf))
    assert abs(v / implied - 1) < 0.01


def test_simulate_on_a_tetgen_mesh_constant_mode(tmp_path, capsys):
    out = tmp_path / "run"
    assert main(["simulate", "--mesh", str(MESHES / "sphere_r35mm_1k.node"), "--mode", "constant", "--rate", "1e-5", "--steps", "10", "--dt", "60", "--out", str(out), "--quiet"]) == 0
    assert capsys.readouterr() == ("", "")  # --quiet: nothing but errors
    text = (out / "summary.json").read_text()
    summary = json.loads(text)
    assert summary["mesh"]["tets"] == 977
    # The inputs as the user gave them (and the defaults as written), not as float32 holds them.
    assert '"rh": 0.6,' in text and '"rate": 1e-05,' in text
    inputs = summary["inputs"]
    assert inputs["diffusivity"] == 5e-10 and inputs["temperature"] == 20.0 and inputs["phi_min"] == 0.1
    assert inputs["ks"] == wj.load_fruit("apple").ks and inputs["fruit_given"] is False


def test_a_run_on_your_own_mesh_says_whose_properties_it_takes(tmp_path, capsys):
    assert main(["simulate", "--mesh", str(MESHES / "sphere_r35mm_1k.node"), "--steps", "2", "--out", str(tmp_path / "run")]) == 0
    line = capsys.readouterr().out.splitlines()[0]
    assert line.startswith("sphere_r35mm_1k.node with apple's properties (the default fruit; choose one with --fruit): "), line
    assert "with apple's properties (the default" in json.loads((tmp_path / "run" / "summary.json").read_text())["title"]


@pytest.mark.parametrize(
    "argv, said",
    [
        ([], "apple"),
        (["--fruit", "apple"], "apple"),
        (["--fruit", "plum"], "plum"),
        (["--fruit", "grape", "--scale", "2"], "grape (its embedded mesh, scaled by 2)"),
        (["--fruits", "k.toml", "--fruit", "kiwi"], "kiwi (the embedded apple mesh, rescaled)"),
        (["--mesh", "m/pear.obj", "--fruit", "pear"], "pear.obj with pear's properties"),
        (["--mesh", "m/pear.obj"], "pear.obj with apple's properties (the default fruit; choose one with --fruit)"),
    ],
)
def test_describe_run(argv, said):
    from types import SimpleNamespace

    from wither_cli import build_parser
    from wither_cli._simulate_cmd import DEFAULT_FRUIT, describe_run

    args = build_parser().parse_args(["simulate", "--out", "o", *argv])
    assert describe_run(args, SimpleNamespace(name=args.fruit or DEFAULT_FRUIT)) == said


def _float_flags(parser, command):
    sub = next(a for a in parser._actions if a.dest == "command").choices[command]
    return [a.option_strings[-1] for a in sub._actions if a.type is float]


REQUIRED = {"simulate": ["--out", "o"], "fit": ["--fit", "ks", "--out", "o"], "batch": ["s.toml", "--out", "o"],
            "masks": ["p.png", "--out", "o", "--distance", "1", "--yfov", "30"], "render": ["run", "--out", "o"]}


@pytest.mark.parametrize("command", sorted(REQUIRED))
def test_negative_numbers_in_e_notation_are_values(command):
    """``--diffusivity -1e-9`` is a (bad) value for the value's own check, not a missing argument."""
    from wither_cli import build_parser

    parser = build_parser()
    flags = _float_flags(parser, command)
    assert flags or command == "render"
    for flag in flags:
        for text, value in (("-1e-9", -1e-9), ("-2.5E+3", -2500.0), ("-.5e1", -5.0), ("-3", -3.0)):
            assert getattr(parser.parse_args([command, *REQUIRED[command], flag, text]), flag[2:].replace("-", "_")) == value, (flag, text)
        assert math.isinf(getattr(parser.parse_args([command, *REQUIRED[command], flag, "-inf"]), flag[2:].replace("-", "_")))
    if command == "masks":  # comma lists of numbers too
        assert parser.parse_args([command, *REQUIRED[command], "--azimuth", "-30,-6e1"]).azimuth == "-30,-6e1"
    with pytest.raises(SystemExit):  # a flag is still a flag
        parser.parse_args([command, *REQUIRED[command], "-e9"])


def test_negative_e_notation_reaches_the_value_check(tmp_path, capsys):
    assert main(["simulate", "--steps", "2", "--out", str(tmp_path / "r"), "--diffusivity", "-1e-9"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("error: ") and "--diffusivity must not be negative" in err and "\n" not in err, err


def test_pyproject_license_is_an_spdx_string():
    """``license = {text = ...}`` makes setuptools >= 77 warn on every install; the SPDX string needs >= 77."""
    import tomllib

    meta = tomllib.loads((ROOT / "pyproject.toml").read_text())
    assert meta["project"]["license"] == "MIT"
    assert "setuptools>=77" in meta["build-system"]["requires"]


def test_mesh_command_writes_tetgen(tmp_path):
    surf = tmp_path / "ball.obj"
    trimesh.creation.icosphere(2, radius=0.03).export(surf)
    assert main(["mesh", str(surf), "--out", str(tmp_path / "m"), "--edge-length", "0.01"]) == 0
    for ext in ("node", "ele", "face"):
        assert (tmp_path / "m" / f"mesh.{ext}").is_file()


@pytest.mark.parametrize(
    "args, message",
    [
        (["--rh", "1.5"], "rh must be"),
        (["--temperature", "nan"], "temperature must be a finite"),
        (["--ks", "-1"], "--ks must not be negative"),
        (["--diffusivity=-1e-9"], "--diffusivity must not be negative"),
        (["--shrinkage", "nan"], "shrinkage must be"),
        (["--dt", "0"], "--dt must be"),
        (["--temperature", "500"], "temperature must be <="),
        (["--fruit", "durian"], "unknown fruit"),
        (["--fruit", "durian"], "add one with --fruits FILE.toml"),
        (["--mesh", "/nonexistent/fruit.node", "--size", "0.05"], "--size, --edge-length and --core apply to surface meshes"),
        (["--mesh", "/nonexistent/fruit.obj"], "not found"),
        (["--mesh", "/nonexistent/fruit.node"], "not found"),
        (["--mesh", "fruit.xyz"], "unknown mesh format"),
        (["--mode", "constant", "--rate", "1", "--dt", "2"], "rate*dt"),
    ],
)
def test_bad_input_one_line_error(tmp_path, capsys, args, message):
    code = main(["simulate", "--steps", "2", "--out", str(tmp_path / "r"), "--quiet", *args])
    err = capsys.readouterr().err.strip()
    assert code == 2
    assert err.startswith("error: ") and "\n" not in err and message in err, err
    assert not (tmp_path / "r").exists()


def test_open_surface_and_bad_tetgen(tmp_path, capsys):
    open_surface = trimesh.creation.icosphere(1)
    open_surface.update_faces(np.arange(len(open_surface.faces)) > 0)
    open_surface.export(tmp_path / "open.obj")
    assert main(["mesh", str(tmp_path / "open.obj"), "--out", str(tmp_path / "m")]) == 2
    assert "watertight" in capsys.readouterr().err
    (tmp_path / "bad.node").write_text("3 3 0 0\n0 0 0 0\n1 1 0 0\n")
    (tmp_path / "bad.ele").write_text("1 4 0\n0 0 1 2 3\n")
    assert main(["simulate", "--mesh", str(tmp_path / "bad.node"), "--out", str(tmp_path / "r")]) == 2
    assert capsys.readouterr().err.startswith("error: ")


def test_existing_output_is_kept_unless_overwrite(tmp_path, capsys):
    out = tmp_path / "run"
    out.mkdir()
    (out / "precious.txt").write_text("keep me")
    assert main(["simulate", "--steps", "2", "--out", str(out), "--quiet"]) == 2
    assert "exists" in capsys.readouterr().err
    assert (out / "precious.txt").read_text() == "keep me"
    # A run that fails half-way (bad parameter found late) leaves the old folder intact.
    assert main(["simulate", "--steps", "2", "--out", str(out), "--overwrite", "--quiet", "--rh", "7"]) == 2
    assert (out / "precious.txt").exists()
    assert main(["simulate", "--steps", "2", "--save-every", "1", "--out", str(out), "--overwrite", "--quiet"]) == 0
    assert not (out / "precious.txt").exists() and (out / "curve.csv").exists()
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".run")]


def test_cli_contraction_choices_are_the_simulators():
    from wither_cli._simulate_cmd import CONTRACTIONS

    assert tuple(sorted(CONTRACTIONS)) == tuple(sorted(wj.CONTRACTIONS))


def test_crushed_flesh_is_warned_of(tmp_path, capsys):
    """A plum dried past half its volume on `shape` crushes the flesh round its stone: the run says so on
    stderr (how many tets, from when) even with --quiet, and summary.json counts them."""
    out = tmp_path / "plum"
    assert main(["simulate", "--fruit", "plum", "--days", "40", "--temperature", "25", "--rh", "0.4", "--save-every", "240",
                 "--out", str(out), "--quiet"]) == 0
    err = capsys.readouterr().err
    n = json.loads((out / "summary.json").read_text())["final"]["inverted_tets_max"]
    assert n > 0 and f"warning: {n} of " in err and "tets inverted" in err and "--contraction solve" in err
