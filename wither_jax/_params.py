"""Parameters of a withering run: a pytree of arrays, differentiable leaf by leaf."""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float

from ._errors import WitherInputError
from ._fruits import Fruit
from ._parameter_table import PARAMETERS, check_parameters

MODES = ("physical", "constant", "random")
CONTRACTIONS = ("shape", "solve", "thesis")
#: Seconds in a day (run lengths are given in days, steps in seconds).
SECONDS_PER_DAY = 86400.0
DEFAULT_VOLUME_ITERATIONS = 0


class Params(eqx.Module):
    """Everything a rollout depends on besides the mesh and the state.

    Every array field is a leaf that `jax.grad` can differentiate; ``mode`` and
    ``contraction`` and ``volume_iterations`` are static (they pick code paths). Build one with
    `make_params`, which fills defaults from a `Fruit` and validates values. The
    leaves are scalars (``loss_multiplier``: (F,)); a batch of runs (`wither_jax.batch`)
    stacks them, every leaf with the same leading axes (``*batch``).

    Attributes:
        ks: transpiration coefficient, mg/(kg*s*MPa) (``physical`` mode).
        rate: loss rate k, 1/s (``constant`` and ``random`` modes).
        diffusivity: moisture diffusivity D of the flesh, m^2/s.
        shrinkage: beta in V* = V0 (1 - beta (1 - phi)).
        temperature: air (and fruit) temperature, degrees C.
        rh: relative humidity of the air, 0..1.
        vpl: vapour-pressure lowering at the skin surface (~0.98).
        water_content: initial water mass fraction X0.
        density: bulk density of the fruit, kg/m^3.
        phi_min: floor of the water fraction (thesis: 0.1).
        dt: time step, s.
        loss_multiplier: (F,) per-skin-face factor on the loss rate (skin porosity).
        mode: ``"physical"``, ``"constant"`` or ``"random"``.
        contraction: ``"shape"`` (default), ``"solve"`` or ``"thesis"``.
        volume_iterations: volume-projection sweeps after the ``shape`` mean
            or the ``solve`` step (0: none; ignored by ``thesis``).
    """

    ks: Float[Array, "*batch"]
    rate: Float[Array, "*batch"]
    diffusivity: Float[Array, "*batch"]
    shrinkage: Float[Array, "*batch"]
    temperature: Float[Array, "*batch"]
    rh: Float[Array, "*batch"]
    vpl: Float[Array, "*batch"]
    water_content: Float[Array, "*batch"]
    density: Float[Array, "*batch"]
    phi_min: Float[Array, "*batch"]
    dt: Float[Array, "*batch"]
    loss_multiplier: Float[Array, "*batch faces"]
    mode: str = eqx.field(static=True, default="physical")
    contraction: str = eqx.field(static=True, default="shape")
    volume_iterations: int = eqx.field(static=True, default=DEFAULT_VOLUME_ITERATIONS)


