"""`fitting.refine_surface`: a smooth surface fitted to silhouettes that pyrender drew.

The truth is an ellipsoid (semi-axes 40, 34, 30 mm) whose masks pyrender renders (an
independent renderer; its masks sit ~0.4 px off the analytic ones, which the fit must absorb
as shape error, not more): eight views on day 0 and eight more on day 1, where it has shrunk
to 0.97 of its size, turned 8 degrees about the vertical and moved (2, -1.5, -0.9) mm. The fit
starts from a sphere too large by 5 mm (a visual hull is too large) and must recover the
volume, the day's scale and turn.
"""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

import fitting
from data_synthetic.pyrender_masks import render_mask
from wither_jax import WitherInputError

AXES = np.array([0.040, 0.034, 0.030])
CENTRE = np.array([0.0, 0.0, 0.032])
SCALE, TURN_DEG, MOVE_MM = 0.97, 8.0, np.array([2.0, -1.5, -0.9])
XLA_OPTIMISE = False  # compile-bound: see tests/conftest.py


def _ellipsoid(scale=1.0, turn_deg=0.0, move_mm=(0.0, 0.0, 0.0)):
    m = trimesh.creation.icosphere(subdivisions=5)
    th = np.deg2rad(turn_deg)
    R = np.array([[np.cos(th), -np.sin(th), 0], [np.sin(th), np.cos(th), 0], [0, 0, 1]])
    m.vertices = CENTRE + (scale * m.vertices * AXES) @ R.T + 1e-3 * np.asarray(move_mm)
    return m


def _squashed(mesh, factors=(0.985, 0.985, 0.95)):
    """``mesh`` shrunk about CENTRE by per-axis ``factors``: a shape change that is no similarity."""
    out = mesh.copy()
    out.vertices = CENTRE + (np.asarray(mesh.vertices) - CENTRE) * np.asarray(factors)
    return out


def _views(day: int, size: int = 96):
    return [fitting.silhouettes.camera_from_description(0.30, (12.0, 38.0)[i % 2], 45.0 * i + 17.0 * day + 5.0, 0.35, size, size,
                                            target=CENTRE, name=f"d{day}v{i}", up=(0.0, 0.0, 1.0)) for i in range(8)]


@pytest.fixture(scope="module")
def scene():  # ~45 s: the fits are in make validate

    cameras, observations = {}, []
    for day, mesh in ((0, _ellipsoid()), (1, _ellipsoid(SCALE, TURN_DEG, MOVE_MM))):
        for cam in _views(day):
            cameras[cam.name] = cam
            observations.append(fitting.Observation(day * 86400.0, cam.name, render_mask(mesh, cam), cam.name))
    start = trimesh.creation.icosphere(subdivisions=3, radius=0.045)
    start.vertices += CENTRE + [0.001, -0.001, 0.0]
    refined = fitting.refine_surface(start, cameras, observations, degree=4)
    return dict(cameras=cameras, observations=observations, refined=refined, truth=_ellipsoid())


@pytest.mark.slow
def test_recovers_volume_scale_and_turn(scene):
    """Measured (degree 4, 96 px, 642-vertex sphere): volume -0.04 %, scale error 0.02 %, turn 0.34 deg off."""
    r, truth = scene["refined"], scene["truth"]
    assert r.converged, r.result
    vol_err = r.volume_m3 / truth.volume - 1
    print(f"start {r.initial_volume_m3 / truth.volume - 1:+.2%} -> refined {vol_err:+.3%}; "
          f"scale {r.scales[86400.0]:.5f}; pose {r.registration.start[0]}; IoU {min(r.iou_after):.4f}..{max(r.iou_after):.4f}")
    assert r.initial_volume_m3 / truth.volume - 1 > 0.5  # the start really was far off
    assert abs(vol_err) < 0.01
    assert abs(r.scales[86400.0] / SCALE - 1) < 0.002
    assert abs(r.registration.start[0][0] - TURN_DEG) < 0.5
    assert min(r.iou_after) > 0.98


@pytest.mark.slow
def test_the_refined_surface_lies_on_the_ellipsoid(scene):
    """Every refined vertex within 0.4 mm of the truth (a 96-px pixel is ~0.9 mm there; measured max 0.19 mm)."""
    v = np.asarray(scene["refined"].mesh.vertices) - CENTRE
    # The ellipsoid's radial distance along each vertex's direction.
    d = v / np.linalg.norm(v, axis=1, keepdims=True)
    r_true = 1.0 / np.sqrt(((d / AXES) ** 2).sum(axis=1))
    err = np.linalg.norm(v, axis=1) - r_true
    print(f"radial error: mean {1e3 * err.mean():+.3f} mm, max |{1e3 * np.abs(err).max():.3f}| mm")
    assert np.abs(err).max() < 4e-4
    assert scene["refined"].mesh.is_watertight


