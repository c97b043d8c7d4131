"""Procedural fruit assets for wither-jax (seeded, reproducible).

    python data_synthetic/make_fruits.py              # wither_jax/data/fruits/<preset>/, data_synthetic/fruits/torus/
    python data_synthetic/make_fruits.py --embedded   # + the presets' tet meshes (wither_jax/data/fruits/<preset>/mesh.*)
    python data_synthetic/make_fruits.py --spheres    # + data_synthetic/meshes/

The preset fruits (the built-in fruits of ``wither_jax/data/fruits.toml``) are
written into the package (`wither_jax.fruit_files`), the torus (the thesis's
test shape, no fruit) here. Each folder gets ``surface.obj`` (closed, outward
wound, with UVs and normals), ``core.obj`` (plum only), ``fresh.png`` /
``withered.png`` (256² RGB) and ``height.png`` (256² 16-bit wrinkle height);
the torus also a ``fruit.toml`` of its constants (the presets' are in
``fruits.toml``, the one table). The textures' mean CIE L*a*b* is calibrated
to the ``[<fruit>.colour]`` tables of ``fruits.toml`` (withered always, fresh
where a value is given).

Surfaces are grids over (latitude, longitude) -- or (major, minor) angle for
the torus -- so UVs come for free. Positions are written once; only the
texture coordinates are duplicated along the seam (and per triangle at the
poles), which is how OBJ keeps a texture seam sharp without cutting the
surface open: loaders that split vertices by UV (trimesh does) recover the
closed surface with ``merge_vertices(merge_tex=True)``.

Surfaces and textures are bit-reproducible from the seed; tet meshes are not
(fTetWild is not deterministic), so the shipped ones are kept in git.
"""

from __future__ import annotations

import argparse
import os
import tempfile
from pathlib import Path

import imageio.v3 as iio
import numpy as np
import scipy.ndimage as ndi
import trimesh

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
PACKAGED = ROOT / "wither_jax" / "data" / "fruits"  # the presets' folders (`wither_jax.fruit_files` reads them)

from wither_jax._meshing import load_surface, tetrahedralize  # noqa: E402
from wither_jax._topology import signed_volumes  # noqa: E402
from wither_jax._tetgen import write_tetgen  # noqa: E402

TEX = 256
SEED = 20240611
DENSITY_NOTE = "typical, unverified"


# ------------------------------------------------------------------ surfaces


def _grid_mesh(xyz, poles=None):
    """Triangulate an (n_v, n_u, 3) grid of positions, periodic in u.

    Rows are v (latitude from bottom to top, or the torus minor angle);
    columns are u. With `poles` = (bottom, top) points, the first/last rows
    are closed by pole fans; without, the grid is periodic in v too (torus).

    Returns (vertices, faces, uv, faces_uv): faces index vertices, faces_uv
    index uv; seam columns / pole fans get their own uv entries.
    """
    periodic_v = poles is None
    n_v, n_u, _ = xyz.shape
    verts = xyz.reshape(-1, 3)
    vid = np.arange(n_v * n_u).reshape(n_v, n_u)
    # uv grid has one extra column (u = 1) and, for the torus, one extra row.
    n_tv = n_v + 1 if periodic_v else n_v
    uu, vv = np.meshgrid(np.arange(n_u + 1) / n_u, np.arange(n_tv), indexing="xy")
    if periodic_v:
        vv = vv / n_v
    else:
        vv = (vv + 1) / (n_v + 1)  # rows sit between the poles (v = 0, 1)
    uv = np.stack([uu, vv], -1).reshape(-1, 2)
    tid = np.arange(n_tv * (n_u + 1)).reshape(n_tv, n_u + 1)

    rows = n_v if periodic_v else n_v - 1
    i, j = np.meshgrid(np.arange(rows), np.arange(n_u), indexing="ij")
    i, j = i.ravel(), j.ravel()
    i1, j1 = (i + 1) % n_v, (j + 1) % n_u
    a, b, c, d = vid[i, j], vid[i, j1], vid[i1, j1], vid[i1, j]
    ta, tb, tc, td = tid[i, j], tid[i, j + 1], tid[i + 1, j + 1], tid[i + 1, j]
    faces = [np.stack([a, b, c], 1), np.stack([a, c, d], 1)]
    faces_uv = [np.stack([ta, tb, tc], 1), np.stack([ta, tc, td], 1)]
    if not periodic_v:
        j = np.arange(n_u)
        for row, pole_v, flip, point in ((0, 0.0, True, poles[0]), (n_v - 1, 1.0, False, poles[1])):
            pole = len(verts)
            verts = np.vstack([verts, np.reshape(point, (1, 3))])
            fan_uv = len(uv) + j
            uv = np.vstack([uv, np.stack([(j + 0.5) / n_u, np.full(n_u, pole_v)], 1)])
            r0, r1 = vid[row, j], vid[row, (j + 1) % n_u]
            t0, t1 = tid[row, j], tid[row, j + 1]
            if flip:
                faces.append(np.stack([np.full(n_u, pole), r1, r0], 1))
                faces_uv.append(np.stack([fan_uv, t1, t0], 1))
            else:
                faces.append(np.stack([np.full(n_u, pole), r0, r1], 1))
                faces_uv.append(np.stack([fan_uv, t0, t1], 1))
    return verts, np.vstack(faces), uv, np.vstack(faces_uv)