def make_params(
    model,
    fruit: Fruit,
    *,
    mode: str = "physical",
    contraction: str = "shape",
    volume_iterations: int = DEFAULT_VOLUME_ITERATIONS,
    ks: float | None = None,
    rate: float = PARAMETERS["rate"].default,
    diffusivity: float = PARAMETERS["diffusivity"].default,
    shrinkage: float | None = None,
    temperature: float = PARAMETERS["temperature"].default,
    rh: float = PARAMETERS["rh"].default,
    vpl: float = PARAMETERS["vpl"].default,
    phi_min: float = PARAMETERS["phi_min"].default,
    dt: float = PARAMETERS["dt"].default,
    loss_multiplier=None,
    dtype=None,
) -> Params:
    """Validated `Params` for a model, with the fruit's defaults.

    Defaults, units and bounds of every value are the rows of `wither_jax.PARAMETERS`;
    a value outside them raises `ParameterError` (a `WitherInputError`) naming the argument.

    Arguments:
        model: the `Model` (for the number of skin faces).
        fruit: supplies ``ks``, ``water_content`` and ``density`` defaults.
        mode: ``"physical"`` (Becker & Fricke transpiration), ``"constant"`` or
            ``"random"`` (the thesis's two modes, rate ``rate`` in 1/s).
        contraction: ``"shape"`` (rotation-aware rest shape, one weighted mean
            per step; default), ``"solve"`` (the same targets met by the whole
            mesh in the least-squares sense each step: the volume reached does
            not depend on the mesh; 11-18x the cost) or ``"thesis"`` (shrink
            towards the centroid, exact reproduction).
        volume_iterations: Jacobi sweeps of volume projection after the
            ``shape`` mean (0: the mean alone); more hold each tet's
            water-implied volume closer where drying is non-uniform.
        ks: transpiration coefficient, mg/(kg*s*MPa); default the fruit's.
        rate: loss rate k, 1/s, of the thesis modes.
        diffusivity: D, m^2/s.
        shrinkage: beta, in [0, 1/(1 - phi_min)) (the target volume stays positive at the
            water floor); default X0*rho/rho_water in physical mode, 1 in the thesis modes.
        temperature: degrees C, in [-10, 60].
        rh: relative humidity, in [0, 1].
        vpl: vapour-pressure lowering, in (0, 1].
        phi_min: water-fraction floor, in [0, 1).
        dt: time step, s.
        loss_multiplier: optional (F,) per-skin-face loss factors (default 1).
        dtype: float dtype of the leaves (default float32; float64 needs
            ``jax.config.update("jax_enable_x64", True)``).

    Returns:
        The `Params`.
    """
    if mode not in MODES:
        raise WitherInputError(f"unknown mode {mode!r}; choose one of {', '.join(MODES)}")
    if contraction not in CONTRACTIONS:
        raise WitherInputError(f"unknown contraction {contraction!r}; choose one of {', '.join(CONTRACTIONS)}")
    if isinstance(volume_iterations, bool) or int(volume_iterations) != volume_iterations or volume_iterations < 0:
        raise WitherInputError(f"volume_iterations must be a non-negative integer, got {volume_iterations!r}")
    dtype = resolve_dtype(dtype)
    given = dict(ks=ks, rate=rate, diffusivity=diffusivity, shrinkage=shrinkage, temperature=temperature, rh=rh, vpl=vpl,
                 water_content=fruit.water_content, density=fruit.density, phi_min=phi_min, dt=dt)
    values = {k: PARAMETERS[k].default_for(fruit, mode) if v is None else v for k, v in given.items()}
    # Traced values (make_params inside jax.grad / vmap) are not checked.
    values.update(check_parameters({k: v for k, v in values.items() if not isinstance(v, jax.core.Tracer)}, mode))
    if loss_multiplier is None:
        loss_multiplier = np.full(model.n_faces, PARAMETERS["loss_multiplier"].default)
    elif not isinstance(loss_multiplier, jax.core.Tracer):
        lm = np.asarray(loss_multiplier, dtype=np.float64)
        if lm.shape != (model.n_faces,):
            raise WitherInputError(f"loss_multiplier must have one value per skin face ({model.n_faces}), got shape {lm.shape}")
        for v in (lm.min(), lm.max()) if lm.size else ():
            PARAMETERS["loss_multiplier"].check(v)
        if mode != "physical" and lm.max() * values["rate"] * values["dt"] >= 1.0:
            raise WitherInputError("max(loss_multiplier)*rate*dt must be below 1; use a smaller dt")
    leaves = {k: jnp.asarray(v, dtype) for k, v in values.items()}
    return Params(loss_multiplier=jnp.asarray(loss_multiplier, dtype), mode=mode, contraction=contraction,
                  volume_iterations=int(volume_iterations), **leaves)


def resolve_dtype(dtype):
    """float32 by default; float64 only where x64 is enabled (we never enable it)."""
    dtype = jnp.dtype(jnp.float32 if dtype is None else dtype)
    if dtype == jnp.float64 and not jax.config.jax_enable_x64:
        raise WitherInputError('float64 needs jax.config.update("jax_enable_x64", True) before any JAX work')
    if dtype not in (jnp.float32, jnp.float64):
        raise WitherInputError(f"dtype must be float32 or float64, got {dtype}")
    return dtype
