"""The skin shell of a withering run: a fine skin mesh embedded in the tets, relaxed at every saved row.

One-way coupling: the flesh rollout runs as always; each saved row's tet-node
positions give the flesh surface under every skin vertex (its anchor, through
the rest embedding), the skin's rest size follows the flesh's local surface
shrink by the fraction ``skin_shrinkage``, and the shell relaxes onto that
foundation, warm-started from the previous row and sub-stepped wherever the
mismatch jumps by more than a fraction of the onset strain.
"""

from __future__ import annotations

import math
import time
import warnings
from dataclasses import asdict, dataclass

import jax.numpy as jnp
import numpy as np

from .._errors import WitherInputError
from ._energy import ShellMaterial, ShellRest, make_foundation
from ._mesh import ShellMesh
from ._relax import relax_until_stationary

# The refined skin's triangle budget: 4 bytes x ~300 floats per face of solver state and
# its L-BFGS history keep 400k faces under ~1 GB; past it a row's solve takes minutes.
MAX_FACES = 400_000


@dataclass(frozen=True)
class ShellSettings:
    """What the skin shell is made of and how finely it is meshed.

    Attributes:
        thickness_m: skin thickness h, m.
        skin_modulus_pa, skin_poisson: the skin's Young's modulus and Poisson ratio.
        flesh_modulus_pa, flesh_poisson: the flesh's (the foundation's).
        skin_shrinkage: fraction of the flesh's local surface shrink that the
            skin's rest size follows (0: the skin keeps its rest area).
        edge_m: target skin edge length, m; None: an eighth of the predicted
            wavelength, but no finer than ``MAX_FACES`` allows.
        seed: seed of the small perturbation that breaks the symmetry.
        max_faces: the cap on the refined skin's triangles.
        substep: largest mismatch-strain increment per relaxation, in units of
            the onset strain (rows that jump more are sub-stepped).
        max_steps: L-BFGS iteration cap per relaxation.
    """

    thickness_m: float
    skin_modulus_pa: float
    skin_poisson: float
    flesh_modulus_pa: float
    flesh_poisson: float
    skin_shrinkage: float
    edge_m: float | None = None
    seed: int = 0
    max_faces: int = 100_000
    substep: float = 1.0
    max_steps: int = 3000

    def __post_init__(self):
        for name in ("thickness_m", "skin_modulus_pa", "flesh_modulus_pa"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise WitherInputError(f"{name.replace('_', ' ')} must be a positive number, got {v!r}")
        for name in ("skin_poisson", "flesh_poisson"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and -1.0 < v < 0.5):
                raise WitherInputError(f"{name.replace('_', ' ')} must lie in (-1, 0.5), got {v!r}")
        if not (0.0 <= self.skin_shrinkage <= 1.0):
            raise WitherInputError(f"skin shrinkage must lie in [0, 1], got {self.skin_shrinkage!r}")
        if self.edge_m is not None and not (math.isfinite(self.edge_m) and self.edge_m > 0):
            raise WitherInputError(f"skin edge must be a positive length, got {self.edge_m!r}")
        if not (1 <= self.max_faces <= MAX_FACES):
            raise WitherInputError(f"max faces must lie in 1..{MAX_FACES}, got {self.max_faces!r}")
        if not (self.substep > 0 and self.max_steps >= 1):
            raise WitherInputError("substep must be positive and max_steps at least 1")

    @classmethod
    def from_fruit(cls, fruit, **overrides) -> "ShellSettings":
        """The fruit's preset (``fruits.toml``), with ``overrides`` (None values ignored)."""
        keys = ("thickness_m", "skin_modulus_pa", "skin_poisson", "flesh_modulus_pa", "flesh_poisson", "skin_shrinkage")
        preset = {k: getattr(fruit, "skin_" + k if k == "thickness_m" else k, None) for k in keys}
        values = {**preset, **{k: v for k, v in overrides.items() if v is not None}}
        missing = [k for k in keys if values.get(k) is None]
        if missing:
            raise WitherInputError(f"fruit {fruit.name!r} has no skin preset for {', '.join(missing)}; give them to "
                                   f"ShellSettings.from_fruit as overrides or in its fruits file")
        return cls(**values)

    @property
    def material(self) -> ShellMaterial:
        return ShellMaterial(self.thickness_m, self.skin_modulus_pa, self.skin_poisson, self.flesh_modulus_pa, self.flesh_poisson)


def _area(vertices, faces):
    x = vertices[faces]
    return 0.5 * np.linalg.norm(np.cross(x[:, 1] - x[:, 0], x[:, 2] - x[:, 0]), axis=1)


def estimated_faces(vertices: np.ndarray, faces: np.ndarray, settings: ShellSettings, *, check: bool = True) -> int:
    """Triangles the refined skin would have at ``settings.edge_m``; refuses more than ``settings.max_faces``.

    An explicit edge length is a request: past the cap it is an error (before any
    compute); the default edge is capped at ``settings.max_faces`` instead.
    ``check=False`` only counts (a caller that words the refusal itself).
    """
    area = float(_area(np.asarray(vertices, np.float64), np.asarray(faces)).sum())
    edge = settings.edge_m if settings.edge_m is not None else settings.material.theory.wavelength_m / 8.0
    n = int(area / (0.433 * edge * edge))  # equilateral triangles of side `edge`
    if check and settings.edge_m is not None and n > settings.max_faces:
        raise WitherInputError(f"edge_m = {settings.edge_m:g} m needs ~{n} triangles on this skin, more than max_faces = "
                               f"{settings.max_faces} (raise max_faces, at most {MAX_FACES}, or coarsen the edge)")
    return n


def _radial_projection(vertices, faces, level):
    """An icosphere of ``level`` projected radially onto a surface star-shaped about its centroid; None if it is not."""
    import trimesh
    from scipy.spatial import cKDTree

    centre = trimesh.Trimesh(vertices, faces, process=False).center_mass
    ico = trimesh.creation.icosphere(subdivisions=level)
    dirs = np.asarray(ico.vertices)
    tri = np.asarray(vertices)[faces] - centre  # (F, 3, 3)
    tc = tri.mean(1)
    tc_dir = tc / np.linalg.norm(tc, axis=1, keepdims=True)
    # Candidate triangles of a ray: those whose centroid direction is within a few triangle sizes.
    size = np.max(np.linalg.norm(tri - tc[:, None], axis=2), axis=1) / np.linalg.norm(tc, axis=1)
    radius = 2.0 * float(size.max()) + 1e-9
    cand = cKDTree(tc_dir).query_ball_point(dirs, radius)
    t_hit = np.full(len(dirs), np.inf)
    for i, c in enumerate(cand):
        c = np.asarray(c, np.int64)
        if c.size == 0:
            return None
        a, b, e = tri[c, 0], tri[c, 1] - tri[c, 0], tri[c, 2] - tri[c, 0]
        d = dirs[i]
        p = np.cross(d, e)
        det = np.einsum("ij,ij->i", b, p)
        ok = np.abs(det) > 1e-30
        inv = np.where(ok, 1.0 / np.where(ok, det, 1.0), 0.0)
        s_ = -a
        u = np.einsum("ij,ij->i", s_, p) * inv
        q = np.cross(s_, b)
        v = (q @ d) * inv
        t = np.einsum("ij,ij->i", e, q) * inv
        hit = ok & (u >= -1e-9) & (v >= -1e-9) & (u + v <= 1 + 1e-9) & (t > 0)
        if not hit.any():
            return None
        if np.ptp(t[hit]) > 1e-6 * t[hit].max():
            return None  # two distinct crossings: not star-shaped
        t_hit[i] = t[hit].min()
    return centre + dirs * t_hit[:, None], np.asarray(ico.faces, np.int64)


def refine_surface(vertices: np.ndarray, faces: np.ndarray, settings: ShellSettings, log=None):
    """The skin mesh: near-equilateral triangles of the target edge length on the surface.

    A star-shaped surface (every ray from its centroid crosses it once) gets an
    icosphere projected radially onto its loop-subdivided (smooth) copy, at the
    finest level within ``settings.max_faces`` that reaches the target edge;
    others are loop-subdivided.

    Returns:
        ``(vertices, faces, edge_m, note)``: the refined closed mesh, its mean
        edge length and a one-line note (what was chosen, or that the cap cut it).
    """
    import trimesh

    mesh = trimesh.Trimesh(vertices, faces, process=True)  # merges UV-seam duplicates
    if not mesh.is_watertight:
        raise WitherInputError("the skin surface is not closed (watertight); the shell needs a closed skin")
    lam = settings.material.theory.wavelength_m
    target = settings.edge_m if settings.edge_m is not None else lam / 8.0
    v0, f0 = np.asarray(mesh.vertices), np.asarray(mesh.faces)
    v, f = v0, f0
    # A smooth copy of the surface (loop subdivision, finer than the target) to sample from.
    while np.mean(trimesh.Trimesh(v, f, process=False).edges_unique_length) > 0.5 * target and len(f) < 200_000:
        v, f = trimesh.remesh.subdivide_loop(v, f, iterations=1)
    area = float(_area(v, f).sum())
    wanted = area / (0.433 * target * target)
    capped = wanted > settings.max_faces
    # An icosphere's levels give 20 * 4^n faces: the finest within the cap.
    level = int(np.clip(np.ceil(np.log(max(wanted, 20) / 20.0) / np.log(4.0)), 1, 8))
    while level > 1 and 20 * 4**level > settings.max_faces:
        level -= 1
    projected = _radial_projection(v, f, level)
    if projected is not None:
        # Near-equilateral triangles everywhere: no mesh direction for the wrinkles to follow.
        v, f = projected
    else:
        # Not star-shaped about its centre: the surface loop-subdivided to the target, within the cap.
        v, f = v0, f0
        while np.mean(trimesh.Trimesh(v, f, process=False).edges_unique_length) > 1.15 * target and 4 * len(f) <= settings.max_faces:
            v, f = trimesh.remesh.subdivide_loop(v, f, iterations=1)
    mesh = trimesh.Trimesh(v, f, process=False)
    edge = float(np.mean(mesh.edges_unique_length))
    note = (f"skin shell: {len(f)} triangles, mean edge {1e3 * edge:.3g} mm = predicted wavelength "
            f"{1e3 * lam:.3g} mm / {lam / edge:.1f}")
    if capped:
        note += f" (capped at {settings.max_faces} triangles: the wavelength is resolved by fewer than 8 edges)"
        if lam / edge < 4:
            note += "; finer wrinkles are carried by the bump map"
    return np.asarray(v, np.float64), np.asarray(f, np.int64), edge, note, capped


@dataclass
class ShellRun:
    """The relaxed skin of every saved row.

    Attributes:
        rest_vertices: (V, 3). faces: (F, 3).
        positions: (R, V, 3) relaxed skin per saved row.
        anchors: (R, V, 3) the flesh-surface points under the skin per row.
        rows: per row, a dict of solver and pattern figures.
        summary: the ``"skin"`` object of ``summary.json``.
    """

    rest_vertices: np.ndarray
    faces: np.ndarray
    positions: np.ndarray
    anchors: np.ndarray
    rows: list
    summary: dict


def _row_geometry(rest_area, anchors, faces, shrinkage):
    area = _area(anchors, faces)
    flesh = np.sqrt(np.maximum(area, 1e-300) / rest_area)  # local linear stretch of the flesh surface
    skin = 1.0 - shrinkage * (1.0 - flesh)
    mismatch = float(np.sum(rest_area * (1.0 - flesh / skin)) / np.sum(rest_area))
    return skin, mismatch


def relax_run(rest_nodes, tets, node_rows, surface_vertices, surface_faces, settings: ShellSettings, *,
              dtype: str = "float64", progress: bool = False, log=None) -> ShellRun:
    """Relax the skin shell at every saved row of a run.

    Arguments:
        rest_nodes: (N, 3) rest tet-node positions. tets: (T, 4).
        node_rows: (R, N, 3) tet-node positions of the saved rows (row 0: rest).
        surface_vertices, surface_faces: the skin surface at rest (an OBJ's, or
            the tet boundary), refined to the shell mesh here.
        settings: `ShellSettings`.
        dtype: the solve's float type ("float64" needs jax_enable_x64).
        progress: show a progress bar over rows.
        log: callable for one-line notes (what mesh was chosen); None: silent,
            but a mesh that the cap cut below 8 edges a wavelength warns.

    Returns:
        The `ShellRun`.
    """
    from ..skin._embedding import embed_points

    if dtype == "float64":
        import jax

        if not jax.config.jax_enable_x64:
            raise WitherInputError("the shell's float64 solve needs jax_enable_x64 (wither simulate turns it on)")
    verts, faces, edge, note, capped = refine_surface(np.asarray(surface_vertices), np.asarray(surface_faces), settings)
    if log is not None:
        log(note)
    elif capped:
        warnings.warn(note, stacklevel=2)
    emb = embed_points(rest_nodes, tets, verts)
    tets = np.asarray(tets)
    mesh = ShellMesh.closed(faces, len(verts))
    rest = ShellRest.build(mesh, verts, dtype=dtype)
    material = settings.material
    th = material.theory
    rest_area = _area(verts, faces)
    rng = np.random.default_rng(settings.seed)
    # A seeded dimple field, 1 % of h along the rest normals, breaks the symmetry.
    import trimesh

    normals = trimesh.Trimesh(verts, faces, process=False).vertex_normals
    d = jnp.asarray(rng.standard_normal(len(verts))[:, None] * 0.01 * settings.thickness_m * normals, dtype)
    rows_out, positions, anchors_out = [], [], []
    prev_nodes = np.asarray(node_rows[0], np.float64)
    prev_mismatch = 0.0
    iterator = range(len(node_rows))
    if progress:
        from tqdm.auto import tqdm

        iterator = tqdm(iterator, desc="skin shell", unit="row", leave=False)
    t_all = time.perf_counter()
    for r in iterator:
        nodes = np.asarray(node_rows[r], np.float64)
        _, mismatch = _row_geometry(rest_area, emb.deform(tets, nodes), faces, settings.skin_shrinkage)
        n_sub = max(1, math.ceil(abs(mismatch - prev_mismatch) / (settings.substep * th.onset_strain)))
        steps, t0 = 0, time.perf_counter()
        for s in range(1, n_sub + 1):
            w = s / n_sub
            anchors = emb.deform(tets, (1 - w) * prev_nodes + w * nodes)
            scale, _ = _row_geometry(rest_area, anchors, faces, settings.skin_shrinkage)
            foundation = make_foundation(rest, jnp.asarray(anchors, dtype))
            d, info, n = relax_until_stationary(rest, foundation, material, d, jnp.asarray(scale, dtype),
                                                max_steps=settings.max_steps)
            steps += n
        x = anchors + np.asarray(d, np.float64)
        positions.append(x)
        anchors_out.append(anchors)
        rows_out.append({"row": r, "mismatch_strain": mismatch, "substeps": n_sub, "iterations": steps,
                         "force_residual": float(info.force_residual), "converged": bool(info.converged),
                         "energy_j": float(info.energy), "energy_start_j": float(info.energy_start),
                         "seconds": time.perf_counter() - t0})
        prev_nodes, prev_mismatch = nodes, mismatch
    wall = time.perf_counter() - t_all
    pattern = measure_pattern(positions[-1], anchors_out[-1], faces, th.wavenumber)
    summary = {
        "model": "shell",
        "thickness_m": settings.thickness_m,
        "skin_modulus_pa": settings.skin_modulus_pa,
        "skin_poisson": settings.skin_poisson,
        "flesh_modulus_pa": settings.flesh_modulus_pa,
        "flesh_poisson": settings.flesh_poisson,
        "skin_shrinkage": settings.skin_shrinkage,
        "seed": settings.seed,
        "faces": int(len(faces)),
        "vertices": int(len(verts)),
        "edge_m": edge,
        "edge_capped": capped,
        "note": note,
        "predicted_wavelength_m": th.wavelength_m,
        "predicted_onset_strain": th.onset_strain,
        "mismatch_strain": rows_out[-1]["mismatch_strain"],
        **pattern,
        "solver": {"method": "L-BFGS (optimistix), energy in float64" if dtype == "float64" else "L-BFGS (optimistix)",
                   "rows": len(rows_out), "iterations_total": int(sum(x["iterations"] for x in rows_out)),
                   "all_converged": bool(all(x["converged"] for x in rows_out)),
                   "max_force_residual": float(max(x["force_residual"] for x in rows_out)),
                   "wall_s": wall, "per_row": rows_out},
        "settings": asdict(settings),
    }
    return ShellRun(verts, faces, np.stack(positions), np.stack(anchors_out), rows_out, summary)


def measure_pattern(x, anchors, faces, wavenumber) -> dict:
    """Wavelength and amplitude of the skin's deflection from the flesh under it, and its folds.

    The deflection is high-passed below 0.3 k₀ (the fruit's own shape change is not a wrinkle).
    """
    from . import _measure

    w = _measure.normal_deflection(x - anchors, anchors, faces)
    cutoff = 0.3 * wavenumber
    rms_amp, half_ptp = _measure.amplitude(_measure.high_pass(anchors, faces, w, cutoff))
    return {
        "wavelength_m": float(_measure.wavelength(anchors, faces, w, cutoff)),
        "amplitude_m": rms_amp,
        "amplitude_peak_m": half_ptp,
        "folded_faces": int(_measure.folded_faces(x, anchors, faces)),
        "self_intersections": int(_measure.self_intersections(x, faces)),
    }
