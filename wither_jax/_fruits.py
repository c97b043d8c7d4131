"""Per-fruit constants: water content, transpiration coefficient, density, size;
optionally skin/flesh mechanics and measured skin colours."""

from __future__ import annotations

import dataclasses
import math
import tomllib
from importlib import resources
from pathlib import Path

from ._errors import WitherInputError
from ._toml_files import read_toml

_KEYS = ("water_content", "ks", "density", "diameter_m")
# Optional skin/flesh mechanics (all default to None).
_POSITIVE = ("skin_thickness_m", "skin_modulus_pa", "flesh_modulus_pa", "turgor_pa", "cell_bulk_modulus_pa",
             "wall_modulus_pa")
_POISSON = ("skin_poisson", "flesh_poisson")
_MECHANICS = _POSITIVE + _POISSON + ("skin_shrinkage",)
_COLOUR_KEYS = {"fresh_lab", "fresh_source", "fresh_measured", "withered_lab", "withered_source", "withered_measured"}


@dataclasses.dataclass(frozen=True)
class Fruit:
    """Constants of one kind of fruit.

    Attributes:
        name: the fruit's name.
        water_content: initial water mass fraction X0 (0..1).
        ks: transpiration coefficient, mg/(kg*s*MPa) (Becker & Fricke 1996).
        density: bulk density of the flesh, kg/m^3.
        diameter_m: typical diameter, m (used to size meshes given in other units).
        source: where the numbers come from.
        skin_thickness_m: skin thickness h, m (None: not given).
        skin_modulus_pa: skin Young's modulus, Pa (None: not given).
        skin_poisson: skin Poisson ratio, in (-1, 0.5) (None: not given).
        flesh_modulus_pa: flesh Young's modulus, Pa (None: not given).
        flesh_poisson: flesh Poisson ratio, in (-1, 0.5) (None: not given).
        skin_shrinkage: fraction (0..1) of the flesh's surface shrink that the
            skin's rest size follows (None: not given).
        turgor_pa: cell turgor P0 at harvest, Pa (None: the flesh keeps
            ``flesh_modulus_pa`` whatever its water; `wither_jax._turgor`).
        cell_bulk_modulus_pa: the cells' bulk elastic modulus ε_B, Pa.
        wall_modulus_pa: Young's modulus of the flaccid flesh (no turgor), Pa.
        mechanics_source: where the mechanics numbers come from.
        colour_fresh_lab: mean CIE L*a*b* (D65) of the fresh skin, or None.
        colour_fresh_measured: True if ``colour_fresh_lab`` is a measurement (False: an estimate).
        colour_fresh_source: where it comes from.
        colour_withered_lab: mean CIE L*a*b* (D65) of the fully withered skin, or None.
        colour_withered_measured: True if ``colour_withered_lab`` is a measurement.
        colour_withered_source: where it comes from.
    """

    name: str
    water_content: float
    ks: float
    density: float
    diameter_m: float
    source: str = ""
    skin_thickness_m: float | None = None
    skin_modulus_pa: float | None = None
    skin_poisson: float | None = None
    flesh_modulus_pa: float | None = None
    flesh_poisson: float | None = None
    skin_shrinkage: float | None = None
    turgor_pa: float | None = None
    cell_bulk_modulus_pa: float | None = None
    wall_modulus_pa: float | None = None
    mechanics_source: str = ""
    colour_fresh_lab: tuple[float, float, float] | None = None
    colour_fresh_measured: bool = False
    colour_fresh_source: str = ""
    colour_withered_lab: tuple[float, float, float] | None = None
    colour_withered_measured: bool = False
    colour_withered_source: str = ""

    @property
    def ideal_shrinkage(self) -> float:
        """beta = X0 * rho_fruit / rho_water: volume lost equals the volume of water lost."""
        return self.water_content * self.density / 1000.0

    def wrinkle_onset(self) -> tuple[float, float] | None:
        """Film-on-substrate wrinkling at onset, from the mechanics preset.

        Returns:
            ``(wavelength_m, onset_strain)``: ``lambda = 2 pi h (Es/(3 Ef))^(1/3)`` and
            ``eps_c = (3 Ef/Es)^(2/3) / 4`` with plane-strain moduli ``E/(1 - nu^2)``
            (Chen & Hutchinson 2004; Cerda & Mahadevan 2003); None if any of h, the
            moduli or the Poisson ratios is not given.
        """
        vals = (self.skin_thickness_m, self.skin_modulus_pa, self.skin_poisson, self.flesh_modulus_pa, self.flesh_poisson)
        if any(v is None for v in vals):
            return None
        from ._buckling import BucklingTheory

        theory = BucklingTheory(*vals)
        return theory.wavelength_m, theory.onset_strain


def _number(v) -> bool:
    return not isinstance(v, bool) and isinstance(v, (int, float)) and math.isfinite(v)


def _lab(v, where: str) -> tuple[float, float, float]:
    if not (isinstance(v, list) and len(v) == 3 and all(_number(x) for x in v)):
        raise WitherInputError(f"{where} must be [L, a, b] (three numbers), got {v!r}")
    if not 0.0 <= v[0] <= 100.0 or not all(-150.0 <= x <= 150.0 for x in v[1:]):
        raise WitherInputError(f"{where} must have L* in 0..100 and a*, b* in -150..150, got {v!r}")
    return (float(v[0]), float(v[1]), float(v[2]))


