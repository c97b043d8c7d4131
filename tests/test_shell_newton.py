"""The skin shell's Newton solver: its Hessian is the energy's, it finds the same minimisers as L-BFGS,
it leaves saddles, it keeps folds from crossing, and a step in the flesh's modulus gives each side
its own wavelength."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
import scipy.sparse as sp

from wither_jax.shell import _measure as ms
from wither_jax.shell._contact import SkinContact
from wither_jax.shell._energy import (ShellMaterial, ShellRest, dihedral_angle, dihedral_angle_derivatives,
                                     hinge_angle_energy, hinge_element,
                                      make_foundation, shell_energy)
from wither_jax.shell._flat import flat_strip
from wither_jax.shell._mesh import ShellMesh, geodesic_sphere
from wither_jax.shell._cholesky import CholeskyFactor, NotPositiveDefinite, nested_dissection, preconditioned_cg
from wither_jax.shell._newton import HessianPattern, NewtonSolver, _derivatives, hinge_hessians, newton_relax
from wither_jax.shell._relax import relax

FILM = ShellMaterial(1e-4, 10e6, 0.3, 10e3, 0.45)


@pytest.mark.xla_optimise(False)  # compile-bound
def test_assembled_hessian_is_the_energys_own():
    v, f = geodesic_sphere(3)
    mat = ShellMaterial(0.02, 2e3, 0.3, 1.0, 0.45)
    rest = ShellRest.build(ShellMesh.closed(f, len(v)), v)
    rng = np.random.default_rng(0)
    fo = make_foundation(rest, v * 0.97, material=mat, flesh_modulus=jnp.asarray(rng.uniform(0.5, 2.0, len(v))))
    d = jnp.asarray(rng.normal(size=v.shape) * 0.01)
    scale = jnp.asarray(rng.uniform(0.98, 1.02, len(f)))
    pattern = HessianPattern(rest, len(v))
    _, g, data = _derivatives(rest, fo, mat, d, scale, pattern.slot, nnz=pattern.nnz)
    # The references jitted: op by op, jax.hessian's nested vmap(jvp(grad)) dispatches each of its ops eagerly.
    dense = np.asarray(jax.jit(jax.hessian(lambda x: shell_energy(rest, fo, mat, x, scale)))(d)).reshape(3 * len(v), 3 * len(v))
    g_ref = np.asarray(jax.jit(jax.grad(lambda x: shell_energy(rest, fo, mat, x, scale)))(d)).reshape(-1)
    assert np.allclose(np.asarray(g).reshape(-1), g_ref, rtol=1e-12, atol=1e-12 * np.abs(g_ref).max())
    assert np.abs(pattern.matrix(data).toarray() - dense).max() <= 1e-10 * np.abs(dense).max()


@pytest.mark.xla_optimise(False)  # compile-bound
def test_closed_form_hinge_derivatives_are_autodiffs():
    """The dihedral angle's closed-form gradient and Hessian, and the hinge Hessians built from them, equal
    `jax.grad` and `jax.hessian` of the angle and of the hinge energy, on random hinges folded anywhere in (-π, π) and of any shape."""
    rng = np.random.default_rng(3)
    c = jnp.asarray(rng.normal(size=(400, 4, 3)))
    weight, rest_angle = jnp.asarray(rng.uniform(0.5, 2.0, 400)), jnp.asarray(rng.uniform(-0.5, 0.5, 400))
    angles = np.asarray(jax.vmap(dihedral_angle)(c))
    assert angles.min() < -2.5 and angles.max() > 2.5  # strongly folded hinges are among them
    g_ref = np.asarray(jax.jit(jax.vmap(jax.grad(dihedral_angle)))(c)).reshape(-1, 12)
    g, blocks = dihedral_angle_derivatives(c.reshape(-1, 12).T)
    assert np.abs(np.asarray(g).T - g_ref).max() <= 1e-12 * np.abs(g_ref).max()
    hessian_ref = np.asarray(jax.jit(jax.vmap(jax.hessian(dihedral_angle)))(c)).reshape(-1, 12, 12)
    hessian = np.asarray(jnp.concatenate([jnp.concatenate(row, axis=1) for row in blocks], axis=0)).transpose(2, 0, 1)
    assert np.abs(hessian - hessian_ref).max() <= 1e-12 * np.abs(hessian_ref).max()
    h_ref = np.asarray(jax.jit(jax.vmap(jax.hessian(hinge_element), (0, 0, 0, None)))(c, weight, rest_angle, 3.0)).reshape(-1, 12, 12)
    h = np.asarray(hinge_hessians(c, weight, rest_angle, 3.0)).transpose(4, 0, 2, 1, 3).reshape(-1, 12, 12)
    assert np.abs(h - h_ref).max() <= 1e-11 * np.abs(h_ref).max()


def test_the_nested_dissection_factor_solves_as_the_dense_matrix_does():
    """METIS's block ordering is a permutation that keeps each vertex's x, y, z together, and the
    factor under it solves the shell's (shifted) Hessian as a dense solve does; an indefinite one is refused."""
    v, f = geodesic_sphere(6)
    mat = ShellMaterial(0.02, 2e3, 0.3, 1.0, 0.45)
    rest = ShellRest.build(ShellMesh.closed(f, len(v)), v)
    fo = make_foundation(rest, v * 0.9, material=mat)
    d = jnp.asarray(np.random.default_rng(1).normal(size=v.shape) * 0.01)
    pattern = HessianPattern(rest, len(v))
    a = pattern.matrix(_derivatives(rest, fo, mat, d, jnp.ones(len(f)), pattern.slot, nnz=pattern.nnz)[2])
    p = nested_dissection(a, 3)
    assert np.array_equal(np.sort(p), np.arange(a.shape[0]))
    assert np.array_equal(p.reshape(-1, 3) % 3, np.tile(np.arange(3), (len(v), 1)))
    dense = a.toarray()
    lowest = np.linalg.eigvalsh(dense)[0]
    assert lowest < 0  # compressed past onset: the factor must refuse it
    with pytest.raises(NotPositiveDefinite):
        CholeskyFactor().factor(a)
    shifted = a + (1.0 - lowest) * sp.identity(a.shape[0], format="csr")
    b = np.random.default_rng(2).normal(size=a.shape[0])
    x_ref = np.linalg.solve(shifted.toarray(), b)
    for block in (3, None):
        x = CholeskyFactor(block=block).factor(shifted).solve(b)
        assert np.abs(x - x_ref).max() <= 1e-10 * np.abs(x_ref).max()


