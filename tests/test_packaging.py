"""What the wheel holds: the three packages, not the checkout's synthetic data (read from the build files)."""

from __future__ import annotations

import tomllib
from pathlib import Path

import pytest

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


# ---------------------------------------------------------------- the preset fruits' packaged files


def _package_data_globs() -> list[str]:
    return tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]["package-data"]["wither_jax"]


def test_every_file_of_the_package_data_is_in_the_wheel():
    """setuptools' package-data globs (``data/*``, ``data/fruits/*/*``: ``*`` stops at a ``/``) match every
    file under wither_jax/data, so that a new file or folder is not silently left out of the wheel."""
    import fnmatch
    import re

    pats = [re.compile(fnmatch.translate(g).replace(".*", "[^/]*")) for g in _package_data_globs()]
    data = ROOT / "wither_jax" / "data"
    files = [p.relative_to(ROOT / "wither_jax").as_posix() for p in data.rglob("*") if p.is_file() and not any(
        part.startswith(".") for part in p.relative_to(data).parts)]  # caches (.wither-cache) are not data
    assert len(files) >= 1 + 5 * 7
    assert [f for f in files if not any(p.fullmatch(f) for p in pats)] == []


def test_every_preset_fruit_ships_its_own_shape_core_and_textures():
    """Each built-in fruit has its packaged folder: a tet mesh that fills its own surface (and puts its
    core tets inside its own core), and its own textures; no two fruits share a shape or a texture."""
    import hashlib

    import numpy as np
    import trimesh

    import wither_jax as wj
    from wither_jax._meshing import load_surface, winding_number

    digests = set()
    for name in sorted(wj.builtin_fruits()):
        files = wj.fruit_files(name)
        assert files is not None and files.name == name and files.source == f"embedded {name}", name
        model = wj.load_model(files.mesh)
        surface = load_surface(files.surface)
        volume = float(np.asarray(model.rest_volume).sum())
        assert abs(volume / surface.volume - 1) < 0.02, (name, volume, surface.volume)
        assert np.allclose(np.ptp(np.asarray(model.rest_nodes), 0), surface.extents, rtol=0.02), name
        core = np.asarray(model.material) == wj.CORE
        if files.core is None:
            assert not core.any(), name
        else:
            centroids = np.asarray(model.rest_nodes)[np.asarray(model.tets)].mean(1)
            inside = winding_number(load_surface(files.core), centroids) > 0.5
            assert core.sum() > 100 and np.array_equal(core, inside), name
        assert trimesh.load(files.surface, force="mesh", process=False).visual.uv is not None, name
        for path in (files.surface, files.fresh, files.withered, files.height):
            digests.add(hashlib.sha256(path.read_bytes()).hexdigest())
    assert len(digests) == 4 * len(wj.builtin_fruits())  # every file its own
    assert wj.fruit_files("kiwi") is None and wj.fruit_files("../fruits") is None


def test_data_synthetic_holds_no_copy_of_the_packaged_fruits():
    """One copy of each fact: no file under data_synthetic/ repeats a packaged one, and no second fruits table."""
    import hashlib

    digest = lambda p: hashlib.sha256(p.read_bytes()).hexdigest()  # noqa: E731
    packaged = {digest(p) for p in (ROOT / "wither_jax" / "data").rglob("*") if p.is_file()}
    copies = [p for p in (ROOT / "data_synthetic").rglob("*") if p.is_file() and ".wither-cache" not in p.parts
              and p.suffix in (".obj", ".png", ".node", ".ele", ".face", ".toml") and digest(p) in packaged]
    assert copies == []
    assert sorted(p.relative_to(ROOT).as_posix() for p in ROOT.rglob("fruits.toml") if ".venv" not in p.parts) == [
        "wither_jax/data/fruits.toml"]


# ---------------------------------------------------------------- a wheel, installed as a new user would


def _build_wheel(out: Path) -> Path:
    """The wheel of the working tree (tracked and untracked, not ignored files), built in a copy."""
    import shutil
    import subprocess
    import sys

    src = out / "src"
    names = subprocess.run(["git", "ls-files", "-co", "--exclude-standard", "-z"], cwd=ROOT, capture_output=True,
                           check=True).stdout.decode().split("\0")
    for name in filter(None, names):
        if (ROOT / name).is_file():
            (src / name).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(ROOT / name, src / name)
    dist = out / "dist"
    build = subprocess.run([sys.executable, "-m", "uv", "build", "--wheel", "--out-dir", str(dist), str(src)],
                           capture_output=True, text=True)
    if build.returncode != 0:  # no uv: pip builds it in isolation too
        subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps", "-q", "-w", str(dist), str(src)], check=True)
    (wheel,) = dist.glob("wither_jax-*.whl")
    return wheel


