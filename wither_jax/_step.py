"""One pure step of the simulation: ``step(model, params, state) -> state``.

Stages, each reading what the previous one wrote (thesis §5.5's loop):
1. water loss at the skin, 2. diffusion, 3. target volumes, 4.-5. contraction
and the segment mean. The state after the step carries time + dt.
"""

from __future__ import annotations

import jax

from ._contraction import contract_warm
from ._diffusion import diffuse
from ._params import Params
from ._state import State
from ._topology import Model
from ._transpiration import lose_water


def step(model: Model, params: Params, state: State) -> State:
    """Advance the fruit by one time step ``params.dt``.

    Arguments:
        model: the static `Model` (hashable; static under ``eqx.filter_jit``).
        params: the `Params`.
        state: the `State` before the step.

    Returns:
        The `State` after the step.
    """
    key, sub = jax.random.split(state.key)
    phi = lose_water(model, params, state.phi, state.positions, sub)
    phi = diffuse(model, phi, params.diffusivity, params.dt)
    positions, move = contract_warm(model, params, state.positions, phi, state.move_warmstart)
    return State(positions=positions, phi=phi, time=state.time + params.dt, key=key, move_warmstart=move)
