"""A run folder on disk: ``curve.csv``, ``summary.json``, ``frames.npz``, surfaces, plot.

The format `wither simulate` writes and `wither render` (and notebooks) read, and
output folders that appear whole or not at all (`atomic_output_dir`).
"""

from __future__ import annotations

import contextlib
import csv
import json
import shutil
import tempfile
from pathlib import Path

import numpy as np

from ._errors import WitherInputError
from ._rollout import Curve
from ._topology import Model

def package_versions(packages) -> dict:
    """``{"python": ..., package: version}`` for the installed ones of ``packages`` (for summaries and fit.json)."""
    import platform
    from importlib.metadata import PackageNotFoundError, version

    out = {"python": platform.python_version()}
    for pkg in packages:
        try:
            out[pkg] = version(pkg)
        except PackageNotFoundError:
            pass
    return out


def check_output_dir(out: str | Path, overwrite: bool) -> Path:
    """Refuse an existing output folder unless ``overwrite`` (call it before any work)."""
    out = Path(out)
    if out.exists() and not overwrite:
        raise WitherInputError(f"output folder {out} exists; it is replaced only with overwrite=True")
    if out.exists() and not out.is_dir():
        raise WitherInputError(f"output path {out} exists and is not a folder")
    return out


@contextlib.contextmanager
def atomic_output_dir(out: str | Path, overwrite: bool = False):
    """Yield a temporary folder beside ``out``; on success it replaces ``out``.

    On an exception the temporary folder is removed and ``out`` is untouched.
    """
    out = check_output_dir(out, overwrite)
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{out.name}.tmp-", dir=out.parent))
    try:
        yield tmp
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    old = None
    if out.exists():
        old = out.parent / f".{out.name}.old-{tmp.name[-8:]}"
        out.rename(old)
    tmp.rename(out)
    if old is not None:
        shutil.rmtree(old, ignore_errors=True)


CURVE_COLUMNS = (
    "step",
    "time_s",
    "time_days",
    "volume_m3",
    "water_fraction",
    "water_mass_kg",
    "mass_kg",
    "skin_water",
    "skin_area_m2",
    "inverted_tets",
)


def curve_table(curve: Curve) -> dict[str, np.ndarray]:
    """The curve as named NumPy columns (``CURVE_COLUMNS``)."""
    o = curve.observables
    t = np.asarray(o.time_s, np.float64)
    return {
        "step": np.asarray(curve.step),
        "time_s": t,
        "time_days": t / 86400.0,
        "volume_m3": np.asarray(o.volume_m3, np.float64),
        "water_fraction": np.asarray(o.water_fraction, np.float64),
        "water_mass_kg": np.asarray(o.water_mass_kg, np.float64),
        "mass_kg": np.asarray(o.mass_kg, np.float64),
        "skin_water": np.asarray(o.skin_water, np.float64),
        "skin_area_m2": np.asarray(o.skin_area_m2, np.float64),
        "inverted_tets": np.asarray(o.inverted_tets),
    }


