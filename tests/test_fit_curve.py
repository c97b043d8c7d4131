"""Curve fits against targets made on a finer, differently tetrahedralised mesh.

Truth: ``sphere_r35mm_5k`` (4.5k tets, dt = 1 h; data_synthetic/make_targets.py);
fitted on ``sphere_r35mm_1k`` (1k tets) with dt = 1 day (60 steps), float64.
"""

import json
from pathlib import Path

import jax.numpy as jnp
import numpy as np
import pytest
import wither_jax as wj

import fitting

ROOT = Path(__file__).resolve().parents[1]
TARGETS = ROOT / "data_synthetic" / "targets"
COARSE = ROOT / "data_synthetic" / "meshes" / "sphere_r35mm_1k.node"
TRUTH = json.loads((TARGETS / "truth.json").read_text())["targets"]

# Noise draws for the coverage test: fixed here, before any fit is run, never re-drawn.
NOISE_SEEDS = tuple(range(1000, 1020))
NOISE = 0.01  # Gaussian, sigma = 1 % of each value


@pytest.fixture(scope="module")
def coarse():
    return wj.load_model(COARSE), wj.load_fruit("apple")


def physical_params(model, fruit, **kw):
    t = TRUTH["sphere_mass_physical"]
    return wj.make_params(model, fruit, dt=86400.0, temperature=t["temperature"], rh=t["rh"], dtype="float64", **kw)


def test_ks_from_noiseless_mass_curve_within_1_percent(coarse):
    model, fruit = coarse
    target = fitting.load_curve(TARGETS / "sphere_mass_physical.csv")
    assert target.quantity == "mass_kg" and target.n == 31
    rep = fitting.fit_curve(model, physical_params(model, fruit), target, "ks")
    ks_true = TRUTH["sphere_mass_physical"]["ks"]
    assert rep.converged, rep.stats["result"]
    assert abs(rep.values["ks"] / ks_true - 1) < 0.01, rep.values
    assert rep.identifiable and not rep.warnings
    # The mesh is not the fruit: the size ratio is a fitted nuisance, a few per cent off 1.
    assert 0.9 < rep.stats["scale"] < 1.1


@pytest.mark.slow  # make validate: 20 fits (~30 s); the noiseless fit stays in make test
def test_ks_at_1_percent_noise_error_and_coverage(coarse):
    model, fruit = coarse
    base = fitting.load_curve(TARGETS / "sphere_mass_physical.csv")
    ks_true = TRUTH["sphere_mass_physical"]["ks"]
    params = physical_params(model, fruit)
    errors, covered, converged = [], 0, 0
    for seed in NOISE_SEEDS:
        rng = np.random.default_rng(seed)
        sigma = NOISE * base.values
        y = base.values + sigma * rng.standard_normal(base.n)
        target = fitting.curve_target(base.times_s, y, "mass_kg", sigma)
        rep = fitting.fit_curve(model, params, target, "ks")
        converged += rep.converged
        errors.append(rep.values["ks"] / ks_true - 1)
        lo, hi = rep.ci95["ks"]
        covered += lo <= ks_true <= hi
    errors = np.abs(errors)
    print(f"median |error| {100 * np.median(errors):.2f} %, max {100 * errors.max():.2f} %, 95 % CI covers truth in {covered}/{len(NOISE_SEEDS)}")
    assert converged == len(NOISE_SEEDS)
    assert np.median(errors) < 0.03
    assert covered >= 16


def test_rate_and_diffusivity_from_volume_curve_constant_mode(coarse):
    """k and D are both identifiable from a volume curve in constant mode.

    The thesis's constant mode removes a fraction k*dt of each skin tet's water
    per face and step, so its k is tied to the mesh's skin layer and to dt (see
    the report); identifiability is checked on the fitted mesh and dt, with
    noise: truth k = 2e-6 1/s, D = 2e-10 m^2/s, start k = 1e-6, D = 5e-10.
    """
    model, fruit = coarse
    kw = dict(mode="constant", dt=43200.0, dtype="float64")
    truth = wj.make_params(model, fruit, rate=2e-6, diffusivity=2e-10, **kw)
    times = np.array([0, 1, 2, 3.5, 5, 7, 9, 12, 15, 19, 24, 30]) * 86400.0
    v = np.asarray(fitting.curves.simulate_curve(model, truth, times, "volume_m3"))
    sigma = 0.002 * v
    y = v + sigma * np.random.default_rng(7).standard_normal(v.shape)
    target = fitting.curve_target(times, y, "volume_m3", sigma)
    rep = fitting.fit_curve(model, wj.make_params(model, fruit, rate=1e-6, diffusivity=5e-10, **kw), target, "rate,diffusivity")
    print(rep.values, rep.ci95, rep.stats["num_steps"], rep.condition_number)
    assert rep.converged and rep.identifiable, rep.warnings
    assert abs(rep.values["rate"] / 2e-6 - 1) < 0.05
    assert abs(rep.values["diffusivity"] / 2e-10 - 1) < 0.10
    for name, true in (("rate", 2e-6), ("diffusivity", 2e-10)):
        lo, hi = rep.ci95[name]
        assert lo <= true <= hi, (name, lo, hi)
    assert abs(rep.correlation[0, 1]) < 1


