"""The Warp peer step (data_synthetic/peers/warp_step.py) against the NumPy reference.

Warp is an optional bench dependency: without it this module is skipped.
The peer runs in float32 with CG stopped at 1e-6 relative residual, so the
comparison tolerance is float32-sized (1e-4 relative over 200 steps).
"""


import numpy as np
import pytest

pytest.importorskip("warp", reason="warp-lang (optional bench dependency) is not installed")

from data_synthetic.peers import warp_step  # noqa: E402

from data_synthetic.sphere_meshes import sphere_mesh  # noqa: E402
from data_synthetic.peers.reference_numpy import build_topology, reference_rollout  # noqa: E402


@pytest.fixture(scope="module")
def sphere():
    return sphere_mesh()


def _compare(a, r, rtol=1e-4):
    np.testing.assert_allclose(a["volume"], r["volume"], rtol=rtol)
    np.testing.assert_allclose(a["water_fraction"], r["water_fraction"], rtol=rtol)
    np.testing.assert_array_equal(a["inverted"], r["inverted"])
    scale = np.abs(r["positions_final"]).max()
    np.testing.assert_allclose(a["positions_final"], r["positions_final"], rtol=0, atol=rtol * scale)
    np.testing.assert_allclose(a["phi_final"], r["phi_final"], rtol=rtol)


@pytest.mark.parametrize("contraction", ["shape", "thesis"])
@pytest.mark.parametrize("D", [0.0, 1e-7])
def test_warp_matches_reference(sphere, contraction, D):
    nodes, tets = sphere
    kw = dict(k=1e-3, D=D, dt=1.0, contraction=contraction)
    a = warp_step.WarpStep(nodes, tets, **kw).rollout(200)
    r = reference_rollout(nodes, tets, n_steps=200, **kw)
    assert r["volume"][-1] < 0.97 * r["volume"][0]  # real drying, not a no-op
    _compare(a, r)


def test_warp_matches_reference_core_and_mult(sphere):
    nodes, tets = sphere
    topo = build_topology(nodes, tets)
    material = (np.linalg.norm(topo.C0, axis=1) < 0.015).astype(int)
    rng = np.random.default_rng(3)
    loss_multiplier = rng.uniform(0.0, 3.0, len(topo.bfaces))
    kw = dict(k=1e-3, D=3e-8, dt=2.0, beta=0.8, phi_min=0.2, contraction="shape",
              material=material, loss_multiplier=loss_multiplier)
    a = warp_step.WarpStep(nodes, tets, **kw).rollout(100)
    r = reference_rollout(nodes, tets, n_steps=100, **kw)
    _compare(a, r)


def test_warp_cg_stops_on_rule(sphere):
    nodes, tets = sphere
    sim = warp_step.WarpStep(nodes, tets, k=1e-2, D=1e-6, dt=10.0)
    sim.step()
    assert 0 < sim.last_cg_iters <= warp_step.CG_MAXITER
