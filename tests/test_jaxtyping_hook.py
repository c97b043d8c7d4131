"""The test-time type checks are live: conftest.py's jaxtyping import hook has decorated
`wither_jax` and `fitting` with `@jaxtyped(typechecker=beartype)`, so a call that breaks
an annotation fails, even where the function itself would go on without complaint."""

import os

import jax
import jax.numpy as jnp
import jaxtyping
import numpy as np
import pytest

pytestmark = pytest.mark.skipif(os.environ.get("WITHER_TYPECHECK", "1") == "0",
                                reason="test-time type checks turned off (WITHER_TYPECHECK=0)")


def test_a_dtype_the_annotation_rules_out_fails():
    import wither_jax as wj

    celsius = jnp.asarray([20, 25])  # int: jnp would promote it and return two pressures
    with pytest.raises(jaxtyping.TypeCheckError, match="temperature_c"):
        wj.saturation_vapour_pressure(celsius)
    assert wj.saturation_vapour_pressure(celsius.astype(float)).shape == (2,)


def test_axes_of_one_name_must_agree():
    from fitting.silhouettes import soft_iou_loss

    pred = jnp.full((4, 5), 0.5)
    with pytest.raises(jaxtyping.TypeCheckError, match="target"):
        soft_iou_loss(pred, np.ones((1, 5)))  # "H W" for both: (1, 5) would broadcast
    with pytest.raises(jaxtyping.TypeCheckError, match="target"):
        jax.jit(soft_iou_loss)(pred, np.ones((1, 5)))  # under jit: checked at trace time
    assert float(soft_iou_loss(pred, np.ones((4, 5)))) == pytest.approx(0.5)


def test_without_typecheck_lets_the_call_through(without_typecheck):
    from fitting.silhouettes import soft_iou_loss

    # What a caller without the checks gets: the broadcast goes through.
    assert float(soft_iou_loss(jnp.full((4, 5), 0.5), np.ones((1, 5)))) == pytest.approx(0.5)
