"""The dynamic state of a withering fruit: what one step reads and writes."""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
from jaxtyping import Array, Float, Int, Key

from ._params import Params
from ._topology import Model


class State(eqx.Module):
    """Positions, water and clock of a fruit at one instant.

    Attributes:
        positions: (N, 3) node positions, m.
        phi: (T,) water fraction of each tet (1 = initial water).
        time: elapsed time, s.
        key: PRNG key for the ``random`` loss mode.
        move_warmstart: (N, 3) the last step's ``solve``-contraction move, m: the
            first iterate of the next step's linear solve (a warm start, as MJX's
            ``qacc_warmstart``; it changes the iterations, not the result). Zeros
            at rest and in the other contractions.
    """

    positions: Float[Array, "nodes 3"]
    phi: Float[Array, " tets"]
    time: Float[Array, ""]
    key: Key[Array, ""]
    move_warmstart: Float[Array, "nodes 3"]


def init_state(model: Model, params: Params, *, seed: int | Int[Array, ""] = 0) -> State:
    """The rest state: rest positions, full water, time 0.

    Arguments:
        model: the static `Model`.
        params: used for the float dtype.
        seed: seed of the ``random`` mode's key (reproducible runs); an integer array
            under `jax.vmap` (a batch of runs).

    Returns:
        The `State` at rest.
    """
    dtype = params.dt.dtype
    return State(
        positions=jnp.asarray(model.rest_nodes, dtype),
        phi=jnp.ones(model.n_tets, dtype),
        time=jnp.zeros((), dtype),
        key=jax.random.key(seed),
        move_warmstart=jnp.zeros((model.n_nodes, 3), dtype),
    )
