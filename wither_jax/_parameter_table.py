"""The one table of the simulation's physical parameters (`PARAMETERS`), next to `Params`.

Every row gives a parameter's name (the `make_params` argument and the `Params` leaf),
units, default (a number, or a rule: "the fruit's", "ideal shrinkage in physical mode,
1 otherwise"), bounds (open or closed), whether it is a positive scale quantity that is
fitted in log space, the modes in which it acts, a one-line help and its source. From it
are made: the ``wither`` flags and their help (`wither_cli`), the checks of
`make_params`, the bounds of a fit's `fitting.ParameterSpace` and of a sweep
(`wither_jax.batch`). Nothing here imports JAX.

Messages name arguments (``shrinkage must be < ...``); the command line maps them to
its flags (`ParameterError.subject`).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable

from ._errors import WitherInputError

_ALL = ("physical", "constant", "random")
_THESIS_MODES = ("constant", "random")
#: The shrinkage's upper bound: a target volume ``V0 (1 - beta (1 - phi))`` stays positive
#: down to the water floor ``phi_min`` only for ``beta < 1/(1 - phi_min)``.
SHRINKAGE_UPPER = "1/(1 - phi_min)"
#: Open bounds of linear parameters are kept this far inside (relative) by a fit's clipping.
OPEN_MARGIN = 1e-6


class ParameterError(WitherInputError):
    """A parameter outside its bounds (or a combination that breaks a limit).

    ``str(e)`` names the arguments (``"rh must be <= 1, got 1.5"``); ``subject`` (the
    parameter names, joined by ``*`` in the message) and ``detail`` (the rest) let a
    command line say the same about its flags.
    """

    def __init__(self, subject: tuple[str, ...], detail: str):
        self.subject = tuple(subject)
        self.detail = detail
        super().__init__(f"{'*'.join(self.subject)} {detail}")


@dataclasses.dataclass(frozen=True)
class Parameter:
    """One row of `PARAMETERS`.

    Attributes:
        name: the `make_params` argument and `Params` field.
        units: SI-style units as printed ("1": dimensionless).
        default: the default value, or a rule ``(fruit, mode) -> value``.
        default_text: the default in words (a rule's description; a number's ``:g``).
        lower: lower bound (None: unbounded).
        upper: upper bound (None: unbounded; `SHRINKAGE_UPPER`: depends on ``phi_min``).
        lower_open: the lower bound itself is refused.
        upper_open: the upper bound itself is refused.
        log: a positive scale quantity, fitted (and best swept) in log space.
        modes: the modes in which it has an effect.
        help: one line: what it is.
        source: where the default and bounds come from.
        flag: the ``wither simulate`` flag (None: not a flag, e.g. a fruit property).
        fit_range: for log parameters, the positive range a fit searches (within the
            bounds); None for linear ones (a fit uses the bounds) and unfitted ones.
        fit_step: for linear parameters, the value change per unit of a fit's vector.
        fittable: a fit may vary it.
    """

    name: str
    units: str
    default: float | Callable | None
    default_text: str
    lower: float | None
    upper: float | str | None
    lower_open: bool
    upper_open: bool
    log: bool
    modes: tuple[str, ...]
    help: str
    source: str
    flag: str | None = None
    fit_range: tuple[float, float] | None = None
    fit_step: float = 1.0
    fittable: bool = False

    def __post_init__(self):
        if isinstance(self.upper, str) and self.upper != SHRINKAGE_UPPER:
            raise ValueError(f"unknown bound {self.upper!r}")
        if self.fit_range is not None:
            lo, hi = self.fit_range
            if not (0 < lo < hi) or self.problem(lo) or self.problem(hi):
                raise ValueError(f"{self.name}: fit range {self.fit_range} must be positive and within the bounds")

    def bounds(self, phi_min: float | None = None) -> tuple[float, float]:
        """``(lower, upper)`` as numbers (-inf/inf where unbounded; the shrinkage's from ``phi_min``,
        inf where ``phi_min`` is not known)."""
        lo = -math.inf if self.lower is None else float(self.lower)
        if self.upper is None:
            hi = math.inf
        elif self.upper == SHRINKAGE_UPPER:
            hi = math.inf if phi_min is None else 1.0 / (1.0 - float(phi_min))
        else:
            hi = float(self.upper)
        return lo, hi

    def bounds_text(self) -> str:
        """The bounds in words: ``in [0, 1]``, ``>= 0``, ``> 0``, ``in [0, 1/(1 - phi_min))``."""
        lo = None if self.lower is None else f"{self.lower:g}"
        hi = None if self.upper is None else (self.upper if isinstance(self.upper, str) else f"{self.upper:g}")
        if lo is not None and hi is not None:
            return f"in {'(' if self.lower_open else '['}{lo}, {hi}{')' if self.upper_open else ']'}"
        if lo is not None:
            return f"{'>' if self.lower_open else '>='} {lo}"
        if hi is not None:
            return f"{'<' if self.upper_open else '<='} {hi}"
        return "any finite number"

    def problem(self, value, phi_min: float | None = None) -> str | None:
        """What is wrong with ``value`` (``"must be <= 1, got 1.5"``), or None if it is allowed."""
        try:
            v = float(value)
        except (TypeError, ValueError):
            return f"must be a number, got {value!r}"
        if not math.isfinite(v):
            return f"must be a finite number, got {v}"
        lo, hi = self.bounds(phi_min)
        if v < lo or (self.lower_open and v == lo):
            if lo == 0:
                return ('must be positive' if self.lower_open else 'must not be negative') + f', got {v:g}'
            return f"must be {'>' if self.lower_open else '>='} {lo:g}, got {v:g}"
        if v > hi or (self.upper_open and v == hi):
            where = f"{self.upper} = {hi:g}" if isinstance(self.upper, str) else f"{hi:g}"
            return f"must be {'<' if self.upper_open else '<='} {where}, got {v:g}"
        return None

    def check(self, value, phi_min: float | None = None) -> float:
        """``value`` as a float, or `ParameterError` naming this parameter."""
        why = self.problem(value, phi_min)
        if why is not None:
            raise ParameterError((self.name,), why)
        return float(value)

    def default_for(self, fruit=None, mode: str = "physical") -> float | None:
        """The default value for a fruit and mode (None where it needs a fruit that is not given)."""
        if callable(self.default):
            return None if fruit is None else float(self.default(fruit, mode))
        return self.default

    def fit_bounds(self, phi_min: float | None = None) -> tuple[float, float]:
        """The value range of a fit: ``fit_range`` for log parameters, else the bounds,
        open ends moved `OPEN_MARGIN` (relative) inside."""
        if self.log:
            if self.fit_range is None:
                raise ValueError(f"{self.name} has no fit range")
            return self.fit_range
        lo, hi = self.bounds(phi_min)
        if self.lower_open:
            lo += OPEN_MARGIN * max(1.0, abs(lo))
        if self.upper_open:
            hi -= OPEN_MARGIN * max(1.0, abs(hi))
        return lo, hi

    def flag_help(self) -> str:
        """The flag's help line: what it is, units, bounds, default."""
        units = "" if self.units == "1" else f", {self.units}"
        return f"{self.help}{units}, {self.bounds_text()} (default: {self.default_text})"


