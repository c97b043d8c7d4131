"""Hostile inputs (issue 30): no traceback and no silent wrong answer.

Two parts:

* `CASES`, a table of bad inputs to every subcommand (mesh, simulate, board, calibrate, photos,
  fit, render, masks, batch) and every input file kind (OBJ, PLY, STL, TetGen, photos CSV, mass
  CSV, board JSON, manifest JSON, sweep TOML, run folder). Each runs ``wither_cli.main`` in this
  process with an existing, marked output (and ``--overwrite`` where the command has it) and must
  end with exit status 2, exactly one line on stderr, ``error: ...`` holding the case's words, no
  traceback, and the marked output as it was. Every case is refused before any heavy work (no
  fTetWild, no rollout, no calibration): the table runs in seconds.
* Property tests (hypothesis, a fixed seed, a bounded number of examples) of the readers: any
  text or value a reader is given ends as its result or as one `WitherInputError`, never as
  another exception.

The cases that were wrong answers with exit 0 and are now right (the readings on the photos'
clock, ``sigma_g``, a Latin-1 comment) are tested for the right answer at the end.
"""

from __future__ import annotations

import dataclasses
import json
import zipfile
from pathlib import Path

import numpy as np
import pytest
import trimesh
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from conftest import MESHES
from wither_cli import main
from wither_jax import WitherInputError

FUZZ = settings(derandomize=True, deadline=None, database=None,
                suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])
#: Examples per reader: a bounded budget in make test, the long tail in make validate.
BUDGET, BUDGET_SLOW = 100, 2000
MARK = "precious: an earlier run's output"


# ----------------------------------------------------------------- files the cases start from


def _obj_text(vertices, faces) -> str:
    return "".join(f"v {x!r} {y!r} {z!r}\n" for x, y, z in np.asarray(vertices, float).tolist()) + \
        "".join(f"f {a + 1} {b + 1} {c + 1}\n" for a, b, c in np.asarray(faces).tolist())


def _sphere(radius=0.03, centre=(0.0, 0.0, 0.0)):
    return trimesh.creation.icosphere(2, radius=radius).apply_translation(centre)


SPHERE = _sphere()
SPHERE_OBJ = _obj_text(SPHERE.vertices, SPHERE.faces)
BOARD = {"dictionary": "DICT_5X5_100", "squares_x": 7, "squares_y": 5, "square_m": 0.03, "marker_m": 0.022}


def _write(folder: Path, name: str, content) -> str:
    path = folder / name
    path.parent.mkdir(parents=True, exist_ok=True)
    if isinstance(content, bytes):
        path.write_bytes(content)
    else:
        path.write_text(content, encoding="utf-8")
    return str(path)


def _png(folder: Path, name: str, array) -> str:
    import imageio.v3 as iio

    path = folder / name
    path.parent.mkdir(parents=True, exist_ok=True)
    iio.imwrite(path, np.asarray(array, np.uint8), extension=".png")
    return str(path)


@pytest.fixture(scope="module")
def base(tmp_path_factory):
    """Good files for the cases to spoil: a surface in three formats, a TetGen mesh, a board, six
    distinct photos (stand-ins: every photo case is refused before a photo is opened), a run folder."""
    d = tmp_path_factory.mktemp("fuzz_base")
    files = {"obj": _write(d, "sphere.obj", SPHERE_OBJ), "board": _write(d, "board.json", json.dumps(BOARD))}
    SPHERE.export(d / "sphere.ply")
    SPHERE.export(d / "sphere.stl")
    files["ply"], files["stl"] = str(d / "sphere.ply"), str(d / "sphere.stl")
    files["node_text"] = (MESHES / "sphere_r35mm_1k.node").read_text()
    files["ele_text"] = (MESHES / "sphere_r35mm_1k.ele").read_text()
    for k in range(6):
        _write(d, f"photos/p{k}.jpg", bytes([k]) * 64)
    files["photos"] = [str(d / f"photos/p{k}.jpg") for k in range(6)]
    files["run"] = str(_run_folder(d / "run"))
    files["dir"] = str(d)
    return files


def _run_folder(run: Path) -> Path:
    """A complete run folder as `wither simulate` writes it (two rows of the 1k-tet sphere at rest)."""
    import wither_jax as wj

    model = wj.load_model(MESHES / "sphere_r35mm_1k.node")
    run.mkdir()
    rows = 2
    np.savez_compressed(run / "frames.npz", step=np.arange(rows), time_s=np.arange(rows) * 3600.0,
                        positions=np.repeat(model.rest_nodes[None], rows, 0).astype(np.float32),
                        phi=np.ones((rows, model.n_tets), np.float32), rest_nodes=model.rest_nodes, tets=model.tets,
                        material=model.material, boundary_faces=model.boundary_faces, face_owner=model.face_owner)
    from wither_jax._run_files import CURVE_COLUMNS

    (run / "curve.csv").write_text(",".join(CURVE_COLUMNS) + "\n" + "".join(",".join(["1"] * len(CURVE_COLUMNS)) + "\n" for _ in range(rows)))
    (run / "summary.json").write_text(json.dumps({"mesh": {"source": "sphere"}, "skin": {"model": "texture"}}))
    return run


# ----------------------------------------------------------------- the table


@dataclasses.dataclass(frozen=True)
class Case:
    """``make(folder, base)`` writes the case's files into ``folder`` and returns the arguments
    (``--out`` is added: ``out`` says how); the one stderr line must hold ``said``."""

    id: str
    make: object
    said: str
    out: str = "dir"  # "dir": --out FOLDER --overwrite; "file": --out FILE --overwrite (calibrate); "sweep": --out FOLDER (batch)