def test_conjugate_gradients_on_a_lagged_factor_solve_or_refuse():
    """CG preconditioned by the factor of a nearby matrix reaches the dense solve's answer to its tolerance;
    it refuses (None) an indefinite matrix and a budget too small."""
    v, f = geodesic_sphere(6)
    mat = ShellMaterial(0.02, 2e3, 0.3, 1.0, 0.45)
    rest = ShellRest.build(ShellMesh.closed(f, len(v)), v)
    fo = make_foundation(rest, v * 0.9, material=mat)
    pattern = HessianPattern(rest, len(v))
    rng = np.random.default_rng(3)

    def hessian(d):
        return pattern.matrix(_derivatives(rest, fo, mat, jnp.asarray(d), jnp.ones(len(f)), pattern.slot, nnz=pattern.nnz)[2])

    d = rng.normal(size=v.shape) * 0.01
    a, a_next = hessian(d), hessian(d + rng.normal(size=v.shape) * 0.002)
    lowest_next = np.linalg.eigvalsh(a_next.toarray())[0]
    assert lowest_next < 0  # so that the unshifted a_next below is indefinite
    lowest = min(np.linalg.eigvalsh(a.toarray())[0], lowest_next)
    eye = sp.identity(a.shape[0], format="csr")
    shift = (1.0 - lowest) * eye
    lagged = CholeskyFactor().factor(a + shift)
    b = rng.normal(size=a.shape[0])
    op = sp.linalg.aslinearoperator(a_next + shift)
    x, k = preconditioned_cg(op, b, lagged, 1e-10, 200)
    x_ref = np.linalg.solve((a_next + shift).toarray(), b)
    assert x is not None and 1 < k < 200
    assert np.linalg.norm(x - x_ref) <= 1e-8 * np.linalg.norm(x_ref)
    assert preconditioned_cg(op, b, lagged, 1e-10, 1) == (None, 1)  # one iteration cannot reach 1e-10
    x, k = preconditioned_cg(sp.linalg.aslinearoperator(a_next), b, lagged, 1e-10, 200)  # indefinite
    assert x is None


