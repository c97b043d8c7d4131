"""The model's prediction of a curve at a target's times, inside JAX.

One `wither_jax.rollout` to the last target time records the mass/volume every
``save_every`` steps; the prediction at each target time is the linear
interpolation between the recorded rows (``jnp.interp``: differentiable in the
parameters, and the target times may be traced, so one compilation serves
every target with the same number of points and the same horizon).
"""

from __future__ import annotations


import equinox as eqx
import jax.numpy as jnp
import wither_jax as wj
from jaxtyping import Array, Float
from wither_jax import WitherInputError


def steps_for(times_s, dt: float) -> int:
    """Number of steps of length ``dt`` that reach the last of ``times_s`` (`wither_jax.steps_to_reach`:
    refused past what a rollout holds)."""
    return wj.steps_to_reach(float(max(times_s)), float(dt), "the last target time")


class CurveSimulator(eqx.Module):
    """Simulates one observable of a fruit over a fixed horizon.

    Attributes:
        model: the `wither_jax.Model` (static).
        state0: the initial `wither_jax.State`.
        quantity: ``"mass_kg"`` or ``"volume_m3"``.
        n_steps: steps of the rollout.
        save_every: steps between recorded rows (1: every step).
    """

    model: wj.Model = eqx.field(static=True)
    state0: wj.State
    quantity: str = eqx.field(static=True)
    n_steps: int = eqx.field(static=True)
    save_every: int = eqx.field(static=True)

    @classmethod
    def create(cls, model: wj.Model, params: wj.Params, times_s, quantity: str, *, save_every: int = 1, seed: int = 0) -> "CurveSimulator":
        """A simulator reaching the last of ``times_s`` with the step ``params.dt``.

        Arguments:
            model: the `wither_jax.Model`.
            params: the run's `wither_jax.Params` (its ``dt`` sets the step count).
            times_s: the target times, s.
            quantity: ``"mass_kg"`` or ``"volume_m3"``.
            save_every: steps between recorded rows; 1 interpolates between
                consecutive steps, larger strides are coarser.
            seed: seed of the initial state's key (``random`` mode).

        Returns:
            The `CurveSimulator`.
        """
        if quantity not in ("mass_kg", "volume_m3"):
            raise WitherInputError(f"unknown quantity {quantity!r}")
        if int(save_every) < 1:
            raise WitherInputError(f"save_every must be at least 1, got {save_every}")
        n_steps = steps_for(times_s, float(params.dt))
        return cls(model=model, state0=wj.init_state(model, params, seed=seed), quantity=quantity, n_steps=n_steps, save_every=int(save_every))

    def rows(self, params: wj.Params) -> tuple[Float[Array, " rows"], Float[Array, " rows"]]:
        """The recorded rows: (times, values), from time 0 to the horizon.

        Arguments:
            params: the `wither_jax.Params`.

        Returns:
            ``(times_s, values)``, each (rows,).
        """
        _, curve = wj.rollout(self.model, params, self.state0, self.n_steps, self.save_every)
        return curve.observables.time_s, getattr(curve.observables, self.quantity)

    def __call__(self, params: wj.Params, times_s: Float[Array, " n"]) -> Float[Array, " n"]:
        """The observable at ``times_s`` (linear interpolation between rows).

        Arguments:
            params: the `wither_jax.Params`.
            times_s: (n,) times within the horizon, s.

        Returns:
            (n,) predicted values (kg or m^3).
        """
        t, v = self.rows(params)
        return self.at(t, v, times_s)

    @staticmethod
    def at(t: Float[Array, " rows"], v: Float[Array, " rows"], times_s: Float[Array, " n"]) -> Float[Array, " n"]:
        """The recorded rows ``(t, v)`` interpolated to ``times_s`` (what `__call__` returns)."""
        return jnp.interp(jnp.asarray(times_s, v.dtype), t, v)


def simulate_curve(model: wj.Model, params: wj.Params, times_s, quantity: str, *, save_every: int = 1) -> Float[Array, " n"]:
    """One-shot prediction of ``quantity`` at ``times_s`` (see `CurveSimulator`).

    Arguments:
        model: the `wither_jax.Model`.
        params: the `wither_jax.Params`.
        times_s: (n,) times, s.
        quantity: ``"mass_kg"`` or ``"volume_m3"``.
        save_every: steps between recorded rows.

    Returns:
        (n,) values.
    """
    sim = CurveSimulator.create(model, params, times_s, quantity, save_every=save_every)
    return _predict(sim, params, jnp.asarray(times_s, params.dt.dtype))


@eqx.filter_jit
def _predict(sim, params, times_s):
    return sim(params, times_s)
