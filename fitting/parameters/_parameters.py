"""Fittable parameters: names as the ``wither simulate`` flags, mapped to `wither_jax.Params` leaves.

The solver sees one flat vector ``x``. Positive quantities are fitted in log
space relative to their starting value (``value = start * exp(x)``), the others
linearly in a typical unit (``value = start + typical * x``), so ``x = 0`` is
the start and every component is O(1). Hard bounds clip the value; a fit that
ends at a bound is reported as such. ``loss_multiplier`` is a vector: one log
multiplier per skin patch (see `fitting.parameters.SkinPatches`).

Log scale, bounds, typical step, units and modes are the rows of
`wither_jax.PARAMETERS`: a log parameter searches the row's ``fit_range``, a
linear one its bounds (open ends kept just inside), and a starting value is
refused in the same words as by `wither_jax.make_params`.
"""

from __future__ import annotations

import dataclasses
import math

import equinox as eqx
import jax.numpy as jnp
import numpy as np
import wither_jax as wj
from jaxtyping import Array, ArrayLike, Float
from wither_jax import WitherInputError

from ._patches import SkinPatches, patch_to_faces


@dataclasses.dataclass(frozen=True)
class ParameterSpec:
    """One fittable parameter: a name of the fit and its row of `wither_jax.PARAMETERS`.

    Attributes:
        name: the CLI name (as the ``wither simulate`` flag; ``loss_multiplier`` for the skin field).
        leaf: the `wither_jax.Params` field it sets (the table row's name).
        row: the `wither_jax.Parameter` (units, bounds, log scale, fit range, modes).
    """

    name: str
    leaf: str
    row: wj.Parameter

    @property
    def log(self) -> bool:
        """Fitted in log space (positive quantities)."""
        return self.row.log

    @property
    def typical(self) -> float:
        """For linear parameters, the change of value per unit of ``x`` (1 for log ones)."""
        return self.row.fit_step

    @property
    def unit(self) -> str:
        """The CLI unit."""
        return self.row.units + (" (per patch)" if self.name == "loss_multiplier" else "")

    @property
    def modes(self) -> tuple[str, ...]:
        """The simulation modes in which it has an effect."""
        return self.row.modes

    def bounds(self, phi_min: float | None = None) -> tuple[float, float]:
        """Hard (lower, upper) value bounds of the fit (CLI units); the shrinkage's depend on ``phi_min``."""
        return self.row.fit_bounds(phi_min)


FIT_PARAMETERS: dict[str, ParameterSpec] = {
    name: ParameterSpec(name, leaf, wj.PARAMETERS[leaf])
    for name, leaf in (("ks", "ks"), ("rate", "rate"), ("diffusivity", "diffusivity"), ("shrinkage", "shrinkage"),
                       ("temperature", "temperature"), ("rh", "rh"), ("loss_multiplier", "loss_multiplier"))
}


def parse_parameter_names(text: str | list[str] | tuple[str, ...]) -> tuple[str, ...]:
    """``"ks,diffusivity"`` (or a list) -> validated, de-duplicated names.

    Raises:
        WitherInputError: an empty list or an unknown name.
    """
    names = [n.strip() for n in (text.split(",") if isinstance(text, str) else text) if n.strip()]
    if not names:
        raise WitherInputError("parse_parameter_names needs at least one parameter name")
    for n in names:
        if n not in FIT_PARAMETERS:
            raise WitherInputError(f"unknown parameter {n!r}; fittable: {', '.join(FIT_PARAMETERS)}")
    if len(set(names)) != len(names):
        raise WitherInputError(f"a parameter is named twice in {','.join(names)}")
    return tuple(names)


