"""The skin shell of a withering run: a fine skin mesh embedded in the tets, relaxed at every saved row.

One-way coupling: the flesh rollout runs as always; each saved row's tet-node
positions give the flesh surface under every skin vertex (its anchor, through
the rest embedding), the skin's rest size follows the flesh's local surface
shrink by the fraction ``skin_shrinkage``, and the shell relaxes onto that
foundation, warm-started from the previous row and sub-stepped wherever the
mismatch jumps by more than a fraction of the onset strain.
"""

from __future__ import annotations

import dataclasses
import functools
import math
import time
import warnings
from dataclasses import asdict, dataclass

import jax.numpy as jnp
import numpy as np

from .._errors import WitherInputError
from ._contact import default_contact
from ._energy import ShellRest, make_foundation
from ._mesh import ShellMesh
from ._cholesky import CholeskyFactor
from ._newton import HessianPattern, NewtonSolver, newton_relax
from ._relax import relax_until_stationary
from ._settings import MAX_FACES, ShellSettings
from ..skin._wrinkle_map import needs_bump_map

#: The fewest mesh edges a wavelength can span (Nyquist): a measured wavelength below it is not reported.
NYQUIST_EDGES = 2.0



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
    edge = settings.edge_m if settings.edge_m is not None else settings.meshing_theory.wavelength_m / 8.0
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


def refine_skin_mesh(vertices: np.ndarray, faces: np.ndarray, settings: ShellSettings, log=None):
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
    lam = settings.meshing_theory.wavelength_m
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
        if needs_bump_map(lam, edge):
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


def _spread(values, weights=None) -> dict:
    """min, mean, max of per-vertex values (and their area-weighted mean)."""
    v = np.asarray(values, np.float64)
    out = {"min": float(v.min()), "mean": float(v.mean()), "max": float(v.max())}
    if weights is not None:
        out["area_mean"] = float(np.sum(weights * v) / np.sum(weights))
    return out


class _RowProgress:
    """The rows' progress bar's note of the running relaxation (sub-step, Newton iteration, force residual),
    redrawn at most twice a second: a `newton_relax` monitor once its sub-step is bound."""

    def __init__(self, bar):
        self.bar, self.drawn = bar, 0.0

    def __call__(self, substep: str, iteration: int, residual: float):
        now = time.monotonic()
        redraw = now - self.drawn >= 0.5
        if redraw:
            self.drawn = now
        self.bar.set_postfix_str(f"sub-step {substep}, Newton iteration {iteration}, force residual {residual:.1e}",
                                 refresh=redraw)


