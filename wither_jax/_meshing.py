"""Closed surface (OBJ) -> positively oriented tetrahedral mesh, via fTetWild.

fTetWild (through ``pytetwild``) is robust to imperfect input, but we still
insist on a closed, consistently wound surface: a leaky fruit has no volume to
lose water from, and the error is far easier to act on here than later.

An optional inner ``core`` surface (a plum stone, an apple core) is passed to
fTetWild together with the outer surface, so its boundary is embedded as tet
faces (up to fTetWild's envelope, 1e-3 of the bounding box). Tets are then
labelled by whether their centroid lies inside the core, using generalized
winding numbers (robust, and needs no ray-casting backend).

Plain NumPy, outside ``jit``.
"""

from __future__ import annotations

import hashlib
import json
import os
from pathlib import Path

import numpy as np
import pytetwild
import trimesh

from ._atomic import atomic_write
from ._bounds import check_fruit_size
from ._errors import WitherInputError
from ._topology import CORE, FLESH, signed_volumes

# Bump when the output of `tetrahedralize` changes for the same input.
_CACHE_VERSION = 1


def mesh_file(path: str | os.PathLike, what: str = "mesh") -> Path:
    """``path`` as a `Path` if it is a file; else the error that says what it is instead."""
    path = Path(path)
    if path.is_dir():
        raise WitherInputError(f"{path}: is a folder, not a {what} file (.obj/.ply/.stl, or TetGen .node/.ele)")
    if not path.is_file():
        raise WitherInputError(f"{path}: {what} file not found")
    return path


def load_surface(path: str | os.PathLike, *, scale: float | None = None, size: float | None = None):
    """Load a closed triangle surface for meshing.

    Vertices duplicated along UV seams (or normal creases) are merged, so a
    textured OBJ becomes one closed surface. An inside-out surface is flipped.

    Arguments:
        path: an OBJ (or any format trimesh reads as a single mesh).
        scale: multiply coordinates by this factor (e.g. 0.01 for cm -> m).
        size: instead of `scale`, rescale so that the largest bounding-box
            extent equals `size` (in metres).

    Returns:
        A geometry-only `trimesh.Trimesh` (no UVs), outward wound.

    Raises:
        WitherInputError: missing or unreadable file (a truncated OBJ said as such), empty
            mesh, NaN or infinite coordinates, a mesh too small to merge its seams (in other
            units), a flat one, a surface that is not closed and manifold or that holds more than
            one body, or bad `scale` / `size`.
    """
    if scale is not None and size is not None:
        raise WitherInputError("load_surface: give scale or size, not both")
    for name, val in (("scale", scale), ("size", size)):
        if val is not None and not (np.isfinite(val) and val > 0):
            raise WitherInputError(f"load_surface: {name} must be a positive number, got {val!r}")
    path = mesh_file(path, "surface")
    try:
        # Unprocessed: processing drops NaN vertices and merges close ones, which would hide
        # non-finite coordinates and a mesh in other units behind "not watertight".
        raw = trimesh.load(path, force="mesh", process=False)
    except Exception as e:  # trimesh raises many types for bad files
        raise WitherInputError(f"{path}: cannot read surface ({_obj_problem(path) or f'{type(e).__name__}: {e}'})") from None
    if not isinstance(raw, trimesh.Trimesh) or len(raw.faces) == 0:
        raise WitherInputError(f"{path}: no triangles found; " + (_obj_problem(path) or "is it a surface mesh (OBJ with 'f' lines)?"))
    vertices = np.asarray(raw.vertices, dtype=np.float64)
    faces = np.asarray(raw.faces)
    if vertices.ndim != 2 or vertices.shape[1] != 3 or faces.ndim != 2 or faces.shape[1] != 3:
        raise WitherInputError(f"{path}: vertices are not x y z triples; " + (_obj_problem(path) or "is the file damaged or cut short?"))
    if faces.min() < 0 or faces.max() >= len(vertices):  # an unprocessed load does not check them
        wrong = faces.max() if faces.max() >= len(vertices) else faces.min()
        raise WitherInputError(f"{path}: a face refers to vertex {wrong + 1}, but the file has {len(vertices)} vertices; is it damaged or cut short?")
    bad = np.flatnonzero(~np.all(np.isfinite(vertices), axis=1))
    if bad.size:
        raise WitherInputError(f"{path}: vertex coordinates contain NaN or infinity (vertex {bad[0] + 1}"
                               + (f" and {bad.size - 1} more)" if bad.size > 1 else ")"))
    used = vertices[np.unique(faces)]
    extent = float(np.ptp(used, axis=0).max())
    if not extent > 0:
        raise WitherInputError(f"{path}: every vertex is at one point; not a surface")
    if size is not None:
        scale = float(size) / extent
    if scale is not None:
        vertices = vertices * float(scale)
        extent *= float(scale)
    reach = float(np.abs(vertices).max())
    if reach > 1e9:  # merging rounds coordinates to multiples of trimesh.tol.merge in int64: 1e9 m is far inside that
        raise WitherInputError(f"{path}: coordinates reach {reach:.3g} m, beyond any fruit (and what merging its seams can hold); "
                               "in other units? rescale it (--scale, or --size in metres)")
    # Seams split vertices by UV/normal: merging (trimesh's tolerance) joins them; a mesh so
    # small that distinct vertices are that close would collapse.
    if extent < 1e4 * trimesh.tol.merge:
        raise WitherInputError(f"{path}: the mesh is {extent:.3g} m across, too small to mesh as it is (vertices closer than "
                               f"{trimesh.tol.merge:g} merge); in other units? rescale it (--scale, or --size in metres)")
    try:
        mesh = trimesh.Trimesh(vertices, faces, process=True)
    except Exception as e:  # trimesh's merging raises many types on damaged input
        raise WitherInputError(f"{path}: cannot process surface ({_obj_problem(path) or f'{type(e).__name__}: {e}'})") from None
    return _checked(mesh, str(path), truncated=_ends_mid_line(path))