def test_newton_with_and_without_krylov_steps_finds_the_same_minimum():
    """The inexact (CG on a lagged factor) steps change the path, not the minimum: on a film at 4x its
    onset strain, from a rough start (0.3 h), the same energy and pattern as factorising every
    iteration, with some steps taken by CG."""
    th = FILM.theory
    strip = flat_strip(th.wavelength_m, 24, 4)
    d0 = jnp.asarray(np.random.default_rng(0).normal(size=(len(strip.vertices), 3)) * 0.3 * FILM.thickness)
    fo = strip.foundation(4.0 * th.onset_strain, FILM)
    ones = jnp.ones(len(strip.mesh.faces))
    pattern = HessianPattern(strip.rest, len(strip.vertices))
    d, info = newton_relax(strip.rest, fo, FILM, d0, ones, pattern)
    d_ref, ref = newton_relax(strip.rest, fo, FILM, d0, ones, pattern, NewtonSolver(krylov_iterations=0))
    assert info.converged and ref.converged and info.krylov_solves > 0 and ref.krylov_solves == 0
    assert info.energy == pytest.approx(ref.energy, rel=1e-9)
    # The same pattern, up to where along the periodic strip it sits: its RMS deflection.
    assert np.sqrt(np.mean(d[:, 2] ** 2)) == pytest.approx(np.sqrt(np.mean(d_ref[:, 2] ** 2)), rel=1e-4)


@pytest.mark.parametrize("ratio", [0.9, 1.25, 1.5, 2.0])
def test_newton_finds_the_lbfgs_minimiser_and_the_amplitude_law(ratio):
    th = FILM.theory
    strip = flat_strip(th.wavelength_m, 24, 4)
    d0 = jnp.asarray(np.random.default_rng(0).normal(size=(len(strip.vertices), 3)) * 1e-3 * FILM.thickness)
    fo = strip.foundation(ratio * th.onset_strain, FILM)
    ones = jnp.ones(len(strip.mesh.faces))
    d, info = newton_relax(strip.rest, fo, FILM, d0, ones, HessianPattern(strip.rest, len(strip.vertices)))
    assert info.converged and info.stable and info.force_residual < 1e-4 and info.lowest_eigenvalue >= -1e-6
    d_ref, info_ref = relax(strip.rest, fo, FILM, d0, ones)
    amp, amp_ref = 0.5 * np.ptp(d[:, 2]), 0.5 * float(np.ptp(np.asarray(d_ref[:, 2])))
    assert info.energy <= float(info_ref.energy) * (1 + 1e-6)  # as low as L-BFGS's, or lower
    if ratio < 1:
        assert amp < 1e-3 * FILM.thickness and info.escapes == 0
    else:
        assert abs(amp / amp_ref - 1) < 0.02 and abs(info.energy / float(info_ref.energy) - 1) < 0.02
        assert abs(amp / th.amplitude_m(ratio * th.onset_strain) - 1) < 0.05  # measured: 1.5 %, 0.8 %, 0.7 %