def test_harmonic_basis_is_orthonormal_and_complete():
    s = trimesh.creation.icosphere(subdivisions=4)
    d = s.vertices / np.linalg.norm(s.vertices, axis=1, keepdims=True)
    w = np.asarray(s.area_faces)
    area = np.zeros(len(d))
    np.add.at(area, s.faces.ravel(), np.repeat(w / 3, 3))
    B, deg = fitting.photos.harmonic_basis(d, area, 3)
    assert B.shape == (len(d), 16) and list(np.bincount(deg)) == [1, 3, 5, 7]
    gram = (B * (area * 4 * np.pi / area.sum())[:, None]).T @ B
    np.testing.assert_allclose(gram, np.eye(16), atol=1e-10)
    # x^2 y is of degree 3: the basis spans it exactly.
    f = d[:, 0] ** 2 * d[:, 1]
    coef = np.linalg.lstsq(B, f, rcond=None)[0]
    np.testing.assert_allclose(B @ coef, f, atol=1e-10)


def test_bad_inputs_are_refused():
    start = trimesh.creation.icosphere(subdivisions=2, radius=0.04)
    cams = {c.name: c for c in _views(0, size=32)[:2]} | {"big": _views(1, size=48)[0]}
    obs = [fitting.Observation(0.0, name, np.zeros((32, 32), bool), f"{name}.png") for name in list(cams)[:2]]
    with pytest.raises(WitherInputError, match="not given"):
        fitting.refine_surface(start, {}, obs)
    with pytest.raises(WitherInputError, match="no observations"):
        fitting.refine_surface(start, cams, [])
    with pytest.raises(WitherInputError, match="cut.png"):
        fitting.refine_surface(start, cams, [fitting.Observation(0.0, obs[0].camera, obs[0].mask[:20], "cut.png")])
    with pytest.raises(WitherInputError, match="image sizes"):
        fitting.refine_surface(start, cams, obs + [fitting.Observation(0.0, "big", np.zeros((48, 48), bool), "big.png")])


@pytest.mark.slow  # one refinement's compilation: 80 s under load
def test_floor_moves_what_sank_below_it_onto_it():
    """``floor_z`` (the board the fruit stands on): after the fit no vertex lies below the plane
    and the volume moved is reported: with the floor through the centre, about half of the
    fitted surface's (one step on two 32-px views of the ellipsoid)."""
    cams = {c.name: c for c in _views(0, size=32)[:2]}
    obs = [fitting.Observation(0.0, n, render_mask(_ellipsoid(), c), n) for n, c in cams.items()]
    start = trimesh.creation.icosphere(subdivisions=3, radius=0.036)
    start.vertices += CENTRE
    floored = fitting.refine_surface(start, cams, obs, degree=2, max_steps=1, floor_z=float(CENTRE[2]))
    z = floored.mesh.vertices[:, 2]
    assert z.min() == pytest.approx(CENTRE[2], abs=1e-12) and z.max() > CENTRE[2] + 0.02
    assert floored.mesh.is_watertight
    below = floored.below_floor_m3 / (floored.volume_m3 + floored.below_floor_m3)
    assert 0.4 < below < 0.6, below


