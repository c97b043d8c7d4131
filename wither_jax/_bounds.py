"""What a run can represent and what the machine can hold: the bounds inputs are checked against
before any work starts (plain Python: no JAX).

* `MAX_STEPS`: a rollout's step count. Time is carried in float32 by default (``time + dt`` each
  step, `wither_jax.step`), which counts whole steps exactly only up to 2**24; step indices are
  int32 where float64 is off. 2**24 hourly steps are ~1900 years, so no real drying experiment
  is near it, and a time past it (a typo, ``1e300`` days) is refused, not computed.
* `FRUIT_SIZE_M`: the largest extent of a fruit, metres. The smallest fruits worth a mesh (a
  currant, a grape seedling's berry) are a few millimetres; the largest (a record pumpkin) ~2 m.
  A mesh outside 1 mm .. 3 m is in other units (millimetres read as metres, or the reverse) far
  more often than it is a fruit; ``--allow-any-size`` (``any_size=True``) takes it as it is.
* `available_memory_bytes` and `check_memory`: what a file to be written (an image) may take.
"""

from __future__ import annotations

import math
import os

from ._errors import WitherInputError

#: Most steps in one rollout (float32 time counts whole steps exactly up to 2**24).
MAX_STEPS = 2**24
#: (smallest, largest) extent of a fruit's mesh, metres.
FRUIT_SIZE_M = (1e-3, 3.0)


def steps_to_reach(t_max_s: float, dt_s: float, what: str = "the last time") -> int:
    """Number of steps of ``dt_s`` that reach ``t_max_s`` (at least 1), refused past `MAX_STEPS`.

    Arguments:
        t_max_s: the latest time to simulate, s (finite, >= 0).
        dt_s: the time step, s (finite, > 0).
        what: how the time is said in the error (a file and its row, a flag).

    Returns:
        ``max(1, ceil(t_max_s / dt_s))`` (a time within 1e-9 steps of a whole step is that step).

    Raises:
        WitherInputError: a time that is not finite and >= 0, a step that is not finite and
            positive, or more than `MAX_STEPS` steps.
    """
    t, dt = float(t_max_s), float(dt_s)
    if not (math.isfinite(dt) and dt > 0):
        raise WitherInputError(f"the time step must be a positive number of seconds, got {dt:g}")
    if not (math.isfinite(t) and t >= 0):
        raise WitherInputError(f"{what} must be a finite time >= 0, got {t:g} s")
    steps = t / dt
    if steps > MAX_STEPS:
        raise WitherInputError(f"{what} ({t / 86400:.6g} days) takes {steps:.3g} steps of {dt:g} s; a run holds at most "
                               f"{MAX_STEPS} ({MAX_STEPS * dt / 86400 / 365.25:.4g} years at this step): check the time's units, or use a longer --dt")
    return max(1, math.ceil(steps - 1e-9))


def check_fruit_size(extent_m: float, source: str) -> None:
    """Refuse a mesh whose largest extent is outside `FRUIT_SIZE_M` (wrong units, most likely).

    Arguments:
        extent_m: the mesh's largest bounding-box extent, metres (after any scaling).
        source: the mesh, as said in the error.

    Raises:
        WitherInputError: an extent outside 1 mm .. 3 m, naming the rescaling flags.
    """
    lo, hi = FRUIT_SIZE_M
    e = float(extent_m)
    if lo <= e <= hi:
        return
    hint = ("millimetres read as metres? --scale 0.001 rescales them" if e > hi else
            "metres expected: rescale with --scale (e.g. 1000 from kilometres)")
    raise WitherInputError(f"{source}: the mesh is {e:.3g} m across, outside the {lo * 1e3:g} mm .. {hi:g} m of a fruit "
                           f"({hint}, or --size gives its width in metres; --allow-any-size takes it as it is)")


def available_memory_bytes() -> int:
    """Memory the system can give now (Linux ``MemAvailable``; else the free pages; else physical memory)."""
    try:
        with open("/proc/meminfo") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    try:
        return os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_AVPHYS_PAGES")
    except (ValueError, OSError, AttributeError):
        return 2**34  # 16 GiB: an unknown system is taken as a modest one


def check_memory(nbytes: float, what: str, advice: str) -> None:
    """Refuse work that needs more than half the memory available now (before it starts).

    Arguments:
        nbytes: the estimated peak memory, bytes.
        what: what needs it, as said in the error.
        advice: what to change, as said in the error.

    Raises:
        WitherInputError: ``nbytes`` above half of `available_memory_bytes`.
    """
    budget = 0.5 * available_memory_bytes()
    if not nbytes <= budget:
        raise WitherInputError(f"{what} needs ~{nbytes / 1e9:.3g} GB of memory, more than half of the {2 * budget / 1e9:.3g} GB "
                               f"available; {advice}")