def write_curve_csv(path: Path, table: dict[str, np.ndarray]) -> None:
    with open(path, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(CURVE_COLUMNS)
        for i in range(len(table["step"])):
            w.writerow([f"{table[c][i]:.10g}" if table[c].dtype.kind == "f" else int(table[c][i]) for c in CURVE_COLUMNS])


def surface_mesh(model: Model, positions: np.ndarray):
    """The skin as a trimesh (outward-wound boundary faces), unused nodes dropped."""
    import trimesh

    faces = model.boundary_faces
    used, inverse = np.unique(faces, return_inverse=True)
    return trimesh.Trimesh(np.asarray(positions)[used], inverse.reshape(-1, 3), process=False)


def write_run(out: Path, model: Model, curve: Curve, summary: dict, shell=None) -> None:
    """Write a run folder's files into ``out`` (an existing, empty folder).

    Arguments:
        out: the folder.
        model: the `Model` the run used.
        curve: the `Curve`, with ``positions`` and ``phi`` saved.
        summary: JSON-able dict of inputs and figures.
        shell: a `wither_jax.shell.ShellRun`, or None. With it, ``surface_rest.obj``
            and ``surface_final.obj/.ply`` are the skin shell (same vertices in the
            same order, same faces) and ``skin_shell.npz`` holds every saved row.
    """
    from ._plotting import plot_curve

    table = curve_table(curve)
    write_curve_csv(out / "curve.csv", table)
    positions = np.asarray(curve.positions)
    np.savez_compressed(
        out / "frames.npz",
        step=table["step"],
        time_s=table["time_s"],
        positions=positions.astype(np.float32),
        phi=np.asarray(curve.phi, np.float32),
        rest_nodes=model.rest_nodes,
        tets=model.tets,
        material=model.material,
        boundary_faces=model.boundary_faces,
        face_owner=model.face_owner,
    )
    if shell is None:
        surface_mesh(model, model.rest_nodes).export(out / "surface_rest.obj")
        final = surface_mesh(model, positions[-1])
    else:
        import trimesh

        np.savez_compressed(out / "skin_shell.npz", rest_vertices=shell.rest_vertices, faces=shell.faces,
                            positions=shell.positions.astype(np.float32), anchors=shell.anchors.astype(np.float32))
        trimesh.Trimesh(shell.rest_vertices, shell.faces, process=False).export(out / "surface_rest.obj")
        final = trimesh.Trimesh(shell.positions[-1], shell.faces, process=False)
    final.export(out / "surface_final.obj")
    final.export(out / "surface_final.ply")
    plot_curve(table, out / "curves.png", title=summary.get("title", "withering run"))
    with open(out / "summary.json", "w") as f:
        json.dump(summary, f, indent=2, sort_keys=False)


#: The arrays of ``frames.npz`` (`write_run`) and the shape each must have: R rows, N nodes, T tets, F faces.
FRAME_ARRAYS = {"rest_nodes": ("N", 3), "tets": ("T", 4), "material": ("T",), "boundary_faces": ("F", 3), "face_owner": ("F",),
                "step": ("R",), "time_s": ("R",), "positions": ("R", "N", 3), "phi": ("R", "T")}


def read_npz(path: Path) -> dict:
    """Every array of an ``.npz`` file, read now (a truncated or corrupt file is one error, naming it)."""
    import io
    import zipfile

    data = path.read_bytes()  # bytes: a file that fails to load leaves no handle open
    try:
        with np.load(io.BytesIO(data), allow_pickle=False) as z:
            return {k: z[k] for k in z.files}
    except (OSError, ValueError, EOFError, zipfile.BadZipFile, KeyError) as e:
        raise WitherInputError(f"cannot read {path} ({type(e).__name__}: {e}); is it truncated? write it again (wither simulate)") from None


def check_frames(frames: dict, path: Path) -> None:
    """Refuse a ``frames.npz`` without the arrays `FRAME_ARRAYS` names, in their shapes, with node
    ids in range."""
    missing = [k for k in FRAME_ARRAYS if k not in frames]
    if missing:
        raise WitherInputError(f"{path}: lacks {', '.join(missing)}; not a frames file of wither simulate")
    dims: dict = {}
    for k, shape in FRAME_ARRAYS.items():
        a = frames[k]
        ok = a.ndim == len(shape) and a.dtype.kind in "iuf"
        for d, n in zip(shape, a.shape if ok else ()):
            if isinstance(d, int):
                ok = ok and n == d
            else:
                ok = ok and dims.setdefault(d, n) == n
        if not ok:
            raise WitherInputError(f"{path}: {k} has shape {a.shape} ({a.dtype}), expected ({', '.join(map(str, shape))}) "
                                   f"with {', '.join(f'{d}={n}' for d, n in dims.items())}")
    if dims["R"] < 1 or dims["T"] < 1:
        raise WitherInputError(f"{path}: holds no rows or no tets")
    for k in ("tets", "boundary_faces"):
        ids = frames[k]
        if ids.dtype.kind not in "iu" or ids.min() < 0 or ids.max() >= dims["N"]:
            raise WitherInputError(f"{path}: {k} refers to nodes outside 0..{dims['N'] - 1}")


def load_run(run_dir: str | Path) -> dict:
    """Read a run folder written by `write_run`.

    Returns:
        dict with ``summary`` (dict), ``curve`` (columns), ``frames`` (arrays) and
        ``shell`` (the arrays of ``skin_shell.npz``, or None for a texture skin).

    Raises:
        WitherInputError: a missing folder or file, or one that cannot be read (truncated,
            corrupt, lacking a column or an array, arrays of inconsistent shapes), naming it.
    """
    run_dir = Path(run_dir)
    if not run_dir.is_dir():
        raise WitherInputError(f"run folder not found: {run_dir}" if not run_dir.exists() else f"{run_dir} is not a folder; give a run folder of wither simulate")
    try:
        try:
            summary = json.loads((run_dir / "summary.json").read_text())
        except ValueError as e:  # JSON and UTF-8 errors
            raise WitherInputError(f"{run_dir / 'summary.json'}: not valid JSON ({e}); write the run again (wither simulate)") from None
        frames = read_npz(run_dir / "frames.npz")
        with open(run_dir / "curve.csv") as f:
            rows = list(csv.DictReader(f))
    except FileNotFoundError as e:
        raise WitherInputError(f"{run_dir} is not a complete run folder (missing {Path(e.filename).name}); make one with wither simulate") from None
    except (OSError, ValueError) as e:
        raise WitherInputError(f"cannot read run folder {run_dir}: {e}") from None
    if not isinstance(summary, dict) or not all(isinstance(summary.get(k, {}), dict) for k in ("mesh", "skin")):
        raise WitherInputError(f"{run_dir / 'summary.json'}: expected a JSON object (with objects for mesh and skin) as wither simulate writes")
    check_frames(frames, run_dir / "frames.npz")
    try:
        curve = {c: np.array([float(r[c]) for r in rows]) for c in CURVE_COLUMNS}
    except (KeyError, TypeError, ValueError) as e:
        raise WitherInputError(f"{run_dir / 'curve.csv'}: a missing column or a non-numeric cell ({type(e).__name__}: {e})") from None
    shell = None
    if (run_dir / "skin_shell.npz").is_file():
        shell = read_npz(run_dir / "skin_shell.npz")
    return {"summary": summary, "curve": curve, "frames": frames, "shell": shell}