def test_structured_jacobian_is_plain_jacfwd(monkeypatch):
    """The refinement's Jacobian, built view by view from the shape's and the view's own pose's
    tangents (`value_and_jacobian`), is plain ``jax.jacfwd`` of the residuals (to
    1e-12 of its largest entry) and central differences, on three days of two 32-px views of the
    ellipsoid (degree 2: 9 coefficients, two posed days with a size each, so that each view's pose rows
    land in its own day's columns; the pixels of the default band). The objective is the one
    `refine_surface` builds and hands the solver, and the solver reads its `value_and_jacobian`."""
    import jax
    import jax.numpy as jnp

    from fitting.photos import _refine_surface as rs

    captured = {}

    def capture(objective, targets, **kw):
        captured.update(objective=objective, targets=targets, x0=kw["x0"])
        raise RuntimeError("captured")

    monkeypatch.setattr(rs, "solve", capture)
    cams, obs = {}, []
    for day, mesh in ((0, _ellipsoid()), (1, _ellipsoid(SCALE, TURN_DEG, MOVE_MM)), (2, _ellipsoid(SCALE**2, -TURN_DEG, -MOVE_MM))):
        for cam in _views(day, size=32)[:2]:
            cams[cam.name] = cam
            obs.append(fitting.Observation(day * 86400.0, cam.name, render_mask(mesh, cam), cam.name))
    start = trimesh.creation.icosphere(subdivisions=2, radius=0.042)
    start.vertices += CENTRE
    rest = _ellipsoid()
    with pytest.raises(RuntimeError, match="captured"):  # day 1 changed as a squashed ellipsoid would: the change's path is differentiated too
        fitting.refine_surface(start, cams, obs, degree=2, subdivisions=2, shape_change={86400.0: (rest, _squashed(rest))})
    obj, targets = captured["objective"], captured["targets"]
    assert obj.space.size == 9 + 2 * 5 and obj.n_local == 5
    assert float(np.ptp(np.asarray(obj.change))) > 0.02
    rng = np.random.default_rng(0)
    x = jnp.asarray(captured["x0"]) + jnp.asarray(np.r_[rng.normal(0, 0.01, 9), [0.01, 1.0, 0.5, -0.5, 0.2],
                                                         [-0.01, -1.0, 0.3, 0.4, -0.1]])
    plain = np.asarray(jax.jit(jax.jacfwd(lambda z: obj.plain_residuals(z, targets)))(x))
    assert x.dtype == jnp.float64 and np.abs(plain[:, 9:]).max() > 0 and np.abs(plain[: 2 * obj.rows.shape[1], 9:]).max() == 0
    view_rows = obj.rows.shape[1]  # each day's pose moves its own two views' rows only
    for day in (1, 2):
        cols = slice(9 + 5 * (day - 1), 9 + 5 * day)
        assert np.abs(plain[2 * day * view_rows:2 * (day + 1) * view_rows, cols]).max() > 0
        assert not np.any(np.delete(plain[:6 * view_rows], np.s_[2 * day * view_rows:2 * (day + 1) * view_rows], axis=0)[:, cols])
    from fitting.solvers._solve import residuals_and_jacobian

    r, jac = (np.asarray(a) for a in jax.jit(lambda z, t: obj.value_and_jacobian(z, t))(x, targets))
    np.testing.assert_array_equal(r, np.asarray(obj.plain_residuals(x, targets)))
    np.testing.assert_allclose(jac, plain, rtol=0, atol=1e-12 * np.abs(plain).max())
    # what the solver is handed: the assembled Jacobian, not jacfwd's
    np.testing.assert_array_equal(np.asarray(residuals_and_jacobian(obj, x, targets)[1]), jac)
    f = jax.jit(lambda z: obj.plain_residuals(z, targets))
    for k in (0, 4, 9, 10, 13, 14, 15):  # coefficients of degree 0 and 1, the size, the turn, a move; day 2's size and turn
        h = 1e-7 if k in (0, 4, 9, 14) else 1e-5
        fd = (np.asarray(f(x.at[k].add(h))) - np.asarray(f(x.at[k].add(-h)))) / (2 * h)
        assert np.linalg.norm(jac[:, k] - fd) <= 1e-6 * np.linalg.norm(jac[:, k]), k


def test_radial_change_is_the_ratio_of_the_radii():
    """`radial_change` of an ellipsoid squashed by per-axis factors and moved equals the analytic
    ratio of the two ellipsoids' radii along each direction (measured: 2e-4 at 5120 faces, their
    facets); of a similarity, its factor; a surface with a hole is refused."""
    from fitting.photos._refine_surface import radial_change

    dirs = np.asarray(trimesh.creation.icosphere(subdivisions=2).vertices)
    dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
    rest = trimesh.creation.icosphere(subdivisions=4)
    rest.vertices = CENTRE + rest.vertices * AXES
    factors = np.array([0.985, 0.985, 0.95])
    later = _squashed(rest, factors)
    later.vertices += [0.002, -0.001, 0.003]
    radius = lambda axes: 1.0 / np.sqrt(((dirs / axes) ** 2).sum(axis=1))  # noqa: E731
    exact = radius(AXES * factors) / radius(AXES)
    assert np.abs(radial_change(rest, later, dirs) / exact - 1).max() < 5e-4
    np.testing.assert_allclose(radial_change(rest, _squashed(rest, (0.97,) * 3), dirs), 0.97, rtol=1e-12)
    holed = trimesh.Trimesh(rest.vertices, rest.faces[1:], process=False)  # face 0 gone
    through = rest.triangles_center[:1] - CENTRE  # the ray through the hole
    with pytest.raises(WitherInputError, match="leave it nowhere"):
        radial_change(holed, later, through / np.linalg.norm(through))


