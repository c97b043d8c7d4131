"""Sphere tet meshes for tests and benchmarks (pytetwild 0.2.3 from an icosphere).

pytetwild returns negatively oriented tets; they are flipped to positive here.
fTetWild is not deterministic, so the spheres that tests use are committed
(``data_synthetic/meshes/tests/``, written by ``data_synthetic/make_test_meshes.py``).
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

COMMITTED = Path(__file__).resolve().parent / "meshes" / "tests"


def orient_positive(nodes: np.ndarray, tets: np.ndarray) -> np.ndarray:
    """Swap two vertices of every tet with negative signed volume."""
    tets = np.array(tets, dtype=np.int64)
    p = nodes[tets]
    vol = np.einsum("ij,ij->i", p[:, 1] - p[:, 0], np.cross(p[:, 2] - p[:, 0], p[:, 3] - p[:, 0]))
    neg = vol < 0
    tets[neg] = tets[neg][:, [0, 2, 1, 3]]
    return tets


def sphere_mesh_name(*, radius=0.035, subdivisions=2, edge_length_fac=0.2):
    """The committed mesh of these settings: ``sphere_r35mm_ico2_f0p2`` (``.node``/``.ele`` in `COMMITTED`)."""
    return f"sphere_r{radius * 1e3:g}mm_ico{subdivisions}_f{edge_length_fac:g}".replace(".", "p")


def sphere_mesh(*, radius=0.035, subdivisions=2, edge_length_fac=0.2, cache_dir=None, committed=True):
    """(nodes (N,3) float64, tets (T,4) int64, positively oriented).

    Defaults give ~1.6k tets; ``subdivisions=4, edge_length_fac=0.025`` ~43k.
    The committed mesh of these settings is read when there is one (unless
    ``committed=False``); else pytetwild meshes the icosphere. With
    ``cache_dir`` the mesh is stored/loaded as an .npz there.
    """
    name = sphere_mesh_name(radius=radius, subdivisions=subdivisions, edge_length_fac=edge_length_fac)
    if committed and (COMMITTED / f"{name}.node").is_file():
        return read_tetgen(COMMITTED / f"{name}.node")
    path = None
    if cache_dir is not None:
        path = Path(cache_dir) / f"sphere_r{radius:g}_s{subdivisions}_f{edge_length_fac:g}.npz"
        if path.exists():
            d = np.load(path)
            return d["nodes"], d["tets"]
    import pytetwild
    import trimesh

    ico = trimesh.creation.icosphere(subdivisions=subdivisions, radius=radius)
    nodes, tets = pytetwild.tetrahedralize(
        np.asarray(ico.vertices, np.float64), np.asarray(ico.faces, np.int32),
        edge_length_fac=edge_length_fac,
    )
    nodes = np.asarray(nodes, np.float64)
    tets = orient_positive(nodes, tets)
    if path is not None:
        os.makedirs(path.parent, exist_ok=True)
        np.savez(path, nodes=nodes, tets=tets)
    return nodes, tets


def replicate(nodes: np.ndarray, tets: np.ndarray, copies: int, spacing: float | None = None):
    """``copies`` disjoint translated copies of a mesh (for scaling benchmarks)."""
    if spacing is None:
        spacing = 1.5 * float(np.ptp(nodes, axis=0).max())
    offs = np.arange(copies)[:, None] * np.array([spacing, 0.0, 0.0])
    X = (nodes[None] + offs[:, None, :]).reshape(-1, 3)
    Tt = (tets[None] + (np.arange(copies) * len(nodes))[:, None, None]).reshape(-1, 4)
    return X, Tt


def read_tetgen(base):
    """(nodes, tets) from TetGen ``base.node`` / ``base.ele`` (0- or 1-based ids).

    A small independent reader (comments after '#', extra columns ignored);
    the returned tets are 0-based and positively oriented.
    """
    base = str(base)
    for ext in (".node", ".ele"):
        if base.endswith(ext):
            base = base[: -len(ext)]

    def rows(path):
        out = []
        with open(path) as fh:
            for line in fh:
                line = line.split("#", 1)[0].split()
                if line:
                    out.append(line)
        return out

    nrows = rows(base + ".node")
    n = int(nrows[0][0])
    node_tab = np.array([[float(v) for v in r[:4]] for r in nrows[1:1 + n]])
    first = int(node_tab[0, 0])
    nodes = np.empty((n, 3))
    nodes[node_tab[:, 0].astype(np.int64) - first] = node_tab[:, 1:4]
    erows = rows(base + ".ele")
    t = int(erows[0][0])
    tets = np.array([[int(v) for v in r[1:5]] for r in erows[1:1 + t]], np.int64) - first
    return nodes, orient_positive(nodes, tets)
