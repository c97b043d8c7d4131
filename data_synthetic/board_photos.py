"""Synthetic "photos" of a printed ChArUco board (tests only): pyrender, a distorting lens, noise, JPEG.

The board is a textured plane (the print, with a white paper margin) lying on a table in the
board frame of `fitting.photos._board` (origin at the chessboard centre, z up). A hand-held camera
(random distance, elevation, azimuth, aim and roll; seeded) renders an ideal pinhole image with
pyrender's `IntrinsicsCamera`, supersampled 2x and padded; the distorted photo is resampled from it
through the inverse of OpenCV's radial model (k1, k2), solved here by fixed-point iteration (not
by OpenCV, which is under test), with 2x2 samples per pixel. Then a smooth light falloff, Gaussian
sensor noise and JPEG compression. `render_fruit_photos` puts a lit, textured fruit
(`fruit_on_board`) on the board in front of a plain backdrop and returns its true coverage too.

Conventions: pyrender's camera looks along its -z with y up and puts pixel centres at +0.5
(its ``cx`` is measured from the image's left edge); OpenCV's looks along +z with y down and puts
them at integers. So cx_pyrender = cx_opencv + 0.5, and R_opencv = diag(1, -1, -1) R_pyrender^T.
"""

from __future__ import annotations

import dataclasses
import os
from pathlib import Path

os.environ.setdefault("PYOPENGL_PLATFORM", "egl")

import numpy as np  # noqa: E402

from fitting.photos._board import BoardSpec, board_image  # noqa: E402
from wither_jax.skin._renderer import look_at_z_up  # noqa: E402

GL_TO_CV = np.diag([1.0, -1.0, -1.0])


@dataclasses.dataclass(frozen=True)
class TrueCamera:
    """The truth behind one synthetic photo (OpenCV conventions, board frame)."""

    fx: float
    fy: float
    cx: float
    cy: float
    k1: float
    k2: float
    width: int
    height: int
    rotation: np.ndarray  # board -> OpenCV camera
    centre: np.ndarray  # camera centre in the board frame, m

    @property
    def translation(self) -> np.ndarray:
        return -self.rotation @ self.centre


def hand_held_poses(n: int, seed: int, distance=(0.38, 0.60), elevation_deg=(35.0, 75.0), aim_m=0.03, roll_deg=15.0):
    """``n`` pyrender camera-to-board poses around the board, spread in azimuth, jittered; seeded."""
    rng = np.random.default_rng(seed)
    poses = []
    for k in range(n):
        az = np.radians(360.0 * k / n + rng.uniform(-20, 20))
        el = np.radians(rng.uniform(*elevation_deg))
        d = rng.uniform(*distance)
        target = np.r_[rng.uniform(-aim_m, aim_m, 2), 0.0]
        eye = target + d * np.array([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)])
        pose = look_at_z_up(eye, target)
        roll = np.radians(rng.uniform(-roll_deg, roll_deg))
        c, s = np.cos(roll), np.sin(roll)
        pose[:3, :3] = pose[:3, :3] @ np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])
        poses.append(pose)
    return poses


def _board_mesh(spec: BoardSpec, paper_margin_m=0.015, px_per_m=6000.0, emissive=False):
    import pyrender

    n = int(round(spec.square_m * px_per_m))
    margin = int(round(paper_margin_m * px_per_m))
    tex = board_image(spec, n, margin)
    w = (spec.squares_x * n + 2 * margin) / n * spec.square_m  # paper size, m
    h = (spec.squares_y * n + 2 * margin) / n * spec.square_m
    positions = np.array([[-w / 2, -h / 2, 0], [w / 2, -h / 2, 0], [w / 2, h / 2, 0], [-w / 2, h / 2, 0]], np.float32)
    # pyrender flips the texture rows on upload (OpenGL: v = 0 is the image's bottom row), and the
    # board frame's y points to the print's top: so v = (y + h/2) / h.
    uv = np.array([[0, 0], [1, 0], [1, 1], [0, 1]], np.float32)
    rgb = np.repeat(tex[..., None], 3, axis=2)
    texture = pyrender.Texture(source=rgb, source_channels="RGB")
    if emissive:  # unlit in a lit scene: the print looks as it does under RenderFlags.FLAT
        material = pyrender.MetallicRoughnessMaterial(baseColorFactor=[0.0, 0.0, 0.0, 1.0], emissiveTexture=texture,
                                                      emissiveFactor=[1.0, 1.0, 1.0], metallicFactor=0.0, roughnessFactor=1.0)
    else:
        material = pyrender.MetallicRoughnessMaterial(baseColorTexture=texture, metallicFactor=0.0, roughnessFactor=1.0)
    prim = pyrender.Primitive(positions=positions, texcoord_0=uv, indices=np.array([[0, 1, 2], [0, 2, 3]], np.uint32),
                              normals=np.tile([0, 0, 1], (4, 1)).astype(np.float32), material=material)
    return pyrender.Mesh([prim])