def revolve(shape, n_lat: int, n_lon: int):
    """Sample ``shape(s, phi) -> (x, y, z)`` for s in (0, pi) (bottom->top) and close the poles."""
    s = np.pi * np.arange(1, n_lat) / n_lat
    phi = 2 * np.pi * np.arange(n_lon) / n_lon
    S, P = np.meshgrid(s, phi, indexing="ij")
    xyz = np.stack(shape(S, P), -1)
    poles = [np.stack(shape(np.full(1, t), np.zeros(1)), -1) for t in (0.0, np.pi)]
    return _grid_mesh(xyz, poles)


def torus(R: float, r: float, n_major: int, n_minor: int):
    """Torus around z; u = major angle, v = minor angle."""
    v = 2 * np.pi * np.arange(n_minor) / n_minor
    u = 2 * np.pi * np.arange(n_major) / n_major
    V, U = np.meshgrid(v, u, indexing="ij")
    rho = R + r * np.cos(V)
    xyz = np.stack([rho * np.cos(U), rho * np.sin(U), r * np.sin(V)], -1)
    return _grid_mesh(xyz)


def _bump(x, w):
    return np.exp(-((x / w) ** 2))


def _lon_noise(rng, k: int, amp: float):
    """A smooth random periodic function of longitude (k harmonics)."""
    a = rng.normal(size=k) * amp / np.arange(1, k + 1)
    ph = rng.uniform(0, 2 * np.pi, size=k)
    return lambda p: sum(a[i] * np.cos((i + 1) * p + ph[i]) for i in range(k))


def apple_shape(rng):
    noise = _lon_noise(rng, 4, 0.02)

    def shape(s, p):
        rho = np.sin(s) * (1 - 0.12 * np.cos(s)) * (1 + (0.02 * np.cos(5 * p) + noise(p)) * np.sin(s) ** 2)
        z = -1.1 * np.cos(s) + 0.2 * _bump(s, 0.4) - 0.42 * _bump(np.pi - s, 0.45)
        return rho * np.cos(p), rho * np.sin(p), z

    return shape


def pear_shape(rng):
    noise = _lon_noise(rng, 3, 0.02)

    def shape(s, p):
        neck = 1 - 0.58 / (1 + np.exp(-(s - 1.8) / 0.2))  # bulb below, neck above
        rho = np.sin(s) ** 0.85 * neck * (1 + noise(p) * np.sin(s) ** 2)
        z = -1.45 * np.cos(s) - 0.2 * np.cos(s) ** 3 + 0.06 * _bump(s, 0.4) - 0.05 * _bump(np.pi - s, 0.3)
        return rho * np.cos(p), rho * np.sin(p), z

    return shape


def plum_shape(rng):
    noise = _lon_noise(rng, 3, 0.015)

    def shape(s, p):
        suture = 1 - 0.045 * _bump(np.angle(np.exp(1j * p)), 0.3) * np.sin(s)
        rho = np.sin(s) * suture * (1 + noise(p) * np.sin(s) ** 2)
        z = -1.06 * np.cos(s) - 0.08 * _bump(np.pi - s, 0.45)
        return rho * np.cos(p), rho * np.sin(p), z

    return shape


