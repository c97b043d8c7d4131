"""Rendering a run folder: which skin and textures belong to it, and `render_run`."""

from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np

from .._errors import WitherInputError
from .._loading import fruit_files
from ._embedding import SkinSurface, fit_to_mesh, load_surface_obj, spherical_uv_surface
from ._skin import Skin, SkinLook
from ._wrinkle_map import needs_bump_map
from ._textures import SkinTextures, default_textures, fruit_textures, load_textures, textures_beside


def _note(log, msg: str) -> None:
    if log is not None:
        log(msg)


def embedded_apple_surface() -> Path:
    """The embedded apple's high-res surface with UVs (``surface.obj`` of `wither_jax.fruit_files` ``("apple")``)."""
    return fruit_files("apple").surface


def _preset_of_run(run: dict):
    """The `FruitFiles` of the preset whose packaged mesh the run took (``mesh.source`` is `FruitFiles.source`), or None."""
    source = str(run["summary"].get("mesh", {}).get("source", ""))
    return fruit_files(source.removeprefix("embedded ")) if source.startswith("embedded ") else None


def _surface_path_of_run(run: dict, run_dir: Path | None) -> Path | None:
    source = str(run["summary"].get("mesh", {}).get("source", ""))
    if source.startswith("embedded "):
        files = _preset_of_run(run)
        return None if files is None else files.surface
    if not source:
        return None
    p = Path(source)
    if p.suffix.lower() in (".node", ".ele", ".face", ""):
        p = p.with_suffix(".obj")
    candidates = [p] if p.is_absolute() else [p, *([run_dir.parent / p] if run_dir is not None else [])]
    return next((c for c in candidates if c.is_file()), None)


def skin_for_run(run: dict, *, run_dir: str | Path | None = None, surface: str | Path | None = None,
                 fresh: str | Path | None = None, withered: str | Path | None = None, height: str | Path | None = None,
                 texture_size: int = 512, look: SkinLook | None = None, log=None) -> Skin:
    """The `Skin` of a loaded run (`wither_jax._run_files.load_run`), with its surface and textures.

    The surface is, in order: ``surface``; the OBJ the run was meshed from
    (``summary.json``'s ``mesh.source``; the packaged one for a preset's embedded
    mesh; ``X.obj`` beside a TetGen ``X.node``); else the tet mesh's boundary
    with spherical UVs (said through ``log``). Textures: ``fresh``/``withered``/
    ``height``; else those beside the surface (``fruit.toml`` or
    ``fresh.png``..., as beside a preset's packaged surface); else the packaged
    textures of the run's fruit (``summary.json``'s ``fruit.name``) if it is a
    preset, else the apple's (said through ``log``).

    Arguments:
        run: the dict `load_run` returns.
        run_dir: the run folder (to resolve relative mesh paths).
        surface: an OBJ with UVs to use as the skin.
        fresh, withered, height: texture files (fresh and withered together).
        texture_size: side of the baked textures.
        look: `SkinLook` settings.
        log: callable for one-line notes, e.g. ``print`` (default None: silent; the notes are in ``Skin.note`` too).

    Returns:
        The `Skin` (its ``note`` repeats what was said).
    """
    frames = run["frames"]
    rest, tets = frames["rest_nodes"], frames["tets"]
    notes = []
    preset = _preset_of_run(run)
    path = Path(surface) if surface is not None else _surface_path_of_run(run, Path(run_dir) if run_dir else None)
    skin_surface: SkinSurface | None = None
    shell = run.get("shell")
    if shell is not None and surface is None:
        # The relaxed shell is the skin's geometry; spherical UVs on its own fine mesh.
        skin_surface, shell_vertex = spherical_uv_surface(shell["rest_vertices"], shell["faces"])
        skin_surface = SkinSurface(skin_surface.vertices, skin_surface.faces, skin_surface.uv,
                                   f"skin shell ({len(shell['faces'])} triangles)", generated_uv=True)
    elif path is None:
        notes.append("no surface with UVs known for this run; using the tet mesh's boundary with spherical UVs")
    else:
        skin_surface = load_surface_obj(path)
        if skin_surface is None:
            notes.append(f"{path} has no texture coordinates; using the tet mesh's boundary with spherical UVs")
        else:
            fitted = fit_to_mesh(skin_surface, rest)
            if fitted is None:
                notes.append(f"{path} does not match the run's mesh (extent or position); using the tet mesh's boundary with spherical UVs")
            skin_surface = fitted
    if (fresh is None) != (withered is None):
        raise WitherInputError("give both the fresh and the withered texture (fresh and withered), or neither")
    textures: SkinTextures | None = None
    if fresh is not None:
        textures = load_textures(fresh, withered, height)
    elif height is not None:
        raise WitherInputError("height (a wrinkle map) needs fresh and withered too")
    elif path is not None and preset is not None and path == preset.surface:
        textures = fruit_textures(preset.name)
    elif path is not None:
        textures = textures_beside(path)
    if textures is None:
        textures = fruit_textures(str(run["summary"].get("fruit", {}).get("name", ""))) or default_textures()
        notes.append(f"no textures found beside the surface; using the {textures.source}")
    skin = Skin.build(rest, tets, skin_surface, textures, boundary_faces=frames["boundary_faces"], texture_size=texture_size, look=look)
    if shell is not None and surface is None:
        skin.shell_vertex = shell_vertex
        sk = run["summary"].get("skin", {})
        lam = float(sk.get("predicted_wavelength_m", 0.0))
        if needs_bump_map(lam, float(sk.get("edge_m", 0.0))):
            skin.use_wrinkle_map(lam, seed=int(sk.get("seed", 0)))
            notes.append(f"skin shell: wrinkles of {1e3 * lam:.2g} mm are finer than its mesh; drawn as a bump map at that wavelength")
    if skin.note and skin.note not in " ".join(notes) and skin_surface is not None:
        notes.append(skin.note)
    for n in notes:
        _note(log, f"note: {n}")
    skin.note = "; ".join(notes)
    return skin


