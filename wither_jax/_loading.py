"""From files to a `Model`: TetGen meshes as they are, surface OBJs tetrahedralised, and the
preset fruits' packaged meshes."""

from __future__ import annotations

import dataclasses
from importlib import resources
from pathlib import Path

import numpy as np

from ._bounds import check_fruit_size
from ._errors import WitherInputError
from ._fruits import Fruit, load_fruit
from ._topology import Model


@dataclasses.dataclass(frozen=True)
class FruitFiles:
    """The packaged files of a preset fruit: ``wither_jax/data/fruits/<name>/``.

    Attributes:
        name: the fruit's name, as in `builtin_fruits`.
        mesh: the TetGen base ``mesh.node`` (``.ele``, ``.face``), metres, material 1 the
            core: `surface` (with `core`) filled by fTetWild (data_synthetic/make_fruits.py
            ``--embedded``), kept in git as fTetWild does not repeat itself.
        surface: ``surface.obj``, the closed skin with texture coordinates.
        core: ``core.obj``, the inner surface the mesh's core follows (the plum's stone), or
            None for a fruit without one.
        fresh, withered, height: the skin's colour textures and wrinkle height map (PNG).
    """

    name: str
    mesh: Path
    surface: Path
    core: Path | None
    fresh: Path
    withered: Path
    height: Path

    @property
    def source(self) -> str:
        """How a run names this mesh (``summary.json``'s ``mesh.source``): ``"embedded <name>"``."""
        return f"embedded {self.name}"


def fruit_files(name: str) -> FruitFiles | None:
    """The packaged files of the preset fruit ``name``; None for a fruit without any (one of a fruits file)."""
    folder = Path(str(resources.files("wither_jax").joinpath("data/fruits"))) / name
    if not name or "/" in name or "\\" in name or not (folder / "mesh.node").is_file():
        return None
    core = folder / "core.obj"
    return FruitFiles(name, folder / "mesh.node", folder / "surface.obj", core if core.is_file() else None,
                      folder / "fresh.png", folder / "withered.png", folder / "height.png")


def default_apple_path() -> Path:
    """Path of the embedded apple mesh (``mesh.node`` of `fruit_files` ``("apple")``; ~5k tets, metres)."""
    return fruit_files("apple").mesh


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


def fruit_model(fruit: Fruit, *, scale: float | None = None, any_size: bool = False) -> Model:
    """The mesh a run of ``fruit`` takes when it is given none.

    Arguments:
        fruit: the `Fruit`. A preset (`fruit_files` has its files) takes its own packaged mesh, as
            it is; any other fruit takes the embedded apple's, rescaled so that its largest
            extent is the fruit's ``diameter_m``.
        scale: multiply the coordinates by this instead (of the preset's mesh, or of the apple's).
        any_size: take the mesh at any size; by default one outside `wither_jax.FRUIT_SIZE_M`
            after scaling is refused.

    Returns:
        The `Model`.

    Raises:
        WitherInputError: a mesh outside `wither_jax.FRUIT_SIZE_M` after scaling (unless ``any_size``).
    """
    files = fruit_files(fruit.name)
    model = load_model(default_apple_path() if files is None else files.mesh, any_size=True)
    extent = float((model.rest_nodes.max(0) - model.rest_nodes.min(0)).max())
    if files is not None and scale is None:
        factor, what = 1.0, files.source
    elif scale is not None:
        factor, what = float(scale), f"the embedded {'apple' if files is None else fruit.name} scaled by {scale:g}"
    else:
        factor, what = fruit.diameter_m / extent, f"the embedded apple at {fruit.name}'s size"
    if not any_size:
        check_fruit_size(extent * factor, what)
    return model if factor == 1.0 else Model.from_arrays(model.rest_nodes * factor, model.tets, model.material)


def load_default_apple(fruits_file: str | Path | None = None) -> tuple[Model, Fruit]:
    """The embedded apple: its `Model` and its `Fruit` constants.

    Arguments:
        fruits_file: optional TOML overriding the apple's constants.

    Returns:
        ``(model, fruit)``.
    """
    return load_model(default_apple_path()), load_fruit("apple", fruits_file)