def stone_shape(s, p):
    """Plum stone: flattened, pointed at the top (unit-ish; scaled later)."""
    taper = 1 - 0.25 * np.clip(-np.cos(s), 0, 1) ** 2
    rho = np.sin(s) * taper
    return 0.75 * rho * np.cos(p), 1.0 * rho * np.sin(p), -1.3 * np.cos(s)


def ellipsoid_shape(a: float, c: float, dimple: float = 0.0):
    def shape(s, p):
        rho = a * np.sin(s)
        return rho * np.cos(p), rho * np.sin(p), -c * np.cos(s) + dimple * _bump(s, 0.3)

    return shape


def _fit(verts, *, width=None, height=None):
    """Uniformly scale (about the bbox centre) to a horizontal width or a height."""
    verts = verts - (verts.max(0) + verts.min(0)) / 2
    ext = verts.max(0) - verts.min(0)
    f = width / ext[:2].max() if width is not None else height / ext[2]
    return verts * f


def write_obj(path: Path, verts, faces, uv, faces_uv, comment: str):
    """OBJ with v / vt / vn; outward winding checked here."""
    mesh = trimesh.Trimesh(verts, faces, process=False)
    if mesh.volume < 0:
        faces, faces_uv = faces[:, ::-1], faces_uv[:, ::-1]
        mesh = trimesh.Trimesh(verts, faces, process=False)
    assert mesh.is_watertight and mesh.volume > 0, path
    normals = mesh.vertex_normals
    lines = [f"# {comment}", "# units: metres; generated by data_synthetic/make_fruits.py"]
    lines += [f"v {x:.5g} {y:.5g} {z:.5g}" for x, y, z in verts]
    lines += [f"vt {u:.5f} {v:.5f}" for u, v in uv]
    lines += [f"vn {x:.3f} {y:.3f} {z:.3f}" for x, y, z in normals]
    f1, t1 = faces + 1, faces_uv + 1
    lines += [f"f {a}/{ta}/{a} {b}/{tb}/{b} {c}/{tc}/{c}" for (a, b, c), (ta, tb, tc) in zip(f1, t1)]
    _atomic_text(path, "\n".join(lines) + "\n")


def _atomic_text(path: Path, text: str):
    fd, tmp = tempfile.mkstemp(dir=path.parent, suffix=".tmp")
    with os.fdopen(fd, "w", encoding="utf-8", newline="\n") as f:
        f.write(text)
    os.chmod(tmp, 0o644)  # mkstemp creates 0600
    os.replace(tmp, path)


# ------------------------------------------------------------------ textures


def tile_noise(rng, cells_u: int, cells_v: int, octaves: int = 4):
    """Tileable fBm value noise on a TEX x TEX grid, in [0, 1]."""
    out = np.zeros((TEX, TEX))
    amp, total = 1.0, 0.0
    for o in range(octaves):
        cu, cv = cells_u * 2**o, cells_v * 2**o
        if cu > TEX or cv > TEX:
            break
        lattice = rng.uniform(-1, 1, size=(cv, cu))
        layer = ndi.zoom(lattice, (TEX / cv, TEX / cu), order=3, mode="grid-wrap", grid_mode=True)
        out += amp * layer[:TEX, :TEX]
        total += amp
        amp *= 0.5
    out /= total
    return (out - out.min()) / (np.ptp(out) + 1e-12)


def worley(rng, n_points: int):
    """Tileable distance to the nearest of `n_points` random sites, in [0, 1]."""
    sites = rng.uniform(0, 1, size=(n_points, 2))
    g = (np.arange(TEX) + 0.5) / TEX
    u, v = np.meshgrid(g, g, indexing="xy")
    d = np.full((TEX, TEX), np.inf)
    for su, sv in sites:
        du = np.abs(u - su)
        dv = np.abs(v - sv)
        du, dv = np.minimum(du, 1 - du), np.minimum(dv, 1 - dv)
        d = np.minimum(d, du * du + dv * dv)
    d = np.sqrt(d)
    return d / d.max()


def _mix(a, b, t):
    t = np.clip(t, 0, 1)[..., None]
    return np.asarray(a) * (1 - t) + np.asarray(b) * t