def test_the_monitor_sees_every_iteration_and_the_converged_residual():
    th = FILM.theory
    strip = flat_strip(th.wavelength_m, 24, 4)
    d0 = jnp.asarray(np.random.default_rng(0).normal(size=(len(strip.vertices), 3)) * 1e-3 * FILM.thickness)
    seen = []
    _, info = newton_relax(strip.rest, strip.foundation(1.5 * th.onset_strain, FILM), FILM, d0,
                           jnp.ones(len(strip.mesh.faces)), HessianPattern(strip.rest, len(strip.vertices)),
                           monitor=lambda k, res: seen.append((k, res)))
    assert info.converged and info.iterations > 1
    counts = [k for k, _ in seen]
    assert counts[0] == 0 and counts[-1] == info.iterations and sorted(counts) == counts
    assert set(range(info.iterations + 1)) <= set(counts)  # a call at every iteration's start (escapes add more)
    assert seen[-1][1] == pytest.approx(info.force_residual, rel=1e-9) and seen[-1][1] < 1e-4


def test_a_flat_skin_past_onset_is_a_saddle_that_newton_leaves():
    th = FILM.theory
    strip = flat_strip(th.wavelength_m, 24, 4)
    fo = strip.foundation(1.5 * th.onset_strain, FILM)
    flat = jnp.zeros((len(strip.vertices), 3))  # an exact equilibrium: zero force, but unstable
    d, info = newton_relax(strip.rest, fo, FILM, flat, jnp.ones(len(strip.mesh.faces)),
                           HessianPattern(strip.rest, len(strip.vertices)))
    assert info.escapes >= 1 and info.converged and info.stable
    assert 0.5 * np.ptp(d[:, 2]) == pytest.approx(th.amplitude_m(1.5 * th.onset_strain), rel=0.05)
    # Not allowed to call the flat state converged when it cannot escape.
    d, info = newton_relax(strip.rest, fo, FILM, flat, jnp.ones(len(strip.mesh.faces)),
                           HessianPattern(strip.rest, len(strip.vertices)), NewtonSolver(max_escapes=0))
    assert not info.converged and info.stable is False and info.lowest_eigenvalue < 0


def test_contact_keeps_two_sheets_apart():
    # Two triangles 1 mm apart, the upper pushed through the lower in one step: the barrier grows
    # without bound and continuous collision detection cuts the step before the crossing.
    v = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0.2, 0.2, 1e-3], [1.2, 0.2, 1e-3], [0.2, 1.2, 1e-3]], float)
    f = np.array([[0, 1, 2], [3, 4, 5]])
    c = SkinContact(v, f, dhat=2e-3, stiffness=1.0)
    far, near = v.copy(), v.copy()
    far[3:, 2] = 5e-3
    near[3:, 2] = 1e-4
    assert c.energy(far) == 0.0 and c.energy(near) > c.energy(v) > 0.0
    through = v.copy()
    through[3:, 2] = -1e-3
    t = c.max_step(v, through)  # the sheets meet at t = 0.5 of the straight path
    stopped = v + 0.9 * t * (through - v)
    assert 0.4 < t < 0.5 and not c.intersects(stopped) and np.all(stopped[3:, 2] > 0)


def test_a_step_too_short_to_reach_any_pair_is_free_without_a_search():
    # Two sheets just beyond the barrier's reach (2.01 mm, d-hat 2 mm) moved towards each other: moves under
    # d-hat / 2 a vertex cannot close the gap (`SkinContact.max_step` skips ipctk's search for them); moves up
    # to 1.5 d-hat can, and are searched. Each answer equals ipctk's own search of the same path.
    import ipctk

    from wither_jax.shell._contact import _f

    v = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0.2, 0.2, 2.01e-3], [1.2, 0.2, 2.01e-3], [0.2, 1.2, 2.01e-3]], float)
    f = np.array([[0, 1, 2], [3, 4, 5]])
    c = SkinContact(v, f, dhat=2e-3, stiffness=1.0)
    assert c.active_pairs(v) == 0
    rng = np.random.default_rng(0)
    short = cut = 0
    for reach in np.linspace(0.2, 1.5, 27) * c.dhat:
        move = np.zeros_like(v)
        move[:3, 2], move[3:, 2] = reach, -reach  # straight at each other
        move += rng.uniform(-0.05, 0.05, v.shape) * reach * np.r_[1, 1, 0]  # and a little sideways
        move *= min(1.0, reach / np.max(np.linalg.norm(move, axis=1)))
        t = c.max_step(v, v + move)
        truth = float(ipctk.compute_collision_free_stepsize(c.mesh, _f(v), _f(v + move), narrow_phase_ccd=ipctk.AdditiveCCD()))
        assert t == truth, (reach, t, truth)
        short += reach < 0.5 * c.dhat
        cut += truth < 1.0
    assert short >= 5 and cut >= 10  # both kinds of step were taken, and the long ones met