def _undistort_normalised(xd, yd, k1, k2, iterations=40):
    """Invert x_d = x (1 + k1 r^2 + k2 r^4) by fixed-point iteration (radial model only)."""
    x, y = xd.copy(), yd.copy()
    for _ in range(iterations):
        r2 = x * x + y * y
        f = 1 + k1 * r2 + k2 * r2 * r2
        x, y = xd / f, yd / f
    r2 = x * x + y * y
    f = 1 + k1 * r2 + k2 * r2 * r2
    assert max(np.abs(x * f - xd).max(), np.abs(y * f - yd).max()) < 1e-9, "inverse distortion did not converge"
    return x, y


def render_photos(out_dir, spec: BoardSpec, n: int = 8, seed: int = 0, width: int = 960, height: int = 720,
                  fx=910.0, fy=905.0, cx=487.3, cy=353.6, k1=-0.12, k2=0.05, noise=3.0, jpeg_quality=88,
                  table_rgb=(0.45, 0.36, 0.27)):
    """Render ``n`` JPEG photos of the board into ``out_dir``; return (paths, [TrueCamera]).

    Arguments are the truth, in OpenCV conventions (``cx``, ``cy`` with pixel centres at integers).
    """
    paths, truths, _ = _render(out_dir, spec, None, n, seed, width, height, fx, fy, cx, cy, k1, k2, noise, jpeg_quality,
                               table_rgb, hand_held_poses(n, seed))
    return paths, truths


def fruit_on_board(fruit: str = "apple", offset_m=(0.0, 0.0), turn_deg: float = 0.0):
    """The textured packaged ``surface.obj`` of a preset fruit (metres; `wither_jax.fruit_files`) standing on the board:
    its lowest point on z = 0, its axis vertical, turned by ``turn_deg`` about z and moved by
    ``offset_m`` (x, y) from the board's centre. Returns a trimesh with the fruit's fresh texture."""
    import trimesh
    import wither_jax as wj
    from PIL import Image

    files = wj.fruit_files(fruit)
    mesh = trimesh.load(files.surface, force="mesh")
    mesh.merge_vertices(merge_tex=True, merge_norm=True)  # the OBJ splits vertices at the texture seam
    uv = mesh.visual.uv
    c, s = np.cos(np.radians(turn_deg)), np.sin(np.radians(turn_deg))
    m = np.eye(4)
    m[:3, :3] = [[c, -s, 0], [s, c, 0], [0, 0, 1]]
    m[:3, 3] = [offset_m[0], offset_m[1], -mesh.bounds[0, 2]]
    mesh.apply_transform(m)
    mesh.visual = trimesh.visual.TextureVisuals(uv=uv, image=Image.open(files.fresh).convert("RGB"))
    return mesh


def render_fruit_photos(out_dir, spec: BoardSpec, fruit_mesh, n: int = 8, seed: int = 0, width: int = 960, height: int = 720,
                        fx=910.0, fy=905.0, cx=487.3, cy=353.6, k1=-0.12, k2=0.05, noise=3.0, jpeg_quality=88,
                        backdrop_rgb=(0.62, 0.66, 0.70), poses=None):
    """Photos of a fruit standing on the board in front of a plain backdrop (the scene's background
    colour all round, like a paper sweep); the same hand-held cameras, lens, light falloff, noise
    and JPEG as `render_photos`. The fruit is lit (an ambient term and a lamp from above one side,
    so it is shaded); the board is drawn as the unlit print it is in `render_photos`. No shadows
    are cast (a real fruit's shadow on the board is a harder case than this one).

    Returns:
        ``(paths, truths, coverage)``: the JPEG files, the `TrueCamera` per photo, and per photo the
        fruit's true coverage in the photo's (distorted) pixels, float in [0, 1], rendered from the
        fruit alone through the same camera, lens and 2x2 sampling (no noise).
    """
    poses = hand_held_poses(n, seed, distance=(0.40, 0.55), elevation_deg=(25.0, 60.0), aim_m=0.015) if poses is None else poses
    return _render(out_dir, spec, fruit_mesh, n, seed, width, height, fx, fy, cx, cy, k1, k2, noise, jpeg_quality,
                   backdrop_rgb, poses)