def _shell_bumps(run: dict, skin: Skin, row: int) -> float | None:
    """The bump strength of a shell run's row: the predicted amplitude where the mesh is too coarse, else none."""
    if getattr(skin, "shell_vertex", None) is None:
        return None
    sk = run["summary"].get("skin", {})
    lam, edge = float(sk.get("predicted_wavelength_m", 0.0)), float(sk.get("edge_m", 0.0))
    if not needs_bump_map(lam, edge):
        return 0.0  # the relaxed mesh carries the wrinkles itself
    rows = sk.get("solver", {}).get("per_row", [])
    eps = float(rows[row]["mismatch_strain"]) if row < len(rows) else 0.0
    ec, h = float(sk["predicted_onset_strain"]), float(sk["thickness_m"])
    return h * float(np.sqrt(max(eps / ec - 1.0, 0.0)))  # A = h sqrt(eps/eps_c - 1)


def _shell_row(run: dict, skin: Skin, row: int):
    """The relaxed shell's vertices of a saved row, in the render surface's order (None: texture skin)."""
    shell_vertex = getattr(skin, "shell_vertex", None)
    if run.get("shell") is None or shell_vertex is None:
        return None
    return np.asarray(run["shell"]["positions"][row], np.float64)[shell_vertex]


def _day_labels(time_s: np.ndarray) -> list[str]:
    return [f"day {t / 86400.0:.1f}".replace(".0", "") for t in np.asarray(time_s, float)]


