"""Per-day rigid poses (`fitting.Registration`) fitted beside the physics, and scale readings
fitted with the masks.

The pear of tests/test_image_offset.py (the committed 1066-tet mesh, ``constant`` mode), stretched 1.3x along x
so that a turn about the vertical is visible, seen by 3 cameras at 64^2 on days 0, 10 and 20;
the truth runs on the same mesh and is moved by planted poses on days 10 and 20, so what is
measured is the registration, not the mesh. Run with ``-s`` to see the measured errors.
"""

import dataclasses
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import fitting
import wither_jax as wj
from fitting.silhouettes import SilhouetteObjective, silhouette_data
from fitting.silhouettes._objective import _jac
from wither_jax import WitherInputError

ROOT = Path(__file__).resolve().parents[1]
from data_synthetic import make_silhouette_targets as mst  # noqa: E402

# Compile-bound: XLA's optimisations off for this module (tests/conftest.py).
XLA_OPTIMISE = False

DAY = 86400.0
DT = 5 * DAY
TIMES = [0.0, 10 * DAY, 20 * DAY]
RATE = 1e-6
SIZE = 64
# Planted (yaw_deg, x_mm, y_mm, z_mm) on days 10 and 20.
PLANTED = {10 * DAY: (8.0, 3.0, -2.0, -1.0), 20 * DAY: (-5.0, -2.0, 4.0, -1.5)}


def _params(model, rate=RATE):
    return mst.constant_rate_params(model, rate, DT)


@pytest.fixture(scope="module")
def case(tmp_path_factory):
    pear = mst.fit_model(tmp_path_factory.mktemp("pear"), 12, 16, 0.012)
    model = wj.Model.from_arrays(np.asarray(pear.rest_nodes) * [1.3, 1.0, 1.0], np.asarray(pear.tets))
    p = _params(model)
    _, curve = wj.rollout(model, p, wj.init_state(model, p), int(round(TIMES[-1] / DT)), 1, save_fields=True)
    rows = [int(round(t / DT)) for t in TIMES]
    positions = [np.asarray(curve.positions[k]) for k in rows]
    mass = np.asarray(curve.observables.mass_kg)[rows]
    cams = {c.name: c for c in mst.cameras(SIZE, 3)}
    frame = fitting.Registration((), pivot=tuple(np.asarray(model.rest_nodes).mean(axis=0))).frame(np.asarray(model.rest_nodes))
    faces = np.asarray(model.boundary_faces)
    obs = []
    for t, pos in zip(TIMES, positions):
        if t in PLANTED:
            pos = np.asarray(fitting.silhouettes.apply_pose(jnp.asarray(pos), jnp.asarray(PLANTED[t]), frame))
        for name, cam in cams.items():
            obs.append(fitting.Observation(t, name, np.asarray(fitting.silhouettes.hard_silhouette(pos, faces, cam)), ""))
    return model, cams, obs, mass


def test_pose_moves_points_rigidly():
    """A pose is a rotation about the axis through the pivot and a translation in mm."""
    reg = fitting.Registration((DAY,), axis=(0.0, 0.0, 2.0), pivot=(0.01, 0.0, 0.0))
    frame = reg.frame(np.zeros((1, 3)))
    np.testing.assert_allclose(frame[1:] @ frame[1:].T, np.eye(3), atol=1e-12)
    pts = jnp.asarray(np.random.default_rng(0).normal(size=(20, 3)) * 0.02)
    moved = np.asarray(fitting.silhouettes.apply_pose(pts, jnp.asarray([90.0, 1.0, 2.0, 3.0]), frame))
    d0 = np.linalg.norm(np.asarray(pts)[:, None] - np.asarray(pts)[None], axis=-1)
    np.testing.assert_allclose(np.linalg.norm(moved[:, None] - moved[None], axis=-1), d0, atol=1e-12)
    # The pivot turns onto itself; a point 1 cm along e1 from it goes 1 cm along e2.
    probe = jnp.asarray([[0.01, 0.0, 0.0], [0.02, 0.0, 0.0]])
    out = np.asarray(fitting.silhouettes.apply_pose(probe, jnp.asarray([90.0, 0.0, 0.0, 0.0]), frame))
    np.testing.assert_allclose(out, [[0.01, 0.0, 0.0], [0.01, 0.01, 0.0]], atol=1e-12)
    np.testing.assert_allclose(np.asarray(fitting.silhouettes.apply_pose(probe, jnp.zeros(4), frame)), probe, atol=0)