def _render(out_dir, spec, fruit, n, seed, width, height, fx, fy, cx, cy, k1, k2, noise, jpeg_quality, table_rgb, poses):
    import cv2
    import pyrender
    from PIL import Image

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng(seed + 1000)
    s, pad = 2, 64  # supersampling factor; margin of the ideal render, pixels at 1x
    W, H = s * (width + 2 * pad), s * (height + 2 * pad)
    camera = pyrender.IntrinsicsCamera(fx=s * fx, fy=s * fy, cx=s * (cx + 0.5 + pad), cy=s * (cy + 0.5 + pad), znear=0.02, zfar=5.0)
    if fruit is None:
        scene = pyrender.Scene(bg_color=np.r_[table_rgb, 1.0], ambient_light=np.ones(3))
        scene.add(_board_mesh(spec))
        flags = pyrender.RenderFlags.FLAT
    else:
        scene = pyrender.Scene(bg_color=np.r_[table_rgb, 1.0], ambient_light=np.full(3, 0.45))
        scene.add(_board_mesh(spec, emissive=True))
        scene.add(pyrender.Mesh.from_trimesh(fruit, smooth=True))
        light = look_at_z_up(np.array([0.25, -0.15, 0.5]), np.zeros(3))
        scene.add(pyrender.DirectionalLight(color=np.ones(3), intensity=2.5), pose=light)
        flags = pyrender.RenderFlags.NONE
        alone = pyrender.Scene(bg_color=np.zeros(4), ambient_light=np.ones(3))
        white = fruit.copy()
        white.visual = __import__("trimesh").visual.ColorVisuals(white, face_colors=np.tile([255, 255, 255, 255], (len(white.faces), 1)))
        alone.add(pyrender.Mesh.from_trimesh(white, smooth=False))
        alone_cam = alone.add(camera, pose=np.eye(4))
    cam_node = scene.add(camera, pose=np.eye(4))

    # Where each photo pixel's 2x2 samples come from in the ideal (padded, 2x) render.
    v, u = np.mgrid[0:height, 0:width].astype(np.float64)
    maps = []
    for du, dv in ((-0.25, -0.25), (0.25, -0.25), (-0.25, 0.25), (0.25, 0.25)):
        x, y = _undistort_normalised((u + du - cx) / fx, (v + dv - cy) / fy, k1, k2)
        ui, vi = fx * x + cx, fy * y + cy  # ideal pinhole pixel, OpenCV convention, 1x
        maps.append(((s * (ui + 0.5 + pad) - 0.5).astype(np.float32), (s * (vi + 0.5 + pad) - 0.5).astype(np.float32)))

    renderer = pyrender.OffscreenRenderer(W, H)
    paths, truths, coverage = [], [], []
    try:
        for k, pose in enumerate(poses):
            scene.set_pose(cam_node, pose)
            ideal, _ = renderer.render(scene, flags=flags)
            ideal = ideal.astype(np.float32)
            photo = sum(cv2.remap(ideal, mx, my, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE) for mx, my in maps) / 4
            if fruit is not None:
                alone.set_pose(alone_cam, pose)
                cover, _ = renderer.render(alone, flags=pyrender.RenderFlags.FLAT)
                cover = cover[..., 0].astype(np.float32) / 255.0
                coverage.append(sum(cv2.remap(cover, mx, my, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT, borderValue=0.0)
                                    for mx, my in maps) / 4)
            # Light: a smooth falloff across the frame (a lamp to one side), different per photo.
            a = rng.uniform(0, 2 * np.pi)
            ramp = ((u - width / 2) * np.cos(a) + (v - height / 2) * np.sin(a)) / max(width, height)
            photo *= (rng.uniform(0.75, 0.95) + rng.uniform(0.15, 0.3) * ramp)[..., None]
            photo += rng.normal(0.0, noise, photo.shape)
            path = out / f"photo_{k:02d}.jpg"
            Image.fromarray(np.clip(np.rint(photo), 0, 255).astype(np.uint8)).save(path, quality=jpeg_quality)
            R = GL_TO_CV @ pose[:3, :3].T
            truths.append(TrueCamera(fx, fy, cx, cy, k1, k2, width, height, R, pose[:3, 3].copy()))
            paths.append(path)
    finally:
        renderer.delete()
    return paths, truths, coverage


def one_line_error(excinfo, *needles):
    """The message of a raised error: one line, holding each of ``needles``."""
    msg = str(excinfo.value)
    assert "\n" not in msg, msg
    for n in needles:
        assert str(n) in msg, msg
    return msg