def _speckle(rng, density: float, radius: float):
    dots = (rng.uniform(size=(TEX, TEX)) < density).astype(float)
    dots = ndi.gaussian_filter(dots, radius, mode="wrap")
    return np.clip(dots / (dots.max() + 1e-12), 0, 1)


def _wither(rng, fresh, brown, amount: float):
    """Duller, browner, patchier version of a fresh texture (no decay spots: a dried fruit is not a rotten one).

    Its mean colour is set afterwards by `calibrate` to the measured value in
    ``wither_jax/data/fruits.toml``; this only makes the pattern.
    """
    patches = tile_noise(rng, 6, 6)
    grey = fresh.mean(-1, keepdims=True)
    dull = 0.5 * fresh + 0.5 * grey
    out = _mix(dull, brown, amount * (0.6 + 0.4 * patches))
    return out * (0.8 + 0.1 * patches[..., None])


def _lab_to_srgb(lab):
    import colour

    return np.asarray(colour.XYZ_to_sRGB(colour.Lab_to_XYZ(lab)))


def calibrate(img, target_lab, iterations: int = 8):
    """Shift an sRGB float image (H, W, 3) in CIELAB (D65) so that its mean L*a*b* is ``target_lab``.

    The pattern (each texel's offset from the mean) is kept; clipping to the
    sRGB gamut moves the mean, so the shift is repeated a few times.

    Returns:
        The image, float in [0, 1].
    """
    from wither_jax.skin import srgb_to_cielab

    target = np.asarray(target_lab, np.float64)
    lab = srgb_to_cielab(np.clip(img, 0, 1))
    shift = np.zeros(3)
    out = img
    for _ in range(iterations):
        shift += target - srgb_to_cielab(np.clip(out, 0, 1)).reshape(-1, 3).mean(0)
        out = np.clip(_lab_to_srgb(lab + shift), 0, 1)
    return out


def colour_table() -> dict:
    """The ``[<fruit>.colour]`` tables of ``wither_jax/data/fruits.toml`` (the one place the colours live)."""
    import tomllib

    table = tomllib.loads((PACKAGED.parent / "fruits.toml").read_text())
    out = {name: entry["colour"] for name, entry in table.items() if isinstance(entry, dict) and "colour" in entry}
    out["torus"] = out.get("apple", {})  # the thesis's test shape is dressed as the apple
    return out


def textures(name: str, rng):
    v = np.linspace(1, 0, TEX)[:, None] * np.ones((1, TEX))  # image row 0 is v = 1 (top)
    pole = np.maximum(_bump(v, 0.12), _bump(1 - v, 0.12))
    streak = tile_noise(rng, 48, 4)
    blot = tile_noise(rng, 5, 4)
    wrinkles = 1 - np.abs(2 * tile_noise(rng, 12, 10) - 1)  # ridged: creases
    if name in ("apple", "torus"):
        # 'Golden Delicious' (the cultivar of the measured stored colour): yellow-green, a faint blush in streaks.
        t = 0.55 * blot + 0.45 * streak + 0.5 * pole - 0.3
        fresh = _mix([0.74, 0.62, 0.30], [0.80, 0.76, 0.36], t)
        fresh = _mix(fresh, [0.92, 0.88, 0.62], 0.6 * _speckle(rng, 0.004, 0.8))
        brown, amount, height = [0.42, 0.22, 0.10], 0.55, wrinkles
    elif name == "pear":
        fresh = _mix([0.62, 0.72, 0.20], [0.85, 0.72, 0.25], 0.8 * blot)
        fresh = _mix(fresh, [0.45, 0.35, 0.15], 0.7 * _speckle(rng, 0.01, 0.7))
        brown, amount, height = [0.45, 0.32, 0.12], 0.6, wrinkles
    elif name == "plum":
        fresh = _mix([0.28, 0.08, 0.30], [0.45, 0.18, 0.45], blot)
        fresh = _mix(fresh, [0.60, 0.55, 0.70], 0.35 * tile_noise(rng, 20, 20))  # bloom
        brown, amount, height = [0.20, 0.07, 0.12], 0.5, wrinkles
    elif name == "grape":
        fresh = _mix([0.55, 0.70, 0.25], [0.72, 0.78, 0.35], blot)
        brown, amount, height = [0.45, 0.30, 0.10], 0.65, wrinkles
    elif name == "orange":
        dimples = worley(rng, 400)
        fresh = _mix([0.95, 0.50, 0.05], [0.98, 0.62, 0.10], blot)
        fresh = fresh * (0.9 + 0.1 * dimples[..., None])
        brown, amount = [0.55, 0.30, 0.08], 0.45
        height = 0.7 * dimples + 0.3 * wrinkles
    else:
        raise ValueError(name)
    withered = _wither(rng, fresh, brown, amount)
    ref = colour_table().get(name, {})
    if "fresh_lab" in ref:
        fresh = calibrate(fresh, ref["fresh_lab"])
    if "withered_lab" in ref:
        withered = calibrate(withered, ref["withered_lab"])
    height = (height - height.min()) / np.ptp(height)
    as8 = lambda img: np.clip(np.rint(img * 255), 0, 255).astype(np.uint8)  # noqa: E731
    return as8(fresh), as8(withered), np.rint(height * 65535).astype(np.uint16)


