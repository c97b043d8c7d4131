"""A sweep's output folder: a CSV table of runs and per-chunk curve files, resumable.

Layout of ``DIR``::

    manifest.json        what the folder holds (sweep digest, chunking)
    sweep.toml           a copy of the sweep file, when one was given
    runs.csv             one row per finished run (parameters, final figures, flag)
    chunks/chunk-000012.npz   curves of chunk 12's runs, (runs, rows) arrays

Chunk files are the record: each is written to a temporary name and renamed,
so a file is either whole or absent. ``runs.csv`` is streamed (rows appended
as chunks finish) and rebuilt from the chunk files on every start and at the
end, so a crash mid-append loses nothing.
"""

from __future__ import annotations

import csv
import io
import json
import os
from pathlib import Path

import numpy as np

from .._atomic import atomic_write
from .._errors import WitherInputError
from ._sweep import SWEPT_PARAMETERS, SECONDS_PER_DAY

OBSERVABLES = ("time_s", "volume_m3", "water_fraction", "water_mass_kg", "mass_kg", "skin_water", "skin_area_m2", "inverted_tets")
COLUMNS = (
    ("run_id", "fruit")
    + tuple(SWEPT_PARAMETERS)
    + ("days", "volume_m3", "volume_ratio", "mass_kg", "mass_loss_percent", "water_fraction", "skin_water",
       "inverted_tets_max", "flag", "chunk")
)
FLAGS = ("ok", "inverted", "nonfinite")


def chunk_path(out: Path, chunk_id: int) -> Path:
    """Path of a chunk's curve file."""
    return Path(out) / "chunks" / f"chunk-{chunk_id:06d}.npz"


def prepare_output(out, sweep, chunk: int, n_chunks: int, resume: bool, source_text: str | None = None) -> Path:
    """Create (or, with ``resume``, check) a sweep's output folder, before any compute.

    Arguments:
        out: the folder.
        sweep: the `Sweep`.
        chunk: runs per chunk.
        n_chunks: number of chunks.
        resume: continue a folder made by the same sweep and chunking.
        source_text: the sweep file's text, copied to ``sweep.toml``.

    Returns:
        The folder's `Path`.
    """
    out = Path(out)
    manifest = {"format": "wither-batch/1", "digest": sweep.digest, "n_runs": sweep.n_runs, "chunk": chunk,
                "n_chunks": n_chunks, "n_steps": sweep.n_steps, "save_every": sweep.save_every}
    path = out / "manifest.json"
    if out.exists() and not out.is_dir():
        raise WitherInputError(f"output path {out} exists and is not a folder")
    if out.exists() and any(out.iterdir()):
        if not path.exists():
            raise WitherInputError(f"output folder {out} exists and is not a sweep folder; choose another output folder")
        if not resume:
            raise WitherInputError(f"output folder {out} holds a sweep; pass resume=True to continue it")
        try:
            old = json.loads(path.read_text())
        except (OSError, json.JSONDecodeError) as e:
            raise WitherInputError(f"cannot read {path}: {e}") from None
        if old.get("digest") != sweep.digest:
            raise WitherInputError(f"{out} was made by a different sweep (digest {old.get('digest')}, this one {sweep.digest})")
        if old.get("chunk") != chunk:
            raise WitherInputError(f"{out} was written in chunks of {old.get('chunk')} runs; resume with chunk={old.get('chunk')}")
        return out
    (out / "chunks").mkdir(parents=True, exist_ok=True)
    if source_text is not None:
        atomic_write(out / "sweep.toml", source_text)
    atomic_write(path, json.dumps(manifest, indent=1))
    return out


def finished_chunks(out) -> set[int]:
    """Ids of the chunks whose curve file is complete."""
    folder = Path(out) / "chunks"
    if not folder.is_dir():
        return set()
    return {int(p.stem.split("-")[1]) for p in folder.glob("chunk-*.npz")}


def write_chunk(out, chunk_id: int, sweep, run_ids, result: dict, process: int = 0) -> Path:
    """Write one chunk's curves and flags (temporary file, then rename).

    Arguments:
        out: the sweep folder.
        chunk_id: the chunk's id.
        sweep: the `Sweep`.
        run_ids: (B,) the chunk's run ids.
        result: `run_batch`'s output for them.
        process: the id of the process that computed it.

    Returns:
        The file's path.
    """
    run_ids = np.asarray(run_ids)
    arrays = {k: np.asarray(result[k]) for k in OBSERVABLES + ("nonfinite", "step")}
    arrays["run_id"] = run_ids
    arrays["fruit"] = sweep.fruit[run_ids].astype("U")
    arrays.update({f"param_{k}": sweep.values[k][run_ids] for k in SWEPT_PARAMETERS})
    arrays["process"] = np.array(process)
    path = chunk_path(out, chunk_id)
    atomic_write(path, lambda p: np.savez(p, **arrays))
    return path


