"""The skin shell's meshes: hinge tables, periodic patches, and the refined fruit skin."""

from pathlib import Path

import numpy as np
import pytest
import trimesh

import wither_jax as wj
from wither_jax import WitherInputError
from wither_jax.shell import ShellSettings, estimated_faces, hinge_table, periodic_patch, refine_skin_mesh

TORUS = Path(__file__).resolve().parent.parent / "data_synthetic" / "fruits" / "torus" / "surface.obj"
GRAPE = wj.fruit_files("grape").surface


def test_hinges_of_a_closed_surface():
    ico = trimesh.creation.icosphere(subdivisions=2)
    hinges, hinge_faces = hinge_table(ico.faces)
    assert len(hinges) == 3 * len(ico.faces) // 2  # every edge is interior
    # i -> j runs along the first face, and l is the second face's vertex off the edge.
    for (i, j, k, l), (f0, f1) in zip(hinges[:50], hinge_faces[:50]):
        face0 = list(ico.faces[f0])
        assert face0[(face0.index(i) + 1) % 3] == j and k in face0
        assert l in ico.faces[f1] and l not in (i, j)


def test_a_non_manifold_surface_is_refused():
    faces = np.array([[0, 1, 2], [1, 0, 3], [0, 1, 4]])
    with pytest.raises(WitherInputError, match="not manifold"):
        hinge_table(faces)


def test_periodic_patch_has_every_edge_twice():
    verts, mesh = periodic_patch(1.0, 0.866, 8, 8)
    assert len(mesh.faces) == 2 * 64 and len(mesh.hinges) == 3 * 64
    with pytest.raises(WitherInputError):
        periodic_patch(1.0, 1.0, 8, 5)


def test_grape_skin_is_refined_isotropically():
    grape = trimesh.load(GRAPE, process=False, force="mesh")
    settings = ShellSettings.from_fruit(wj.load_fruit("grape"))
    v, f, edge, note, capped = refine_skin_mesh(grape.vertices, grape.faces, settings)
    mesh = trimesh.Trimesh(v, f, process=False)
    lengths = mesh.edges_unique_length
    assert mesh.is_watertight and not capped
    # 8 edges a wavelength of the flaccid flesh, where the skin wrinkles (the turgid flesh's is shorter, but no skin wrinkles on it)
    assert settings.meshing_theory.wavelength_m / edge >= 8.0
    assert lengths.std() / lengths.mean() < 0.15  # near-equilateral, no preferred direction
    source = trimesh.Trimesh(grape.vertices, grape.faces, process=True)
    assert mesh.volume == pytest.approx(source.volume, rel=0.03)
    assert "triangles" in note


def test_the_cap_cuts_resolution_and_says_so():
    grape = trimesh.load(GRAPE, process=False, force="mesh")
    settings = ShellSettings.from_fruit(wj.load_fruit("grape"), max_faces=2000)
    _, f, _, note, capped = refine_skin_mesh(grape.vertices, grape.faces, settings)
    assert capped and len(f) <= 2000 and "capped" in note


def test_a_torus_falls_back_to_subdivision():
    torus = trimesh.load(TORUS, process=False, force="mesh")
    settings = ShellSettings.from_fruit(wj.load_fruit("grape"), edge_m=2e-3, max_faces=50_000)
    v, f, edge, _, _ = refine_skin_mesh(torus.vertices * 0.5, torus.faces, settings)
    assert trimesh.Trimesh(v, f, process=False).is_watertight and len(f) >= len(torus.faces)


def test_an_edge_needing_too_many_triangles_is_refused_before_compute():
    grape = trimesh.load(GRAPE, process=False, force="mesh")
    settings = ShellSettings.from_fruit(wj.load_fruit("grape"), edge_m=1e-5)
    with pytest.raises(WitherInputError, match="needs ~"):
        estimated_faces(grape.vertices, grape.faces, settings)


@pytest.mark.parametrize("key, value, message", [
    ("thickness_m", 0.0, "thickness_m must be positive"), ("skin_modulus_pa", -1.0, "skin_modulus_pa must be positive"),
    ("skin_poisson", 0.5, "skin_poisson must be < 0.5"), ("flesh_poisson", -1.0, "flesh_poisson must be > -1"),
    ("skin_shrinkage", 1.2, "skin_shrinkage must be <= 1"), ("thickness_m", 1e3, "thickness_m must be <= 0.01"),
])
def test_bad_settings_are_refused(key, value, message):
    with pytest.raises(WitherInputError, match=message.replace("(", r"\(").replace(")", r"\)").replace("[", r"\[").replace("]", r"\]")):
        ShellSettings.from_fruit(wj.load_fruit("grape"), **{key: value})