# The rigid pose alone in make validate: pose+size runs the same structured rule with one more
# local column (and the rigid 4-vector form of apply_pose is fitted in the joint test below).
@pytest.mark.slow  # make validate (~35-50 s each: four one-off programs); test_turns.py's four-lobed fit runs the rule in make test
@pytest.mark.parametrize("scale", [False, True], ids=["pose", "pose+size"])
def test_structured_jacobian_with_poses_offsets_and_mass(case, scale):
    """d residual / d (log rate, shared offset, poses (and sizes)) in float64: the structured
    forward rule equals plain jacfwd and central differences, with contour rows and
    scale-reading rows on."""
    model, cams, obs, mass = case
    p = _params(model)
    space = fitting.ParameterSpace.create(("rate",), p)
    start = ((0.02, 1.0, 0.5, -0.5, 0.2),) if scale else ((1.0, 0.5, -0.5, 0.2),)
    reg = fitting.Registration((10 * DAY,), start, scale=scale)
    sub = [o for o in obs if o.time_s in (0.0, 10 * DAY)][:5]
    small = {n: dataclasses.replace(c, width=40, height=40) for n, c in cams.items()}
    sub = [fitting.Observation(o.time_s, o.camera, o.mask[12:52, 12:52], "") for o in sub]
    obj = SilhouetteObjective.create(model, p, space, small, sub, contour_weight=0.05, image_offset="shared", registration=reg)
    k_pose = 5 if scale else 4
    assert obj.space.size == 1 + 2 + k_pose and obj.n_local == 2 + k_pose
    assert obj.space.labels()[1:4] == ["image_offset[shared].x", "image_offset[shared].y",
                                       "pose[t=10 d].log_scale" if scale else "pose[t=10 d].yaw_deg"]
    data = silhouette_data(small, sub, jnp.float64, sigma=1.0)
    data = dataclasses.replace(data, mass_times_s=jnp.asarray(TIMES), mass_kg=jnp.asarray(mass * 1.1),
                               mass_weights=jnp.asarray([3.0, 2.0, 1.0]))
    x = jnp.asarray([0.2, 0.13, -0.21] + ([0.015] if scale else []) + [1.5, 0.4, -0.7, 0.3])
    r, jac = (np.asarray(a) for a in _jac(obj, x, data))
    plain = np.asarray(jax.jit(jax.jacfwd(lambda z: obj.plain_residuals(z, data)))(x))
    np.testing.assert_allclose(jac, plain, rtol=0, atol=1e-12 * np.abs(plain).max())
    f = jax.jit(lambda z: obj.plain_residuals(z, data))
    for k in [0] + list(range(3, 3 + k_pose)):  # the rate and the pose (the offsets' columns: tests/test_image_offset.py)
        # A step of similar geometric size: 1e-5 in log size moves the outline ~50x what 1e-5 deg or mm do.
        h = 1e-7 if scale and k == 3 else 1e-5
        e = np.zeros(len(x))
        e[k] = h
        fd = (np.asarray(f(x + e)) - np.asarray(f(x - e))) / (2 * h)
        assert np.abs(jac[:, k]).max() > 1e-4, k
        assert np.linalg.norm(jac[:, k] - fd) <= 1e-7 * np.linalg.norm(jac[:, k]), k
    # The scale readings' rows depend on the physics alone; day 0's rows on no pose.
    n_mass = 3
    mass_rows = slice(len(r) - n_mass, len(r))
    assert np.abs(jac[mass_rows, 0]).max() > 0 and not np.any(jac[mass_rows, 1:])
    day0 = np.concatenate([np.full(40 * 40, o.time_s == 0.0) for o in sub] * 2 + [np.zeros(n_mass, bool)])
    assert not np.any(jac[day0, 3:])
    # The same columns from the column-by-column path (used for the loss-multiplier field).
    r2, jac2 = fitting.silhouettes.jacobian_by_columns(obj, x, data)
    np.testing.assert_allclose(jac2, plain, rtol=0, atol=1e-12 * np.abs(plain).max())


def test_a_scaled_pose_scales_about_the_pivot_before_turning():
    frame = fitting.Registration((1.0,), pivot=(0.01, 0.0, 0.02)).frame(np.zeros((1, 3)))
    pts = jnp.asarray([[0.03, 0.0, 0.02], [0.01, 0.0, 0.05]])
    out = np.asarray(fitting.silhouettes.apply_pose(pts, jnp.asarray([np.log(0.9), 90.0, 1.0, 0.0, 0.0]), frame))
    # Scaled by 0.9 about the pivot, turned a quarter about z, moved 1 mm along x.
    np.testing.assert_allclose(out, [[0.011, 0.018, 0.02], [0.011, 0.0, 0.047]], atol=1e-12)
    with pytest.raises(WitherInputError, match="4 or 5 components"):
        fitting.silhouettes.apply_pose(pts, jnp.zeros(3), frame)