def withering_fruit_photos(out_dir, spec: BoardSpec, surfaces, placements, n: int = 6, seed: int = 0, width: int = 800,
                           height: int = 600, rgb=(0.72, 0.16, 0.10), distance=(0.45, 0.60), **lens):
    """Photos of a fruit on the board over days, moved and turned between them (hand-held, per day).

    Arguments:
        out_dir: where ``day_<k>/photo_<j>.jpg`` go.
        spec: the board.
        surfaces: per day, a trimesh of the fruit's skin (board frame orientation, any position).
        placements: per day, ``(turn_deg, x_m, y_m)``: turned about the vertical through its
            centroid, then stood on the board (lowest point on z = 0) at (x, y).
        n: views per day; seed: the first day's camera seed (day k uses seed + k).
        distance: the cameras' range of distances from the board, m.
        rgb: the fruit's colour (vertex colours; the lamp shades it).
        lens: `render_fruit_photos`'s camera and lens keywords (fx, fy, cx, cy, k1, k2, noise, jpeg_quality).

    Returns:
        ``(paths_by_day, truths_by_day, meshes_by_day)``: the photos, the `TrueCamera`s and the
        placed skins (board frame) of each day.
    """
    import trimesh

    paths, truths, placed = [], [], []
    for k, (surface, (turn, x, y)) in enumerate(zip(surfaces, placements)):
        mesh = surface.copy()
        c = mesh.vertices.mean(axis=0)
        th = np.radians(turn)
        rot = np.array([[np.cos(th), -np.sin(th), 0], [np.sin(th), np.cos(th), 0], [0, 0, 1]])
        v = (mesh.vertices - c) @ rot.T
        v += np.array([x, y, -v[:, 2].min()])
        mesh = trimesh.Trimesh(v, mesh.faces, process=False)
        mesh.visual = trimesh.visual.ColorVisuals(mesh, vertex_colors=np.tile(np.r_[np.asarray(rgb) * 255, 255].astype(np.uint8),
                                                                               (len(v), 1)))
        poses = hand_held_poses(n, seed + k, distance=distance, elevation_deg=(25.0, 60.0), aim_m=0.015)
        p, t, _ = render_fruit_photos(Path(out_dir) / f"day_{k}", spec, mesh, n=n, seed=seed + k, width=width, height=height,
                                      poses=poses, **lens)
        paths.append(p)
        truths.append(t)
        placed.append(mesh)
    return paths, truths, placed


#: The synthetic drying experiment's truth (tests/test_photos_fit.py, benchmarks/bench_photos.py).
EXPERIMENT_KS = 3 * 16.5  # 3x the apple preset: ~1.2 % of the mass a day at 30 C, 30 % RH
EXPERIMENT_CLIMATE = {"temperature": 30.0, "rh": 0.3}
EXPERIMENT_LENS = dict(width=1024, height=768, fx=975.0, fy=970.0, cx=514.2, cy=380.3, k1=-0.10, k2=0.04)
#: A 9 x 6 board of 30 mm squares (27 x 18 cm: A4 landscape): the fruit hides the middle of a
#: 7 x 5 board from low views (fewer than 8 corners left in some photos).
EXPERIMENT_BOARD = dict(squares_x=9, squares_y=6)


@dataclasses.dataclass(frozen=True)
class ExperimentFruit:
    """One fruit of `drying_experiment`: its packaged tet mesh (`wither_jax.fruit_files`, axis
    along z, lowest point down), stretched by ``stretch`` along (x, y, z); withering under ``ks``;
    put down each later day turned by up to ``turn_deg`` about the vertical and moved by up to
    ``move_m`` along x and y (uniform, seeded)."""

    name: str
    ks: float
    stretch: tuple = (1.0, 1.0, 1.0)
    turn_deg: float = 12.0
    move_m: float = 0.008


#: The experiment's fruits. The apple: the embedded apple mesh (TetGen, ~5k tets) made oval.
#: The pear: the packaged pear (7.3k tets, 90 mm tall) standing on its wide end, the issue-29 shoot's
#: Ks 40, turned +-25 degrees and moved +-6 mm.
EXPERIMENT_FRUITS = {"apple": ExperimentFruit("apple", EXPERIMENT_KS, stretch=(1.15, 1.0, 1.0)),
                     "pear": ExperimentFruit("pear", 40.0, turn_deg=25.0, move_m=0.006)}


