"""Synthetic fit targets, honestly made (seeded; no downloads).

    python data_synthetic/make_targets.py            # data_synthetic/targets/*.csv + truth.json

Every curve comes from a ground-truth run on a FINER and differently
tetrahedralised mesh than the one the tests, notebook and benchmark fit, and
with a finer time step (1 h), so that no fit is an inverse crime:

| target | truth mesh | fitted on |
|---|---|---|
| ``sphere_mass_physical*.csv`` | ``sphere_r35mm_5k`` (4.5k tets) | ``sphere_r35mm_1k`` (1k tets) |
| ``sphere_volume_constant*.csv`` | ``sphere_r35mm_5k`` | ``sphere_r35mm_1k`` |
| ``apple_volume_constant*.csv`` | apple surface re-tetrahedralised, ~15k tets | embedded apple (5k tets) |

Times are irregular (sorted seeded uniform draws, plus day 0). Noise is
Gaussian with a standard deviation of 1 % of each value (`NOISE`), seeded, and
written as the ``sigma`` column of the ``*_noisy.csv`` files; the noiseless
curves are kept beside them (tests draw their own noise from fixed seeds).
``truth.json`` records the true parameters, the meshes and the seeds.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent

import jax  # noqa: E402

jax.config.update("jax_enable_x64", True)  # an application script may choose the precision

import wither_jax as wj  # noqa: E402
from fitting.curves import curve_target, simulate_curve, write_curve  # noqa: E402

OUT = HERE / "targets"
SEED = 20240612
NOISE = 0.01
TRUTH_DT = 3600.0

SPHERE_FINE = HERE / "meshes" / "sphere_r35mm_5k.node"
SPHERE_COARSE = HERE / "meshes" / "sphere_r35mm_1k.node"

# Drying conditions of the physical-mode target: warm, dry air (~25 % mass loss in 60 days).
PHYSICAL = dict(mode="physical", ks=20.0, temperature=30.0, rh=0.3, diffusivity=5e-10)
CONSTANT = dict(mode="constant", rate=2e-6, diffusivity=2e-10, shrinkage=1.0)


def irregular_times(rng, days: float, n: int) -> np.ndarray:
    """Day 0 plus ``n - 1`` sorted distinct uniform draws in (0, days], in seconds (rounded to 0.01 day)."""
    while True:
        t = np.round(np.sort(rng.uniform(0.0, days, n - 1)), 2)
        t[-1] = days
        if np.all(np.diff(t) > 0) and t[0] > 0:
            return np.concatenate([[0.0], t]) * 86400.0


def fine_apple(n_target: int = 15000):
    """The apple surface tetrahedralised anew at ~``n_target`` tets (cached beside the surface)."""
    surface = wj.fruit_files("apple").surface
    embedded = wj.load_model(wj.default_apple_path())
    vol = float(embedded.rest_volume.sum())
    edge = float(np.cbrt(6 * np.sqrt(2) * vol / n_target))
    # Cached under build/ (git-ignored), not beside the shipped surface.
    return wj.load_model(surface, edge_length=edge, cache_dir=ROOT / "build" / "wither-cache")


def truth_curve(model, fruit, quantity, times, **kw):
    params = wj.make_params(model, fruit, dt=TRUTH_DT, dtype="float64", **kw)
    return np.asarray(simulate_curve(model, params, times, quantity))


def noisy(rng, values: np.ndarray, level: float = NOISE) -> tuple[np.ndarray, np.ndarray]:
    """Values plus Gaussian noise of ``level`` times each value; returns (noisy, sigma)."""
    sigma = level * np.abs(values)
    return values + sigma * rng.standard_normal(values.shape), sigma


def write_pair(name, times, values, quantity, column, rng, comment):
    write_curve(OUT / f"{name}.csv", curve_target(times, values, quantity, value_column=column), comment=comment + "; noiseless")
    y, s = noisy(rng, values)
    write_curve(OUT / f"{name}_noisy.csv", curve_target(times, y, quantity, s, value_column=column),
                comment=comment + f"; Gaussian noise sigma = {NOISE:g} x value")


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--no-apple", action="store_true", help="skip the apple target (needs fTetWild, ~1 min)")
    args = ap.parse_args(argv)
    OUT.mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng(SEED)
    fruit = wj.load_fruit("apple")
    fine = wj.load_model(SPHERE_FINE)
    truth = {"seed": SEED, "noise_relative_sigma": NOISE, "truth_dt_s": TRUTH_DT, "fruit": "apple", "targets": {}}

    t = irregular_times(rng, 60.0, 31)
    m = truth_curve(fine, fruit, "mass_kg", t, **PHYSICAL)
    write_pair("sphere_mass_physical", t, m, "mass_kg", "mass_g", rng, f"truth: {SPHERE_FINE.name} ({fine.n_tets} tets), {PHYSICAL}")
    truth["targets"]["sphere_mass_physical"] = {"mesh": SPHERE_FINE.name, "tets": fine.n_tets, "fit_on": SPHERE_COARSE.name, **PHYSICAL}

    t = irregular_times(rng, 30.0, 21)
    v = truth_curve(fine, fruit, "volume_m3", t, **CONSTANT)
    write_pair("sphere_volume_constant", t, v, "volume_m3", "volume_ml", rng, f"truth: {SPHERE_FINE.name} ({fine.n_tets} tets), {CONSTANT}")
    truth["targets"]["sphere_volume_constant"] = {"mesh": SPHERE_FINE.name, "tets": fine.n_tets, "fit_on": SPHERE_COARSE.name, **CONSTANT}

    if not args.no_apple:
        apple = fine_apple()
        t = irregular_times(rng, 30.0, 16)
        v = truth_curve(apple, fruit, "volume_m3", t, **CONSTANT)
        write_pair("apple_volume_constant", t, v, "volume_m3", "volume_ml", rng, f"truth: apple surface re-tetrahedralised ({apple.n_tets} tets), {CONSTANT}")
        truth["targets"]["apple_volume_constant"] = {"mesh": "fruits/apple/surface.obj (fTetWild, fine)", "tets": apple.n_tets,
                                                     "fit_on": "embedded apple", **CONSTANT}
    (OUT / "truth.json").write_text(json.dumps(truth, indent=2) + "\n")
    for p in sorted(OUT.glob("*.csv")):
        print("wrote", p.relative_to(ROOT))


if __name__ == "__main__":
    main()