def test_free_sizes_need_scale_readings(case):
    model, cams, obs, _ = case
    reg = fitting.Registration((10 * DAY,), scale=True)
    with pytest.raises(WitherInputError, match="needs scale readings"):
        fitting.fit_silhouettes(model, _params(model), cams, obs, ["rate"], nuisances=fitting.NuisanceOptions(registration=reg))


@pytest.mark.slow  # make validate (~40 s)
@pytest.mark.xla_optimise(True)  # runtime-bound: a fit
def test_recovers_planted_poses_and_rate_jointly_with_scale_readings(case):
    """From the masks alone (translations started from the triangulated mask centroids, turns
    from 0; the rate from 1.5x), then jointly with scale readings (the truth's mass x 1.2: a fruit
    heavier than the mesh, the ratio eliminated) weighted by their noise against the masks': each
    day's pose and the rate are found, and the report says how the readings were weighted.
    Measured (-s): turns within 0.3 deg, translations within 0.1 mm, the rate within 0.3 %."""
    model, cams, obs, mass = case
    reg = fitting.initial_registration(cams, obs)
    assert reg.times_s == (10 * DAY, 20 * DAY)
    for t, s in zip(reg.times_s, reg.start):  # the centroids start the translation to within ~0.2 mm
        print("start", t / DAY, np.round(s, 2), "planted", PLANTED[t])
        assert s[0] == 0.0 and np.abs(np.asarray(s[1:]) - PLANTED[t][1:]).max() < 1.0
    target = fitting.curve_target(np.asarray(TIMES), 1.2 * mass, "mass_kg", sigma=np.full(3, 1e-4))
    fit = fitting.fit_silhouettes(model, _params(model, 1.5 * RATE), cams, obs, ("rate",), mass=target,
                                  nuisances=fitting.NuisanceOptions(image_offset=False, registration=reg))
    assert fit.report.converged, fit.report.stats["result"]
    for t, planted in PLANTED.items():
        got = fit.poses[t]
        entry = next(e for e in fit.report.stats["poses"]["times"] if e["time_s"] == t)
        print("day", t / DAY, "fitted", np.round(got, 3), "planted", planted, "yaw ci95", entry["ci95"]["yaw_deg"])
        # The bound (1 deg). A turn of the 64^2 oval moves its outline by ~0.1 px a degree:
        # measured errors up to 0.61 deg over two runs of this fit.
        assert abs(got[0] - planted[0]) < 1.0
        np.testing.assert_allclose(got[1:], planted[1:], atol=0.3)
        lo, hi = entry["ci95"]["yaw_deg"]
        assert lo < got[0] < hi
    st = fit.report.stats["mass"]
    print("rate: joint", fit.report.values["rate"] / RATE - 1, "masks alone", st["masks_alone_values"]["rate"] / RATE - 1,
          fit.report.ci95)
    assert abs(st["masks_alone_values"]["rate"] / RATE - 1) < 0.03
    assert abs(fit.report.values["rate"] / RATE - 1) < 0.03
    assert st["fitted"] and st["n_readings"] == 3 and st["sigma_from"] == "the curve's uncertainty column"
    assert st["silhouette_noise"] > 0 and st["masks_variance_inflation"] >= 1.0
    assert fitting.curves.fit_json(fit.report)["stats"]["poses"]["times"][0]["time_s"] == 10 * DAY
    assert [e["time_days"] for e in fit.report.stats["poses"]["times"]] == [10.0, 20.0]


def test_bad_registration_arguments(case):
    model, cams, obs, _ = case
    with pytest.raises(WitherInputError, match="distinct finite times"):
        fitting.Registration((DAY, DAY))
    with pytest.raises(WitherInputError, match="yaw_deg, x_mm, y_mm, z_mm"):
        fitting.Registration((DAY,), ((1.0, 2.0),))
    with pytest.raises(WitherInputError, match="has no observation"):
        fitting.fit_silhouettes(model, _params(model), cams, obs, ("rate",),
                                nuisances=fitting.NuisanceOptions(registration=fitting.Registration((3 * DAY,))))
    with pytest.raises(WitherInputError, match="mass must be a fitting.CurveTarget of mass"):
        fitting.fit_silhouettes(model, _params(model), cams, obs, ("rate",), mass=np.ones(3))
    with pytest.raises(WitherInputError, match="two"):
        fitting.initial_registration(cams, [o for o in obs if o.camera == "view0" or o.time_s == 0.0])