def _venv_with_the_wheel(out: Path, wheel: Path) -> Path:
    """A fresh venv holding the wheel; the dependencies read from this interpreter's site-packages by a
    path line (not its .pth files, so the checkout's editable install is not seen)."""
    import subprocess
    import sys
    import sysconfig

    venv = out / "venv"
    subprocess.run([sys.executable, "-m", "venv", str(venv)], check=True)
    py = venv / "bin" / "python"
    site = subprocess.run([str(py), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"], capture_output=True,
                          text=True, check=True).stdout.strip()
    deps = {sysconfig.get_paths()["purelib"], sysconfig.get_paths()["platlib"]}
    (Path(site) / "_wither_deps.pth").write_text("".join(f"{d}\n" for d in sorted(deps)))
    subprocess.run([str(py), "-m", "pip", "install", "-q", "--no-deps", "--no-index", str(wheel)], check=True)
    return venv


@pytest.mark.slow
def test_a_wheel_simulates_and_renders_every_preset_on_its_own_mesh_and_skin(tmp_path):
    """From the wheel in a fresh venv, in an empty folder: ``wither simulate --fruit F --days 1`` runs on F's
    packaged mesh (its source, node and tet counts) and ``wither render`` draws F's skin: the rendered
    fruit's mean chromaticity (r, g, b over their sum: the shading's brightness left out) is nearest
    F's own fresh texture's of all the presets'."""
    import json
    import os
    import subprocess

    import imageio.v3 as iio
    import numpy as np

    import wither_jax as wj

    venv = _venv_with_the_wheel(tmp_path, _build_wheel(tmp_path))
    work = tmp_path / "empty"
    work.mkdir()
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "VIRTUAL_ENV")}
    where = subprocess.run([str(venv / "bin" / "python"), "-c", "import wither_jax; print(wither_jax.__file__)"], cwd=work,
                           env=env, capture_output=True, text=True, check=True).stdout
    assert where.startswith(str(venv)), where  # the wheel's package, not the checkout's
    names = sorted(wj.builtin_fruits())
    chroma = lambda rgb: rgb / rgb.sum()  # noqa: E731
    fresh = {n: chroma(iio.imread(wj.fruit_files(n).fresh)[..., :3].reshape(-1, 3).mean(0)) for n in names}
    for name in names:
        def wither(*args):
            r = subprocess.run([str(venv / "bin" / "wither"), *args], cwd=work, env=env, capture_output=True, text=True)
            assert r.returncode == 0, (name, args, r.stderr[-2000:])

        wither("simulate", "--fruit", name, "--days", "1", "--save-every", "24", "--quiet", "--out", name)
        summary = json.loads((work / name / "summary.json").read_text())
        packaged = wj.load_model(wj.fruit_files(name).mesh)
        mesh = summary["mesh"]
        assert (mesh["source"], mesh["nodes"], mesh["tets"]) == (f"embedded {name}", packaged.n_nodes, packaged.n_tets)
        assert summary["title"].startswith(f"{name}, ")
        wither("render", name, "--size", "96", "--quiet", "--out", f"{name}_render")
        info = json.loads((work / f"{name}_render" / "render.json").read_text())
        assert info["textures"] == f"packaged {name} textures" and info["skin"].endswith(f"fruits/{name}/surface.obj")
        assert info["skin"].startswith(str(venv)) and info["notes"] == ""
        rgb = iio.imread(work / f"{name}_render" / "before.png")[..., :3].astype(float)
        fruit = rgb[(rgb < 235).any(-1)]  # not the white background
        assert len(fruit) > 0.05 * rgb.shape[0] * rgb.shape[1], name
        mean = chroma(fruit.mean(0))
        nearest = min(names, key=lambda n: float(np.linalg.norm(fresh[n] - mean)))
        print(f"{name}: {mesh['nodes']} nodes, {mesh['tets']} tets; rendered chromaticity {np.round(mean, 3)} "
              f"(its texture's {np.round(fresh[name], 3)}), nearest: {nearest}")
        assert nearest == name, (name, mean, {n: np.round(v, 3) for n, v in fresh.items()})