def _ideal_shrinkage(fruit, mode: str) -> float:
    return fruit.ideal_shrinkage if mode == "physical" else 1.0


def _row(name, units, default, lower, upper, *, lower_open=False, upper_open=False, log=False, modes=_ALL,
         help, source, flag=True, fit_range=None, fit_step=1.0, fittable=False, default_text=None) -> Parameter:
    if default_text is None:
        default_text = f"{default:g}"
    return Parameter(name=name, units=units, default=default, default_text=default_text, lower=lower, upper=upper,
                     lower_open=lower_open, upper_open=upper_open, log=log, modes=tuple(modes), help=help, source=source,
                     flag=("--" + name.replace("_", "-")) if flag else None, fit_range=fit_range, fit_step=fit_step,
                     fittable=fittable)


_FRUIT_TABLE = "thesis Table 1 after Becker & Fricke 1996 and Bastin & Henken 1997 (wither_jax/data/fruits.toml)"

#: name -> `Parameter`, in the order of `Params`.
PARAMETERS: dict[str, Parameter] = {
    p.name: p
    for p in (
        _row("ks", "mg/(kg s MPa)", lambda fruit, mode: fruit.ks, 0.0, None, log=True, modes=("physical",),
             default_text="the fruit's", help="transpiration coefficient Ks",
             source=f"Becker & Fricke 1996; per fruit: {_FRUIT_TABLE}", fit_range=(1e-6, 1e6), fittable=True),
        _row("rate", "1/s", 1e-6, 0.0, None, log=True, modes=_THESIS_MODES,
             help="loss rate k of the constant/random modes (rate*dt < 1)",
             source="thesis §5.5 update_water_content (modes 1, 2); rate*dt < 1 keeps (1 - k dt) positive",
             fit_range=(1e-14, 1e-2), fittable=True),
        _row("diffusivity", "m^2/s", 5e-10, 0.0, None, log=True, help="moisture diffusivity D of the flesh",
             source="order of magnitude of fruit-flesh moisture diffusivities (1e-10..1e-9 m^2/s); not a measurement",
             fit_range=(1e-16, 1e-5), fittable=True),
        _row("shrinkage", "1", _ideal_shrinkage, 0.0, SHRINKAGE_UPPER, upper_open=True,
             default_text="X0*rho/rho_water in physical mode, 1 otherwise",
             help="beta in V* = V0 (1 - beta (1 - phi))",
             source="ideal shrinkage: the volume lost is the volume of water lost; thesis: 1; the bound keeps V* > 0 "
                    "at the water floor phi_min", fit_step=0.1, fittable=True),
        _row("temperature", "C", 20.0, -10.0, 60.0, modes=("physical",), help="air (and fruit) temperature",
             source="range of the model (Tetens saturation vapour pressure over water)", fit_step=5.0, fittable=True),
        _row("rh", "1", 0.6, 0.0, 1.0, modes=("physical",), help="relative humidity of the air",
             source="definition", fit_step=0.1, fittable=True),
        _row("vpl", "1", 0.98, 0.0, 1.0, lower_open=True, modes=("physical",),
             help="vapour-pressure lowering at the skin", source="Becker & Fricke 1996"),
        _row("water_content", "1", lambda fruit, mode: fruit.water_content, 0.0, 1.0, lower_open=True, upper_open=True,
             default_text="the fruit's", help="initial water mass fraction X0", source=_FRUIT_TABLE, flag=False),
        _row("density", "kg/m^3", lambda fruit, mode: fruit.density, 0.0, None, lower_open=True, log=True,
             default_text="the fruit's", help="bulk density of the fruit", source="typical per fruit (fruits.toml)",
             flag=False),
        _row("phi_min", "1", 0.1, 0.0, 1.0, upper_open=True, help="water-fraction floor",
             source="thesis §5.5 (0.1)"),
        _row("dt", "s", 3600.0, 0.0, None, lower_open=True, log=True, help="time step",
             source="numerical: the implicit diffusion is stable for any dt; the thesis modes need rate*dt < 1"),
        _row("loss_multiplier", "1", 1.0, 0.0, None, log=True, help="per-skin-face factor on the loss (skin porosity)",
             source="1: a uniform skin", flag=False, fit_range=(1e-3, 1e3), fittable=True),
    )
}