def _ends_mid_line(path: Path) -> bool:
    """True for a text mesh whose last line has no newline (a file cut short, often)."""
    try:
        with open(path, "rb") as f:
            f.seek(0, os.SEEK_END)
            if f.tell() == 0:
                return False
            f.seek(-1, os.SEEK_END)
            last = f.read(1)
    except OSError:
        return False
    return path.suffix.lower() == ".obj" and last not in (b"\n", b"\r")


def _obj_problem(path: Path) -> str | None:
    """What is wrong with an OBJ's text, if that is what trimesh failed on (a truncated file,
    most often): the first vertex without three coordinates, or face without three vertices
    in range; None for another format or when nothing is found."""
    if path.suffix.lower() != ".obj":
        return None
    try:
        lines = path.read_bytes().decode("latin-1").splitlines()
    except OSError:
        return None
    cut = " (the file ends there: truncated?)"
    n_vertices = sum(1 for ln in lines if ln.split()[:1] == ["v"])
    seen_faces = False
    for lineno, line in enumerate(lines, start=1):
        tokens = line.split("#", 1)[0].split()
        last = cut if lineno == len(lines) else ""
        if not tokens:
            continue
        if tokens[0] == "v":
            try:
                ok = len([float(t) for t in tokens[1:4]]) == 3
            except ValueError:
                ok = False
            if not ok:
                return f"line {lineno}: a vertex needs three coordinates, got {line.strip()!r}{last}"
        elif tokens[0] == "f":
            seen_faces = True
            try:
                refs = [int(t.split("/")[0]) for t in tokens[1:]]
            except ValueError:
                refs = []
            if len(refs) < 3:
                return f"line {lineno}: a face needs three vertex numbers, got {line.strip()!r}{last}"
            bad = [r for r in refs if not (1 <= r <= n_vertices or -n_vertices <= r <= -1)]
            if bad:
                return f"line {lineno}: face refers to vertex {bad[0]}, but the file has {n_vertices} vertices{last}"
    if not seen_faces:
        return f"{n_vertices} vertices and no faces ('f' lines)" + (cut if n_vertices else "")
    return None


def _checked(mesh: trimesh.Trimesh, name: str, *, scale=None, size=None, truncated: bool = False) -> trimesh.Trimesh:
    if not np.all(np.isfinite(mesh.vertices)):
        raise WitherInputError(f"{name}: vertex coordinates contain NaN or infinity")
    extents = mesh.extents if len(mesh.vertices) else np.zeros(3)
    if not extents.max() > 0:
        raise WitherInputError(f"{name}: every vertex is at one point; not a surface")
    if extents.min() <= 1e-9 * extents.max():
        axis = "xyz"[int(np.argmin(extents))]
        raise WitherInputError(f"{name}: the surface is flat (no extent along {axis}); a fruit's surface must enclose a volume")
    if not mesh.is_watertight:
        raise WitherInputError(
            f"{name}: surface is not watertight (has holes or non-manifold edges)"
            + ("; the file ends mid-line: was it cut short (truncated)?" if truncated else
               "; close it first, e.g. trimesh.repair.fill_holes(mesh), or remesh it (e.g. with a voxel remesher)")
        )
    if not mesh.is_winding_consistent:
        raise WitherInputError(
            f"{name}: faces are not consistently wound; try trimesh.repair.fix_winding(mesh)"
        )
    bodies = mesh.body_count
    if bodies > 1:
        raise WitherInputError(f"{name}: the surface is {bodies} separate closed pieces; a mesh is one fruit (give each fruit "
                               "a file of its own, and a stone or core inside it with --core)")
    if mesh.volume < 0:
        mesh.invert()
    if not mesh.volume > 0:
        raise WitherInputError(f"{name}: surface encloses no volume")
    if scale is not None:
        mesh.apply_scale(float(scale))
    elif size is not None:
        mesh.apply_scale(float(size) / float(mesh.extents.max()))
    return mesh


