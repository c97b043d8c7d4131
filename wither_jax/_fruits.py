"""Per-fruit constants: water content, transpiration coefficient, density, size."""

from __future__ import annotations

import dataclasses
import math
import tomllib
from importlib import resources
from pathlib import Path

from ._errors import WitherInputError
from ._toml_files import read_toml

_KEYS = ("water_content", "ks", "density", "diameter_m")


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
    """

    name: str
    water_content: float
    ks: float
    density: float
    diameter_m: float
    source: str = ""

    @property
    def ideal_shrinkage(self) -> float:
        """beta = X0 * rho_fruit / rho_water: volume lost equals the volume of water lost."""
        return self.water_content * self.density / 1000.0


def _parse(table: dict, origin: str) -> dict[str, Fruit]:
    fruits = {}
    for name, entry in table.items():
        if not isinstance(entry, dict):
            raise WitherInputError(f"{origin}: [{name}] must be a table of {', '.join(_KEYS)}")
        unknown = set(entry) - set(_KEYS) - {"source", "name"}
        if unknown:
            raise WitherInputError(f"{origin}: [{name}] has unknown keys {sorted(unknown)}")
        missing = [k for k in _KEYS if k not in entry]
        if missing:
            raise WitherInputError(f"{origin}: [{name}] is missing {missing}")
        values = {}
        for k in _KEYS:
            v = entry[k]
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v <= 0:
                raise WitherInputError(f"{origin}: [{name}].{k} must be a positive number, got {v!r}")
            values[k] = float(v)
        if values["water_content"] >= 1:
            raise WitherInputError(f"{origin}: [{name}].water_content must be below 1")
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
            ``water_content, ks, density, diameter_m`` (and optional ``source``).

    Returns:
        The `Fruit`.
    """
    fruits = builtin_fruits()
    if fruits_file is not None:
        path = Path(fruits_file)
        table = read_toml(path, "fruits file")
        fruits.update(_parse(table, str(path)))
    if name not in fruits:
        raise WitherInputError(f"unknown fruit {name!r}; known: {', '.join(sorted(fruits))} (add one with --fruits FILE.toml)")
    return fruits[name]
