"""Turns of a near-symmetric fruit are reported as not identified (issue 29).

The pear is a surface of revolution: it looks the same turned, up to its mesh's facets. As in
photos, the model is not the truth: the truth is the fine committed pear (32 x 44 surface,
6 mm tets), the model the coarse one (12 x 16, 12 mm: 16 facets around, which a turn moves);
both as they are (near-symmetric) and stretched 1.3x along x (an oval: a turn is seen).
``constant`` mode, 3 cameras at 96^2 on days 0, 10, 20; the truth turned and moved by planted
poses on days 10 and 20; the rate and the poses fitted from the masks alone
(`fitting.initial_registration`: turns start at 0). A turn is reported as identified when a
5 deg turn moves the model's outline on average by at least the outline's model error (the
RMS px by which each time's silhouettes stand dilated against their masks) and its interval
(with that error) is within +-5 deg. Run with ``-s`` to see the measured values.

Measured: the oval's turns +8.12 and -4.54 deg (planted +8, -5), intervals [4.08, 12.16] and
[-7.66, -1.42] (model error 2.0 and 1.6 deg: the outline error is 0.13 px, the coarse mesh's);
a 5 deg turn moves its outline 0.23-0.27 px. The symmetric pear's turns -0.46 and -2.24 deg
(planted +8, -5): a 5 deg turn moves its outline 0.104-0.108 px, under its outline error
0.114 px, so both are reported as not identified (a narrow margin: the coarse mesh's 16 facets
are what a turn moves). That fit does not converge in 50 steps, and its rate is far off
(x0.009): poses of a symmetric model are not what this test settles (see the report).
"""

import jax.numpy as jnp
import numpy as np
import pytest

import fitting
import wither_jax as wj
from data_synthetic import make_silhouette_targets as mst

DAY = 86400.0
DT = 5 * DAY
TIMES = [0.0, 10 * DAY, 20 * DAY]
RATE = 1e-6
SIZE = 96
PLANTED = {10 * DAY: (8.0, 3.0, -2.0, -1.0), 20 * DAY: (-5.0, -2.0, 4.0, -1.5)}


def _params(model, rate=RATE):
    return mst.constant_rate_params(model, rate, DT)


def _stretched(model, stretch, lobes=0.0):
    """``model`` stretched along x; with ``lobes``, its radius about the axis times 1 + lobes cos(4 phi) first
    (four-fold: the same turned by 90 deg, facets included where the mesh has 4k of them around)."""
    x = np.asarray(model.rest_nodes, np.float64).copy()
    if lobes:
        c = x[:, :2].mean(axis=0)
        phi = np.arctan2(x[:, 1] - c[1], x[:, 0] - c[0])
        x[:, :2] = c + (x[:, :2] - c) * (1.0 + lobes * np.cos(4 * phi))[:, None]
    return wj.Model.from_arrays(x * [stretch, 1.0, 1.0], np.asarray(model.tets))


