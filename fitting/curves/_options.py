"""How a curve fit simulates its prediction and compares it with the target: a declared option
object, checked when it is made (the solver's options are `fitting.solvers.SolverOptions`)."""

from __future__ import annotations

import dataclasses
import math

from wither_jax import WitherInputError


@dataclasses.dataclass(frozen=True)
class CurveOptions:
    """The comparison of a curve fit (`fitting.curves.fit_curve`, `CurveObjective`).

    Attributes:
        save_every: rollout steps between the recorded rows the prediction is interpolated from.
        fit_scale: eliminate the mesh-to-fruit size ratio in closed form (the target's fruit need
            not be the mesh's size; `CurveObjective`); False: compare absolute values.
        smoothness: the weight of the loss-multiplier regulariser on neighbouring skin patches
            (used only when ``loss_multiplier`` is fitted).
    """

    save_every: int = 1
    fit_scale: bool = True
    smoothness: float = 1.0

    def __post_init__(self):
        if not (isinstance(self.save_every, int) and not isinstance(self.save_every, bool) and self.save_every >= 1):
            raise WitherInputError(f"save_every must be a positive integer, got {self.save_every!r}")
        if not isinstance(self.fit_scale, bool):
            raise WitherInputError(f"fit_scale must be True or False, got {self.fit_scale!r}")
        if not (math.isfinite(self.smoothness) and self.smoothness >= 0):
            raise WitherInputError(f"smoothness must be a number >= 0, got {self.smoothness!r}")