def winding_number(surface: trimesh.Trimesh, points: np.ndarray, chunk: int = 2048) -> np.ndarray:
    """Generalized winding number of a closed surface at each point.

    ~1 inside, ~0 outside (Van Oosterom & Strackee solid angles, summed).

    Arguments:
        surface: an outward-wound triangle mesh.
        points: ``(P, 3)`` query points.
        chunk: points per batch (memory is ``chunk * faces`` floats).

    Returns:
        ``(P,)`` float64 winding numbers.
    """
    tri = np.asarray(surface.triangles, dtype=np.float64)
    points = np.asarray(points, dtype=np.float64)
    out = np.empty(len(points))
    for s in range(0, len(points), chunk):
        d = tri[None, :, :, :] - points[s : s + chunk, None, None, :]
        a, b, c = d[:, :, 0], d[:, :, 1], d[:, :, 2]
        la, lb, lc = (np.linalg.norm(x, axis=-1) for x in (a, b, c))
        num = np.einsum("pfi,pfi->pf", a, np.cross(b, c))
        den = (
            la * lb * lc
            + np.einsum("pfi,pfi->pf", a, b) * lc
            + np.einsum("pfi,pfi->pf", b, c) * la
            + np.einsum("pfi,pfi->pf", c, a) * lb
        )
        out[s : s + chunk] = np.arctan2(num, den).sum(axis=1) / (2.0 * np.pi)
    return out


def _run_ftetwild(vertices: np.ndarray, faces: np.ndarray, edge_length_fac: float):
    """The one call into fTetWild (a seam for tests to monkeypatch)."""
    # fTetWild is not bit-reproducible (even on one thread): cache results
    # (`tetrahedralize_cached`) or ship the mesh where repeatability matters.
    return pytetwild.tetrahedralize(
        np.ascontiguousarray(vertices, dtype=np.float64),
        np.ascontiguousarray(faces, dtype=np.int32),
        edge_length_fac=edge_length_fac,
        optimize=True,
        num_threads=0,
        quiet=True,
    )


def tetrahedralize(
    surface: trimesh.Trimesh,
    *,
    edge_length: float | None = None,
    core: trimesh.Trimesh | None = None,
):
    """Fill a closed surface with tetrahedra.

    Arguments:
        surface: a closed, outward-wound surface (see `load_surface`).
        edge_length: target tet edge length, in the surface's units (default:
            1/20 of the bounding-box diagonal). Mapped to fTetWild's edge
            length relative to the bounding-box diagonal.
        core: optional closed surface strictly inside `surface`. Its boundary
            is embedded in the mesh; tets whose centroid lies inside it get
            material `CORE`.

    Returns:
        ``(nodes, tets, material)``: ``(N, 3)`` float64, ``(T, 4)`` int64 with
        positive signed volume, ``(T,)`` int8 (0 flesh, 1 core). Degenerate
        tets and unreferenced nodes are removed.

    Raises:
        WitherInputError: bad `edge_length`, a core outside the surface, or an
            empty result.
    """
    surface = _checked(trimesh.Trimesh(surface.vertices, surface.faces, process=True), "surface")
    diag = float(np.linalg.norm(surface.extents))
    if edge_length is None:
        fac = 0.05
    else:
        if not (np.isfinite(edge_length) and edge_length > 0):
            raise WitherInputError(f"tetrahedralize: edge_length must be positive, got {edge_length!r}")
        fac = float(edge_length) / diag
        if fac > 1.0:
            raise WitherInputError(
                f"tetrahedralize: edge_length {edge_length:g} exceeds the bounding-box "
                f"diagonal {diag:g}; use a smaller value (same units as the surface)"
            )
    vertices, faces = surface.vertices, surface.faces
    if core is not None:
        core = _checked(trimesh.Trimesh(core.vertices, core.faces, process=True), "core")
        if np.any(winding_number(surface, core.vertices) < 0.5):
            raise WitherInputError(
                "tetrahedralize: the core surface is not inside the outer surface; "
                "check that both use the same units and placement"
            )
        vertices = np.vstack([surface.vertices, core.vertices])
        faces = np.vstack([surface.faces, core.faces + len(surface.vertices)])

    nodes, tets = _run_ftetwild(vertices, faces, fac)
    nodes = np.asarray(nodes, dtype=np.float64)
    tets = np.asarray(tets, dtype=np.int64).reshape(-1, 4)
    if len(tets) == 0:
        raise WitherInputError(
            "tetrahedralize: fTetWild returned no tets; the surface may be too thin "
            "for the edge length, try a smaller edge_length"
        )
    vol = signed_volumes(nodes, tets)
    neg = vol < 0
    tets[neg] = tets[neg][:, [0, 2, 1, 3]]
    vol = np.abs(vol)
    keep = vol >= 1e-12 * vol.mean()
    tets = tets[keep]
    if len(tets) == 0:
        raise WitherInputError("tetrahedralize: every tet is degenerate")

    used = np.unique(tets)
    remap = np.full(len(nodes), -1, dtype=np.int64)
    remap[used] = np.arange(len(used))
    nodes, tets = nodes[used], remap[tets]

    material = np.full(len(tets), FLESH, dtype=np.int8)
    if core is not None:
        inside = winding_number(core, nodes[tets].mean(axis=1)) > 0.5
        material[inside] = CORE
    return nodes, tets, material


