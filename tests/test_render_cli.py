"""`wither render` end to end on a short run of the embedded apple, and its one-line errors."""

import json

import imageio.v3 as iio
import numpy as np
import pytest

import wither_jax as wj
from wither_cli import main


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
    out = tmp_path_factory.mktemp("sim") / "apple"
    assert main(["simulate", "--steps", "48", "--save-every", "24", "--out", str(out), "--quiet"]) == 0
    return out


def test_render_end_to_end(run_dir, tmp_path, capsys):
    out = tmp_path / "render"
    code = main(["render", str(run_dir), "--out", str(out), "--size", "96", "--views", "2", "--gif", "--cutaway", "--turntable"])
    assert code == 0, capsys.readouterr().err
    for name in ("before.png", "after.png", "contact_sheet.png", "timelapse.gif", "cutaway.gif", "turntable.gif",
                 "cutaway_sheet.png", "render.json", "views/before_01.png", "views/after_00.png"):
        assert (out / name).is_file(), name
    assert sorted(p.name for p in (out / "timelapse").iterdir()) == [f"frame_{i:04d}.png" for i in range(3)]
    assert len(list((out / "turntable").iterdir())) == 36
    before, after = iio.imread(out / "before.png"), iio.imread(out / "after.png")
    assert before.shape == (96, 96, 3) and not np.array_equal(before, after)
    info = json.loads((out / "render.json").read_text())
    assert info["rows"] == 3 and info["skin"] == str(wj.fruit_files("apple").surface) and info["notes"] == ""
    assert info["textures"] == "packaged apple textures"
    assert iio.imread(out / "timelapse.gif").shape[0] == 3
    assert "wrote" in capsys.readouterr().out


def _err(capsys):
    err = capsys.readouterr().err.strip().splitlines()
    return err[-1] if err else ""


def test_render_errors_are_one_line(run_dir, tmp_path, capsys):
    out = str(tmp_path / "r")
    assert main(["render", str(tmp_path / "nope"), "--out", out]) == 2
    assert "run folder not found" in _err(capsys)
    assert main(["render", str(run_dir), "--out", out, "--format", "avi"]) == 2
    assert "unknown output format 'avi'" in _err(capsys)
    assert main(["render", str(run_dir), "--out", out, "--fresh", str(tmp_path / "missing.png"), "--withered", str(tmp_path / "w.png")]) == 2
    assert "fresh texture not found" in _err(capsys)
    assert main(["render", str(run_dir), "--out", out, "--fresh", str(tmp_path / "missing.png")]) == 2
    assert "both the fresh and the withered" in _err(capsys)
    assert main(["render", str(run_dir), "--out", out, "--height", str(tmp_path / "h.png")]) == 2
    assert "--height needs --fresh and --withered" in _err(capsys)
    assert main(["render", str(run_dir), "--out", out, "--size", "8"]) == 2
    assert "--size must be 16..8192" in _err(capsys)
    assert main(["render", str(run_dir), "--out", str(run_dir)]) == 2
    assert "exists" in _err(capsys)
    assert not (tmp_path / "r").exists()


def test_mp4_time_lapse_is_written(run_dir, tmp_path):
    assert main(["render", str(run_dir), "--out", str(tmp_path / "r"), "--mp4", "--size", "64"]) == 0
    data = (tmp_path / "r" / "timelapse.mp4").read_bytes()
    # An ISO media file (imageio's ffmpeg reader leaks file handles, so check the container).
    assert data[4:8] == b"ftyp" and b"mdat" in data and len(data) > 1000


def test_obj_without_uvs_falls_back_and_says_so(run_dir, tmp_path, capsys):
    import trimesh

    surface = trimesh.load(run_dir / "surface_rest.obj", process=False)
    plain = tmp_path / "plain.obj"
    plain.write_text("".join(f"v {x} {y} {z}\n" for x, y, z in surface.vertices) + "".join(f"f {a + 1} {b + 1} {c + 1}\n" for a, b, c in surface.faces))
    out = tmp_path / "r"
    assert main(["render", str(run_dir), "--out", str(out), "--size", "64", "--surface", str(plain), "--no-spots"]) == 0
    err = capsys.readouterr().err
    assert "has no texture coordinates" in err and "spherical UVs" in err
    assert json.loads((out / "render.json").read_text())["skin"].startswith("tet-mesh boundary")
