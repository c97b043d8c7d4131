"""The JAX core (wither_jax) against the independent NumPy reference.

Float64, constant (thesis) loss mode, all three contractions, with and without
diffusion, with a core, with a per-face loss multiplier: the curves agree to
1e-4 relative (in practice ~1e-14) in volume and water fraction, and the
inverted-tet counts are identical.

Two gaps in the written step spec were settled (and the reference follows):
core tets target their rotated rest shape in the thesis contraction too (spec
step 6), and an inverted tet proposes no shrink (t = 1, as the thesis's C++ skips
tets that do not shrink) -- see ``test_core_tets`` and
``test_thesis_inverted_tets``.
"""

from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from conftest import slow_unless

import wither_jax as wj
from data_synthetic.sphere_meshes import read_tetgen, sphere_mesh
from data_synthetic.peers.reference_numpy import build_topology, reference_rollout, reference_step, signed_volumes

# Compile-bound: XLA's optimisations off for this module (tests/conftest.py).
XLA_OPTIMISE = False

MESH = Path(__file__).resolve().parents[1] / "data_synthetic" / "meshes" / "sphere_r35mm_1k"
RTOL = 1e-4
N_STEPS = 200


@pytest.fixture(scope="module")
def sphere():
    if MESH.with_suffix(".ele").exists():
        return read_tetgen(MESH)  # 977 tets, radius 35 mm
    return sphere_mesh()  # ~1.6k tets from pytetwild


@pytest.fixture(scope="module")
def apple():
    return wj.builtin_fruits()["apple"]


def _core_of(nodes, tets, radius=0.015):
    c = nodes[tets].mean(axis=1)
    return (np.linalg.norm(c, axis=1) < radius).astype(int)


def _to_model_face_order(model, topo, mult_ref):
    """Per-boundary-face values from the reference's face order to the model's."""
    index = {tuple(k): i for i, k in enumerate(np.sort(topo.bfaces, axis=1))}
    return mult_ref[[index[tuple(k)] for k in np.sort(np.asarray(model.boundary_faces), axis=1)]]


def _run_both(nodes, tets, apple, *, contraction, k, D, dt=1.0, beta=1.0, phi_min=0.1,
              material=None, loss_multiplier=None, n_steps=N_STEPS):
    model = wj.Model.from_arrays(nodes, tets, material=material)
    topo = build_topology(nodes, tets, material)
    lm = None if loss_multiplier is None else _to_model_face_order(model, topo, loss_multiplier)
    params = wj.make_params(model, apple, mode="constant", contraction=contraction, rate=k,
                            diffusivity=D, dt=dt, shrinkage=beta, phi_min=phi_min,
                            loss_multiplier=lm, dtype=jnp.float64)
    state = wj.init_state(model, params)
    final, curve = jax.jit(lambda p, s: wj.rollout(model, p, s, n_steps=n_steps))(params, state)
    jx = {
        "volume": np.asarray(curve.observables.volume_m3),
        "water_fraction": np.asarray(curve.observables.water_fraction),
        "inverted": np.asarray(curve.observables.inverted_tets),
        "positions_final": np.asarray(final.positions),
    }
    ref = reference_rollout(nodes, tets, k=k, D=D, beta=beta, phi_min=phi_min, dt=dt,
                            n_steps=n_steps, contraction=contraction, material=material,
                            loss_multiplier=loss_multiplier)
    return jx, ref


def _assert_agree(jx, ref):
    assert jx["volume"].shape == ref["volume"].shape
    np.testing.assert_allclose(jx["volume"], ref["volume"], rtol=RTOL, atol=0)
    np.testing.assert_allclose(jx["water_fraction"], ref["water_fraction"], rtol=RTOL, atol=0)
    np.testing.assert_array_equal(jx["inverted"], ref["inverted"])
    scale = np.abs(ref["positions_final"]).max()
    np.testing.assert_allclose(jx["positions_final"], ref["positions_final"], rtol=0,
                               atol=RTOL * scale)


