"""What the skin shell is made of, how finely it is meshed and how it is solved: `ShellSettings`."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .._buckling import BucklingTheory
from .._errors import WitherInputError
from .._parameter_table import SKIN_PARAMETERS
from ._energy import ShellMaterial

# The refined skin's triangle budget: 4 bytes x ~300 floats per face of solver state and
# its L-BFGS history keep 400k faces under ~1 GB; past it a row's solve takes minutes.
MAX_FACES = 400_000
# The coarsest skin mesh the shell makes: an icosphere of one subdivision (`refine_skin_mesh`).
MIN_FACES = 80


def check_max_faces(n, name: str = "max faces"):
    """Refuse a cap on the skin mesh's triangles outside MIN_FACES..MAX_FACES, naming it as ``name``."""
    if not (MIN_FACES <= n <= MAX_FACES):
        raise WitherInputError(f"{name} must lie in {MIN_FACES}..{MAX_FACES} (the coarsest skin mesh has {MIN_FACES} "
                               f"triangles), got {n!r}")


@dataclass(frozen=True)
class ShellSettings:
    """What the skin shell is made of and how finely it is meshed.

    Attributes:
        thickness_m: skin thickness h, m.
        skin_modulus_pa, skin_poisson: the skin's Young's modulus and Poisson ratio.
        flesh_modulus_pa, flesh_poisson: the flesh's (the foundation's).
        skin_shrinkage: fraction of the flesh's local surface shrink that the
            skin's rest size follows (0: the skin keeps its rest area).
        edge_m: target skin edge length, m; None: an eighth of the predicted
            wavelength, but no finer than ``MAX_FACES`` allows.
        seed: seed of the small perturbation that breaks the symmetry.
        max_faces: the cap on the refined skin's triangles.
        substep: largest mismatch-strain increment per relaxation, in units of
            the onset strain (rows that jump more are sub-stepped).
        max_steps: L-BFGS iteration cap per relaxation (``solver="lbfgs"``).
        turgor_pa, cell_bulk_modulus_pa, wall_modulus_pa: the flesh's turgor
            model (`wither_jax._turgor`): its modulus falls from
            ``flesh_modulus_pa`` at full water to ``wall_modulus_pa`` past the
            turgor-loss point; None (all three): a constant ``flesh_modulus_pa``.
        solver: "newton" (`newton_relax`, default) or "lbfgs" (`relax_until_stationary`).
        contact: keep the skin from passing through itself (`SkinContact`; Newton only).
    """

    thickness_m: float
    skin_modulus_pa: float
    skin_poisson: float
    flesh_modulus_pa: float
    flesh_poisson: float
    skin_shrinkage: float
    edge_m: float | None = None
    seed: int = 0
    max_faces: int = 100_000
    substep: float = 4.0
    max_steps: int = 3000
    turgor_pa: float | None = None
    cell_bulk_modulus_pa: float | None = None
    wall_modulus_pa: float | None = None
    solver: str = "newton"
    contact: bool = True

    def __post_init__(self):
        for name, row in SKIN_PARAMETERS.items():  # the bounds of the one table (the flags' too)
            v = getattr(self, name)
            if v is not None:
                row.check(v)
        if self.edge_m is not None and not (math.isfinite(self.edge_m) and self.edge_m > 0):
            raise WitherInputError(f"skin edge must be a positive length, got {self.edge_m!r}")
        check_max_faces(self.max_faces)
        if not (self.substep > 0 and self.max_steps >= 1):
            raise WitherInputError("substep must be positive and max_steps at least 1")
        turgor = (self.turgor_pa, self.cell_bulk_modulus_pa, self.wall_modulus_pa)
        if any(v is not None for v in turgor):
            if any(v is None for v in turgor):
                raise WitherInputError("the turgor model needs all of turgor_pa, cell_bulk_modulus_pa and wall_modulus_pa")
            if not self.turgor_pa < self.cell_bulk_modulus_pa:
                raise WitherInputError(f"turgor_pa ({self.turgor_pa:g}) must be below cell_bulk_modulus_pa "
                                       f"({self.cell_bulk_modulus_pa:g}): turgor must fall to zero before the water does")
            if not self.wall_modulus_pa <= self.flesh_modulus_pa:
                raise WitherInputError(f"wall_modulus_pa ({self.wall_modulus_pa:g}) must not exceed flesh_modulus_pa "
                                       f"({self.flesh_modulus_pa:g}), the modulus at full turgor")
        if self.solver not in ("newton", "lbfgs"):
            raise WitherInputError(f"solver must be 'newton' or 'lbfgs', got {self.solver!r}")
        if self.contact and self.solver != "newton":
            raise WitherInputError("skin contact needs the Newton solver (contact off with lbfgs)")

    @property
    def softens(self) -> bool:
        """Whether the flesh's modulus follows its water (the turgor model is set)."""
        return self.turgor_pa is not None

    def flesh_modulus_at(self, phi):
        """The flesh's Young's modulus at relative water ``phi`` (array), Pa (`wither_jax._turgor.flesh_modulus`)."""
        if not self.softens:
            return np.full(np.shape(phi), float(self.flesh_modulus_pa))
        from .._turgor import flesh_modulus

        return np.asarray(flesh_modulus(np.asarray(phi, np.float64), self.flesh_modulus_pa, self.wall_modulus_pa,
                                        self.turgor_pa, self.cell_bulk_modulus_pa))

    @property
    def bulk_modulus_pa(self) -> float:
        """The flesh's volumetric stiffness K_b, Pa: its cells' bulk modulus ε_B with the turgor model, else
        the elastic E_f / (3 (1 - 2 ν_f)) (`make_foundation`)."""
        if self.softens:
            return float(self.cell_bulk_modulus_pa)
        return float(self.flesh_modulus_pa) / (3.0 * (1.0 - 2.0 * self.flesh_poisson))

    @property
    def turgor_loss_point(self) -> float | None:
        """φ_tlp = 1 - P0/ε_B (None without the turgor model)."""
        return None if not self.softens else 1.0 - self.turgor_pa / self.cell_bulk_modulus_pa

    @property
    def meshing_theory(self) -> BucklingTheory:
        """The `BucklingTheory` whose wavelength the mesh must carry: the softest flesh's (E_wall) where it softens."""
        e = self.wall_modulus_pa if self.softens else self.flesh_modulus_pa
        return BucklingTheory(self.thickness_m, self.skin_modulus_pa, self.skin_poisson, e, self.flesh_poisson)

    @classmethod
    def from_fruit(cls, fruit, **overrides) -> "ShellSettings":
        """The fruit's preset (``fruits.toml``), with ``overrides`` (None values ignored)."""
        keys = ("thickness_m", "skin_modulus_pa", "skin_poisson", "flesh_modulus_pa", "flesh_poisson", "skin_shrinkage")
        preset = {k: getattr(fruit, "skin_" + k if k == "thickness_m" else k, None) for k in keys}
        for k in ("turgor_pa", "cell_bulk_modulus_pa", "wall_modulus_pa"):
            if getattr(fruit, k, None) is not None:
                preset[k] = getattr(fruit, k)
        values = {**preset, **{k: v for k, v in overrides.items() if v is not None}}
        missing = [k for k in keys if values.get(k) is None]
        if missing:
            raise WitherInputError(f"fruit {fruit.name!r} has no skin preset for {', '.join(missing)}; give them to "
                                   f"ShellSettings.from_fruit as overrides or in its fruits file")
        return cls(**values)

    @property
    def material(self) -> ShellMaterial:
        return ShellMaterial(self.thickness_m, self.skin_modulus_pa, self.skin_poisson, self.flesh_modulus_pa, self.flesh_poisson)