# ------------------------------------------------------------------ fruits

# The shapes made here, in the order that seeds their random draws (``[SEED, index]``).
SHAPES = ("apple", "grape", "orange", "pear", "plum", "torus")
PRESETS = SHAPES[:-1]  # the built-in fruits: written into the package
# The torus's constants (no fruit: the apple's water and Ks, thesis Fig. 15's test shape); the presets' are in fruits.toml.
TORUS = (0.84, 16.5, 840.0, "like apple (thesis Fig. 15 test shape)")
# Tets of each preset's packaged mesh: the apple ~5k; the others at fTetWild's default edge (1/20 of the
# diagonal), the mesh `wither simulate --mesh surface.obj` made of them before they were packaged.
EMBEDDED_TETS = {"apple": 5000}


def rng_of(name: str):
    """The seeded random generator of one shape's surface and textures."""
    return np.random.default_rng([SEED, SHAPES.index(name)])


def folder_of(name: str) -> Path:
    """Where a shape's files live: the package for a preset, data_synthetic/fruits for the torus."""
    return PACKAGED / name if name in PRESETS else HERE / "fruits" / name


def surfaces(name: str, rng):
    """(surface, core or None) as (verts, faces, uv, faces_uv) tuples, in metres."""
    core = None
    if name == "apple":
        v, f, uv, fuv = revolve(apple_shape(rng), 28, 48)
        v = _fit(v, width=0.075)
    elif name == "pear":
        v, f, uv, fuv = revolve(pear_shape(rng), 32, 44)
        v = _fit(v, height=0.09)
    elif name == "plum":
        v, f, uv, fuv = revolve(plum_shape(rng), 24, 40)
        v = _fit(v, width=0.045)
        cv, cf, cuv, cfuv = revolve(stone_shape, 14, 24)
        core = (_fit(cv, height=0.026) + [0, 0, 0.002], cf, cuv, cfuv)
    elif name == "grape":
        v, f, uv, fuv = revolve(ellipsoid_shape(1.0, 1.15, 0.03), 18, 28)
        v = _fit(v, height=0.018)
    elif name == "orange":
        v, f, uv, fuv = revolve(ellipsoid_shape(1.0, 0.95, 0.04), 28, 48)
        v = _fit(v, width=0.075)
    elif name == "torus":
        v, f, uv, fuv = torus(0.03, 0.012, 48, 24)
    else:
        raise ValueError(name)
    return (v, f, uv, fuv), core


def _toml(name, verts, x0, ks, rho, source, has_core):
    ext = verts.max(0) - verts.min(0)
    lines = [
        f'name = "{name}"',
        f"water_content = {x0}",
        f"ks = {ks}  # mg/(kg s MPa)",
        f"density = {rho}  # kg/m^3, {DENSITY_NOTE}",
        f"diameter_m = {ext[:2].max():.4f}  # largest horizontal width",
        f"height_m = {ext[2]:.4f}",
        f'source = "water_content, ks: {source}; density: {DENSITY_NOTE}"',
        f"seed = {SEED}",
        'surface = "surface.obj"',
    ]
    if has_core:
        lines.append('core = "core.obj"')
    lines += ['fresh_texture = "fresh.png"', 'withered_texture = "withered.png"', 'height_map = "height.png"']
    return "\n".join(lines) + "\n"