@pytest.mark.slow  # make validate (~25 s); the loss-multiplier field's gradients stay in make test (test_gradients.py)
def test_loss_field_by_bfgs_with_smoothness(coarse):
    """The loss-multiplier field by BFGS: a mass curve sees only the area-weighted mean
    multiplier; the smoothness regulariser picks the uniform field, Ks_true/Ks."""
    model, fruit = coarse
    target = fitting.load_curve(TARGETS / "sphere_mass_physical.csv")
    patches = fitting.make_patches(model, 16, seed=0)
    rep = fitting.fit_curve(model, physical_params(model, fruit), target, "loss_multiplier", patches=patches,
                             solver=fitting.SolverOptions(max_steps=200))
    assert rep.stats["solver"] == "bfgs" and rep.converged, rep.stats["result"]
    lf = np.asarray(rep.values["loss_multiplier"])
    assert lf.shape == (16,) and np.ptp(lf) < 1e-3 * lf.mean()
    mean = float((lf * patches.area).sum() / patches.area.sum())
    assert abs(mean / (TRUTH["sphere_mass_physical"]["ks"] / fruit.ks) - 1) < 0.01


def test_projected_scale_is_the_least_squares_ratio_of_numpy_or_jax_inputs():
    """The report calls it on NumPy predictions (the slow photo fit met this through the type checker)."""
    from fitting.curves._objective import projected_scale

    p, w = np.array([1.0, 2.0, 4.0]), np.array([1.0, 0.5, 2.0])
    y = 1.7 * p + np.array([0.01, -0.02, 0.005])
    a_ref = np.sum(w**2 * y * p) / np.sum(w**2 * p**2)
    for args in ((p, y, w), (jnp.asarray(p), jnp.asarray(y), jnp.asarray(w))):
        assert float(projected_scale(*args)) == pytest.approx(a_ref, rel=1e-6)


@pytest.mark.parametrize("make, message", [
    (lambda: fitting.curves.CurveOptions(save_every=0), "save_every must be a positive integer, got 0"),
    (lambda: fitting.curves.CurveOptions(smoothness=-1.0), "smoothness must be a number >= 0, got -1.0"),
    (lambda: fitting.curves.CurveOptions(smoothness=float("nan")), "smoothness must be a number >= 0, got nan"),
])
def test_curve_options_are_checked_when_made(make, message):
    with pytest.raises(wj.WitherInputError) as e:
        make()
    assert str(e.value) == message


def test_options_of_another_kind_are_refused_in_words_without_the_type_checker():
    """Here beartype refuses them by the annotations (tests/conftest.py); a user's process has no such
    hook, and gets the options' own one-line errors."""
    import subprocess
    import sys

    code = f"""
import wither_jax as wj, fitting
model, fruit = wj.load_model({str(COARSE)!r}), wj.load_fruit("apple")
target = fitting.load_curve({str(TARGETS / "sphere_mass_physical.csv")!r})
params = wj.make_params(model, fruit, dt=86400.0)
for make in (lambda: fitting.fit_curve(model, params, target, "ks", solver={{"max_steps": 3}}),
             lambda: fitting.fit_curve(model, params, target, "ks", curve=fitting.SolverOptions()),
             lambda: fitting.curves.CurveOptions(save_every=2.0), lambda: fitting.curves.CurveOptions(fit_scale="no")):
    try:
        make()
    except wj.WitherInputError as e:
        print(e)
"""
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT)  # this checkout
    assert r.returncode == 0, r.stderr
    assert r.stdout.splitlines() == ["solver must be a fitting SolverOptions, got dict",
                                     "curve must be a fitting CurveOptions, got SolverOptions",
                                     "save_every must be a positive integer, got 2.0", "fit_scale must be True or False, got 'no'"]
