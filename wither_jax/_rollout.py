"""Rollouts: many steps under ``lax.scan``, observables saved every N steps.

`rollout` is one pure, jit-able, differentiable function. Each step is
rematerialised under ``jax.checkpoint``, so reverse mode keeps one state per
step (~270 MB for 1000 steps of a 43k-tet fruit) instead of every intermediate;
a second checkpoint level per saved chunk would cut that further but costs a
third forward pass (measured: 8.4x vs 7.1x the forward time on 4.5k tets).
`simulate` runs the same chunks from Python with a progress bar, for the CLI
and notebooks.
"""

from __future__ import annotations

import math

import equinox as eqx
import jax
import jax.numpy as jnp
from jaxtyping import Array, Float

from ._observables import Observables, observe
from ._params import Params
from ._state import State
from ._step import step
from ._topology import Model


class Curve(eqx.Module):
    """A rollout's record: row 0 is the start, row i the state after i*save_every steps.

    Attributes:
        step: (S,) step number of each row.
        observables: `Observables` with a leading (S,) axis.
        positions: (S, N, 3) positions per row, or None when not saved.
        phi: (S, T) water fractions per row, or None when not saved.
    """

    step: Array
    observables: Observables
    positions: Float[Array, "rows nodes 3"] | None = None
    phi: Float[Array, "rows tets"] | None = None


def _record(model, params, state, save_fields):
    obs = observe(model, params, state)
    return obs, (state.positions if save_fields else None), (state.phi if save_fields else None)


def _advance(model: Model, params: Params, state: State, n: int) -> State:
    body = jax.checkpoint(lambda s, _: (step(model, params, s), None))
    state, _ = jax.lax.scan(body, state, None, length=n)
    return state


def _rows(model, params, state, n_rows, save_every, save_fields):
    def chunk(s, _):
        s = _advance(model, params, s, save_every)
        return s, _record(model, params, s, save_fields)

    return jax.lax.scan(chunk, state, None, length=n_rows)


def _row_record(model, params, state, save_fields):
    """`_record` of one state, with a leading (1,) row axis."""
    return jax.tree.map(lambda a: a[None], _record(model, params, state, save_fields))


def _curve(chunks, n_steps: int, save_every: int) -> Curve:
    """Concatenate row chunks (each with a leading axis) into a `Curve`."""
    obs, pos, phi = jax.tree.map(lambda *a: jnp.concatenate(a), *chunks)
    n_full, tail = divmod(n_steps, save_every)
    steps = jnp.arange(n_full + 1) * save_every
    if tail:
        steps = jnp.concatenate([steps, jnp.array([n_steps])])
    return Curve(step=steps, observables=obs, positions=pos, phi=phi)


def rollout(
    model: Model,
    params: Params,
    state: State,
    n_steps: int,
    save_every: int = 1,
    save_fields: bool = False,
) -> tuple[State, Curve]:
    """Run ``n_steps`` steps and record the observables every ``save_every`` steps.

    Pure and jit-able (``model``, ``n_steps``, ``save_every`` and ``save_fields``
    are static); differentiate it with ``jax.grad`` / ``jax.jvp`` / ``jax.jacfwd``.

    Arguments:
        model: the static `Model`.
        params: the `Params`.
        state: the initial `State` (e.g. `init_state`).
        n_steps: number of steps.
        save_every: steps between saved rows; a last row is added at ``n_steps``
            when it is not a multiple.
        save_fields: also save positions and water fractions at every row.

    Returns:
        ``(final_state, curve)``.
    """
    if n_steps < 0 or save_every < 1:
        raise ValueError("n_steps must be >= 0 and save_every >= 1")
    n_full, tail = divmod(n_steps, save_every)
    chunks = [_row_record(model, params, state, save_fields)]
    state, rest = _rows(model, params, state, n_full, save_every, save_fields)
    chunks.append(rest)
    if tail:
        state = _advance(model, params, state, tail)
        chunks.append(_row_record(model, params, state, save_fields))
    return state, _curve(chunks, n_steps, save_every)


_jit_rows = eqx.filter_jit(_rows)
_jit_advance = eqx.filter_jit(_advance)
# The start's and the tail's records and the concatenation, each one program (op by op they were ~30
# small programs, each compiled on its own: ~1.5 s of a run's start on 2 cores).
_jit_row_record = eqx.filter_jit(_row_record)
_jit_curve = eqx.filter_jit(_curve)


def simulate(
    model: Model,
    params: Params,
    state: State,
    n_steps: int,
    save_every: int = 1,
    save_fields: bool = False,
    progress: bool = True,
    description: str = "simulating",
    timing: dict | None = None,
) -> tuple[State, Curve]:
    """`rollout` run from Python in chunks, with a progress bar (not differentiable).

    Same arguments and results as `rollout`, plus ``progress`` (show a tqdm bar),
    ``description`` (its label) and ``timing``: if a dict, it receives
    ``ms_per_step`` measured on the chunks after the first (compiling) one.
    Rows come from a jitted ``lax.scan`` over up to ~1/50 of the run, so a
    run compiles at most three times whatever ``n_steps`` is.
    """
    import time

    from tqdm.auto import tqdm

    n_full, tail = divmod(n_steps, save_every)
    per_call = max(1, math.ceil(n_full / 50))
    chunks = [_jit_row_record(model, params, state, save_fields)]
    timed_s, timed_steps = 0.0, 0
    with tqdm(total=n_steps, desc=description, unit="step", disable=not progress, leave=False) as bar:
        done = 0
        while done < n_full:
            n = min(per_call, n_full - done)
            t0 = time.perf_counter()
            state, rec = jax.block_until_ready(_jit_rows(model, params, state, n, save_every, save_fields))
            if done > 0 and n == per_call:
                timed_s += time.perf_counter() - t0
                timed_steps += n * save_every
            chunks.append(rec)  # concatenated once at the end
            done += n
            bar.update(n * save_every)
        if tail:
            state = _jit_advance(model, params, state, tail)
            chunks.append(_jit_row_record(model, params, state, save_fields))
            bar.update(tail)
    if timing is not None:
        timing["ms_per_step"] = 1e3 * timed_s / timed_steps if timed_steps else None
    return state, _jit_curve(chunks, n_steps, save_every)