def test_the_default_barrier_costs_a_bend_at_half_its_reach():
    """ipctk's barrier is of the squared distance, b = -(d² - d̂²)² ln(d²/d̂²): measured here on one
    vertex over one triangle, and `default_contact`'s κ = B/d̂⁴ makes a pair at d̂/2 cost 0.78 B."""
    from wither_jax.shell._contact import default_contact

    mat = ShellMaterial(1e-4, 1e7, 0.3, 3e4, 0.45)
    h, b = mat.thickness, float(mat.theory.bending_stiffness)
    v = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0.2, 0.2, 1.0], [5, 5, 5], [5, 6, 5]], float) * 1e-3
    f = np.array([[0, 1, 2], [3, 4, 5]])
    c = default_contact(v, f, mat)
    assert c.dhat == h
    x = v.copy()
    x[3, 2] = 0.5 * h  # vertex 3 at d̂/2 above triangle 0; every other pair far out of reach
    assert c.active_pairs(x) == 1
    d2, dh2 = (0.5 * h) ** 2, h * h
    assert c.energy(x) == pytest.approx(c.stiffness * -(d2 - dh2) ** 2 * np.log(d2 / dh2), rel=1e-9)
    assert c.energy(x) / b == pytest.approx(9 / 16 * np.log(4), rel=1e-9)


@pytest.mark.slow  # make validate (~1 min): a sphere's skin folded far past onset, with and without contact
def test_a_folded_skin_with_contact_never_intersects_itself():
    v, f = geodesic_sphere(12)
    edge = float(np.mean(np.linalg.norm(v[f] - v[np.roll(f, 1, axis=1)], axis=-1)))
    h = 0.05 * 8 * edge
    mat = ShellMaterial(h, 3.0 * (1 / (2 * np.pi * 0.05)) ** 3 * 0.91 / 0.8, 0.3, 1.0, 0.45)
    rest = ShellRest.build(ShellMesh.closed(f, len(v)), v)
    from wither_jax.shell._contact import default_contact

    contact = default_contact(v, f, mat)
    pattern, factor = HessianPattern(rest, len(v)), CholeskyFactor()
    d = np.random.default_rng(0).normal(size=v.shape) * 1e-2 * h
    x = v + d
    for eps in np.linspace(0.05, 0.45, 9):
        fo = make_foundation(rest, v * (1 - eps), material=mat, bulk_modulus=10.0)
        # The skin moves from where it was to its new anchors only as far as no crossing allows.
        d, info = newton_relax(rest, fo, mat, d, jnp.ones(len(f)), pattern, contact=contact, factor=factor,
                               start_positions=x)
        x = np.asarray(fo.anchors) + d
        assert ms.self_intersections(x, f) == 0 and not contact.intersects(x)
    assert info.converged and info.contact_pairs > 0  # folds touch, and do not cross


def _two_moduli_strip(ratio_e: float):
    """A periodic strip compressed along x whose flesh is E_f on y < W/2 and ratio_e E_f above."""
    th = FILM.theory
    length = 2 * th.wavelength_m  # 2 waves of the soft side, 4 of the stiff (λ ∝ E_f^(-1/3))
    strip = flat_strip(length, 48, 128)  # each side 2.3 soft wavelengths wide
    y = strip.vertices[:, 1]
    upper = y >= 0.5 * strip.periods[1, 1]
    modulus = np.where(upper, ratio_e * FILM.flesh_modulus, FILM.flesh_modulus)
    return strip, upper, modulus