def relax_run(rest_nodes, tets, node_rows, surface_vertices, surface_faces, settings: ShellSettings, *,
              phi_rows=None, mass_loss_percent=None, dtype: str = "float64", progress: bool = False,
              log=None, solver: NewtonSolver | None = None) -> ShellRun:
    """Relax the skin shell at every saved row of a run.

    Arguments:
        rest_nodes: (N, 3) rest tet-node positions. tets: (T, 4).
        node_rows: (R, N, 3) tet-node positions of the saved rows (row 0: rest).
        surface_vertices, surface_faces: the skin surface at rest (an OBJ's, or
            the tet boundary), refined to the shell mesh here.
        settings: `ShellSettings`.
        phi_rows: (R, T) each tet's relative water per row; needed where the
            flesh softens (``settings.softens``): each skin vertex's foundation
            then follows the modulus of the tet under it.
        mass_loss_percent: (R,) the fruit's mass loss per row, reported with each row.
        dtype: the solve's float type ("float64" needs jax_enable_x64; Newton needs it).
        progress: show a progress bar over rows, with the running row's sub-step, Newton iteration and
            force residual (a row can take minutes).
        log: callable for one-line notes (what mesh was chosen); None: silent,
            but a mesh that the cap cut below 8 edges a wavelength warns.
        solver: `NewtonSolver` settings (None: its defaults).

    Returns:
        The `ShellRun`; a row whose relaxation did not converge (force balance and
        stability) reports no pattern figures (None) and warns.
    """
    from ..skin._embedding import embed_points

    if dtype == "float64":
        import jax

        if not jax.config.jax_enable_x64:
            raise WitherInputError("the shell's float64 solve needs jax_enable_x64 (wither simulate turns it on)")
    if settings.solver == "newton" and dtype != "float64":
        raise WitherInputError("the Newton shell solver needs dtype float64")
    if settings.softens and phi_rows is None:
        raise WitherInputError("a softening flesh (the turgor model) needs phi_rows, each tet's water per row")
    extent = float(np.ptp(np.asarray(surface_vertices, np.float64), axis=0).max())
    if not settings.thickness_m < 0.05 * extent:
        raise WitherInputError(f"skin thickness {settings.thickness_m:g} m is {100 * settings.thickness_m / extent:.3g} % of the "
                               f"fruit's size ({extent:g} m); a skin must be thinner than 5 % of it")
    verts, faces, edge, note, capped = refine_skin_mesh(np.asarray(surface_vertices), np.asarray(surface_faces), settings)
    if log is not None:
        log(note)
    elif capped:
        warnings.warn(note, stacklevel=2)
    emb = embed_points(rest_nodes, tets, verts)
    tets = np.asarray(tets)
    mesh = ShellMesh.closed(faces, len(verts))
    rest = ShellRest.build(mesh, verts, dtype=dtype)
    material = settings.material
    rest_area = _area(verts, faces)
    vertex_area = np.bincount(faces.reshape(-1), np.repeat(rest_area / 3.0, 3), minlength=len(verts))
    newton = solver if solver is not None else NewtonSolver()
    intermediate = dataclasses.replace(newton, check_stability=False)
    pattern = HessianPattern(rest, len(verts)) if settings.solver == "newton" else None
    factor = CholeskyFactor() if settings.solver == "newton" else None
    contact = default_contact(verts, faces, material) if settings.contact else None
    rng = np.random.default_rng(settings.seed)
    # A seeded dimple field, 1 % of h along the rest normals, breaks the symmetry.
    import trimesh

    normals = trimesh.Trimesh(verts, faces, process=False).vertex_normals
    d = np.asarray(rng.standard_normal(len(verts))[:, None] * 0.01 * settings.thickness_m * normals, np.float64)
    if contact is not None and contact.intersects(verts + d):
        raise WitherInputError("the refined skin intersects itself at rest; refine the surface or coarsen --skin-edge")
    rows_out, positions, anchors_out = [], [], []
    x_prev = verts + d  # where the skin is: each relaxation starts from here (collision-free moves, with contact)
    prev_nodes = np.asarray(node_rows[0], np.float64)
    n_rows = len(node_rows)
    phi = (np.ones((n_rows, len(tets))) if phi_rows is None else np.asarray(phi_rows, np.float64))
    prev_phi = phi[0]
    prev_mismatch = 0.0
    iterator = range(n_rows)
    row_progress = None
    if progress:
        from tqdm.auto import tqdm

        iterator = tqdm(iterator, desc="skin shell", unit="row", leave=False)
        row_progress = _RowProgress(iterator)
    t_all = time.perf_counter()
    any_unconverged = False
    for r in iterator:
        nodes = np.asarray(node_rows[r], np.float64)
        _, mismatch = _row_geometry(rest_area, emb.deform(tets, nodes), faces, settings.skin_shrinkage)
        modulus = settings.flesh_modulus_at(phi[r][emb.tet])
        local = dataclasses.replace(settings.material.theory, flesh_modulus_pa=modulus)  # per vertex (arrays)
        onset_here = float(np.min(local.onset_strain))
        n_sub = max(1, math.ceil(abs(mismatch - prev_mismatch) / (settings.substep * onset_here)))
        t0 = time.perf_counter()
        d_start, x_start, steps, escapes, chords, krylov = d, x_prev, 0, 0, 0, 0
        for attempt in range(3):  # a row that fails is relaxed again from its start in 3x the sub-steps
            d, x_before = d_start, x_start
            for s in range(1, n_sub + 1):
                w = s / n_sub
                anchors = emb.deform(tets, (1 - w) * prev_nodes + w * nodes)
                scale, _ = _row_geometry(rest_area, anchors, faces, settings.skin_shrinkage)
                sub_modulus = settings.flesh_modulus_at(((1 - w) * prev_phi + w * phi[r])[emb.tet])
                foundation = make_foundation(rest, jnp.asarray(anchors, dtype), material=material,
                                             flesh_modulus=jnp.asarray(sub_modulus, dtype), bulk_modulus=settings.bulk_modulus_pa)
                if settings.solver == "newton":
                    # Only the row's own state (its last sub-step) is checked for stability: a saddle on the way
                    # stays a saddle (or falls) as the mismatch grows, and the last sub-step's check leaves it.
                    last = s == n_sub
                    monitor = None if row_progress is None else functools.partial(row_progress, f"{s}/{n_sub}")
                    d, info = newton_relax(rest, foundation, material, d, jnp.asarray(scale, dtype), pattern,
                                           newton if last else intermediate, contact=contact, factor=factor,
                                           start_positions=x_before, monitor=monitor)
                    steps += info.iterations
                    escapes += info.escapes
                    chords += info.chord_steps
                    krylov += info.krylov_solves
                    lowest = info.lowest_eigenvalue
                    residual, energy, energy_start = info.force_residual, info.energy, info.energy_start
                    ok = info.converged if last else bool(np.isfinite(residual) and residual < newton.force_tol)
                else:
                    dj, li, n = relax_until_stationary(rest, foundation, material, jnp.asarray(d, dtype),
                                                       jnp.asarray(scale, dtype), max_steps=settings.max_steps)
                    d = np.asarray(dj, np.float64)
                    steps, lowest = steps + n, float("nan")
                    residual, energy, energy_start = float(li.force_residual), float(li.energy), float(li.energy_start)
                    ok = bool(li.converged) and residual < 1e-3
                x_before = np.asarray(foundation.anchors) + d
                if not ok:
                    break
            converged = ok  # the row's state is its last substep's (earlier ones are the path to it)
            if converged or settings.solver != "newton":
                break
            n_sub *= 3
        # A skin that moved a quarter of the fruit off its flesh has left any sane state.
        bounded = bool(np.all(np.isfinite(d)) and np.max(np.linalg.norm(d, axis=1)) < 0.25 * extent)
        converged = converged and bounded
        x = anchors + d
        x_prev = x
        positions.append(x)
        anchors_out.append(anchors)
        k_v = local.wavenumber
        row = {"row": r, "mismatch_strain": mismatch,
               "mass_loss_percent": None if mass_loss_percent is None else float(mass_loss_percent[r]),
               "flesh_modulus_pa": _spread(modulus, vertex_area),
               "predicted_wavelength_m": _spread(local.wavelength_m, vertex_area),
               "predicted_onset_strain": _spread(local.onset_strain, vertex_area),
               "substeps": n_sub, "iterations": steps, "chord_steps": chords, "krylov_solves": krylov, "escapes": escapes,
               "force_residual": residual, "lowest_eigenvalue": lowest, "converged": bool(converged),
               "energy_j": energy, "energy_start_j": energy_start, "seconds": time.perf_counter() - t0}
        k_mean = float(np.sum(vertex_area * k_v) / np.sum(vertex_area))
        pattern_figures = measure_pattern(x, anchors, faces, k_mean)
        row["self_intersections"] = pattern_figures.pop("self_intersections")
        # A mesh carries no wavelength shorter than two of its edges: a reading there is the mesh's, not the skin's.
        row["wavelength_resolved"] = bool(row["predicted_wavelength_m"]["area_mean"] >= NYQUIST_EDGES * edge)
        if not row["wavelength_resolved"]:
            pattern_figures["wavelength_m"] = None
        if converged:
            row.update(pattern_figures)
        else:
            any_unconverged = True
            row.update({k: None for k in pattern_figures})
        rows_out.append(row)
        prev_nodes, prev_mismatch, prev_phi = nodes, mismatch, phi[r]
    wall = time.perf_counter() - t_all
    if any_unconverged:
        bad = [x["row"] for x in rows_out if not x["converged"]]
        warnings.warn(f"skin shell: rows {bad} did not converge (force balance and stability); their pattern "
                      f"figures are not reported", stacklevel=2)
    last = rows_out[-1]
    method = {"newton": "Newton on the assembled sparse Hessian (CHOLMOD supernodal Cholesky), float64",
              "lbfgs": "L-BFGS (optimistix)" + (", energy in float64" if dtype == "float64" else "")}[settings.solver]
    summary = {
        "model": "shell",
        "thickness_m": settings.thickness_m,
        "skin_modulus_pa": settings.skin_modulus_pa,
        "skin_poisson": settings.skin_poisson,
        "flesh_modulus_pa": settings.flesh_modulus_pa,
        "flesh_poisson": settings.flesh_poisson,
        "skin_shrinkage": settings.skin_shrinkage,
        "turgor": None if not settings.softens else {
            "turgor_pa": settings.turgor_pa, "cell_bulk_modulus_pa": settings.cell_bulk_modulus_pa,
            "wall_modulus_pa": settings.wall_modulus_pa, "turgor_loss_point_water_fraction": settings.turgor_loss_point},
        "contact": None if contact is None else {"dhat_m": contact.dhat, "stiffness_n_per_m": contact.stiffness},
        "seed": settings.seed,
        "faces": int(len(faces)),
        "vertices": int(len(verts)),
        "edge_m": edge,
        "edge_capped": capped,
        "note": note,
        "predicted_wavelength_m": last["predicted_wavelength_m"]["area_mean"],
        "predicted_onset_strain": last["predicted_onset_strain"]["area_mean"],
        "mismatch_strain": last["mismatch_strain"],
        **{k: last[k] for k in ("wavelength_m", "wavelength_resolved", "amplitude_m", "amplitude_peak_m", "fold_depth_m",
                                "folded_faces", "self_intersections")},
        "solver": {"method": method, "rows": len(rows_out), "iterations_total": int(sum(x["iterations"] for x in rows_out)),
                   "all_converged": bool(all(x["converged"] for x in rows_out)),
                   "max_force_residual": float(max(x["force_residual"] for x in rows_out)),
                   "wall_s": wall, "per_row": rows_out},
        "settings": asdict(settings),
    }
    return ShellRun(verts, faces, np.stack(positions), np.stack(anchors_out), rows_out, summary)


def measure_pattern(x, anchors, faces, wavenumber) -> dict:
    """Wavelength and amplitude of the skin's deflection from the flesh under it, and its folds.

    The deflection is high-passed below 0.3 k₀ (the fruit's own shape change is not a wrinkle).
    ``amplitude_m`` is √2 × its area-weighted RMS (a sinusoid's amplitude), ``fold_depth_m``
    the crest-to-trough depth of its folds (the 0.5 to 99.5 percentile span).
    """
    from . import _measure

    w = _measure.normal_deflection(x - anchors, anchors, faces)
    cutoff = 0.3 * wavenumber
    w_hp = _measure.high_pass(anchors, faces, w, cutoff)
    rms_amp, half_ptp = _measure.amplitude(w_hp, _measure.mass_matrix(anchors, faces).diagonal())
    return {
        "wavelength_m": float(_measure.wavelength(anchors, faces, w, cutoff)),
        "amplitude_m": rms_amp,
        "amplitude_peak_m": half_ptp,
        "fold_depth_m": float(np.percentile(w_hp, 99.5) - np.percentile(w_hp, 0.5)),
        "folded_faces": int(_measure.folded_faces(x, anchors, faces)),
        "self_intersections": int(_measure.self_intersections(x, faces)),
    }
