"""The least-squares problem of a curve fit: residuals of the model against a target.

Residuals are ``w_i (a * p_i(x) - y_i)`` with ``p_i`` the simulated value at the
i-th target time, ``y_i`` the target and ``w_i = 1/sigma_i`` (given
uncertainties) or ``1/max|y|`` (none given: normalised by the target's scale;
the noise level is then estimated from the residuals). ``a`` is the ratio of
the fruit's size to the mesh's: no mesh has exactly the measured fruit's
initial mass or volume, so by default ``a`` is a nuisance parameter,
eliminated in closed form (variable projection,
``a = sum w^2 y p / sum w^2 p^2``); with ``fit_scale=False`` it is 1. When the
loss-multiplier field is fitted, the smoothness residuals of `fitting.parameters.smoothness_residuals`
are appended.

The target enters as an argument (`CurveData`), not as a constant, so one
compilation serves every target of the same length (noise draws, multi-starts).
"""

from __future__ import annotations

import equinox as eqx
import jax.numpy as jnp
import numpy as np
import wither_jax as wj
from jaxtyping import Array, ArrayLike, Float

from ..parameters._parameters import ParameterSpace
from ..parameters._patches import smoothness_residuals
from ._simulate_curve import CurveSimulator
from ._targets import CurveTarget


def projected_scale(pred: Float[ArrayLike, " n"], values: Float[ArrayLike, " n"], weights: Float[ArrayLike, " n"]) -> Float[Array, ""]:
    """The ratio ``a`` minimising ``sum (w (a p - y))^2`` in closed form (variable projection):
    ``a = sum w^2 y p / sum w^2 p^2``."""
    w2 = weights**2
    return jnp.sum(w2 * values * pred) / jnp.sum(w2 * pred * pred)


class CurveData(eqx.Module):
    """A target as arrays: times (s), values and weights (1/uncertainty)."""

    times_s: Float[Array, " n"]
    values: Float[Array, " n"]
    weights: Float[Array, " n"]
    has_sigma: bool = eqx.field(static=True, default=False)


def curve_data(target: CurveTarget, dtype=jnp.float32) -> CurveData:
    """The `CurveData` of a `CurveTarget` (weights 1/sigma, or 1/max|y| without sigma)."""
    y = np.asarray(target.values)
    w = 1.0 / np.asarray(target.sigma) if target.sigma is not None else np.full_like(y, 1.0 / np.max(np.abs(y)))
    return CurveData(times_s=jnp.asarray(target.times_s, dtype), values=jnp.asarray(y, dtype), weights=jnp.asarray(w, dtype),
                     has_sigma=target.sigma is not None)


class CurveObjective(eqx.Module):
    """Residuals of a curve fit as a function of the solver's vector ``x``.

    Attributes:
        space: the `ParameterSpace` (names, start, bounds).
        params: the run's `wither_jax.Params` (everything not fitted).
        simulator: the `CurveSimulator`.
        fit_scale: eliminate the size ratio ``a`` (default) or fix it to 1.
        smoothness: weight of the loss-multiplier smoothness regulariser.
    """

    space: ParameterSpace
    params: wj.Params
    simulator: CurveSimulator
    fit_scale: bool = eqx.field(static=True, default=True)
    smoothness: float = eqx.field(static=True, default=0.0)

    @classmethod
    def create(cls, model: wj.Model, params: wj.Params, target: CurveTarget, space: ParameterSpace, *,
               save_every: int = 1, fit_scale: bool = True, smoothness: float = 1.0, seed: int = 0) -> "CurveObjective":
        """The objective of fitting ``space`` to ``target``.

        Arguments:
            model: the `wither_jax.Model`.
            params: the run's `wither_jax.Params`.
            target: the `CurveTarget`.
            space: the `ParameterSpace`.
            save_every: steps between recorded rows of the rollout.
            fit_scale: eliminate the mesh-to-fruit size ratio (see the module docstring).
            smoothness: loss-multiplier regulariser weight (used only when ``loss_multiplier`` is fitted).
            seed: seed of the initial state (``random`` mode).

        Returns:
            The `CurveObjective`.
        """
        sim = CurveSimulator.create(model, params, target.times_s, target.quantity, save_every=save_every, seed=seed)
        return cls(space=space, params=params, simulator=sim, fit_scale=bool(fit_scale),
                   smoothness=float(smoothness) if "loss_multiplier" in space.names else 0.0)

    @property
    def n_extra(self) -> int:
        """Number of regulariser residuals appended after the data residuals."""
        if self.smoothness > 0 and self.space.patches is not None:
            return int(self.space.patches.adjacency.shape[0])
        return 0

    @property
    def n_nuisance(self) -> int:
        """Parameters eliminated in closed form (the scale), for degrees of freedom."""
        return int(self.fit_scale)

    def predict(self, x: Float[Array, " p"], times_s: Float[Array, " n"]) -> Float[Array, " n"]:
        """Simulated values (mesh scale, before ``a``) at ``times_s``."""
        return self.simulator(self.space.apply(self.params, x), times_s)

    def scale(self, pred: Float[Array, " n"], data: CurveData) -> Float[Array, ""]:
        """The size ratio ``a`` for a prediction (1 when not fitted)."""
        if not self.fit_scale:
            return jnp.ones((), pred.dtype)
        return projected_scale(pred, data.values, data.weights)

    def residuals(self, x: Float[Array, " p"], data: CurveData) -> Float[Array, " m"]:
        """Weighted residuals (data rows first, then the regulariser rows).

        Arguments:
            x: (p,) the solver's vector.
            data: the `CurveData`.

        Returns:
            (n + n_extra,) residuals.
        """
        return self._residuals_of(x, self.predict(x, data.times_s), data)

    def _residuals_of(self, x, pred, data: CurveData) -> Float[Array, " m"]:
        r = data.weights * (self.scale(pred, data) * pred - data.values)
        if self.n_extra:
            sl = self.space.slices()["loss_multiplier"]
            r = jnp.concatenate([r, smoothness_residuals(self.space.patches, x[sl], self.smoothness)])
        return r

    def outputs(self, x: Float[Array, " p"], data: CurveData) -> tuple[Float[Array, " m"], dict]:
        """`residuals` and what `predict`, `scale` and `fitted_rows` give, from one rollout.

        `fitting.solvers.evaluate` differentiates this (the report's and the column
        scales' Jacobian): the extras come out as the primal's by-products
        instead of as rollouts of their own.

        Returns:
            ``(residuals, {"predicted", "scale", "row_times", "row_values"})``.
        """
        t, v = self.simulator.rows(self.space.apply(self.params, x))
        pred = self.simulator.at(t, v, data.times_s)
        a = self.scale(pred, data)
        return self._residuals_of(x, pred, data), dict(predicted=pred, scale=a, row_times=t, row_values=a * v)

    def fitted_rows(self, x: Float[Array, " p"], data: CurveData) -> tuple[Float[Array, " rows"], Float[Array, " rows"]]:
        """The whole simulated curve at ``x``, scaled to the target: (times_s, values)."""
        params = self.space.apply(self.params, x)
        t, v = self.simulator.rows(params)
        return t, self.scale(self.simulator(params, data.times_s), data) * v
