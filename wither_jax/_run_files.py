"""A run folder on disk: ``curve.csv``, ``summary.json``, ``frames.npz``, surfaces, plot.

The format `wither simulate` writes and `wither render` (and notebooks) read.
"""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np

from ._errors import WitherInputError
from ._rollout import Curve
from ._topology import Model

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


def write_run(out: Path, model: Model, curve: Curve, summary: dict) -> None:
    """Write a run folder's files into ``out`` (an existing, empty folder).

    Arguments:
        out: the folder.
        model: the `Model` the run used.
        curve: the `Curve`, with ``positions`` and ``phi`` saved.
        summary: JSON-able dict of inputs and figures.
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
    surface_mesh(model, model.rest_nodes).export(out / "surface_rest.obj")
    final = surface_mesh(model, positions[-1])
    final.export(out / "surface_final.obj")
    final.export(out / "surface_final.ply")
    plot_curve(table, out / "curves.png", title=summary.get("title", "withering run"))
    with open(out / "summary.json", "w") as f:
        json.dump(summary, f, indent=2, sort_keys=False)


def load_run(run_dir: str | Path) -> dict:
    """Read a run folder written by `write_run`.

    Returns:
        dict with ``summary`` (dict), ``curve`` (columns) and ``frames`` (arrays).
    """
    run_dir = Path(run_dir)
    if not run_dir.is_dir():
        raise WitherInputError(f"run folder not found: {run_dir}")
    try:
        summary = json.loads((run_dir / "summary.json").read_text())
        frames = dict(np.load(run_dir / "frames.npz"))
        with open(run_dir / "curve.csv") as f:
            rows = list(csv.DictReader(f))
    except FileNotFoundError as e:
        raise WitherInputError(f"{run_dir} is not a complete run folder (missing {Path(e.filename).name}); make one with wither simulate") from None
    except (OSError, ValueError) as e:
        raise WitherInputError(f"cannot read run folder {run_dir}: {e}") from None
    curve = {c: np.array([float(r[c]) for r in rows]) for c in CURVE_COLUMNS}
    return {"summary": summary, "curve": curve, "frames": frames}