def _mesh_cases():
    """(id, files writer -> mesh path, the words): one defect of a mesh file each."""
    s, f = SPHERE.vertices, SPHERE.faces
    nan = s.copy()
    nan[4, 1] = np.nan
    inf = s.copy()
    inf[7, 2] = np.inf
    flat = s.copy()
    flat[:, 2] = 0.0
    holed = f[3:]
    two = trimesh.util.concatenate([SPHERE, _sphere(centre=(0.1, 0.0, 0.0))])
    nested = trimesh.util.concatenate([SPHERE, trimesh.Trimesh(s * 0.3, f[:, ::-1])])
    cut = len(SPHERE_OBJ)

    def obj(text):
        return lambda d, b: _write(d, "m.obj", text)

    def exported(mesh, suffix):
        def make(d, b):
            mesh.export(d / f"m.{suffix}")
            return str(d / f"m.{suffix}")
        return make

    return [
        ("obj-nan", obj(_obj_text(nan, f)), "NaN or infinity (vertex 5)"),
        ("obj-inf", obj(_obj_text(inf, f)), "NaN or infinity (vertex 8)"),
        ("obj-flat", obj(_obj_text(flat, f)), "flat (no extent along z)"),
        ("obj-tiny-1e-9m", obj(_obj_text(s * 1e-9 / 0.06, f)), "too small to mesh"),
        ("obj-tiny-points-to-scale", obj(_obj_text(s * 1e-9 / 0.06, f)), "--scale"),
        ("obj-1e6m", obj(_obj_text(s * 1e6 / 0.06, f)), "1e+06 m across"),
        ("obj-in-mm", obj(_obj_text(s * 1000, f)), "--scale 0.001"),
        ("obj-0.5mm", obj(_obj_text(s * 5e-4 / 0.06, f)), "outside the 1 mm .. 3 m of a fruit"),
        ("obj-two-spheres", obj(_obj_text(two.vertices, two.faces)), "2 separate closed pieces"),
        ("obj-sphere-in-sphere", obj(_obj_text(nested.vertices, nested.faces)), "--core"),
        ("obj-holed", obj(_obj_text(s, holed)), "not watertight"),
        ("obj-truncated-in-vertices", obj(SPHERE_OBJ[: cut // 4]), "truncated"),
        ("obj-truncated-mid-vertex", obj(SPHERE_OBJ[: SPHERE_OBJ.index("\n", 40) - 3]), "truncated"),
        ("obj-truncated-in-faces", obj(SPHERE_OBJ[: cut - 5]), "truncated"),
        ("obj-truncated-mid-face", obj(SPHERE_OBJ[: SPHERE_OBJ.rindex("f ") + 4]), "truncated"),
        ("obj-face-out-of-range", obj(SPHERE_OBJ + "f 1 2 9999\n"), "vertex 9999"),
        ("obj-no-faces", obj("v 0 0 0\nv 1 0 0\nv 0 1 0\n"), "no faces"),
        ("obj-empty", obj(""), "no triangles"),
        ("obj-comments-only", obj("# a comment\n# another\n"), "no triangles"),
        ("obj-binary-garbage", lambda d, b: _write(d, "m.obj", bytes(range(256)) * 4), "m.obj"),
        ("obj-inside-out-holed", obj(_obj_text(s, holed[:, ::-1])), "not watertight"),
        ("obj-degenerate-point", obj(_obj_text(np.zeros_like(s), f)), "one point"),
        ("ply-nan", exported(trimesh.Trimesh(nan, f, process=False), "ply"), "NaN or infinity"),
        ("ply-1e6m", exported(trimesh.Trimesh(s * 1e6 / 0.06, f, process=False), "ply"), "1e+06 m across"),
        ("ply-two-spheres", exported(two, "ply"), "2 separate closed pieces"),
        ("ply-truncated", lambda d, b: _write(d, "m.ply", Path(b["ply"]).read_bytes()[:300]), "m.ply"),
        ("ply-empty", lambda d, b: _write(d, "m.ply", b""), "m.ply"),
        ("stl-flat", exported(trimesh.Trimesh(flat, f, process=False), "stl"), "flat"),
        ("stl-holed", exported(trimesh.Trimesh(s, holed, process=False), "stl"), "not watertight"),
        ("stl-1e6m", exported(trimesh.Trimesh(s * 1e6 / 0.06, f, process=False), "stl"), "1e+06 m across"),
        ("stl-truncated", lambda d, b: _write(d, "m.stl", Path(b["stl"]).read_bytes()[:1000]), "m.stl"),
        ("stl-garbage", lambda d, b: _write(d, "m.stl", b"solid x\nfacet normal nan nan\n"), "m.stl"),
        ("mesh-is-a-folder", lambda d, b: str((d / "meshdir.obj").mkdir() or d / "meshdir.obj"), "is a folder"),
        ("mesh-missing", lambda d, b: str(d / "none.obj"), "not found"),
        ("mesh-unknown-format", lambda d, b: _write(d, "m.xyz", "1 2 3\n"), "unknown mesh format"),
    ]


def _tetgen(node=None, ele=None, face=None):
    def make(d, b):
        _write(d, "t.node", b["node_text"] if node is None else node(b["node_text"]))
        if ele is not False:
            _write(d, "t.ele", b["ele_text"] if ele is None else ele(b["ele_text"]))
        if face is not None:
            _write(d, "t.face", face)
        return str(d / "t.node")
    return make


def _scaled_nodes(factor):
    def edit(text):
        lines = text.splitlines()
        out = lines[:2]
        for ln in lines[2:]:
            i, x, y, z = ln.split()
            out.append(f"{i} {float(x) * factor!r} {float(y) * factor!r} {float(z) * factor!r}")
        return "\n".join(out) + "\n"
    return edit


def _tetgen_cases():
    return [
        ("tetgen-header-lies", _tetgen(node=lambda t: t.replace("259 3 0 0", "300 3 0 0")), "header says 300"),
        ("tetgen-nan-node", _tetgen(node=lambda t: t.replace("-0.035 0 0", "nan 0 0", 1)), "NaN or inf"),
        ("tetgen-text-field", _tetgen(node=lambda t: t.replace("-0.035 0 0", "x 0 0", 1)), "non-numeric field"),
        ("tetgen-2d", _tetgen(node=lambda t: t.replace("259 3 0 0", "259 2 0 0")), "only 3-D"),
        ("tetgen-node-out-of-range", _tetgen(ele=lambda t: t.replace("0 162 188 209 191", "0 162 188 209 9999")), "out of range"),
        ("tetgen-no-ele", _tetgen(ele=False), "t.ele: file not found"),
        ("tetgen-empty-ele", _tetgen(ele=lambda t: ""), "empty file"),
        ("tetgen-flat-tet", _tetgen(ele=lambda t: t.replace("0 162 188 209 191", "0 162 162 209 191")), "the same node twice"),
        ("tetgen-1e6m", _tetgen(node=_scaled_nodes(1e6 / 0.07)), "1e+06 m across"),
        ("tetgen-in-mm", _tetgen(node=_scaled_nodes(1000.0)), "--scale 0.001"),
        ("tetgen-binary", _tetgen(node=lambda t: "\x00\xff" * 50), "t.node"),
        ("tetgen-float-index", _tetgen(ele=lambda t: t.replace("0 162 188 209 191", "0 162.5 188 209 191")), "not an integer"),
    ]


def _mesh_command(command):
    """Wrap a mesh-file case as a run of ``command`` that reads it (mesh, simulate, fit)."""
    def wrap(make):
        def argv(d, b):
            path = make(d, b)
            if command == "mesh":
                return ["mesh", path]
            if command == "simulate":
                return ["simulate", "--mesh", path, "--steps", "2", "--quiet"]
            target = _write(d, "target.csv", "time_days,mass_g\n0,100\n1,99\n2,98\n3,97\n")
            return ["fit", "--target", target, "--fit", "ks", "--mesh", path, "--quiet"]
        return argv
    return wrap


def _photos(d: Path, b, rows, header="path,time_days", mass=None, extra=()):
    """``wither photos`` on a table of ``rows`` ((photo index or path, time)), the board and optional readings."""
    table = header + "\n" + "".join(f"{b['photos'][p] if isinstance(p, int) else p},{t}\n" for p, t in rows)
    argv = ["photos", "--photos", _write(d, "photos.csv", table), "--board", b["board"], "--quiet", *extra]
    if mass is not None:
        argv += ["--mass", _write(d, "mass.csv", mass)]
    return argv


TWO_DAYS = [(0, 0), (1, 0), (2, 0), (3, 2), (4, 2), (5, 2)]


def _manifest(d: Path, masks, times=None, camera=None, doc=None):
    """``wither fit --silhouettes`` on a manifest of the given masks (arrays), one 32x32 camera."""
    cam = {"name": "c", "width": 32, "height": 32, "yfov": 0.5, "pose": np.eye(4).tolist(), **(camera or {})}
    obs = [{"time_s": (times or [86400.0 * k for k in range(len(masks))])[k], "camera": "c", "mask": Path(_png(d, f"m{k}.png", m)).name}
           for k, m in enumerate(masks)]
    text = json.dumps(doc if doc is not None else {"cameras": [cam], "observations": obs})
    return ["fit", "--silhouettes", _write(d, "manifest.json", text), "--fit", "ks", "--quiet"]


DISC = (np.add.outer((np.arange(32) - 15.5) ** 2, (np.arange(32) - 15.5) ** 2) < 100) * 255


def _sweep(text):
    return lambda d, b: ["batch", _write(d, "sweep.toml", text), "--quiet"]


def _run_with(edit):
    """``wither render`` of a copy of the good run folder, spoilt by ``edit(folder)``."""
    def make(d, b):
        import shutil

        run = d / "run"
        shutil.copytree(b["run"], run)
        edit(run)
        return ["render", str(run), "--quiet"]
    return make


def _truncate(name, keep=0.5):
    def edit(run):
        data = (run / name).read_bytes()
        (run / name).write_bytes(data[: int(len(data) * keep)])
    return edit


def _frames_without(key=None, **replace):
    def edit(run):
        with np.load(run / "frames.npz") as z:
            arrays = {k: z[k] for k in z.files if k != key}
        arrays.update(replace)
        np.savez(run / "frames.npz", **arrays)
    return edit


def _spoilt(argv, path: Path, content: bytes):
    """``argv``, after ``path`` (one of the files it names) is overwritten with ``content``."""
    path.write_bytes(content)
    return argv


def _calibrate(photos, board=None):
    def make(d, b):
        return ["calibrate", *[b["photos"][p] if isinstance(p, int) else p(d, b) for p in photos],
                "--board", board(d) if board else b["board"]]
    return make


def _copy_of_photo(k):
    return lambda d, b: _write(d, f"copy{k}_{np.random.default_rng(k).integers(1 << 30)}.jpg", Path(b["photos"][0]).read_bytes())


CASES = [
    # mesh files, through each command that reads one
    *[Case(f"{cmd}:{cid}", _mesh_command(cmd)(make), said) for cmd in ("mesh", "simulate", "fit")
      for cid, make, said in _mesh_cases() + _tetgen_cases()
      if not (cmd == "mesh" and cid.startswith("tetgen"))],
    Case("mesh:tetgen-input", lambda d, b: ["mesh", _tetgen()(d, b), "--edge-length", "0.01"], "apply to surface meshes"),
    Case("mesh:edge-length-negative", lambda d, b: ["mesh", b["obj"], "--edge-length", "-1"], "--edge-length must be positive"),
    Case("mesh:scale-nan", lambda d, b: ["mesh", b["obj"], "--scale", "nan"], "--scale must be a positive number"),
    Case("mesh:core-is-a-folder", lambda d, b: ["mesh", b["obj"], "--core", b["dir"]], "is a folder"),
    # simulate: times, counts and sizes against what a run holds
    Case("simulate:days-1e300", lambda d, b: ["simulate", "--days", "1e300"], "a run holds at most 16777216"),
    Case("simulate:days-inf", lambda d, b: ["simulate", "--days", "inf"], "--days must be positive"),
    Case("simulate:dt-tiny", lambda d, b: ["simulate", "--days", "30", "--dt", "1e-300"], "--days"),
    Case("simulate:steps-1e11", lambda d, b: ["simulate", "--steps", "100000000000"], "--steps must be in 1..16777216"),
    Case("simulate:steps-0", lambda d, b: ["simulate", "--steps", "0"], "--steps must be in 1.."),
    Case("simulate:save-every-0", lambda d, b: ["simulate", "--steps", "2", "--save-every", "0"], "--save-every must be at least 1"),
    Case("simulate:rows-beyond-memory", lambda d, b: ["simulate", "--steps", "16000000", "--save-every", "1", "--quiet"], "larger --save-every"),
    Case("simulate:scale-1e6-embedded", lambda d, b: ["simulate", "--steps", "2", "--scale", "1e6"], "--allow-any-size"),
    Case("simulate:scale-1e-6-embedded", lambda d, b: ["simulate", "--steps", "2", "--scale", "1e-6"], "outside the 1 mm .. 3 m"),
    Case("simulate:size-without-mesh", lambda d, b: ["simulate", "--steps", "2", "--size", "0.05"], "need a surface --mesh"),
    Case("simulate:rh-2", lambda d, b: ["simulate", "--steps", "2", "--rh", "2"], "rh must be"),
    Case("simulate:ks-nan", lambda d, b: ["simulate", "--steps", "2", "--ks", "nan"], "--ks"),
    Case("simulate:unknown-fruit", lambda d, b: ["simulate", "--steps", "2", "--fruit", "durian"], "unknown fruit"),
    Case("simulate:fruits-file-broken", lambda d, b: ["simulate", "--steps", "2", "--fruits", _write(d, "f.toml", "[apple\n")], "f.toml"),
    Case("simulate:fruits-file-folder", lambda d, b: ["simulate", "--steps", "2", "--fruit", "x", "--fruits", b["dir"]], "fruits file"),
    Case("simulate:skin-flag-without-shell", lambda d, b: ["simulate", "--steps", "2", "--skin-thickness", "1e-4"], "need --skin shell"),
    # board
    Case("board:marker-0.001mm", lambda d, b: ["board", "--square-mm", "30", "--marker-mm", "0.001"], "--marker-mm is 0.001 mm"),
    Case("board:square-1e6mm", lambda d, b: ["board", "--square-mm", "1e6", "--marker-mm", "5e5"], "--square-mm is 1e+06 mm"),
    Case("board:square-1000mm", lambda d, b: ["board", "--square-mm", "1000", "--marker-mm", "700"], "1 to 500 mm"),
    Case("board:beyond-memory", lambda d, b: ["board", "--squares", "44x44", "--dictionary", "DICT_7X7_1000", "--square-mm", "500",
                                              "--marker-mm", "400"], "GB of memory"),
    Case("board:marker-not-smaller", lambda d, b: ["board", "--marker-mm", "40"], "must be smaller"),
    Case("board:marker-nan", lambda d, b: ["board", "--marker-mm", "nan"], "--marker-mm must be a positive number"),
    Case("board:squares-1x5", lambda d, b: ["board", "--squares", "1x5"], "--squares (its width) must be an integer in 2..100"),
    Case("board:squares-5x500", lambda d, b: ["board", "--squares", "5x500"], "--squares (its height)"),
    Case("board:squares-text", lambda d, b: ["board", "--squares", "seven"], "--squares must look like 7x5"),
    Case("board:squares-3x3", lambda d, b: ["board", "--squares", "3x3"], "calibration needs at least 8"),
    Case("board:too-many-markers", lambda d, b: ["board", "--squares", "30x30"], "holds 100"),
    Case("board:unknown-dictionary", lambda d, b: ["board", "--dictionary", "DICT_9X9"], "unknown ArUco dictionary"),
    Case("board:out-is-a-file", lambda d, b: ["board", "--out", _write(d, "afile", MARK)], "not a folder"),
    # calibrate and board.json
    Case("calibrate:one-photo-three-times", _calibrate([0, 0, 0]), "is the same photo as"),
    Case("calibrate:copies-of-one-photo", _calibrate([0, _copy_of_photo(1), _copy_of_photo(2)]), "is a copy of"),
    Case("calibrate:two-photos", _calibrate([0, 1]), "at least 3"),
    Case("calibrate:min-corners-2", lambda d, b: _calibrate([0, 1, 2])(d, b) + ["--min-corners", "2"], "--min-corners must be at least 4"),
    Case("calibrate:missing-photo", _calibrate([lambda d, b: str(d / "gone.jpg"), 0, 1]), "gone.jpg"),
    Case("calibrate:unreadable-photo", _calibrate([0, 1, 2]), "cannot read the image"),
    *[Case(f"calibrate:board-{cid}", _calibrate([0, 1, 2], board=lambda d, t=text: _write(d, "b.json", t)), said) for cid, text, said in [
        ("square_m-30", json.dumps({**BOARD, "square_m": 30, "marker_m": 22}), "square_m is 30 m"),
        ("square_m-mm-hint", json.dumps({**BOARD, "square_m": 30, "marker_m": 22}), "30 mm is 0.03"),
        ("marker_m-tiny", json.dumps({**BOARD, "marker_m": 1e-7}), "marker_m is 1e-07 m"),
        ("square_m-string", json.dumps({**BOARD, "square_m": "0.03"}), "square_m must be a positive number of metres"),
        ("square_m-true", json.dumps({**BOARD, "square_m": True}), "square_m must be"),
        ("squares_x-float", json.dumps({**BOARD, "squares_x": 7.5}), "squares_x must be an integer"),
        ("missing-key", json.dumps({k: v for k, v in BOARD.items() if k != "marker_m"}), "missing marker_m"),
        ("extra-key", json.dumps({**BOARD, "dpi": 600}), "unknown dpi"),
        ("not-json", "{", "not valid JSON"),
        ("a-list", "[1, 2]", "expected a JSON object"),
        ("latin-1", b"\xff\xfe{}".decode("latin-1"), "b.json"),
        ("dictionary-number", json.dumps({**BOARD, "dictionary": 5}), "dictionary must be a string"),
    ]],
    Case("calibrate:board-missing", _calibrate([0, 1, 2], board=lambda d: str(d / "none.json")), "board file not found"),
    # photos: the table, the readings and the times
    Case("photos:time-1e300", lambda d, b: _photos(d, b, TWO_DAYS[:3] + [(3, 1e300), (4, 1e300)]), "a run holds at most"),
    Case("photos:time-inf", lambda d, b: _photos(d, b, TWO_DAYS[:3] + [(3, "inf"), (4, "inf")]), "finite number >= 0"),
    Case("photos:time-negative", lambda d, b: _photos(d, b, TWO_DAYS[:3] + [(3, -1), (4, -1)]), "line 5: time_days"),
    Case("photos:time-text", lambda d, b: _photos(d, b, TWO_DAYS[:3] + [(3, "two"), (4, 2)]), "time_days must be a number"),
    Case("photos:duplicated-row", lambda d, b: _photos(d, b, TWO_DAYS + [(5, 2)]), "line 8: photo"),
    Case("photos:one-photo-two-days", lambda d, b: _photos(d, b, TWO_DAYS[:3] + [(0, 2), (4, 2)]), "is the same photo as"),
    Case("photos:single-day", lambda d, b: _photos(d, b, TWO_DAYS[:3]), "every photo is of one day"),
    Case("photos:one-view-a-day", lambda d, b: _photos(d, b, TWO_DAYS[:4]), "only one photo at day 2"),
    Case("photos:missing-photo", lambda d, b: _photos(d, b, TWO_DAYS + [("gone.jpg", 2)]), "photo 'gone.jpg' not found"),
    Case("photos:no-rows", lambda d, b: _photos(d, b, []), "at least one row"),
    Case("photos:wrong-header", lambda d, b: _photos(d, b, TWO_DAYS, header="file,day"), "missing: path, time_days"),
    Case("photos:not-utf8", lambda d, b: ["photos", "--photos", _write(d, "p.csv", b"path,time_days\n\xff\xfe,1\n"), "--board", b["board"]], "p.csv"),
    Case("photos:table-is-a-folder", lambda d, b: ["photos", "--photos", b["dir"], "--board", b["board"]], "cannot read the photo table"),
    Case("photos:board-square_m-30", lambda d, b: ["photos", "--photos", _photos(d, b, TWO_DAYS)[2], "--board",
                                                    _write(d, "b.json", json.dumps({**BOARD, "square_m": 30}))], "square_m is 30 m"),
    Case("photos:mass-before-photos", lambda d, b: _photos(d, b, [(p, t + 3) for p, t in TWO_DAYS], mass="time_days,mass_g\n1,100\n4,99\n5,98\n"),
         "before the first photos"),
    Case("photos:mass-1e300", lambda d, b: _photos(d, b, TWO_DAYS, mass="time_days,mass_g\n0,100\n1,99\n1e300,98\n"), "the last reading"),
    Case("photos:mass-volume", lambda d, b: _photos(d, b, TWO_DAYS, mass="time_days,volume_ml\n0,100\n1,99\n"), "need a mass column"),
    Case("photos:mass-sigma-volume", lambda d, b: _photos(d, b, TWO_DAYS, mass="time_days,mass_g,sigma_ml\n0,100,1\n1,99,1\n"), "sigma_ml is an uncertainty of volume"),
    Case("photos:mass-unknown-column", lambda d, b: _photos(d, b, TWO_DAYS, mass="time_days,mass_g,note\n0,100,a\n1,99,b\n"), "unknown column 'note'"),
    Case("photos:mass-repeated-day", lambda d, b: _photos(d, b, TWO_DAYS, mass="time_days,mass_g\n0,100\n0,99\n"), "strictly increasing"),
    Case("photos:mass-sigma-zero", lambda d, b: _photos(d, b, TWO_DAYS, mass="time_days,mass_g,sigma_g\n0,100,0\n1,99,0\n"), "uncertainty must be a positive"),
    Case("photos:day-size-free-no-mass", lambda d, b: _photos(d, b, TWO_DAYS, extra=["--day-size", "free"]), "--day-size free needs --mass"),
    Case("photos:fruit-size", lambda d, b: _photos(d, b, TWO_DAYS, extra=["--fruit-size-mm", "-5"]), "--fruit-size-mm"),
    Case("photos:fit-px", lambda d, b: _photos(d, b, TWO_DAYS, extra=["--fit-px", "8"]), "--fit-px must be at least 32"),
    Case("photos:rest-degree", lambda d, b: _photos(d, b, TWO_DAYS, extra=["--rest-degree", "40"]), "--rest-degree must be 2 to 16"),
    Case("photos:outline-error-px", lambda d, b: _photos(d, b, TWO_DAYS, extra=["--outline-error-px", "-0.1"]), "--outline-error-px"),
    Case("photos:mass-sigma-flag", lambda d, b: _photos(d, b, TWO_DAYS, extra=["--mass-sigma-g", "inf"]), "--mass-sigma-g"),
    Case("photos:mesh-given", lambda d, b: _photos(d, b, TWO_DAYS, extra=["--mesh", b["obj"]]), "--mesh is not used here"),
    Case("photos:dt-zero", lambda d, b: _photos(d, b, TWO_DAYS, extra=["--dt", "0"]), "--dt must be a positive"),
    Case("photos:unknown-parameter", lambda d, b: _photos(d, b, TWO_DAYS, extra=["--fit", "ks,colour"]), "colour"),
    # fit: curves and manifests
    *[Case(f"fit:target-{cid}", lambda d, b, t=text: ["fit", "--target", _write(d, "t.csv", t), "--fit", "ks"], said) for cid, text, said in [
        ("time-1e300", "time_days,mass_g\n0,100\n1,99\n1e300,98\n", "the last time"),
        ("one-point", "time_days,mass_g\n0,100\n", "at least two points"),
        ("too-few-points", "time_days,mass_g\n0,100\n1,99\n", "cannot determine"),
        ("nan-value", "time_days,mass_g\n0,100\n1,nan\n2,98\n", "NaN or infinite"),
        ("negative-time", "time_days,mass_g\n-1,100\n1,99\n2,98\n", "non-negative"),
        ("decreasing", "time_days,mass_g\n0,100\n2,99\n1,98\n", "strictly increasing"),
        ("zero-mass", "time_days,mass_g\n0,100\n1,0\n2,98\n", "must be positive"),
        ("two-time-columns", "time_days,time_h,mass_g\n0,0,100\n1,24,99\n2,48,98\n", "exactly one time column"),
        ("no-value", "time_days\n0\n1\n2\n", "exactly one value column"),
        ("ragged", "time_days,mass_g\n0,100\n1\n2,98\n", "has 1 fields"),
        ("text-cell", "time_days,mass_g\n0,100\n1,lots\n2,98\n", "non-numeric"),
        ("empty", "", "empty file"),
        ("header-twice", "time_days,mass_g,mass_g\n0,100,1\n1,99,1\n2,98,1\n", "appears twice"),
        ("two-sigmas", "time_days,mass_g,sigma,sigma_g\n0,100,1,1\n1,99,1,1\n2,98,1,1\n", "more than one uncertainty"),
        ("binary", "\x00\x01\x02", "t.csv"),
    ]],
    Case("fit:target-missing", lambda d, b: ["fit", "--target", str(d / "none.csv"), "--fit", "ks"], "target curve not found"),
    Case("fit:target-folder", lambda d, b: ["fit", "--target", b["dir"], "--fit", "ks"], "cannot read target curve"),
    Case("fit:no-target", lambda d, b: ["fit", "--fit", "ks"], "give a target curve"),
    Case("fit:empty-fit", lambda d, b: ["fit", "--target", _write(d, "t.csv", "time_days,mass_g\n0,1\n1,0.9\n2,0.8\n"), "--fit", ","], "--fit needs at least one"),
    Case("fit:smoothness-nan", lambda d, b: ["fit", "--target", _write(d, "t.csv", "time_days,mass_g\n0,1\n1,0.9\n2,0.8\n"), "--fit", "ks",
                                             "--smoothness", "nan"], "--smoothness must be a number >= 0"),
    Case("fit:dt-1e-300", lambda d, b: ["fit", "--target", _write(d, "t.csv", "time_days,mass_g\n0,1\n1,0.9\n2,0.8\n"), "--fit", "ks",
                                        "--dt", "1e-300"], "the last time"),
    Case("fit:manifest-all-white", lambda d, b: _manifest(d, [DISC, np.full((32, 32), 255)]), "the mask is all fruit"),
    Case("fit:manifest-all-black", lambda d, b: _manifest(d, [DISC, np.zeros((32, 32))]), "the mask is empty"),
    Case("fit:manifest-inverted", lambda d, b: _manifest(d, [DISC, 255 - DISC]), "is it inverted"),
    Case("fit:manifest-time-1e300", lambda d, b: _manifest(d, [DISC, DISC], times=[0.0, 1e300]), "the last observation"),
    Case("fit:manifest-time-negative", lambda d, b: _manifest(d, [DISC, DISC], times=[0.0, -5.0]), "time_s must be >= 0"),
    Case("fit:manifest-mask-size", lambda d, b: _manifest(d, [DISC, DISC[:16]]), "is 32x16 but camera"),
    Case("fit:manifest-pose-nan", lambda d, b: _manifest(d, [DISC, DISC], camera={"pose": [[float("nan")] * 4] * 4}), "pose must be a 4x4"),
    Case("fit:manifest-not-json", lambda d, b: ["fit", "--silhouettes", _write(d, "m.json", "{"), "--fit", "ks"], "not valid JSON"),
    Case("fit:manifest-a-list", lambda d, b: ["fit", "--silhouettes", _write(d, "m.json", "[]"), "--fit", "ks"], "must be a JSON object"),
    Case("fit:manifest-no-cameras", lambda d, b: _manifest(d, [DISC], doc={"cameras": [], "observations": []}), "'cameras' must be a non-empty list"),
    Case("fit:manifest-unknown-camera", lambda d, b: _manifest(d, [DISC], doc={"cameras": [{"name": "c", "width": 32, "height": 32, "yfov": 0.5,
                                                                                           "pose": np.eye(4).tolist()}],
                                                                              "observations": [{"time_s": 0, "camera": "z", "mask": "m0.png"}]}), "unknown camera 'z'"),
    Case("fit:manifest-mask-missing", lambda d, b: _manifest(d, [DISC], doc={"cameras": [{"name": "c", "width": 32, "height": 32, "yfov": 0.5,
                                                                                         "pose": np.eye(4).tolist()}],
                                                                            "observations": [{"time_s": 0, "camera": "c", "mask": "gone.png"}]}), "mask file not found"),
    Case("fit:manifest-mask-garbage", lambda d, b: _spoilt(_manifest(d, [DISC]), d / "m0.png", b"\x89PNG broken"), "cannot read mask"),
    Case("fit:manifest-sigma-inf", lambda d, b: _manifest(d, [DISC, DISC]) + ["--sigma", "inf"], "--sigma must be a positive"),
    Case("fit:manifest-and-target", lambda d, b: _manifest(d, [DISC, DISC]) + ["--target", "t.csv"], "not both"),
    # render: the run folder
    Case("render:frames-truncated", _run_with(_truncate("frames.npz")), "is it truncated"),
    Case("render:frames-empty", _run_with(_truncate("frames.npz", 0.0)), "frames.npz"),
    Case("render:frames-not-zip", _run_with(lambda r: (r / "frames.npz").write_text("not a zip")), "frames.npz"),
    Case("render:frames-without-positions", _run_with(_frames_without("positions")), "lacks positions"),
    Case("render:frames-bad-shape", _run_with(_frames_without(phi=np.ones((2, 5), np.float32))), "phi has shape (2, 5)"),
    Case("render:frames-tets-out-of-range", _run_with(_frames_without(tets=np.full((977, 4), 10**6))), "tets refers to nodes"),
    Case("render:frames-nan", _run_with(_frames_without(positions=np.full((2, 259, 3), np.nan, np.float32))), "non-finite positions"),
    Case("render:frames-object-array", _run_with(lambda r: np.savez(r / "frames.npz", positions=np.array([{}], dtype=object))), "frames.npz"),
    Case("render:summary-truncated", _run_with(_truncate("summary.json")), "summary"),
    Case("render:summary-a-list", _run_with(lambda r: (r / "summary.json").write_text("[]")), "expected a JSON object"),
    Case("render:summary-mesh-number", _run_with(lambda r: (r / "summary.json").write_text('{"mesh": 3}')), "summary.json"),
    Case("render:curve-missing-column", _run_with(lambda r: (r / "curve.csv").write_text("step\n0\n")), "curve.csv"),
    Case("render:curve-text-cell", _run_with(lambda r: (r / "curve.csv").write_text((r / "curve.csv").read_text().replace("1", "x", 3))), "curve.csv"),
    Case("render:no-frames", _run_with(lambda r: (r / "frames.npz").unlink()), "missing frames.npz"),
    Case("render:not-a-folder", lambda d, b: ["render", _write(d, "run.txt", "x")], "not a folder"),
    Case("render:missing", lambda d, b: ["render", str(d / "none")], "run folder not found"),
    Case("render:size-huge", lambda d, b: ["render", b["run"], "--size", "100000"], "--size must be 16..8192"),
    Case("render:views-0", lambda d, b: ["render", b["run"], "--views", "0"], "--views must be in 1..36"),
    Case("render:fps-nan", lambda d, b: ["render", b["run"], "--fps", "nan"], "--fps must be positive"),
    Case("render:water-range", lambda d, b: ["render", b["run"], "--water-range", "50,10"], "--water-range needs"),
    Case("render:texture-size", lambda d, b: ["render", b["run"], "--texture-size", "99999"], "--texture-size"),
    # masks
    Case("masks:no-object", lambda d, b: ["masks", _png(d, "plain.png", np.full((40, 40, 3), 200)), "--distance", "1", "--yfov", "30"], "plain.png: no object found"),
    Case("masks:photo-missing", lambda d, b: ["masks", str(d / "gone.png"), "--distance", "1", "--yfov", "30"], "photo not found"),
    Case("masks:photo-garbage", lambda d, b: ["masks", _write(d, "bad.png", b"garbage"), "--distance", "1", "--yfov", "30"], "cannot read photo"),
    Case("masks:photo-tiny", lambda d, b: ["masks", _png(d, "tiny.png", np.zeros((2, 2, 3))), "--distance", "1", "--yfov", "30"], "tiny.png"),
    Case("masks:sizes-differ", lambda d, b: ["masks", _png(d, "a.png", np.zeros((40, 40, 3))), _png(d, "b.png", np.zeros((30, 40, 3))),
                                             "--distance", "1", "--yfov", "30"], "same size"),
    Case("masks:distance-negative", lambda d, b: ["masks", _png(d, "a.png", DISC), "--distance", "-1", "--yfov", "30"], "--distance must be positive"),
    Case("masks:yfov-200", lambda d, b: ["masks", _png(d, "a.png", DISC), "--distance", "1", "--yfov", "200"], "--yfov must be in"),
    Case("masks:times-count", lambda d, b: ["masks", _png(d, "a.png", DISC), "--distance", "1", "--yfov", "30", "--times", "0,1"], "--times needs 1"),
    Case("masks:times-nan", lambda d, b: ["masks", _png(d, "a.png", DISC), "--distance", "1", "--yfov", "30", "--times", "nan"], "--times must be finite"),
    Case("masks:azimuth-text", lambda d, b: ["masks", _png(d, "a.png", DISC), "--distance", "1", "--yfov", "30", "--azimuth", "north"], "--azimuth"),
    Case("masks:turntable-0", lambda d, b: ["masks", _png(d, "a.png", DISC), "--distance", "1", "--yfov", "30", "--turntable", "0"], "--turntable"),
    # batch: the sweep file
    Case("batch:not-toml", _sweep("method = \n"), "cannot read sweep file"),
    Case("batch:unknown-key", _sweep("colour = 1\n"), "unknown keys ['colour']"),
    Case("batch:days-1e300", _sweep("days = 1e300\n"), "a run holds at most"),
    Case("batch:steps-1e12", _sweep("steps = 1000000000000\n"), "steps must be at most 16777216"),
    Case("batch:days-and-steps", _sweep("days = 3\nsteps = 4\n"), "not both"),
    Case("batch:samples-0", _sweep('method = "lhs"\nsamples = 0\n'), "samples must be at least 1"),
    Case("batch:too-many-runs", _sweep('method = "random"\nsamples = 100000000\n[parameters]\nks = { min = 1.0, max = 2.0 }\n'), "at most 10 million"),
    Case("batch:grid-1e12", _sweep("[parameters]\nks = { min = 1.0, max = 2.0, num = 1000000 }\nrh = { min = 0.1, max = 0.9, num = 1000000 }\n"), "at most 10 million"),
    Case("batch:rh-range", _sweep("[parameters]\nrh = { min = 0.2, max = 3.0, num = 3 }\n"), "parameters.rh"),
    Case("batch:ks-in-constant-mode", _sweep('mode = "constant"\n[parameters]\nks = [1.0]\n'), "ks only acts in physical mode"),
    Case("batch:unknown-fruit", _sweep('fruit = "durian"\n'), "durian"),
    Case("batch:chunk-negative", lambda d, b: _sweep("days = 1\n")(d, b) + ["--chunk", "-1"], "--chunk must not be negative"),
    Case("batch:memory-nan", lambda d, b: _sweep("days = 1\n")(d, b) + ["--memory-gb", "nan"], "--memory-gb must be positive"),
    Case("batch:sweep-missing", lambda d, b: ["batch", str(d / "none.toml")], "sweep file not found"),
    Case("batch:sweep-is-a-folder", lambda d, b: ["batch", b["dir"]], "cannot read sweep file"),
]

@pytest.mark.parametrize("case", CASES, ids=[c.id for c in CASES])
def test_refused_in_one_line_and_nothing_lost(case, base, tmp_path, capsys):
    work = tmp_path / "in"
    work.mkdir()
    argv = case.make(work, base)
    if case.out == "file" or argv[0] == "calibrate":
        out = tmp_path / "cameras.json"
        out.write_text(MARK)
        argv += ["--out", str(out), "--overwrite"]
    elif "--out" in argv:  # a case about --out itself
        out = Path(argv[argv.index("--out") + 1])
        argv += ["--overwrite"]
    else:
        out = tmp_path / "out"
        out.mkdir()
        (out / "marked.txt").write_text(MARK)
        argv += ["--out", str(out)] + ([] if argv[0] == "batch" else ["--overwrite"])
    before = sorted(p.name for p in tmp_path.iterdir())
    status = main(argv)
    captured = capsys.readouterr()
    err = captured.err
    assert status == 2, (status, err, captured.out[-500:])
    assert err.startswith("error: ") and err.endswith("\n") and err.count("\n") == 1, err
    assert "Traceback" not in err + captured.out
    assert case.said in err, err
    if out.is_dir():
        assert (out / "marked.txt").read_text() == MARK and [p.name for p in out.iterdir()] == ["marked.txt"]
    else:
        assert out.read_text() == MARK
    assert sorted(p.name for p in tmp_path.iterdir()) == before  # no temporary folder left beside it


def test_the_table_covers_every_command_and_file_kind():
    """Every subcommand is in the table, and each input file kind has cases of its own."""
    commands = {c.id.split(":")[0] for c in CASES}
    assert commands == {"mesh", "simulate", "board", "calibrate", "photos", "fit", "render", "masks", "batch"}
    ids = " ".join(c.id for c in CASES)
    for kind in ("obj-", "ply-", "stl-", "tetgen-", "photos:", "mass-", "board-", "manifest-", "batch:", "render:frames", "target-"):
        assert ids.count(kind) >= 3, kind
    assert len(CASES) >= 200, len(CASES)


# ----------------------------------------------------------------- property tests of the readers


#: The property tests of the readers: name -> (the check, its hypothesis strategies); each runs at
#: both budgets (a fresh `given` each time: hypothesis settles a test's settings once).
READERS = {}


def reader(**strategies):
    def register(check):
        READERS[check.__name__[1:]] = (check, strategies)
        return check
    return register


def _one_of_theirs(read, *args):
    """Call a reader: its result, or None when it refused with one `WitherInputError` line."""
    try:
        return read(*args)
    except WitherInputError as e:
        assert "\n" not in str(e) and str(e), repr(e)
        return None


NUMBERS = st.one_of(st.sampled_from(["0", "1", "-1", "2.5", "1e300", "-1e300", "nan", "inf", "-inf", "1e-300", "", " ", "x", "0x10", "1,5"]),
                    st.floats(allow_nan=True, allow_infinity=True).map(repr), st.integers(-10**20, 10**20).map(str))


@reader(header=st.lists(st.sampled_from(["time_days", "time_h", "time_s", "mass_g", "mass_kg", "volume_ml", "sigma", "sigma_g", "sigma_ml",
                                        "std", "note", "", "TIME_DAYS", " mass_g"]), min_size=0, max_size=4),
       rows=st.lists(st.lists(NUMBERS, min_size=0, max_size=5), max_size=6))
def _curve_reader(tmp_path_factory, header, rows):
    path = tmp_path_factory.mktemp("curve") / "c.csv"
    path.write_text(",".join(header) + "\n" + "".join(",".join(r) + "\n" for r in rows))
    from fitting import load_curve

    curve = _one_of_theirs(load_curve, path)
    if curve is not None:  # what it reads is what a fit can use
        assert curve.n >= 2 and np.all(np.diff(curve.times_s) > 0) and np.all(curve.values > 0) and np.all(np.isfinite(curve.times_s))


@reader(rows=st.lists(st.tuples(st.sampled_from(["p0.jpg", "p1.jpg", "p2.jpg", "p3.jpg", "gone.jpg", "", "photos"]), NUMBERS), max_size=7),
       header=st.sampled_from(["path,time_days", "time_days,path", "path", "path,time_days,extra", ""]))
def _photo_table_reader(tmp_path_factory, rows, header):
    d = tmp_path_factory.mktemp("photos")
    for k in range(4):
        (d / f"p{k}.jpg").write_bytes(bytes([k]) * 16)
    (d / "photos").mkdir()
    (d / "t.csv").write_text(header + "\n" + "".join(f"{p},{t}\n" for p, t in rows))
    from fitting import read_photo_table

    table = _one_of_theirs(read_photo_table, d / "t.csv")
    if table is not None:  # distinct photos, at least two a day, finite times from 0
        assert len(set(table.paths)) == len(table.paths) and min(table.times_s) == 0
        assert all(table.times_s.count(t) >= 2 and np.isfinite(t) for t in table.times_s)


JSON_VALUES = st.recursive(st.one_of(st.none(), st.booleans(), st.integers(-10**6, 10**6), st.floats(), st.text(max_size=8)),
                           lambda inner: st.lists(inner, max_size=4) | st.dictionaries(st.text(max_size=8), inner, max_size=4), max_leaves=12)


@reader(edits=st.dictionaries(st.sampled_from(list(BOARD) + ["extra"]), JSON_VALUES | st.floats(1e-6, 1e3), max_size=3),
       drop=st.sets(st.sampled_from(list(BOARD)), max_size=2))
def _board_reader(tmp_path_factory, edits, drop):
    doc = {k: v for k, v in {**BOARD, **edits}.items() if k not in drop}
    path = tmp_path_factory.mktemp("board") / "b.json"
    path.write_text(json.dumps(doc))
    from fitting.photos import PRINTED_SIZE_M, read_board

    spec = _one_of_theirs(read_board, path)
    if spec is not None:  # a board that can be printed
        assert PRINTED_SIZE_M[0] <= spec.marker_m < spec.square_m <= PRINTED_SIZE_M[1]


@reader(doc=st.one_of(JSON_VALUES, st.fixed_dictionaries({"cameras": st.lists(st.dictionaries(
    st.sampled_from(["name", "width", "height", "yfov", "pose", "znear", "zfar"]), JSON_VALUES | st.just(np.eye(4).tolist()), max_size=7), max_size=2),
    "observations": st.lists(st.dictionaries(st.sampled_from(["time_s", "camera", "mask"]),
                                             JSON_VALUES | st.sampled_from(["m.png", "c", 0.0, 1e300]), max_size=3), max_size=3)})))
def _manifest_reader(tmp_path_factory, doc):
    d = tmp_path_factory.mktemp("manifest")
    _png(d, "m.png", DISC)
    (d / "m.json").write_text(json.dumps(doc))
    from fitting import load_manifest

    _one_of_theirs(load_manifest, d / "m.json")


def _spoil_text(text: str, data) -> str:
    """A good mesh file's text with a few of its tokens, lines or its end spoilt."""
    lines = text.splitlines(keepends=True)
    for _ in range(data.draw(st.integers(1, 3))):
        kind = data.draw(st.sampled_from(["token", "drop", "repeat", "truncate", "insert"]))
        if not lines:
            break
        i = data.draw(st.integers(0, len(lines) - 1))
        if kind == "token":
            toks = lines[i].split()
            if toks:
                toks[data.draw(st.integers(0, len(toks) - 1))] = data.draw(NUMBERS)
                lines[i] = " ".join(toks) + "\n"
        elif kind == "drop":
            del lines[i]
        elif kind == "repeat":
            lines.insert(i, lines[i])
        elif kind == "insert":
            lines.insert(i, data.draw(st.sampled_from(["f 1 2\n", "v 1 2\n", "f 0 0 0\n", "vt 0.5\n", "o x\n", "\x00\n", "f -1 -2 -3\n"])))
        else:
            text_ = "".join(lines)
            lines = [text_[: data.draw(st.integers(0, len(text_)))]]
    return "".join(lines)


@reader(data=st.data())
def _surface_reader(tmp_path_factory, data):
    from wither_jax._meshing import load_surface

    path = tmp_path_factory.mktemp("surface") / "s.obj"
    path.write_text(_spoil_text(SPHERE_OBJ, data))
    mesh = _one_of_theirs(load_surface, path)
    if mesh is not None:  # one closed, outward solid with finite coordinates
        assert mesh.is_watertight and mesh.volume > 0 and mesh.body_count == 1 and np.all(np.isfinite(mesh.vertices))


@reader(suffix=st.sampled_from(["ply", "stl"]), cut=st.floats(0, 1), flip=st.lists(st.tuples(st.floats(0, 1), st.integers(0, 255)), max_size=4))
def _binary_surface_readers(tmp_path_factory, suffix, cut, flip):
    from wither_jax._meshing import load_surface

    d = tmp_path_factory.mktemp("binary")
    good = d / f"good.{suffix}"
    SPHERE.export(good)
    raw = bytearray(good.read_bytes())
    for where, value in flip:
        raw[int(where * (len(raw) - 1))] = value
    path = d / f"s.{suffix}"
    path.write_bytes(bytes(raw[: max(0, int(cut * len(raw)))] if cut < 1 else raw))
    mesh = _one_of_theirs(load_surface, path)
    if mesh is not None:
        assert mesh.is_watertight and mesh.volume > 0 and np.all(np.isfinite(mesh.vertices))


@reader(data=st.data(), which=st.sampled_from(["node", "ele"]))
def _tetgen_reader(tmp_path_factory, data, which):
    import wither_jax as wj

    d = tmp_path_factory.mktemp("tetgen")
    node, ele = (MESHES / "sphere_r35mm_1k.node").read_text(), (MESHES / "sphere_r35mm_1k.ele").read_text()
    (d / "t.node").write_text(_spoil_text(node, data) if which == "node" else node)
    (d / "t.ele").write_text(_spoil_text(ele, data) if which == "ele" else ele)
    model = _one_of_theirs(wj.load_model, d / "t.node")
    if model is not None:
        assert np.all(np.isfinite(model.rest_nodes)) and model.n_tets > 0


@reader(table=st.dictionaries(st.sampled_from(["method", "samples", "seed", "days", "steps", "dt", "save_every", "mode", "fruit", "chunk",
                                              "dtype", "scale", "parameters", "phi_min"]),
                             JSON_VALUES | st.sampled_from(["lhs", "grid", "random", "apple", 1e300, 10**13, -1, 0.5,
                                                            {"ks": [1.0, 2.0]}, {"rh": {"min": 0.1, "max": 0.9, "num": 3}}]), max_size=5))
def _sweep_reader(tmp_path_factory, table):
    from wither_jax.batch._sweep import parse_sweep

    sweep = _one_of_theirs(parse_sweep, table)
    if sweep is not None:
        assert 1 <= sweep.n_steps <= 2**24 and sweep.n_runs >= 1


@pytest.mark.parametrize("budget", [BUDGET, pytest.param(BUDGET_SLOW, marks=pytest.mark.slow)])
@pytest.mark.parametrize("reader", sorted(READERS))
def test_reader_refuses_or_reads(reader, budget, tmp_path_factory):
    """Whatever the reader is given, it returns what the property checks or refuses in one line."""
    check, strategies = READERS[reader]
    settings(FUZZ, max_examples=budget)(given(**strategies)(check))(tmp_path_factory)


def test_every_reader_is_fuzzed():
    assert set(READERS) == {"curve_reader", "photo_table_reader", "board_reader", "manifest_reader", "surface_reader",
                            "binary_surface_readers", "tetgen_reader", "sweep_reader"}


# ----------------------------------------------------------------- wrong answers that are right now


def test_readings_are_put_on_the_photos_clock(base, tmp_path):
    """Photos on days 3 and 5, readings on days 3, 4 and 5: the fit sees them at 0, 1 and 2 days
    (before: photos at 0 and 2 days, readings at 3, 4 and 5: Ks 1.37 instead of 34)."""
    from fitting import load_curve, read_photo_table
    from fitting.photos import on_photo_clock

    table = read_photo_table(_photos(tmp_path, base, [(p, t + 3) for p, t in TWO_DAYS])[2])
    assert sorted(set(table.times_s)) == [0.0, 2 * 86400.0] and table.origin_s == 3 * 86400.0
    readings = on_photo_clock(load_curve(_write(tmp_path, "mass.csv", "time_days,mass_g,sigma_g\n3,100,0.5\n4,99,0.5\n5,98,0.5\n")), table)
    assert np.allclose(readings.times_s, [0.0, 86400.0, 2 * 86400.0]) and np.allclose(readings.values, [0.1, 0.099, 0.098])


def test_sigma_g_is_read_in_grams(tmp_path):
    """MASS.csv's documented ``sigma_g`` (docs/photos.md, ``wither photos --help``): grams, kept as kg."""
    from fitting import load_curve

    c = load_curve(_write(tmp_path, "m.csv", "time_days,mass_g,sigma_g\n0,150,0.5\n1,149,0.25\n"))
    assert np.allclose(c.sigma, [5e-4, 2.5e-4])
    c = load_curve(_write(tmp_path, "m.csv", "time_days,mass_kg,sigma_g\n0,0.150,0.5\n1,0.149,0.25\n"))
    assert np.allclose(c.sigma, [5e-4, 2.5e-4]) and c.value_column == "mass_kg"


def test_a_latin1_comment_is_read(tmp_path):
    """A valid OBJ with a Latin-1 comment (trimesh's encoding guess needs charset_normalizer, now declared)."""
    from wither_jax._meshing import load_surface

    path = tmp_path / "latin.obj"
    path.write_bytes("# pomme r\xe9colt\xe9e \xe0 l'automne\n".encode("latin-1") + SPHERE_OBJ.encode())
    mesh = load_surface(path)
    assert mesh.is_watertight and abs(mesh.volume / SPHERE.volume - 1) < 1e-9


def test_any_size_is_taken_when_asked(tmp_path):
    """``--allow-any-size`` (``any_size=True``) takes the 1e6 m sphere as it is: the refusal is a default, not a wall."""
    import wither_jax as wj

    path = _write(tmp_path, "big.node", _scaled_nodes(1e6 / 0.07)((MESHES / "sphere_r35mm_1k.node").read_text()))
    _write(tmp_path, "big.ele", (MESHES / "sphere_r35mm_1k.ele").read_text())
    with pytest.raises(WitherInputError, match="--allow-any-size"):
        wj.load_model(path)
    assert np.ptp(wj.load_model(path, any_size=True).rest_nodes, axis=0).max() > 9e5


def test_the_frames_of_a_good_run_folder_are_read(base):
    """The run folder the render cases spoil is itself read whole (the cases fail on their defect)."""
    from wither_jax._run_files import load_run

    run = load_run(base["run"])
    assert run["frames"]["positions"].shape == (2, 259, 3) and len(run["curve"]["step"]) == 2
    with zipfile.ZipFile(Path(base["run"]) / "frames.npz") as z:
        assert "positions.npy" in z.namelist()