def _parse_colour(col, where: str) -> dict:
    if not isinstance(col, dict):
        raise WitherInputError(f"{where} must be a table with withered_lab (and optionally fresh_lab)")
    unknown = set(col) - _COLOUR_KEYS
    if unknown:
        raise WitherInputError(f"{where} has unknown keys {sorted(unknown)}")
    out = {}
    for which in ("fresh", "withered"):
        for k in (f"{which}_source", f"{which}_measured"):
            if k in col and f"{which}_lab" not in col:
                raise WitherInputError(f"{where}.{k} is given without {which}_lab")
        if f"{which}_lab" not in col:
            continue
        out[f"colour_{which}_lab"] = _lab(col[f"{which}_lab"], f"{where}.{which}_lab")
        measured = col.get(f"{which}_measured", False)
        if not isinstance(measured, bool):
            raise WitherInputError(f"{where}.{which}_measured must be true or false, got {measured!r}")
        out[f"colour_{which}_measured"] = measured
        out[f"colour_{which}_source"] = str(col.get(f"{which}_source", ""))
    return out


def _parse(table: dict, origin: str) -> dict[str, Fruit]:
    fruits = {}
    for name, entry in table.items():
        if not isinstance(entry, dict):
            raise WitherInputError(f"{origin}: [{name}] must be a table of {', '.join(_KEYS)}")
        unknown = set(entry) - set(_KEYS) - set(_MECHANICS) - {"source", "name", "mechanics_source", "colour"}
        if unknown:
            raise WitherInputError(f"{origin}: [{name}] has unknown keys {sorted(unknown)}")
        missing = [k for k in _KEYS if k not in entry]
        if missing:
            raise WitherInputError(f"{origin}: [{name}] is missing {missing}")
        values = {}
        for k in _KEYS:
            v = entry[k]
            if not _number(v) or v <= 0:
                raise WitherInputError(f"{origin}: [{name}].{k} must be a positive number, got {v!r}")
            values[k] = float(v)
        if values["water_content"] >= 1:
            raise WitherInputError(f"{origin}: [{name}].water_content must be below 1")
        for k in _MECHANICS:
            if k not in entry:
                continue
            v = entry[k]
            if not _number(v):
                raise WitherInputError(f"{origin}: [{name}].{k} must be a number, got {v!r}")
            if k in _POSITIVE and v <= 0:
                raise WitherInputError(f"{origin}: [{name}].{k} must be positive, got {v!r}")
            if k in _POISSON and not -1.0 < v < 0.5:
                raise WitherInputError(f"{origin}: [{name}].{k} must be in (-1, 0.5), got {v!r}")
            if k == "skin_shrinkage" and not 0.0 <= v <= 1.0:
                raise WitherInputError(f"{origin}: [{name}].{k} must be in [0, 1], got {v!r}")
            values[k] = float(v)
        turgor_keys = ("turgor_pa", "cell_bulk_modulus_pa", "wall_modulus_pa")
        given = [k for k in turgor_keys if k in values]
        if given and len(given) < 3:
            raise WitherInputError(f"{origin}: [{name}] gives {', '.join(given)} but not all of {', '.join(turgor_keys)}")
        if given and not values["turgor_pa"] < values["cell_bulk_modulus_pa"]:
            raise WitherInputError(f"{origin}: [{name}].turgor_pa must be below cell_bulk_modulus_pa (else turgor never falls to zero)")
        if given and "flesh_modulus_pa" in values and not values["wall_modulus_pa"] <= values["flesh_modulus_pa"]:
            raise WitherInputError(f"{origin}: [{name}].wall_modulus_pa must not exceed flesh_modulus_pa (the modulus at full turgor)")
        if "mechanics_source" in entry:
            values["mechanics_source"] = str(entry["mechanics_source"])
        if "colour" in entry:
            values.update(_parse_colour(entry["colour"], f"{origin}: [{name}.colour]"))
        fruits[name] = Fruit(name=name, source=str(entry.get("source", origin)), **values)
    return fruits


def builtin_fruits() -> dict[str, Fruit]:
    """The fruits shipped with wither-jax (apple, grape, orange, plum)."""
    text = resources.files("wither_jax").joinpath("data/fruits.toml").read_text()
    return _parse(tomllib.loads(text), "built-in fruits.toml")


def load_fruit(name: str, fruits_file: str | Path | None = None) -> Fruit:
    """Look a fruit up by name, in ``fruits_file`` (if given) and then the built-ins.

    Arguments:
        name: e.g. ``"apple"``.
        fruits_file: optional TOML file with ``[name]`` tables holding
            ``water_content, ks, density, diameter_m`` (and optional ``source``,
            skin/flesh mechanics keys and a ``[name.colour]`` table; see
            ``wither_jax/data/fruits.toml``).

    Returns:
        The `Fruit`.
    """
    fruits = builtin_fruits()
    if fruits_file is not None:
        path = Path(fruits_file)
        table = read_toml(path, "fruits file")
        fruits.update(_parse(table, str(path)))
    if name not in fruits:
        raise WitherInputError(f"unknown fruit {name!r}; known: {', '.join(sorted(fruits))} (add one in a fruits file, fruits_file)")
    return fruits[name]
