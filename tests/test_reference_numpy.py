"""Self-checks of the independent NumPy reference (data_synthetic/peers/reference_numpy.py)."""

import numpy as np
import pytest
import scipy.linalg

from data_synthetic.sphere_meshes import sphere_mesh
from data_synthetic.peers.reference_numpy import (
    _polar_rotation_svd,
    build_topology,
    reference_rollout,
    reference_step,
    signed_volumes,
)

# Two unit right tets sharing the face (0, 1, 2): A above z = 0, B below.
TWO_NODES = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1], [0, 0, -1]], float)
TWO_TETS = np.array([[0, 1, 2, 3], [0, 2, 1, 4]])


@pytest.fixture(scope="module")
def sphere():
    return sphere_mesh()  # ~1.6k tets, radius 35 mm


def test_two_tet_topology():
    topo = build_topology(TWO_NODES, TWO_TETS)
    np.testing.assert_allclose(topo.V0, [1 / 6, 1 / 6], rtol=1e-15)
    np.testing.assert_array_equal(topo.n_boundary, [3, 3])
    np.testing.assert_array_equal(np.sort(topo.pairs, axis=1), [[0, 1]])
    np.testing.assert_allclose(topo.pair_area, [0.5], rtol=1e-15)
    np.testing.assert_allclose(topo.pair_dist, [0.5], rtol=1e-15)  # centroids z = +-1/4


def test_sphere_topology_closed_and_outward(sphere):
    nodes, tets = sphere
    topo = build_topology(nodes, tets)
    assert np.all(topo.V0 > 0)
    # every face is a boundary face or in exactly one pair
    assert len(topo.bfaces) + 2 * len(topo.pairs) == 4 * len(tets)
    a, b, c = (nodes[topo.bfaces[:, i]] for i in range(3))
    n2 = np.cross(b - a, c - a)  # twice the area-weighted normal
    # closed surface: sum of area vectors vanishes; divergence theorem gives volume
    assert np.abs(n2.sum(axis=0)).max() < 1e-12 * np.abs(n2).sum()
    vol = np.einsum("ij,ij->", (a + b + c) / 3.0, n2) / 6.0
    assert vol == pytest.approx(topo.V0.sum(), rel=1e-12)
    assert vol == pytest.approx(4 / 3 * np.pi * 0.035**3, rel=0.05)  # inscribed icosphere


def test_polar_rotation_svd_matches_scipy():
    rng = np.random.default_rng(0)
    F = np.eye(3) + 0.3 * rng.standard_normal((50, 3, 3))
    F = F[np.linalg.det(F) > 0]
    R = _polar_rotation_svd(F)
    for Fi, Ri in zip(F, R):
        np.testing.assert_allclose(Ri, scipy.linalg.polar(Fi)[0], atol=1e-12)
    # reflections are excluded: det R = +1 even for det F < 0
    Fneg = F.copy()
    Fneg[:, :, 0] *= -1
    np.testing.assert_allclose(np.linalg.det(_polar_rotation_svd(Fneg)), 1.0, atol=1e-12)


def _hand_step(phiA, phiB, *, D, dt, contraction):
    """One step of the 2-tet mesh written out by hand (k = 0, beta = 1)."""
    V0 = 1 / 6
    a = dt * D * (0.5 / 0.5) / V0  # dt D A/h / V0
    mean, half = (phiA + phiB) / 2, (phiA - phiB) / 2 / (1 + 2 * a)
    pA, pB = mean + half, mean - half  # 2x2 backward Euler: the mean kept, difference / (1 + 2a)
    tA, tB = np.cbrt(pA), np.cbrt(pB)  # at rest V = V0 and R = I, s = t = cbrt(V*/V0)
    X = TWO_NODES
    cA, cB = X[TWO_TETS[0]].mean(0), X[TWO_TETS[1]].mean(0)
    sA = {i: cA + tA * (X[i] - cA) for i in TWO_TETS[0]}
    sB = {i: cB + tB * (X[i] - cB) for i in TWO_TETS[1]}
    # equal rest volumes: plain and V0-weighted means coincide
    x = np.array([(sA[0] + sB[0]) / 2, (sA[1] + sB[1]) / 2, (sA[2] + sB[2]) / 2, sA[3], sB[4]])
    return x, np.array([pA, pB])


@pytest.mark.parametrize("contraction", ["thesis", "shape"])
def test_two_tet_one_step_by_hand(contraction):
    topo = build_topology(TWO_NODES, TWO_TETS)
    phi0 = np.array([0.9, 0.6])
    D, dt = 0.02, 1.5
    x, phi = reference_step(topo, TWO_NODES.copy(), phi0, k=0.0, D=D, dt=dt,
                            contraction=contraction)
    x_hand, phi_hand = _hand_step(0.9, 0.6, D=D, dt=dt, contraction=contraction)
    np.testing.assert_allclose(phi, phi_hand, rtol=1e-14)
    np.testing.assert_allclose(x, x_hand, atol=1e-14)


def test_two_tet_water_loss_by_hand():
    topo = build_topology(TWO_NODES, TWO_TETS)
    k, dt = 0.01, 2.0
    # loss_multiplier per boundary face (order of topo.bfaces): 2 on tet A's faces, 0 on B's
    loss_multiplier = np.where(topo.bface_tet == 0, 2.0, 0.0)
    _, phi = reference_step(topo, TWO_NODES.copy(), np.ones(2), k=k, D=0.0, dt=dt, loss_multiplier=loss_multiplier)
    np.testing.assert_allclose(phi, [(1 - 2 * k * dt) ** 3, 1.0], rtol=1e-15)
    # floor: phi below phi_min is left alone, above it is clipped to phi_min
    _, phi = reference_step(topo, TWO_NODES.copy(), np.array([0.105, 0.05]), k=0.1, D=0.0,
                            dt=1.0, phi_min=0.1)
    np.testing.assert_array_equal(phi, [0.1, 0.05])
    # core tets lose nothing
    topo_c = build_topology(TWO_NODES, TWO_TETS, material=[0, 1])
    _, phi = reference_step(topo_c, TWO_NODES.copy(), np.ones(2), k=k, D=0.0, dt=dt)
    np.testing.assert_allclose(phi, [(1 - k * dt) ** 3, 1.0], rtol=1e-15)