def run_flags(inverted_max, nonfinite) -> np.ndarray:
    """``"nonfinite"`` where a run went NaN/inf, else ``"inverted"`` where a tet inverted, else ``"ok"``."""
    return np.where(np.asarray(nonfinite), "nonfinite", np.where(np.asarray(inverted_max) > 0, "inverted", "ok"))


def chunk_rows(path) -> list[dict]:
    """The table rows of one chunk file."""
    with np.load(path) as z:
        d = {k: z[k] for k in z.files}
    chunk_id = int(Path(path).stem.split("-")[1])
    v, m, wf = d["volume_m3"], d["mass_kg"], d["water_fraction"]
    inv = d["inverted_tets"].max(axis=1)
    flags = run_flags(inv, d["nonfinite"])
    rows = []
    for i, rid in enumerate(d["run_id"]):
        row = {"run_id": int(rid), "fruit": str(d["fruit"][i])}
        row.update({k: float(d[f"param_{k}"][i]) for k in SWEPT_PARAMETERS})
        row.update(days=float(d["time_s"][i, -1]) / SECONDS_PER_DAY, volume_m3=float(v[i, -1]),
                   volume_ratio=float(v[i, -1] / v[i, 0]), mass_kg=float(m[i, -1]),
                   mass_loss_percent=float(100 * (1 - m[i, -1] / m[i, 0])), water_fraction=float(wf[i, -1]),
                   skin_water=float(d["skin_water"][i, -1]), inverted_tets_max=int(inv[i]), flag=str(flags[i]),
                   chunk=chunk_id)
        rows.append(row)
    return rows


class Table:
    """``runs.csv``: rebuilt from the finished chunks, then appended to as chunks finish."""

    def __init__(self, out):
        self.path = Path(out) / "runs.csv"
        self.out = Path(out)

    def rebuild(self) -> int:
        """Rewrite the table, sorted by run id, from every finished chunk; returns the row count."""
        rows = [r for c in sorted(finished_chunks(self.out)) for r in chunk_rows(chunk_path(self.out, c))]
        rows.sort(key=lambda r: r["run_id"])

        text = io.StringIO()
        w = csv.DictWriter(text, fieldnames=COLUMNS, lineterminator="\n")
        w.writeheader()
        w.writerows(rows)
        atomic_write(self.path, text.getvalue())
        return len(rows)

    def append(self, rows: list[dict]) -> None:
        """Append rows (the table must exist: `rebuild` first)."""
        with open(self.path, "a", newline="") as f:
            csv.DictWriter(f, fieldnames=COLUMNS, lineterminator="\n").writerows(rows)
            f.flush()
            os.fsync(f.fileno())


def read_table(out) -> dict[str, np.ndarray]:
    """A sweep folder's ``runs.csv`` as NumPy columns (``run_id``, parameters, finals, ``flag``...)."""
    path = Path(out) / "runs.csv"
    if not path.exists():
        raise WitherInputError(f"no runs.csv in {out}")
    with open(path, newline="") as f:
        rows = list(csv.DictReader(f))
    cols = {}
    for k in COLUMNS:
        vals = [r[k] for r in rows]
        if k in ("fruit", "flag"):
            cols[k] = np.array(vals, dtype="U")
        elif k in ("run_id", "inverted_tets_max", "chunk"):
            cols[k] = np.array(vals, dtype=np.int64)
        else:
            cols[k] = np.array(vals, dtype=np.float64)
    return cols


def load_curves(out) -> dict[str, np.ndarray]:
    """All finished runs' curves, sorted by run id: ``run_id`` (R,), ``step`` (S,), observables (R, S)."""
    parts = [dict(np.load(chunk_path(out, c))) for c in sorted(finished_chunks(out))]
    if not parts:
        raise WitherInputError(f"no finished chunks in {out}")
    order = np.argsort(np.concatenate([p["run_id"] for p in parts]))
    curves = {k: np.concatenate([p[k] for p in parts])[order] for k in ("run_id", "fruit", "nonfinite") + OBSERVABLES}
    curves["step"] = parts[0]["step"]
    return curves