def experiment_skins(fruit: str, days, ks: float | None = None):
    """The `EXPERIMENT_FRUITS` entry ``fruit`` withering as `drying_experiment`'s truth does (``physical``
    mode, the ``solve`` contraction, `EXPERIMENT_CLIMATE`, 6-hour steps) under ``ks`` (default its own):
    ``(model, skins, mass_kg)``, its skin (``trimesh.Trimesh``, the model's frame) on each of ``days`` and
    its mass on every whole day up to the last."""
    import jax.numpy as jnp
    import trimesh

    import wither_jax as wj

    spec_fruit = EXPERIMENT_FRUITS[fruit]
    base = wj.load_model(wj.fruit_files(fruit).mesh)
    model = wj.Model.from_arrays(np.asarray(base.rest_nodes) * np.asarray(spec_fruit.stretch), np.asarray(base.tets))
    params = wj.make_params(model, wj.load_fruit(fruit), ks=spec_fruit.ks if ks is None else float(ks), dt=6 * 3600.0,
                            contraction="solve", dtype=jnp.float64, **EXPERIMENT_CLIMATE)
    per_day = 4
    _, curve = wj.rollout(model, params, wj.init_state(model, params), max(days) * per_day, 1, save_fields=True)
    faces = np.asarray(model.boundary_faces)
    skins = [trimesh.Trimesh(np.asarray(curve.positions[d * per_day]), faces, process=False) for d in days]
    return model, skins, np.asarray(curve.observables.mass_kg)[::per_day]


def drying_experiment(folder, days=(0, 4, 8), views: int = 6, seed: int = 3, placements=None, distance=(0.38, 0.50),
                      fruit: str = "apple"):
    """Photos, tables and board of a synthetic drying experiment, as a person would bring them.

    The truth: the `EXPERIMENT_FRUITS` entry ``fruit`` in ``physical`` mode with the ``solve``
    contraction under its Ks and `EXPERIMENT_CLIMATE`, 6-hour steps; its skin on each of ``days``
    photographed ``views`` times (`withering_fruit_photos`, `EXPERIMENT_LENS`), put down each day
    at ``placements`` (default: day 0 at (4, -3) mm unturned, each later day turned and moved at
    random within the fruit's limits); the scale readings are its mass each day, rounded to
    whole grams.

    Writes ``folder/photos.csv``, ``folder/mass.csv``, ``folder/board/board.json`` and the photos.

    Returns:
        dict ``truths`` (per day, the `TrueCamera`s), ``placed`` (per day, the skin in the board
        frame), ``placements``, ``volume_m3`` (the truth's rest volume), ``ks``, ``fruit`` (the
        preset's name, for ``--fruit``), ``linear_size`` (per day, the skin's volume over day
        0's to the 1/3: its linear size relative to the first photos).
    """
    import csv

    import fitting

    if fruit not in EXPERIMENT_FRUITS:
        raise ValueError(f"fruit must be one of {', '.join(EXPERIMENT_FRUITS)}, got {fruit!r}")
    spec_fruit = EXPERIMENT_FRUITS[fruit]
    folder = Path(folder)
    rng = np.random.default_rng(seed)
    if placements is None:
        lim, turn = spec_fruit.move_m, spec_fruit.turn_deg
        placements = [(0.0, 0.004, -0.003)] + [(float(rng.uniform(-turn, turn)), *rng.uniform(-lim, lim, 2)) for _ in days[1:]]
    model, surfaces, mass_kg = experiment_skins(fruit, days)
    spec = fitting.BoardSpec(**EXPERIMENT_BOARD)
    paths, truths, placed = withering_fruit_photos(folder / "photos", spec, surfaces, placements, n=views, seed=seed,
                                                   distance=distance, **EXPERIMENT_LENS)
    fitting.photos.write_board(folder / "board", spec)
    with open(folder / "photos.csv", "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["path", "time_days"])
        for d, day_paths in zip(days, paths):
            for p in day_paths:
                w.writerow([p.relative_to(folder).as_posix(), d])
    with open(folder / "mass.csv", "w") as f:
        f.write("time_days,mass_g\n")
        for d in range(max(days) + 1):
            f.write(f"{d},{np.round(mass_kg[d] * 1e3):.0f}\n")
    volumes = [abs(float(s.volume)) for s in surfaces]
    return dict(truths=truths, placed=placed, placements=placements, volume_m3=float(model.rest_volume.sum()), ks=spec_fruit.ks,
                fruit=fruit, linear_size={d: (v / volumes[0]) ** (1 / 3) for d, v in zip(days, volumes)})
