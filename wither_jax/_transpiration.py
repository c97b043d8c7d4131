"""Water loss through the skin: Becker & Fricke transpiration and the thesis's modes.

Only tets that own skin faces lose water here; diffusion then carries the loss
inwards. The loss-multiplier field scales each skin face's share (porosity).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
from jaxtyping import Array, Float, Key

from ._geometry import face_areas
from ._params import Params
from ._topology import FLESH, Model


def saturation_vapour_pressure(temperature_c: Float[Array, "..."]) -> Float[Array, "..."]:
    """Saturation vapour pressure over water, Pa (Tetens: 610.78 exp(17.27 T / (T + 237.3)))."""
    return 610.78 * jnp.exp(17.27 * temperature_c / (temperature_c + 237.3))


def transpiration_rate(params: Params) -> Float[Array, ""]:
    """Becker & Fricke mass-loss rate per kg of fruit, kg/(kg*s).

    ``m_dot = Ks * (VPL * p_sat(T) - RH * p_sat(T))`` with Ks in mg/(kg*s*MPa).
    Air wetter than the skin's equilibrium (RH > VPL) gives no loss (and no uptake).
    """
    deficit_mpa = jnp.maximum(params.vpl - params.rh, 0.0) * saturation_vapour_pressure(params.temperature) * 1e-6
    return params.ks * 1e-6 * deficit_mpa


def initial_water(model: Model, params: Params) -> Float[Array, " tets"]:
    """Water mass of each tet at rest, kg (core tets hold none that can leave)."""
    flesh = jnp.asarray(model.material == FLESH)
    v0 = jnp.asarray(model.rest_volume, params.dt.dtype)
    return jnp.where(flesh, params.water_content * params.density * v0, 0.0)


def fruit_mass(model: Model, params: Params, phi: Float[Array, " tets"]) -> Float[Array, ""]:
    """Current fruit mass, kg: the rest mass less the water that has left."""
    w0 = initial_water(model, params)
    m0 = params.density * jnp.sum(jnp.asarray(model.rest_volume, params.dt.dtype))
    return m0 - jnp.sum(w0 * (1.0 - phi))


def lose_water(
    model: Model,
    params: Params,
    phi: Float[Array, " tets"],
    positions: Float[Array, "nodes 3"],
    key: Key[Array, ""],
) -> Float[Array, " tets"]:
    """One step of water loss at the skin.

    Arguments:
        model: the static `Model`.
        params: ``mode`` picks the law (see `Params`).
        phi: water fractions before the step.
        positions: current node positions (physical mode shares the loss by
            the current area of the skin faces).
        key: PRNG key (``random`` mode only).

    Returns:
        Water fractions after the loss, floored at ``phi_min``.
    """
    owner = jnp.asarray(model.face_owner)
    n_tets = model.n_tets
    loss_multiplier = params.loss_multiplier
    if params.mode == "physical":
        total = transpiration_rate(params) * fruit_mass(model, params, phi)  # kg/s
        skin_area = face_areas(positions, jnp.asarray(model.boundary_faces))
        share = skin_area * loss_multiplier / jnp.sum(skin_area)
        lost = jax.ops.segment_sum(share, owner, num_segments=n_tets) * total * params.dt
        w0 = initial_water(model, params)
        has_water = w0 > 0
        dphi = jnp.where(has_water, lost / jnp.where(has_water, w0, 1.0), 0.0)
        new = phi - dphi
    else:
        if params.mode == "random":
            # Mean-preserving random rate per face and step (the thesis drew 1/rand()).
            loss_multiplier = loss_multiplier * jax.random.uniform(key, loss_multiplier.shape, loss_multiplier.dtype, 0.0, 2.0)
        log_keep = jnp.log1p(-params.rate * loss_multiplier * params.dt)
        new = phi * jnp.exp(jax.ops.segment_sum(log_keep, owner, num_segments=n_tets))
    return jnp.where(phi > params.phi_min, jnp.maximum(params.phi_min, new), phi)
