"""The declared static `Model` (issue 15): declared read-only fields, hashing by
content, the `solve` constants built once per model, no unused fields."""

import dataclasses
import pickle
import typing

import jax
import numpy as np
import pytest
import wither_jax as wj
from wither_jax import WitherInputError
from wither_jax._shape_solve import solve_constants
from wither_jax._topology import Model

# Two unit right tets sharing the face (0, 1, 2).
NODES = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1], [0, 0, -1]], float)
TETS = np.array([[0, 1, 2, 3], [0, 2, 1, 4]])

FIELDS = ("rest_nodes", "tets", "material", "rest_volume", "rest_offsets", "rest_edges_inv", "boundary_faces",
          "face_owner", "neighbors", "neighbor_geometry", "corner_volume_weight", "corner_plain_weight")
REMOVED = ("pairs", "pair_geometry", "node_count", "n_boundary", "node_weight")


@pytest.fixture
def model():
    return Model.from_arrays(NODES, TETS)


def _fields(model):
    return {f.name: getattr(model, f.name) for f in dataclasses.fields(model)}


def test_every_field_is_declared_and_read_only(model):
    assert tuple(f.name for f in dataclasses.fields(Model)) == FIELDS
    assert set(vars(model)) == set(FIELDS) | {"_digest"}  # nothing undeclared but the digest
    sizes = {"N": model.n_nodes, "T": model.n_tets, "F": model.n_faces}
    hints = typing.get_type_hints(Model)
    for name, value in _fields(model).items():
        assert isinstance(value, np.ndarray) and value.flags.c_contiguous and not value.flags.writeable, name
        # a jaxtyping declaration (dtype and shape) that the value meets
        assert hints[name].array_type is np.ndarray and isinstance(value, hints[name]), name
        assert value.dtype == hints[name].dtypes[0] and value.ndim == len(hints[name].dim_str.split()), name
        with pytest.raises(ValueError):
            value.reshape(-1)[0] = 0
        with pytest.raises(AttributeError):
            setattr(model, name, value)
    assert model.rest_nodes.shape == (sizes["N"], 3) and model.tets.shape == (sizes["T"], 4)
    assert model.boundary_faces.shape == (6, 3) and model.face_owner.shape == (6,)
    assert model.tets.dtype == np.int32 and model.material.dtype == np.int8 and model.rest_volume.dtype == np.float64
    with pytest.raises(AttributeError):
        model.pairs = np.zeros((1, 2))


def test_unused_fields_are_gone(model):
    for name in REMOVED:
        assert not hasattr(model, name), name
    # the corner weights they built are still the per-node partitions of unity
    for weights in (model.corner_volume_weight, model.corner_plain_weight):
        np.testing.assert_allclose(np.bincount(model.tets.ravel(), weights.ravel()), 1.0, rtol=1e-14)


def test_construction_checks_the_declaration_and_never_freezes_the_callers_arrays(model, without_typecheck):
    """Model's own checks (what a caller without the test-time type checker meets)."""
    fields = {name: np.array(value) for name, value in _fields(model).items()}
    mine = fields["rest_nodes"]
    again = Model(**fields)
    assert again == model and mine.flags.writeable
    mine[0, 0] = 1.0  # the model holds its own copy
    assert again == model and again.rest_nodes[0, 0] == 0.0
    with pytest.raises(WitherInputError, match="tets"):
        Model(**{**fields, "tets": fields["tets"].astype(np.int64)})
    with pytest.raises(WitherInputError, match="corner_plain_weight"):
        Model(**{**fields, "corner_plain_weight": fields["corner_plain_weight"][:1]})  # T disagrees
    with pytest.raises(TypeError):
        Model(fields["rest_nodes"])  # keyword-only


def test_hash_and_equality_are_by_content(model):
    same = Model.from_arrays(NODES.copy(), TETS.copy())
    assert same is not model and same == model and hash(same) == hash(model) and same.digest == model.digest
    moved = NODES.copy()
    moved[3, 2] = 1.5
    other = Model.from_arrays(moved, TETS)
    assert other.digest != model.digest and other != model
    core = Model.from_arrays(NODES, TETS, material=[0, 1])
    assert core.digest != model.digest
    assert pickle.loads(pickle.dumps(model)) == model
    assert len({model, same, other}) == 2


def test_equal_models_share_one_compilation(model):
    traces = []

    def f(m, x):
        traces.append(m)
        return x * m.rest_volume.sum()

    g = jax.jit(f, static_argnums=0)
    g(model, 1.0)
    g(Model.from_arrays(NODES.copy(), TETS.copy()), 2.0)
    assert len(traces) == 1
    moved = NODES.copy()
    moved[4, 2] = -2.0
    g(Model.from_arrays(moved, TETS), 1.0)
    assert len(traces) == 2


def test_solve_constants_are_built_once_per_model(sphere_1k):
    model = Model(**_fields(sphere_1k))  # a fresh instance: nothing built yet
    digest = model.digest
    assert "_solve_constants" not in vars(model)  # from_arrays / construction does not build them
    constants = solve_constants(model)
    assert solve_constants(model) is constants
    assert constants.amg is constants.amg
    assert constants.stiffness.shape == (model.n_nodes,) * 2 and constants.grads.shape == (model.n_tets, 4, 3)
    assert not constants.diag.flags.writeable
    # the constants take no part in the content hash
    assert model.digest == digest and model == sphere_1k and hash(model) == hash(sphere_1k)
    assert "_solve_constants" not in vars(pickle.loads(pickle.dumps(model)))


def test_repr_and_stats(model):
    assert repr(model) == "Model(nodes=5, tets=2, skin_faces=6, core_tets=0)"
    stats = model.stats()
    assert stats["tets"] == 2 and stats["digest"] == model.digest[:16]
    assert wj.Model is Model
