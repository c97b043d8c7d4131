"""The skin shell on a flat periodic strip against film-on-substrate buckling theory.

Chen & Hutchinson (2004), Cerda & Mahadevan (2003): onset wavelength
λ = 2πh (Ē_s/3Ē_f)^(1/3), onset strain ε_c = ¼ (3Ē_f/Ē_s)^(2/3), amplitude
A = h √(ε/ε_c − 1). Each energy term is first checked against its continuum
value, then the assembled shell's onset (from its Hessian) and post-buckling
amplitude (from its relaxed minimiser) against the formulas.
"""

import jax.numpy as jnp
import numpy as np
import pytest

from wither_jax.shell._energy import ShellMaterial, bending_energy, foundation_energy, membrane_energy
from wither_jax.shell._flat import discrete_onset, flat_strip
from wither_jax.shell._relax import relax

# Two skins: E_s/E_f = 1000 (λ ≈ 42 h) and a grape-like one (h 150 µm, 20 MPa on 0.1 MPa).
FILM = ShellMaterial(1e-4, 10e6, 0.3, 10e3, 0.45)
GRAPE = ShellMaterial(150e-6, 20e6, 0.3, 0.1e6, 0.49)


def _wave(strip, k_vec, amplitude):
    phase = strip.vertices[:, 0] * k_vec[0] + strip.vertices[:, 1] * k_vec[1]
    w = amplitude * np.sin(phase)
    return jnp.asarray(np.stack([0 * w, 0 * w, w], 1))


@pytest.mark.parametrize("kx, ky", [(1, 0), (0, 1), (1, 1), (2, 1)])
def test_bending_of_a_wave_is_half_b_kappa_squared(kx, ky):
    strip = flat_strip(1.0, 64, 56)
    length, width = strip.periods[0, 0], strip.periods[1, 1]
    k = np.array([2 * np.pi * kx / length, 2 * np.pi * ky / width])
    a = 1e-4
    e = float(bending_energy(strip.rest, strip.foundation(0.0, FILM), FILM, _wave(strip, k, a)))
    continuum = 0.5 * FILM.theory.bending_stiffness * a**2 * np.linalg.norm(k) ** 4 * length * width / 2
    assert e == pytest.approx(continuum, rel=0.015)


def test_foundation_pushes_back_like_the_half_space_at_the_wrinkle_wavenumber():
    th = FILM.theory
    strip = flat_strip(th.wavelength_m, 64, 8)
    length, width = strip.periods[0, 0], strip.periods[1, 1]
    k = 2 * np.pi / length
    a = 1e-3 * FILM.thickness
    e = float(foundation_energy(strip.rest, strip.foundation(0.0, FILM), FILM, _wave(strip, (k, 0.0), a)))
    half_space = 0.5 * (th.flesh_bar * k / 2) * a**2 * length * width / 2
    assert e == pytest.approx(half_space, rel=5e-3)


def test_membrane_under_uniaxial_plane_strain_is_the_films():
    th = FILM.theory
    strip = flat_strip(1.0, 16, 8)
    eps = 0.01
    d = jnp.zeros((len(strip.vertices), 3))
    e = float(membrane_energy(strip.rest, strip.foundation(eps, FILM), FILM, d, jnp.ones(len(strip.mesh.faces))))
    green = 0.5 * ((1 - eps) ** 2 - 1)
    assert e == pytest.approx(0.5 * th.skin_bar * FILM.thickness * green**2 * strip.periods[0, 0] * strip.periods[1, 1], rel=1e-10)


# The grape preset (~18 s) in make validate; the film in make test.
@pytest.mark.parametrize("material", [FILM, pytest.param(GRAPE, marks=pytest.mark.slow)], ids=["film", "grape"])
def test_onset_wavelength_and_strain_converge_to_theory(material):
    th = material.theory
    errors = []
    for per_wavelength in (8, 16):
        lam, ec = discrete_onset(material, per_wavelength)
        errors.append((lam / th.wavelength_m - 1, ec / th.onset_strain - 1))
    print("\n(per wavelength, λ error, ε_c error):", [(n, f"{a:+.4f}", f"{b:+.4f}") for n, (a, b) in zip((8, 16), errors)])
    for lam_err, ec_err in errors:
        assert abs(lam_err) < 0.10 and abs(ec_err) < 0.10
    # Refinement moves the onset strain towards theory (measured: FILM +2.0 % -> +0.9 % -> +0.6 % at 32).
    assert abs(errors[1][1]) < abs(errors[0][1])


@pytest.mark.parametrize("ratio", [0.9, 1.25, 1.5, 2.0])
def test_amplitude_above_onset_follows_the_square_root_law(ratio):
    th = FILM.theory
    strip = flat_strip(th.wavelength_m, 24, 4)
    rng = np.random.default_rng(0)
    d0 = jnp.asarray(rng.normal(size=(len(strip.vertices), 3)) * 1e-3 * FILM.thickness)
    d, info = relax(strip.rest, strip.foundation(ratio * th.onset_strain, FILM), FILM, d0, jnp.ones(len(strip.mesh.faces)))
    assert bool(info.converged) and float(info.energy) <= float(info.energy_start)
    z = np.asarray(d[:, 2])
    amplitude = 0.5 * (z.max() - z.min())
    expected = th.amplitude_m(ratio * th.onset_strain)
    if ratio < 1:
        assert amplitude < 1e-3 * FILM.thickness  # stays flat below onset
    else:
        assert amplitude == pytest.approx(expected, rel=0.20)
        assert abs(amplitude / expected - 1) < 0.05  # measured: within 3 % at 24 vertices a wave


@pytest.mark.slow  # make validate (~13 s); the onset and the amplitude above it stay in make test
def test_wavelength_is_selected_from_noise_on_a_long_strip():
    th = FILM.theory
    waves = 10.5  # not a whole number of predicted waves: the strip does not dictate λ
    strip = flat_strip(waves * th.wavelength_m, int(waves * 12), 4)
    rng = np.random.default_rng(1)
    d0 = jnp.asarray(rng.normal(size=(len(strip.vertices), 3)) * 1e-2 * FILM.thickness)
    d, info = relax(strip.rest, strip.foundation(1.5 * th.onset_strain, FILM), FILM, d0, jnp.ones(len(strip.mesh.faces)),
                    max_steps=20000)
    assert bool(info.converged)
    z = np.asarray(d[:, 2]).reshape(4, -1)
    spectrum = np.abs(np.fft.rfft(z - z.mean(), axis=1)).mean(0)
    n = int(np.argmax(spectrum))
    # Whole waves only fit as 10 or 11 (λ ±5 %); the pattern must pick one of them.
    assert abs(waves / n - 1) < 0.10
