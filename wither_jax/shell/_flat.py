"""A flat, periodic skin strip on flesh: where the shell meets film-on-substrate theory.

The strip is periodic along x (length L) and y (a few rows: plane strain),
its skin keeps its rest size while the flesh under it is compressed along x
by a mismatch strain ε: the anchors sit at ``(1 - ε) x``. The flat state
``d = 0`` is an equilibrium for every ε; it loses stability where the
Hessian's lowest eigenvalue crosses zero, which gives ε_c(L); the minimum
over L gives the discrete model's onset wavelength and strain.
"""

from __future__ import annotations

from dataclasses import dataclass

import jax
import jax.numpy as jnp
import numpy as np
from scipy.optimize import brentq, minimize_scalar

from ._energy import ShellMaterial, ShellRest, make_foundation, shell_energy
from ._mesh import ShellMesh, periodic_patch


@dataclass(frozen=True)
class FlatStrip:
    """A periodic strip: mesh, rest vertices and periods (see `flat_strip`)."""

    mesh: ShellMesh
    vertices: np.ndarray
    periods: np.ndarray
    rest: ShellRest

    def foundation(self, strain: float, material: ShellMaterial, flesh_modulus=None):
        """The `Foundation` of ``material``'s flesh compressed by ``strain`` along x (``flesh_modulus``: (V,) per vertex)."""
        squeeze = np.array([1.0 - strain, 1.0, 1.0])
        return make_foundation(self.rest, self.vertices * squeeze, self.periods * squeeze, material=material,
                               flesh_modulus=flesh_modulus)


def flat_strip(length: float, nx: int, ny: int = 4, dtype="float64") -> FlatStrip:
    """An equilateral periodic strip of ``nx`` vertices along ``length`` and ``ny`` rows."""
    width = ny * (np.sqrt(3.0) / 2.0) * length / nx
    verts, mesh = periodic_patch(length, width, nx, ny)
    periods = np.array([[length, 0.0, 0.0], [0.0, width, 0.0]])
    return FlatStrip(mesh, verts, periods, ShellRest.build(mesh, verts, periods, dtype=dtype))


def _lowest_eigenvalue(strip: FlatStrip, material: ShellMaterial, strain: float, hess) -> float:
    foundation = strip.foundation(strain, material)
    v = strip.vertices.shape[0]
    h = np.asarray(hess(strip.rest, foundation, jnp.zeros((v, 3), strip.rest.area.dtype)))
    h = h.reshape(3 * v, 3 * v)
    return float(np.linalg.eigvalsh(0.5 * (h + h.T))[0]) / float(np.mean(np.abs(np.diag(h))))


def onset_strain_of_strip(material: ShellMaterial, length: float, nx: int, ny: int = 4, hess=None) -> float:
    """The mismatch strain at which a flat strip of ``length`` first buckles (Hessian's zero crossing)."""
    strip = flat_strip(length, nx, ny)
    f = len(strip.mesh.faces)
    if hess is None:
        hess = _strip_hessian(material, f)
    ec = material.theory.onset_strain
    return brentq(lambda e: _lowest_eigenvalue(strip, material, e, hess), 0.2 * ec, 5.0 * ec, xtol=1e-6 * ec)


def _strip_hessian(material: ShellMaterial, n_faces: int):
    ones = jnp.ones(n_faces)
    return jax.jit(jax.hessian(lambda rest, fd, d: shell_energy(rest, fd, material, d, ones), argnums=2))


def discrete_onset(material: ShellMaterial, per_wavelength: int, ny: int = 4) -> tuple[float, float]:
    """The discrete shell's onset wavelength and strain on a flat strip.

    Minimises the strip's onset strain over its length (one wave per strip,
    ``per_wavelength`` vertices along the predicted wavelength).

    Returns:
        ``(wavelength_m, onset_strain)``.
    """
    lam = material.theory.wavelength_m
    hess = _strip_hessian(material, 2 * per_wavelength * ny)
    res = minimize_scalar(lambda r: onset_strain_of_strip(material, r * lam, per_wavelength, ny, hess),
                          bounds=(0.6, 1.6), method="bounded", options={"xatol": 1e-4})
    return float(res.x * lam), float(res.fun)