@pytest.mark.parametrize("D", [0.0, 1e-7], ids=["no-diffusion", "diffusion"])
@pytest.mark.parametrize("contraction", ["shape", "solve", "thesis"])
def test_curve_matches_reference(sphere, apple, contraction, D):
    nodes, tets = sphere
    jx, ref = _run_both(nodes, tets, apple, contraction=contraction, k=1e-3, D=D)
    assert ref["volume"][-1] < 0.96 * ref["volume"][0]  # strong drying
    _assert_agree(jx, ref)


def test_curve_matches_reference_hard_drying(sphere, apple):
    # phi reaches the floor at the skin; beta, phi_min, loss_multiplier and a core all active
    nodes, tets = sphere
    material = _core_of(nodes, tets)
    loss_multiplier = np.random.default_rng(0).uniform(0.0, 3.0, len(build_topology(nodes, tets).bfaces))
    jx, ref = _run_both(nodes, tets, apple, contraction="shape", k=1e-2, D=1e-8, beta=1.2,
                        phi_min=0.3, material=material, loss_multiplier=loss_multiplier / 1.5)
    assert ref["water_fraction"][-1] < 0.8 and ref["phi_final"].min() < 0.31  # floor active
    _assert_agree(jx, ref)


# With diffusion in make test; without (the core's targets are the same code) in make validate.
@pytest.mark.parametrize("D", slow_unless([0.0, 1e-7], {1e-7}), ids=["no-diffusion", "diffusion"])
@pytest.mark.parametrize("contraction", ["shape", "solve", "thesis"])
def test_core_tets(sphere, apple, contraction, D):
    nodes, tets = sphere
    jx, ref = _run_both(nodes, tets, apple, contraction=contraction, k=1e-3, D=D,
                        material=_core_of(nodes, tets))
    _assert_agree(jx, ref)


def test_thesis_inverted_tets(sphere, apple):
    nodes, tets = sphere
    jx, ref = _run_both(nodes, tets, apple, contraction="thesis", k=2e-2, D=0.0)
    assert jx["inverted"].max() > 0
    _assert_agree(jx, ref)


@pytest.mark.parametrize("contraction", ["shape", "solve", "thesis"])
def test_single_step_from_deformed_state(sphere, apple, contraction):
    # a random deformed state with a rotation: exercises the polar rotation
    # (SVD here, the core's own method there) away from F = I
    nodes, tets = sphere
    rng = np.random.default_rng(4)
    theta = 0.4
    Q = np.array([[np.cos(theta), -np.sin(theta), 0], [np.sin(theta), np.cos(theta), 0], [0, 0, 1]])
    x = (nodes + 5e-4 * rng.standard_normal(nodes.shape)) @ Q.T
    phi = rng.uniform(0.5, 1.0, len(tets))
    topo = build_topology(nodes, tets)
    assert signed_volumes(x, tets).min() > 0  # deformed, not inverted
    model = wj.Model.from_arrays(nodes, tets)
    params = wj.make_params(model, apple, mode="constant", contraction=contraction, rate=1e-3,
                            diffusivity=1e-7, dt=1.0, dtype=jnp.float64)
    state = wj.init_state(model, params)
    state = wj.State(positions=jnp.asarray(x), phi=jnp.asarray(phi), time=state.time, key=state.key,
                     move_warmstart=state.move_warmstart)
    out = wj.step(model, params, state)
    x_ref, phi_ref = reference_step(topo, x, phi, k=1e-3, D=1e-7, dt=1.0, contraction=contraction)
    # The core stops CG at a 1e-12 relative residual (float64; 1e-10 for the shape
    # solve); the reference solves exactly.
    np.testing.assert_allclose(np.asarray(out.phi), phi_ref, rtol=1e-10)
    atol = (1e-11 if contraction == "solve" else 1e-12) * 0.035
    np.testing.assert_allclose(np.asarray(out.positions), x_ref, rtol=0, atol=atol)