def _sha256_file(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def tetrahedralize_cached(
    obj_path: str | os.PathLike,
    cache_dir: str | os.PathLike,
    *,
    scale: float | None = None,
    size: float | None = None,
    edge_length: float | None = None,
    core_path: str | os.PathLike | None = None,
    any_size: bool = False,
):
    """`load_surface` + `tetrahedralize`, cached on disk.

    The cache key hashes the bytes of the surface (and core) file together
    with the settings and the pytetwild version; the result is stored as
    ``cache_dir/tets-<key[:16]>.npz`` (written atomically). The core is
    loaded with the same `scale` / `size` transform as the surface: with
    `size`, the factor is the one computed for the outer surface.

    Arguments:
        obj_path: the outer surface file.
        cache_dir: folder for cached meshes (created if missing).
        scale, size: as in `load_surface`.
        edge_length: as in `tetrahedralize` (after scaling).
        core_path: optional inner surface file.
        any_size: take a surface of any size; by default one whose largest extent (after
            scaling) is outside `wither_jax.FRUIT_SIZE_M` is refused before fTetWild runs.

    Returns:
        ``(nodes, tets, material)`` as in `tetrahedralize`.
    """
    obj_path = mesh_file(obj_path, "surface")
    if core_path is not None:
        mesh_file(core_path, "core surface")
    settings = dict(
        version=_CACHE_VERSION,
        pytetwild=getattr(pytetwild, "__version__", "?"),
        scale=scale,
        size=size,
        edge_length=edge_length,
        surface=_sha256_file(obj_path),
        core=None if core_path is None else _sha256_file(Path(core_path)),
    )
    key = hashlib.sha256(json.dumps(settings, sort_keys=True).encode()).hexdigest()
    cache_dir = Path(cache_dir)
    target = cache_dir / f"tets-{key[:16]}.npz"
    if target.is_file():
        try:
            with np.load(target) as z:
                if str(z["key"]) == key:
                    cached = z["nodes"], z["tets"], z["material"]
                    if not any_size:
                        check_fruit_size(float(np.ptp(cached[0], axis=0).max()), str(obj_path))
                    return cached
        except WitherInputError:
            raise
        except Exception:
            pass  # unreadable or partial cache file: recompute and overwrite

    surface = load_surface(obj_path, scale=scale, size=size)
    if not any_size:
        check_fruit_size(float(surface.extents.max()), str(obj_path))
    core = None
    if core_path is not None:
        # Same transform as the outer surface, so the stone stays in place.
        factor = scale
        if size is not None:
            factor = surface.extents.max() / load_surface(obj_path).extents.max()
        core = load_surface(core_path, scale=factor)
    nodes, tets, material = tetrahedralize(surface, edge_length=edge_length, core=core)

    cache_dir.mkdir(parents=True, exist_ok=True)
    atomic_write(target, lambda p: np.savez(p, key=np.array(key), nodes=nodes, tets=tets, material=material))
    return nodes, tets, material