def render_run(run_dir: str | Path, out_dir: str | Path, *, size: int = 512, views: int = 1, turntable: bool = False,
               turntable_frames: int = 36, gif: bool = False, mp4: bool = False, formats=(), cutaway: bool = False,
               water_range: tuple[float, float] | str | None = None, fps: float = 8.0, surface=None, fresh=None, withered=None,
               height=None, texture_size: int | None = None, look: SkinLook | None = None, overwrite: bool = False,
               log=None) -> dict:
    """Render a run folder written by ``wither simulate``: stills, contact sheet, time-lapse, turntable, cut-away.

    Writes into ``out_dir`` (atomically; refused if it exists unless ``overwrite``):
    ``before.png``, ``after.png`` (first and last saved rows, view 0),
    ``contact_sheet.png`` (views x first/middle/last), ``views/`` (if
    ``views`` > 1), ``timelapse/frame_*.png`` (+ ``timelapse.gif``/``.mp4``),
    ``turntable/`` (+ movies) if ``turntable``, ``cutaway/`` (+ movies,
    ``cutaway_sheet.png``) if ``cutaway``, and ``render.json``.

    Arguments:
        run_dir: the run folder.
        out_dir: the output folder.
        size: image side, pixels.
        views: number of camera azimuths for stills and the contact sheet.
        turntable: also render the last row from ``turntable_frames`` azimuths.
        gif, mp4, formats: movie formats for the time-lapse, turntable and
            cut-away (``formats`` adds names, e.g. ``("gif",)``).
        cutaway: also render the fruit sliced by a vertical plane facing the
            camera, the section and the clipped outer surface coloured by water.
        water_range: (lo, hi) of the cut-away colour scale as fractions of the
            initial water; default the thesis's ``(0, 1)``; ``"auto"``: from the
            run's driest value up to 1 (`auto_range`). A range other than the
            thesis's is written on every cut-away frame.
        fps: movie frame rate.
        surface, fresh, withered, height: override the skin and its textures.
        texture_size: baked texture side (default: ``size``, 256..1024).
        look: `SkinLook` settings.
        overwrite: replace an existing ``out_dir``.
        log: callable for one-line notes, e.g. ``print`` (default None: silent; the notes are in ``render.json`` too).

    Returns:
        dict of what was written (the content of ``render.json``).
    """
    from .._run_files import load_run
    from .._run_files import atomic_output_dir, check_output_dir
    from ._cutaway import THESIS_RANGE, Cutaway, annotate, auto_range, colour_bar, scale_caption
    from ._media import check_movie_formats, contact_sheet, write_frames, write_movie, write_png
    from ._renderer import Renderer, frame_camera, skin_mesh

    movies = check_movie_formats([*(["gif"] if gif else []), *(["mp4"] if mp4 else []), *formats])
    for name, v, lo in (("size", size, 16), ("views", views, 1), ("turntable_frames", turntable_frames, 2)):
        if not isinstance(v, (int, np.integer)) or v < lo:
            raise WitherInputError(f"{name} must be an integer >= {lo}, got {v!r}")
    if views > 36:
        raise WitherInputError(f"views must be at most 36, got {views}")
    if not (np.isfinite(fps) and fps > 0):
        raise WitherInputError(f"fps must be positive, got {fps}")
    if isinstance(water_range, str) and water_range != "auto":
        raise WitherInputError(f"water_range must be (lo, hi), 'auto' or None, got {water_range!r}")
    out = check_output_dir(out_dir, overwrite)
    run = load_run(run_dir)
    frames = run["frames"]
    positions, phi = frames["positions"].astype(np.float64), frames["phi"].astype(np.float64)
    if not np.all(np.isfinite(positions)):
        raise WitherInputError(f"{run_dir}: frames.npz holds non-finite positions; nothing to render")
    n_rows = len(positions)
    texture_size = texture_size or int(min(1024, max(256, size)))
    t0 = time.perf_counter()
    skin = skin_for_run(run, run_dir=run_dir, surface=surface, fresh=fresh, withered=withered, height=height,
                        texture_size=texture_size, look=look, log=log)
    t_setup = time.perf_counter() - t0
    phi_ref = phi[0]
    labels = _day_labels(frames["time_s"])
    base_az = -60.0
    azimuths = [base_az + k * 360.0 / views for k in range(views)]
    cams = [frame_camera(skin.rest_vertices, az) for az in azimuths]
    written: dict = {"run": str(run_dir), "skin": skin.surface.source, "textures": skin.textures.source, "notes": skin.note,
                     "size": size, "texture_size": texture_size, "rows": n_rows, "movies": list(movies)}
    times = []
    mid = n_rows // 2
    with Renderer(size) as renderer, atomic_output_dir(out, overwrite) as tmp:
        lapse, sheet = [], {0: {}, mid: {}, n_rows - 1: {}}
        for i in range(n_rows):
            t = time.perf_counter()
            fr = skin.frame(positions[i], phi[i], phi_ref, vertices=_shell_row(run, skin, i),
                            wrinkle_amplitude_m=_shell_bumps(run, skin, i))
            mesh = skin_mesh(fr)
            rgb, _ = renderer.render([mesh], cams[0])
            times.append(time.perf_counter() - t)
            lapse.append(rgb)
            if i in sheet:
                sheet[i][0] = rgb
                for k in range(1, views):
                    sheet[i][k] = renderer.render([mesh], cams[k])[0]
        write_png(tmp / "before.png", lapse[0])
        write_png(tmp / "after.png", lapse[-1])
        cols = sorted(sheet)
        if views > 1:
            for k in range(views):
                write_png(tmp / "views" / f"before_{k:02d}.png", sheet[0][k])
                write_png(tmp / "views" / f"after_{k:02d}.png", sheet[n_rows - 1][k])
        grid = [[sheet[c][k] for c in cols] for k in range(views)]
        row_labels = [f"view {k + 1}" for k in range(views)] if views > 1 else None
        write_png(tmp / "contact_sheet.png", contact_sheet(grid, [labels[c] for c in cols], row_labels))
        write_frames(tmp / "timelapse", lapse)
        for m in movies:
            write_movie(tmp / f"timelapse.{m}", lapse, fps)
        files = ["before.png", "after.png", "contact_sheet.png", "timelapse/"] + [f"timelapse.{m}" for m in movies]
        if views > 1:
            files.append("views/")
        if turntable:
            fr = skin.frame(positions[-1], phi[-1], phi_ref, vertices=_shell_row(run, skin, n_rows - 1),
                            wrinkle_amplitude_m=_shell_bumps(run, skin, n_rows - 1))
            mesh = skin_mesh(fr)
            spin = [renderer.render([mesh], frame_camera(skin.rest_vertices, base_az + 360.0 * k / turntable_frames))[0]
                    for k in range(turntable_frames)]
            write_frames(tmp / "turntable", spin)
            for m in movies:
                write_movie(tmp / f"turntable.{m}", spin, fps)
            files += ["turntable/"] + [f"turntable.{m}" for m in movies]
        if cutaway:
            cam = cams[0]
            towards = cam.pose[:3, 2].copy()
            towards[2] = 0.0  # a vertical cut facing the camera
            if np.linalg.norm(towards) < 1e-9:
                towards = np.array([1.0, 0.0, 0.0])
            cut = Cutaway.build(frames["rest_nodes"], frames["tets"], cam.target, towards)
            frac = phi / np.maximum(phi_ref, 1e-12)
            if isinstance(water_range, str):
                lo, hi = auto_range(frac)
            else:
                lo, hi = (float(v) for v in (THESIS_RANGE if water_range is None else water_range))
            bar = colour_bar(size, lo, hi)
            cut_frames = [annotate(renderer.render([cut.mesh(positions[i], frac[i], lo, hi)], cam)[0], lo, hi, bar)
                          for i in range(n_rows)]
            write_frames(tmp / "cutaway", cut_frames)
            write_png(tmp / "cutaway_sheet.png", contact_sheet([[cut_frames[c] for c in cols]], [labels[c] for c in cols]))
            for m in movies:
                write_movie(tmp / f"cutaway.{m}", cut_frames, fps)
            written["cutaway_range"] = [lo, hi]
            written["cutaway_scale"] = scale_caption(lo, hi)
            files += ["cutaway/", "cutaway_sheet.png"] + [f"cutaway.{m}" for m in movies]
        written["files"] = files
        written["setup_s"] = round(t_setup, 3)
        written["ms_per_frame"] = round(1e3 * float(np.median(times)), 1)
        written["days"] = [float(d) for d in np.asarray(frames["time_s"]) / 86400.0]
        (tmp / "render.json").write_text(json.dumps(written, indent=2))
    written["out"] = str(out)
    return written