def check_parameters(values: dict, mode: str = "physical") -> dict[str, float]:
    """Check the given values against the table (``phi_min`` first: the shrinkage's bound needs it)
    and ``rate*dt < 1`` in the thesis modes.

    Arguments:
        values: {name: value} of any rows (absent ones are not checked).
        mode: the run's mode.

    Returns:
        {name: float}.

    Raises:
        ParameterError: the first value outside its bounds, or ``rate*dt >= 1``.
    """
    out = {}
    if "phi_min" in values:
        out["phi_min"] = PARAMETERS["phi_min"].check(values["phi_min"])
    phi_min = out.get("phi_min")
    for name, value in values.items():
        if name not in out:
            out[name] = PARAMETERS[name].check(value, phi_min)
    if mode != "physical" and "rate" in out and "dt" in out and out["rate"] * out["dt"] >= 1.0:
        raise ParameterError(("rate", "dt"), f"must be below 1 (got {out['rate'] * out['dt']:g}); use a smaller time step")
    return out


def _skin_row(name, flag, units, lower, upper, *, help, source, lower_open=True, upper_open=False) -> Parameter:
    return Parameter(name=name, units=units, default=None, default_text="the fruit's preset", lower=lower, upper=upper,
                     lower_open=lower_open, upper_open=upper_open, log=False, modes=_ALL, help=help, source=source,
                     flag=flag)


