"""The fit.json entries of a silhouette fit's nuisance parameters: each time's pose and each camera's
image offset, with their 95 % intervals and standard errors (`fitting.silhouettes._fit` reports them)."""

from __future__ import annotations

import numpy as np

from ..solvers._uncertainty import Z95
from ._intervals import _turn_entry
from ._registration import POSE_COMPONENTS
from ._space import FitSpace


def _pose_report(space: FitSpace, x, se, turns, delta: float, rivals):
    """The fitted poses by time and their fit.json entry (values, 95 % intervals, standard errors)."""
    reg = space.registration
    if reg is None:
        return {}, {"fitted": False}
    j0 = space.n_physics + space.n_offset
    comps = reg.components
    k = len(comps)
    poses, entries = {}, []
    for n, t in enumerate(reg.times_s):
        j = slice(j0 + k * n, j0 + k * (n + 1))
        v, s_ = x[j], se[j]
        poses[t] = v[-len(POSE_COMPONENTS):].copy()  # the rigid pose; a fitted size is in the entries
        yaw = j.start + list(comps).index("yaw_deg") if "yaw_deg" in comps else None
        entry_turn = {} if not turns or yaw is None else _turn_entry(v, s_, comps, turns[yaw], delta, rivals[yaw])
        ci = {c: [float(a - Z95 * b), float(a + Z95 * b)] for c, a, b in zip(comps, v, s_)}
        if entry_turn and not entry_turn["turn_identified"]:
            ci["yaw_deg"] = [float(v[list(comps).index("yaw_deg")]) - 180.0, float(v[list(comps).index("yaw_deg")]) + 180.0]
        entries.append({"time_s": t, "time_days": t / 86400, **{c: float(a) for c, a in zip(comps, v)},
                        **({"scale": float(np.exp(v[0]))} if reg.scale else {}),
                        "ci95": ci, "stderr": {c: float(b) for c, b in zip(comps, s_)}, **entry_turn})
    size = (" The silhouettes' size at each time was fitted too (log_scale, scale: a factor about the pivot, before "
            "the turn): it is not used to measure the physics." if reg.scale else "")
    return poses, {"fitted": True, "convention": "the fruit at each time moved from the reference frame: a turn of "
                   "yaw_deg about the vertical axis through the pivot, then a translation (x_mm, y_mm, z_mm) along "
                   "(e1, e2, axis)." + size, "axis": list(reg.axis), "scale": bool(reg.scale), "times": entries}


def _offset_report(space: FitSpace, x, se, corr):
    """The fitted offsets by camera and their fit.json entry (values, 95 % intervals, standard errors, px)."""
    p = space.n_physics
    if not space.n_offset:
        return {}, {"fitted": False}
    cams, offsets = {}, {}
    for k, name in enumerate(space.offset_cameras):
        j = slice(p + 2 * k, p + 2 * k + 2)
        v, s_ = x[j], se[j]
        offsets[name] = v.copy()
        cams[name] = {"value_px": v.tolist(), "ci95_px": [[float(a - Z95 * b), float(a + Z95 * b)] for a, b in zip(v, s_)],
                      "stderr_px": s_.tolist(),
                      "max_abs_correlation_with_physics": float(np.max(np.abs(corr[j, :p])))}
    return offsets, {"fitted": True, "convention": "pixels, x right, y down: each camera's fitted principal-point "
                     "correction, added to its principal_offset (the projected model moves by it)", "cameras": cams}