@pytest.mark.slow  # make validate (~26 s: three refinements); the default band's pixels stay in make test (above)
def test_the_band_fits_what_every_pixel_fits_and_a_missed_band_falls_back():
    """Fitting only the pixels near each mask's outline (``band``) takes the steps every pixel
    takes, where the pixels left out are saturated and equal to their targets: the same surface.
    A band narrower than the rasteriser's cutoff (1 px against sqrt(20) px) leaves pixels that
    are not fitted; the check at the solution finds them and the fit goes on with every pixel."""
    cams = {c.name: c for c in _views(0, size=48)[:3]}
    obs = [fitting.Observation(0.0, n, render_mask(_ellipsoid(), c), n) for n, c in cams.items()]
    start = trimesh.creation.icosphere(subdivisions=2, radius=0.038)
    start.vertices += CENTRE
    kw = dict(degree=2, subdivisions=2, max_steps=8)
    every = fitting.refine_surface(start, cams, obs, band=None, **kw)
    banded = fitting.refine_surface(start, cams, obs, band=6.0, **kw)
    narrow = fitting.refine_surface(start, cams, obs, band=1.0, **kw)
    assert (every.band, banded.band, narrow.band) == (None, 6.0, None)
    assert banded.num_steps == every.num_steps and narrow.num_steps > every.num_steps - 1
    scale = np.abs(every.mesh.vertices - CENTRE).max()
    print(f"banded {np.abs(banded.mesh.vertices - every.mesh.vertices).max() / scale:.2e}, "
          f"narrow {np.abs(narrow.mesh.vertices - every.mesh.vertices).max() / scale:.2e} of the radius")
    np.testing.assert_allclose(banded.mesh.vertices, every.mesh.vertices, rtol=0, atol=1e-9 * scale)
    np.testing.assert_allclose(narrow.volume_m3, every.volume_m3, rtol=1e-4)


def _tapered(mesh):
    """``mesh`` shrunk as a pear does, faster at its top: heights by 0.97 about CENTRE, and the
    horizontal radius by 0.985 at mid-height, 0.97 at the top and 1.0 at the bottom."""
    out = mesh.copy()
    rel = np.asarray(mesh.vertices) - CENTRE
    t = rel[:, 2] / AXES[2]
    rel[:, :2] *= (0.985 - 0.015 * t)[:, None]
    rel[:, 2] *= 0.97
    out.vertices = CENTRE + rel
    return out


@pytest.mark.slow  # make validate (~50 s: a refinement)
def test_a_shape_change_keeps_a_non_similar_shrink_out_of_the_size():
    """Day 1's ellipsoid has shrunk faster at its top (`_tapered`), turned and moved: no
    similarity of day 0's. Given the shape change (the two ellipsoids, as a rollout's skins would
    be), the fitted size is the linear size from the volume within 0.1 % and the surface stays
    day 0's. Measured: +0.024 %. (Fitted as a similarity it came out +0.051 % on this symmetric
    shape with 8 views a day, too close to assert a difference; on the pear of benchmarks/RESULTS.md
    the similarity's pull is -0.3 to -0.5 %.)"""
    truth = _ellipsoid()
    tapered = _tapered(truth)
    th = np.deg2rad(TURN_DEG)
    R = np.array([[np.cos(th), -np.sin(th), 0], [np.sin(th), np.cos(th), 0], [0, 0, 1]])
    day1 = tapered.copy()
    day1.vertices = CENTRE + (np.asarray(tapered.vertices) - CENTRE) @ R.T + 1e-3 * MOVE_MM
    cameras, observations = {}, []
    for day, mesh in ((0, truth), (1, day1)):
        for cam in _views(day):
            cameras[cam.name] = cam
            observations.append(fitting.Observation(day * 86400.0, cam.name, render_mask(mesh, cam), cam.name))
    start = trimesh.creation.icosphere(subdivisions=3, radius=0.045)
    start.vertices += CENTRE + [0.001, -0.001, 0.0]
    size = (tapered.volume / truth.volume) ** (1 / 3)
    changed = fitting.refine_surface(start, cameras, observations, degree=4, shape_change={86400.0: (truth, tapered)})
    err_changed = changed.scales[86400.0] / size - 1
    print(f"size {size:.5f}; error with the shape change {err_changed:+.4%}; volume {changed.volume_m3 / truth.volume - 1:+.3%}; "
          f"turn {changed.registration.start[0][0]:.2f} deg")
    assert changed.converged, changed.result
    assert abs(err_changed) < 0.001
    assert abs(changed.volume_m3 / truth.volume - 1) < 0.01
    assert abs(changed.registration.start[0][0] - TURN_DEG) < 0.5