_ABSURD = "refused past it as absurd for a fruit (not a physical limit)"

#: The skin shell's and the flesh's mechanics (`wither_jax.shell.ShellSettings` field -> `Parameter`):
#: the ``wither simulate --skin shell`` flags, their checks and help. Defaults are per fruit
#: (``fruits.toml``; docs/fruit_presets.md, docs/turgor.md).
SKIN_PARAMETERS: dict[str, Parameter] = {
    p.name: p
    for p in (
        _skin_row("thickness_m", "--skin-thickness", "m", 0.0, 0.01, help="load-bearing skin thickness h",
                  source=f"a fruit skin is tens of um to a few mm thick; 1 cm is {_ABSURD}"),
        _skin_row("skin_modulus_pa", "--skin-modulus", "Pa", 0.0, 1e10, help="skin Young's modulus",
                  source=f"fruit skins: MPa to tens of MPa; 10 GPa is {_ABSURD}"),
        _skin_row("skin_poisson", "--skin-poisson", "1", -1.0, 0.5, upper_open=True, help="skin Poisson ratio",
                  source="isotropic elasticity"),
        _skin_row("flesh_modulus_pa", "--flesh-modulus", "Pa", 0.0, 1e9,
                  help="flesh Young's modulus at full turgor (at harvest)", source=f"fruit flesh: kPa to MPa; 1 GPa is {_ABSURD}"),
        _skin_row("flesh_poisson", "--flesh-poisson", "1", -1.0, 0.5, upper_open=True, help="flesh Poisson ratio",
                  source="isotropic elasticity"),
        _skin_row("skin_shrinkage", "--skin-shrinkage", "1", 0.0, 1.0, lower_open=False,
                  help="fraction of the flesh's surface shrink the skin's rest size follows (0: it keeps its area)",
                  source="definition"),
        _skin_row("turgor_pa", "--turgor-pa", "Pa", 0.0, 5e6, help="cell turgor P0 at harvest",
                  source=f"plant cells: 0.1-1 MPa, guard cells up to ~5 MPa; past that {_ABSURD}"),
        _skin_row("cell_bulk_modulus_pa", "--cell-bulk-modulus-pa", "Pa", 0.0, 1e8,
                  help="the cells' bulk elastic modulus (with P0 it sets the turgor-loss point 1 - P0/eps_B)",
                  source=f"parenchyma: a few MPa, stiff cells tens of MPa; 100 MPa is {_ABSURD}"),
        _skin_row("wall_modulus_pa", "--wall-modulus-pa", "Pa", 0.0, 1e9,
                  help="Young's modulus of the flaccid flesh (no turgor)", source=f"below the turgid flesh's; 1 GPa is {_ABSURD}"),
    )
}