class ParameterSpace(eqx.Module):
    """The map between a flat vector ``x`` and the fitted `wither_jax.Params` leaves.

    Build it with `ParameterSpace.create`.

    Attributes:
        names: the fitted parameter names, in order.
        sizes: number of components of each (1, or the patch count for ``loss_multiplier``).
        start: (p,) starting value of every component (CLI units).
        x_lower: (p,) bounds of ``x``.
        x_upper: (p,) bounds of ``x``.
        patches: the `SkinPatches` of ``loss_multiplier`` (or None).
    """

    names: tuple[str, ...] = eqx.field(static=True)
    sizes: tuple[int, ...] = eqx.field(static=True)
    start: Float[Array, " p"]
    x_lower: Float[Array, " p"]
    x_upper: Float[Array, " p"]
    patches: SkinPatches | None = None

    @classmethod
    def create(cls, names, params: wj.Params, patches: SkinPatches | None = None, start: dict | None = None) -> "ParameterSpace":
        """The space of ``names`` starting from ``params`` (or from ``start`` values).

        Arguments:
            names: parameter names (see `FIT_PARAMETERS`), or a comma-separated string.
            params: the `wither_jax.Params` of the run; their values are the start.
            patches: `SkinPatches`, needed when ``loss_multiplier`` is fitted.
            start: optional {name: value} overriding starting values (CLI units;
                ``loss_multiplier`` takes one value per patch or a scalar).

        Returns:
            The `ParameterSpace`.

        Raises:
            WitherInputError: an unknown name, a parameter without effect in the
                run's mode, a non-positive start of a log parameter, missing patches.
        """
        names = parse_parameter_names(names)
        start = dict(start or {})
        sizes, s0, lo, hi = [], [], [], []
        phi_min = float(params.phi_min)
        for n in names:
            spec = FIT_PARAMETERS[n]
            if params.mode not in spec.modes:
                raise WitherInputError(f"{n} has no effect in {params.mode} mode (it acts in {', '.join(spec.modes)} mode)")
            if n == "loss_multiplier":
                if patches is None:
                    raise WitherInputError("fitting loss_multiplier needs skin patches")
                k = patches.n_patches
                v = np.broadcast_to(np.asarray(start.get(n, 1.0), np.float64), (k,))
            else:
                k = 1
                v = np.asarray([float(start.get(n, getattr(params, spec.leaf)))])
            for value in v:  # the table's bounds, in make_params' words
                why = spec.row.problem(value, phi_min)
                if why is not None:
                    raise WitherInputError(f"the starting value of {n} {why}")
            if spec.log and np.any(v <= 0):
                raise WitherInputError(f"the starting value of {n} must be positive (it is fitted in log space), got {v.min():g}")
            lower, upper = spec.bounds(phi_min)
            if np.any(v < lower) or np.any(v > upper):
                bad = v[(v < lower) | (v > upper)][0]
                raise WitherInputError(f"the starting value of {n} ({bad:g}) is outside the range a fit searches [{lower:g}, {upper:g}]")
            sizes.append(k)
            s0.append(v)
            if spec.log:
                lo.append(np.log(lower / v))
                hi.append(np.log(upper / v))
            else:
                lo.append((lower - v) / spec.typical)
                hi.append((upper - v) / spec.typical)
        dtype = params.dt.dtype
        cat = lambda parts: jnp.asarray(np.concatenate(parts), dtype)  # noqa: E731
        return cls(names=names, sizes=tuple(sizes), start=cat(s0), x_lower=cat(lo), x_upper=cat(hi), patches=patches)

    @property
    def size(self) -> int:
        """Length of ``x``."""
        return int(sum(self.sizes))

    def slices(self) -> dict[str, slice]:
        """The components of ``x`` belonging to each name."""
        out, i = {}, 0
        for n, k in zip(self.names, self.sizes):
            out[n] = slice(i, i + k)
            i += k
        return out

    def labels(self) -> list[str]:
        """One label per component: ``ks``, ``loss_multiplier[0]``, ..."""
        return [n if k == 1 and n != "loss_multiplier" else f"{n}[{j}]" for n, k in zip(self.names, self.sizes) for j in range(k)]

    def is_log(self) -> np.ndarray:
        """(p,) whether each component is in log space."""
        return np.concatenate([np.full(k, FIT_PARAMETERS[n].log) for n, k in zip(self.names, self.sizes)])

    def typical(self) -> np.ndarray:
        """(p,) value change per unit of ``x`` for the linear components (1 for log ones)."""
        return np.concatenate([np.full(k, FIT_PARAMETERS[n].typical) for n, k in zip(self.names, self.sizes)])

    def values(self, x: Float[ArrayLike, " p"]) -> Float[ArrayLike, " p"]:
        """Parameter values (CLI units) at ``x`` (clipped to the bounds); NumPy in, NumPy out
        (a report's conversions compile nothing)."""
        xp = np if isinstance(x, np.ndarray) else jnp
        start, lo, hi = (xp.asarray(a) for a in (self.start, self.x_lower, self.x_upper))
        x = xp.clip(x, lo, hi)
        log = xp.asarray(self.is_log())
        return xp.where(log, start * xp.exp(xp.where(log, x, 0.0)), start + xp.asarray(self.typical(), x.dtype) * x)

    def to_x(self, values: Float[Array, " p"]) -> Float[Array, " p"]:
        """Inverse of `values` (no clipping)."""
        values = jnp.asarray(values, self.start.dtype)
        log = jnp.asarray(self.is_log())
        safe = jnp.where(log, values, 1.0)
        return jnp.where(log, jnp.log(safe / jnp.where(log, self.start, 1.0)), (values - self.start) / jnp.asarray(self.typical(), values.dtype))

    def apply(self, params: wj.Params, x: Float[Array, " p"]) -> wj.Params:
        """``params`` with the fitted leaves set from ``x`` (differentiable in ``x``).

        Arguments:
            params: the run's `wither_jax.Params`.
            x: (p,) the solver's vector.

        Returns:
            The new `wither_jax.Params`.
        """
        v = self.values(x).astype(params.dt.dtype)
        for n, sl in self.slices().items():
            spec = FIT_PARAMETERS[n]
            if n == "loss_multiplier":
                new = params.loss_multiplier * patch_to_faces(self.patches, v[sl])
            else:
                new = v[sl][0]
            params = eqx.tree_at(lambda p, leaf=spec.leaf: getattr(p, leaf), params, new)
        return params

    def at_bounds(self, x, tol: float = 1e-6) -> list[str]:
        """Labels of the components of ``x`` at (or beyond) a bound."""
        x = np.asarray(x)
        hit = (x <= np.asarray(self.x_lower) + tol) | (x >= np.asarray(self.x_upper) - tol)
        return [lab for lab, h in zip(self.labels(), hit) if h]

    def start_box(self, decades: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
        """A box in ``x`` for multi-start: ``decades`` either side of the start in
        log space, ``3 * typical`` for linear parameters, within the bounds."""
        half = np.where(self.is_log(), decades * math.log(10.0), 3.0)
        lo = np.maximum(-half, np.asarray(self.x_lower) * (1 - 1e-9))
        hi = np.minimum(half, np.asarray(self.x_upper) * (1 - 1e-9))
        return lo, hi