def test_two_tet_rollout_observables():
    out = reference_rollout(TWO_NODES, TWO_TETS, k=0.01, D=0.0, dt=1.0, n_steps=3,
                            contraction="thesis")
    phi = 0.99 ** (3 * np.arange(4))
    np.testing.assert_allclose(out["water_fraction"], phi, rtol=1e-14)
    # both tets shrink by the same factor about different centroids; the shared
    # face follows the mean, so the volume is near (not at) V0 * phi
    assert out["volume"][0] == pytest.approx(1 / 3, rel=1e-15)
    assert np.all(np.diff(out["volume"]) < 0)
    np.testing.assert_array_equal(out["inverted"], 0)


@pytest.mark.parametrize("contraction", ["thesis", "shape"])
def test_diffusion_conserves_water(sphere, contraction):
    nodes, tets = sphere
    rng = np.random.default_rng(1)
    phi0 = rng.uniform(0.3, 1.0, len(tets))
    out = reference_rollout(nodes, tets, k=0.0, D=1e-7, dt=5.0, n_steps=20,
                            contraction=contraction, phi0=phi0)
    wf = out["water_fraction"]
    np.testing.assert_allclose(wf, wf[0], rtol=1e-12, atol=0)
    # and it does diffuse: the spread shrinks
    assert out["phi_final"].std() < 0.5 * phi0.std()


def test_diffusion_conserves_water_with_core(sphere):
    nodes, tets = sphere
    topo = build_topology(nodes, tets)
    r = np.linalg.norm(topo.C0, axis=1)
    material = (r < 0.012).astype(int)
    assert 0 < material.sum() < len(tets)
    rng = np.random.default_rng(2)
    phi0 = np.where(material == 1, 1.0, rng.uniform(0.3, 1.0, len(tets)))
    out = reference_rollout(nodes, tets, k=0.0, D=1e-7, dt=5.0, n_steps=10,
                            material=material, phi0=phi0)
    np.testing.assert_allclose(out["water_fraction"], out["water_fraction"][0], rtol=1e-12)
    np.testing.assert_array_equal(out["phi_final"][material == 1], 1.0)  # core exchanges nothing


@pytest.mark.parametrize("contraction", ["thesis", "shape"])
def test_no_loss_no_diffusion_stays_at_rest(sphere, contraction):
    nodes, tets = sphere
    out = reference_rollout(nodes, tets, k=0.0, D=0.0, dt=1.0, n_steps=5,
                            contraction=contraction)
    if contraction == "thesis":
        # t = cbrt(min(1, V0/V0)) = 1 exactly: nothing moves, bit for bit
        np.testing.assert_array_equal(out["positions_final"], nodes)
        np.testing.assert_array_equal(out["volume"], out["volume"][0])
    else:
        # F = Ds Dm^-1 is the identity only to rounding, so R is too
        np.testing.assert_allclose(out["positions_final"], nodes, rtol=0, atol=1e-17)
        np.testing.assert_allclose(out["volume"], out["volume"][0], rtol=1e-14)
    np.testing.assert_array_equal(out["water_fraction"], 1.0)


def test_shape_contraction_rotation_equivariant(sphere):
    nodes, tets = sphere
    Q = scipy.linalg.expm(np.array([[0, -0.3, 0.2], [0.3, 0, -0.5], [-0.2, 0.5, 0]]))
    kw = dict(k=1e-3, D=1e-8, dt=1.0, n_steps=10, contraction="shape")
    a = reference_rollout(nodes, tets, **kw)
    b = reference_rollout(nodes @ Q.T, tets, **kw)
    np.testing.assert_allclose(b["positions_final"], a["positions_final"] @ Q.T, atol=1e-15)
    np.testing.assert_allclose(b["volume"], a["volume"], rtol=1e-12)


def test_strong_drying_shrinks_by_water_lost(sphere):
    # beta = 1, shape contraction: the volume follows the lost water closely
    nodes, tets = sphere
    out = reference_rollout(nodes, tets, k=1e-3, D=0.0, dt=1.0, n_steps=100)
    v = out["volume"] / out["volume"][0]
    assert np.all(np.diff(v) < 0) and np.all(np.diff(out["water_fraction"]) < 0)
    assert v[-1] == pytest.approx(out["water_fraction"][-1], abs=0.05)
    assert signed_volumes(out["positions_final"], tets).min() > 0


@pytest.mark.parametrize("contraction", ["thesis", "shape"])
def test_numpy_bench_peer_matches_reference(sphere, contraction):
    # data_synthetic/peers/numpy_step.py (float32, Jacobi-PCG) is the "NumPy" speed peer

    from data_synthetic.peers.numpy_step import NumpyStep

    nodes, tets = sphere
    kw = dict(k=1e-3, D=1e-7, dt=1.0, contraction=contraction)
    a = NumpyStep(nodes, tets, **kw).rollout(100)
    r = reference_rollout(nodes, tets, n_steps=100, **kw)
    np.testing.assert_allclose(a["volume"], r["volume"], rtol=1e-4)
    np.testing.assert_allclose(a["water_fraction"], r["water_fraction"], rtol=1e-4)
    np.testing.assert_array_equal(a["inverted"], r["inverted"])