def _fit(pear, stretch, lobes=0.0):
    fine, model = _stretched(mst.truth_model(), stretch, lobes), _stretched(pear, stretch, lobes)
    p = _params(fine)
    _, curve = wj.rollout(fine, p, wj.init_state(fine, p), int(round(TIMES[-1] / DT)), 1, save_fields=True)
    cams = {c.name: c for c in mst.cameras(SIZE, 3)}
    frame = fitting.Registration((), pivot=tuple(np.asarray(model.rest_nodes).mean(axis=0))).frame(np.asarray(model.rest_nodes))
    faces = np.asarray(fine.boundary_faces)
    obs = []
    for t in TIMES:
        pos = np.asarray(curve.positions[int(round(t / DT))])
        if t in PLANTED:
            pos = np.asarray(fitting.silhouettes.apply_pose(jnp.asarray(pos), jnp.asarray(PLANTED[t]), frame))
        for name, cam in cams.items():
            obs.append(fitting.Observation(t, name, np.asarray(fitting.silhouettes.hard_silhouette(pos, faces, cam)), ""))
    fit = fitting.fit_silhouettes(model, _params(model, 1.5 * RATE), cams, obs, ("rate",),
                                  nuisances=fitting.NuisanceOptions(image_offset=False,
                                                                    registration=fitting.initial_registration(cams, obs)))
    entries = {e["time_s"]: e for e in fit.report.stats["poses"]["times"]}
    for t, planted in PLANTED.items():
        e = entries[t]
        print(f"stretch {stretch} day {t / DAY:g}: turn {e['yaw_deg']:+.2f} (planted {planted[0]:+.1f}), ci95 "
              f"{np.round(e['ci95']['yaw_deg'], 2)}, model error {e['turn_model_error_deg']:.3g} deg, a {5:g} deg turn moves "
              f"{e['turn_outline_move_px']:.3f} px, best rival {e['turn_rival_offset_deg']:+g} deg at "
              f"{e['turn_rival_misfit_ratio']:.3g}x the misfit, "
              f"identified {e['turn_identified']}; outline error {fit.report.stats['outline_error']['rms_px']:.4f} px; "
              f"{fit.report.stats['result']} in {fit.report.stats['num_steps']} steps; rate x{fit.report.values['rate'] / RATE:.4f}")
    return fit, entries


@pytest.fixture(scope="module")
def pear(tmp_path_factory):
    return mst.fit_model(tmp_path_factory.mktemp("pear"), 12, 16, 0.012)


@pytest.mark.slow  # make validate (~50 s: a fit); the four-lobed fruit's fit below stays in make test
def test_an_oval_fruits_turns_are_identified_and_covered(pear):
    fit, entries = _fit(pear, 1.3)
    assert fit.report.converged, fit.report.stats["result"]
    for t, planted in PLANTED.items():
        e = entries[t]
        lo, hi = e["ci95"]["yaw_deg"]
        assert e["turn_identified"] and hi - lo < 2 * 5.0
        assert lo < planted[0] < hi, (t, planted[0], lo, hi)
        assert e["turn_rival_misfit_ratio"] >= 2.0, e
    assert not any("turns not identified" in w for w in fit.report.warnings)


@pytest.mark.slow  # make validate (~40 s: a fit)
def test_a_symmetric_fruits_turns_are_not_identified(pear):
    fit, entries = _fit(pear, 1.0)
    for t, planted in PLANTED.items():
        e = entries[t]
        lo, hi = e["ci95"]["yaw_deg"]
        assert not e["turn_identified"] and hi - lo > 2 * 5.0
        assert lo < planted[0] < hi, (t, planted[0], lo, hi)
    assert any("turns not identified" in w for w in fit.report.warnings), fit.report.warnings


def test_a_turn_that_another_fits_as_well_is_not_identified(pear):
    """A four-lobed fruit: each turn is sharply seen (a 5 deg turn moves its outline far more than
    its model error, and the local interval is narrow), but the same fruit turned by 90 deg fits its
    photos as well, so no turn is identified (`fitting.silhouettes._intervals.turn_rivals`); the
    oval's best rival (within +-90 deg) misfits by far more (test above: identified)."""
    fit, entries = _fit(pear, 1.0, lobes=0.15)
    delta = fit.report.stats["outline_error"]["delta_px"]
    for t in PLANTED:
        e = entries[t]
        lo, hi = e["ci95_statistical_yaw_deg"]
        assert e["turn_outline_move_px"] >= delta and hi - lo <= 2 * 5.0, (e, delta)  # the local tests alone: seen
        assert abs(abs(e["turn_rival_offset_deg"]) - 90.0) <= 5.0 and e["turn_rival_misfit_ratio"] < 2.0, e
        assert not e["turn_identified"] and e["ci95"]["yaw_deg"][1] - e["ci95"]["yaw_deg"][0] >= 360.0, e
    assert any("turns not identified" in w for w in fit.report.warnings), fit.report.warnings
