"""What a rollout records about a fruit: volume, water, mass, skin, inversions."""

from __future__ import annotations

import equinox as eqx
import jax.numpy as jnp
from jaxtyping import Array, Float, Int

from ._geometry import face_areas, tet_volumes
from ._params import Params
from ._state import State
from ._topology import FLESH, Model
from ._transpiration import fruit_mass, initial_water


class Observables(eqx.Module):
    """Scalar figures of a state (leading axes: saved rows, when stacked).

    Attributes:
        time_s: elapsed time, s.
        volume_m3: total volume of the tet mesh.
        water_fraction: total water / initial water.
        water_mass_kg: water left in the flesh.
        mass_kg: fruit mass.
        skin_water: area-weighted mean water fraction of the tets under the skin.
        skin_area_m2: total skin area.
        inverted_tets: number of tets with non-positive volume.
    """

    time_s: Float[Array, "..."]
    volume_m3: Float[Array, "..."]
    water_fraction: Float[Array, "..."]
    water_mass_kg: Float[Array, "..."]
    mass_kg: Float[Array, "..."]
    skin_water: Float[Array, "..."]
    skin_area_m2: Float[Array, "..."]
    inverted_tets: Int[Array, "..."]


def observe(model: Model, params: Params, state: State) -> Observables:
    """The `Observables` of one state."""
    vol = tet_volumes(state.positions, jnp.asarray(model.tets))
    area = face_areas(state.positions, jnp.asarray(model.boundary_faces))
    w0 = initial_water(model, params)
    flesh_v0 = jnp.where(jnp.asarray(model.material == FLESH), jnp.asarray(model.rest_volume, vol.dtype), 0.0)
    skin_phi = state.phi[jnp.asarray(model.face_owner)]
    return Observables(
        time_s=state.time,
        volume_m3=jnp.sum(vol),
        water_fraction=jnp.sum(flesh_v0 * state.phi) / jnp.sum(flesh_v0),
        water_mass_kg=jnp.sum(w0 * state.phi),
        mass_kg=fruit_mass(model, params, state.phi),
        skin_water=jnp.sum(area * skin_phi) / jnp.sum(area),
        skin_area_m2=jnp.sum(area),
        inverted_tets=jnp.sum(vol <= 0).astype(jnp.int32),
    )