def make_fruit(name: str, out: Path | None = None) -> Path:
    """Write one shape's surface(s) and textures into ``out`` (default: `folder_of`); returns the folder."""
    rng = rng_of(name)
    out = folder_of(name) if out is None else Path(out)
    out.mkdir(parents=True, exist_ok=True)
    (v, f, uv, fuv), core = surfaces(name, rng)
    write_obj(out / "surface.obj", v, f, uv, fuv, f"wither-jax synthetic {name}")
    if core is not None:
        write_obj(out / "core.obj", *core, f"wither-jax synthetic {name} stone")
    fresh, withered, height = textures(name, rng)
    iio.imwrite(out / "fresh.png", fresh)
    iio.imwrite(out / "withered.png", withered)
    iio.imwrite(out / "height.png", height)
    if name not in PRESETS:
        _atomic_text(out / "fruit.toml", _toml(name, v, *TORUS, core is not None))
    return out


# ------------------------------------------------------------------ tet meshes


def _mesh_to_target(surface, n_target: int, tol: float = 0.1, tries: int = 5):
    """Tetrahedralise, adjusting the edge length (tets ~ edge^-3) towards n_target."""
    edge = float(np.cbrt(6 * np.sqrt(2) * surface.volume / n_target))  # regular-tet guess
    best = None
    for _ in range(tries):
        nodes, tets, mat = tetrahedralize(surface, edge_length=edge)
        if best is None or abs(len(tets) - n_target) < abs(len(best[1]) - n_target):
            best = (nodes, tets, mat)
        if abs(len(tets) / n_target - 1) < tol:
            break
        # Surface detail sets a floor on the count, so step harder than edge^-3.
        edge *= (len(tets) / n_target) ** 0.5
    return best


def make_sphere_mesh(n_target: int, radius: float = 0.035):
    """A sphere of `radius` metres with about `n_target` positive tets.

    Returns (nodes, tets, material). For benchmarks that need sizes that are
    not shipped in data_synthetic/meshes/.
    """
    subdiv = int(np.clip(np.round(np.log(max(n_target, 1) / 300) / np.log(4)) + 1, 1, 5))
    surface = trimesh.creation.icosphere(subdivisions=subdiv, radius=radius)
    return _mesh_to_target(surface, n_target)


def make_spheres(out=HERE / "meshes", sizes=(("1k", 1000), ("5k", 5000), ("43k", 43000))):
    out.mkdir(parents=True, exist_ok=True)
    for label, n in sizes:
        nodes, tets, mat = make_sphere_mesh(n)
        assert np.all(signed_volumes(nodes, tets) > 0)
        write_tetgen(out / f"sphere_r35mm_{label}", nodes, tets, digits=9)
        print(f"sphere_r35mm_{label}: {len(nodes)} nodes, {len(tets)} tets")


def make_embedded(name: str = "apple"):
    """A preset's packaged tet mesh, ``mesh.{node,ele,face}`` beside its surface (and core)."""
    out = PACKAGED / name
    if not (out / "surface.obj").is_file():
        make_fruit(name)
    surface = load_surface(out / "surface.obj")
    core = load_surface(out / "core.obj") if (out / "core.obj").is_file() else None
    if name in EMBEDDED_TETS:
        nodes, tets, mat = _mesh_to_target(surface, EMBEDDED_TETS[name])
    else:
        nodes, tets, mat = tetrahedralize(surface, core=core)
    assert np.all(signed_volumes(nodes, tets) > 0)
    write_tetgen(out / "mesh", nodes, tets, faces="boundary", tet_attributes=mat, digits=9)
    print(f"embedded {name}: {len(nodes)} nodes, {len(tets)} tets, {int(mat.sum())} in the core")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("names", nargs="*", default=list(SHAPES), help="fruits to make (default: all)")
    ap.add_argument("--embedded", action="store_true", help="also write the named presets' tet meshes (wither_jax/data/fruits/<name>/mesh.*)")
    ap.add_argument("--spheres", action="store_true", help="also write data_synthetic/meshes/")
    args = ap.parse_args(argv)
    for name in args.names:
        print("wrote", make_fruit(name).relative_to(ROOT))
    if args.embedded:
        for name in args.names:
            if name in PRESETS:
                make_embedded(name)
    if args.spheres:
        make_spheres()


if __name__ == "__main__":
    main()