@pytest.mark.slow  # make validate (~40 s)
def test_a_step_in_the_flesh_modulus_gives_each_side_its_own_wavelength():
    strip, upper, modulus = _two_moduli_strip(8.0)
    th = FILM.theory
    eps = 1.15 * 4.0 * th.onset_strain  # past the stiff side's onset (4 ε_c of the soft's)
    fo = strip.foundation(eps, FILM, flesh_modulus=jnp.asarray(modulus))
    d0 = jnp.asarray(np.random.default_rng(2).normal(size=(len(strip.vertices), 3)) * 1e-2 * FILM.thickness)
    d, info = newton_relax(strip.rest, fo, FILM, d0, jnp.ones(len(strip.mesh.faces)),
                           HessianPattern(strip.rest, len(strip.vertices)), NewtonSolver(max_iterations=400))
    assert info.converged
    z = d[:, 2].reshape(128, 48)
    rows = upper.reshape(128, 48)[:, 0]
    length = strip.periods[0, 0]
    found = {}
    for name, sel in (("soft", ~rows), ("stiff", rows)):
        band = z[sel][16:-16]  # away from the step and the seam
        spectrum = np.abs(np.fft.rfft(band - band.mean(1, keepdims=True), axis=1)).mean(0)
        found[name] = length / int(np.argmax(spectrum[1:]) + 1)
    print(f"\nwavelengths: soft {found['soft'] / th.wavelength_m:.3f} λ_soft, stiff {found['stiff'] / (th.wavelength_m / 2):.3f} λ_stiff")
    assert found["soft"] == pytest.approx(th.wavelength_m, rel=0.10)
    assert found["stiff"] == pytest.approx(th.wavelength_m / 2.0, rel=0.10)


def test_a_hinge_costs_the_classic_bend_when_small_and_without_bound_as_it_folds_flat():
    """ψ = 2 tan(θ/2): to third order the discrete-shell energy ½ B w (θ - θ̄)², and unbounded as θ → ±π
    (the two faces of a hinge share an edge: no contact barrier keeps them apart)."""
    w, b, rest = 1.7, 3.0, 0.05
    for theta in (0.051, 0.04, 0.07):
        classic = 0.5 * b * w * (theta - rest) ** 2
        excess = float(hinge_angle_energy(theta, w, rest, b)) / classic - 1.0  # (ψ - ψ̄)² / (θ - θ̄)² - 1
        assert excess == pytest.approx((theta**2 + theta * rest + rest**2) / 6.0, rel=0.05)
    near_flat = [float(hinge_angle_energy(np.pi - eps, w, rest, b)) for eps in (1e-1, 1e-2, 1e-3)]
    assert near_flat[0] < near_flat[1] < near_flat[2]
    assert near_flat[2] > 1e5 * 0.5 * b * w * (np.pi - rest) ** 2  # the classic energy stays finite there
    assert np.isfinite(float(jax.grad(hinge_angle_energy)(np.pi - 1e-3, w, rest, b)))


def test_the_rows_progress_note_redraws_at_most_twice_a_second():
    from wither_jax.shell._skin_shell import _RowProgress

    class Bar:
        def __init__(self):
            self.calls = []

        def set_postfix_str(self, text, refresh):
            self.calls.append((text, refresh))

    bar = Bar()
    note = _RowProgress(bar)
    for k in range(5):
        note("2/3", k, 0.5 / (k + 1))
    assert [r for _, r in bar.calls] == [True, False, False, False, False]  # one redraw for five quick iterations
    assert bar.calls[-1][0] == "sub-step 2/3, Newton iteration 4, force residual 1.0e-01"
    note.drawn -= 0.5  # half a second later: drawn again
    note("2/3", 5, 0.05)
    assert bar.calls[-1][1] is True
