"""Film-on-substrate buckling: the predictions a skin shell is checked against, and its foundation.

A stiff skin (thickness h, plane-strain modulus Ē_s = E_s/(1-ν_s²)) bonded to a
thick soft flesh (Ē_f) wrinkles when its compressive mismatch strain passes
ε_c (Chen & Hutchinson, J. Appl. Mech. 71:597, 2004; Cerda & Mahadevan,
PRL 90:074302, 2003). Per unit amplitude the flesh half-space pushes back on a
surface wave of wavenumber k with the stress S(k) = Ē_f k / 2, and the film's
compressive force per width at which that wave is neutral is

    N(k) = B k² + S(k) / k²,          B = Ē_s h³ / 12.

Its minimum is at k₀³ = Ē_f / (4B) with N_c = 3 B k₀², which gives

    λ = 2π/k₀ = 2π h (Ē_s / (3 Ē_f))^(1/3),   ε_c = N_c/(Ē_s h) = ¼ (3 Ē_f / Ē_s)^(2/3),

and, above onset, A = h √(ε/ε_c - 1) from the membrane's second-order strain
(ε - ε_c = k₀² A² / 4).

The foundation (why Pasternak). A half-space is non-local; the shell needs a
local foundation. A Winkler bed of springs K alone has S = K: matched to λ
(K = B k₀⁴) it gives N_c = 2 B k₀², 2/3 of the half-space's. A Pasternak bed
(springs K plus a shear layer G, S(k) = K + G k²) has N(k) = B k² + G + K/k²,
minimal at k⁴ = K/B with N_c = 2 B k² + G. Choosing

    K = B k₀⁴ = Ē_f k₀ / 4,      G = B k₀² = Ē_f / (4 k₀)

puts the minimum at k₀ with N_c = 3 B k₀²: the bed is the half-space's
tangent at k₀ (S and dS/dk both equal Ē_f k/2's there), so λ, ε_c and the
amplitude law of the half-space all hold. Away from k₀ the two differ
(the bed is stiffer at much shorter and much longer waves), which matters only
for patterns far from the selected wavelength.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from jaxtyping import ArrayLike


def plane_strain_modulus(modulus: float | ArrayLike, poisson: float) -> float | ArrayLike:
    """Ē = E / (1 - ν²), Pa."""
    return modulus / (1.0 - poisson * poisson)


@dataclass(frozen=True)
class BucklingTheory:
    """The classical predictions for a skin of thickness h on a flesh half-space.

    Attributes:
        thickness_m: h.
        skin_modulus_pa, skin_poisson: E_s, ν_s.
        flesh_modulus_pa, flesh_poisson: E_f (a number, or an array: the predictions then per element), ν_f.
    """

    thickness_m: float
    skin_modulus_pa: float
    skin_poisson: float
    flesh_modulus_pa: float | ArrayLike  # an array gives every prediction per element (per skin vertex)
    flesh_poisson: float

    @property
    def skin_bar(self) -> float:
        """Ē_s, Pa."""
        return plane_strain_modulus(self.skin_modulus_pa, self.skin_poisson)

    @property
    def flesh_bar(self) -> float | ArrayLike:
        """Ē_f, Pa."""
        return plane_strain_modulus(self.flesh_modulus_pa, self.flesh_poisson)

    @property
    def bending_stiffness(self) -> float:
        """B = Ē_s h³ / 12, N m."""
        return self.skin_bar * self.thickness_m**3 / 12.0

    @property
    def wavenumber(self) -> float | ArrayLike:
        """k₀ = (Ē_f / (4 B))^(1/3), 1/m."""
        return (self.flesh_bar / (4.0 * self.bending_stiffness)) ** (1.0 / 3.0)

    @property
    def wavelength_m(self) -> float | ArrayLike:
        """λ = 2π h (Ē_s / (3 Ē_f))^(1/3), m."""
        return 2.0 * math.pi * self.thickness_m * (self.skin_bar / (3.0 * self.flesh_bar)) ** (1.0 / 3.0)

    @property
    def onset_strain(self) -> float | ArrayLike:
        """ε_c = ¼ (3 Ē_f / Ē_s)^(2/3)."""
        return 0.25 * (3.0 * self.flesh_bar / self.skin_bar) ** (2.0 / 3.0)

    def amplitude_m(self, strain: float) -> float:
        """A = h √(ε/ε_c - 1) above onset, 0 below, m."""
        return self.thickness_m * math.sqrt(max(strain / self.onset_strain - 1.0, 0.0))

    @property
    def winkler_stiffness(self) -> float | ArrayLike:
        """K = B k₀⁴ = Ē_f k₀ / 4, Pa/m (springs per unit area)."""
        return self.bending_stiffness * self.wavenumber**4

    @property
    def pasternak_shear(self) -> float | ArrayLike:
        """G = B k₀² = Ē_f / (4 k₀), N/m (shear layer per unit width)."""
        return self.bending_stiffness * self.wavenumber**2

    def sphere_wavelength_m(self, radius_m: float) -> float:
        """Shallow-shell estimate of the onset wavelength on a sphere of radius R.

        Curvature couples normal deflection to membrane stretch and adds
        ~Ē_s h / R² to the foundation's stiffness per unit area, so the
        selected k satisfies B k⁴ = K + Ē_s h / R² (Pasternak bed):
        k⁴ = k₀⁴ (1 + 12 / (h² k₀⁴ R²)).
        """
        k4 = self.wavenumber**4 * (1.0 + 12.0 / (self.thickness_m**2 * self.wavenumber**4 * radius_m**2))
        return 2.0 * math.pi / k4**0.25
