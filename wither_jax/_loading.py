"""From files to a `Model`: TetGen meshes as they are, surface OBJs tetrahedralised."""

from __future__ import annotations

from importlib import resources
from pathlib import Path

import numpy as np

from ._bounds import check_fruit_size
from ._errors import WitherInputError
from ._fruits import Fruit, load_fruit
from ._topology import Model


def default_apple_path() -> Path:
    """Path of the embedded apple mesh (``apple.node``; ~5k tets, metres)."""
    return Path(str(resources.files("wither_jax").joinpath("data/apple.node")))


def load_model(
    path: str | Path,
    *,
    scale: float | None = None,
    size: float | None = None,
    edge_length: float | None = None,
    core: str | Path | None = None,
    cache_dir: str | Path | None = None,
    any_size: bool = False,
) -> Model:
    """Load a mesh file as a `Model`.

    Arguments:
        path: a TetGen ``.node``/``.ele`` (base) path, used as it is (no
            re-meshing), or a surface ``.obj``/``.ply``/``.stl``, tetrahedralised
            with fTetWild and cached.
        scale: multiply coordinates by this (surfaces and TetGen meshes).
        size: rescale so the largest extent is this many metres (surfaces only).
        edge_length: target tet edge length after scaling, m (surfaces only).
        core: optional inner closed surface (pit, core): material 1.
        cache_dir: where tetrahedralised surfaces are cached (default: a
            ``.wither-cache`` folder beside the surface file).
        any_size: take a mesh of any size; by default one whose largest extent
            (after scaling) lies outside `wither_jax.FRUIT_SIZE_M` is refused
            (in other units, most likely), before any tetrahedralisation.

    Returns:
        The `Model`.
    """
    from ._tetgen import read_tetgen

    path = Path(path)
    if path.is_dir():
        from ._meshing import mesh_file

        mesh_file(path)  # says it is a folder
    suffix = path.suffix.lower()
    if suffix in (".node", ".ele", ".face", ""):
        if size is not None or edge_length is not None or core is not None:
            raise WitherInputError("size, edge_length and core apply to surface meshes, not to TetGen files")
        mesh = read_tetgen(path)
        nodes = mesh.nodes * (1.0 if scale is None else float(scale))
        if not any_size and np.all(np.isfinite(nodes)):  # non-finite nodes: `Model.from_arrays` says so
            check_fruit_size(float(np.ptp(nodes, axis=0).max()), str(path))
        material = mesh.material
        if not set(material.tolist()) <= {0, 1}:
            material = (material != material.min()).astype(int)
        try:
            return Model.from_arrays(nodes, mesh.tets, material)
        except WitherInputError as e:
            raise WitherInputError(f"{path}: {e}") from None
    if suffix in (".obj", ".ply", ".stl", ".off"):
        from ._meshing import tetrahedralize_cached

        cache = Path(cache_dir) if cache_dir is not None else path.parent / ".wither-cache"
        nodes, tets, material = tetrahedralize_cached(path, cache, scale=scale, size=size, edge_length=edge_length, core_path=core,
                                                      any_size=any_size)
        return Model.from_arrays(nodes, tets, material)
    raise WitherInputError(f"unknown mesh format {path.suffix!r} ({path}); use .obj/.ply/.stl surfaces or TetGen .node/.ele")


def load_default_apple(fruits_file: str | Path | None = None) -> tuple[Model, Fruit]:
    """The embedded apple: its `Model` and its `Fruit` constants.

    Arguments:
        fruits_file: optional TOML overriding the apple's constants.

    Returns:
        ``(model, fruit)``.
    """
    return load_model(default_apple_path()), load_fruit("apple", fruits_file)
