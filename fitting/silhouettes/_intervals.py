"""The outline's model error in a silhouette fit's intervals, and whether each day's turn is seen
(`fitting.silhouettes._fit` adds them to its covariance and report; `IntervalOptions.outline_error`)."""

from __future__ import annotations


import numpy as np

from ..solvers._uncertainty import Z95
from ._space import FitSpace, SilhouetteData


TURN_IDENTIFIED_DEG = 5.0  # the turn whose effect on the silhouettes says whether a day's turn is seen at all


def _outline_error(data: SilhouetteData, silhouettes, r, jac, *, floor_px: float = 0.0, rest_from_first: bool = False) -> dict:
    """The outline's model error as a term of the intervals.

    Per time t, ``U_t`` is the residual rows' change when every outline of that time moves
    outward by 1 px (``w_i |grad S_i|`` on observation i's rows, 0 elsewhere), and ``c_t =
    U_t . r / U_t . U_t`` the px by which the fitted silhouettes of that time stand dilated
    (+) against their masks: what the fit could not take up of a size error of that time (a
    segmentation's rim, a rendering's bias, a model's mesh). Each time's error ``delta_t`` is
    the RMS of the ``c_t``, or ``floor_px / sqrt(n_t)`` where that is larger (``floor_px`` an
    independent bound on each observation's outline error, independent between its time's
    ``n_t`` observations: what the fit took up leaves no residual). Taken as an error of each
    time's outline, independent between times, it moves the fitted vector by ``(J^T J)^-1 J^T
    U_t delta_t`` per time, whose covariance ``(J^T J)^-1 [sum_t delta_t^2 (J^T U_t)(J^T
    U_t)^T] (J^T J)^-1`` is returned as a meat to add to the statistical one. With ``rest_from_first`` (the rest mesh measured from the
    earliest time's masks) that time's error moves every later time's predicted outline
    instead of its own: its direction is the sum of the later ``U_t``. Returns ``{"meat",
    "meat_residuals" (``rms_px`` alone, each time's own direction: the term without the floor
    and ``rest_from_first``), "rms_px", "by_time_px", "U", "times", "delta" (the RMS of the ``delta_t``), "delta_by_time_px",
    "floor_px", "rest_from_first"}``."""
    n_rows = [int(np.asarray(m).size) if data.rows is None else int(data.rows[i].shape[0]) for i, m in enumerate(data.masks)]
    start = np.concatenate([[0], np.cumsum(n_rows)])
    times = sorted({float(t) for t in np.asarray(data.times_s)})
    U = np.zeros((len(times), r.shape[0]))
    weights = np.asarray(data.weights, np.float64)
    for i, (t, s) in enumerate(zip(np.asarray(data.times_s), silhouettes)):
        gy, gx = np.gradient(np.asarray(s, np.float64))
        u = np.hypot(gx, gy).reshape(-1)
        if data.rows is not None:
            u = u[np.asarray(data.rows[i])]
        U[times.index(float(t)), start[i]:start[i + 1]] = weights[i] * u
    den = np.einsum("tm,tm->t", U, U)
    c = np.where(den > 0, U @ r / np.where(den > 0, den, 1.0), 0.0)
    rms = float(np.sqrt(np.mean(c * c)))
    n_obs = np.array([sum(float(t) == u for t in np.asarray(data.times_s)) for u in times])
    delta_t = np.maximum(rms, float(floor_px) / np.sqrt(n_obs))  # a time's n outlines average n independent errors
    moves = U.copy()
    if rest_from_first and len(times) > 1:
        moves[0] = U[1:].sum(axis=0)
    ju, ju_own = jac.T @ moves.T, jac.T @ U.T  # (p, T)
    return {"meat": (ju * delta_t**2) @ ju.T, "meat_residuals": rms**2 * ju_own @ ju_own.T, "rms_px": rms,
            "by_time_px": {f"{t / 86400:g}": float(v) for t, v in zip(times, c)}, "U": U, "times": times,
            "delta": float(np.sqrt(np.mean(delta_t**2))), "delta_by_time_px": {f"{t / 86400:g}": float(v) for t, v in zip(times, delta_t)},
            "floor_px": float(floor_px), "rest_from_first": bool(rest_from_first)}


def _turn_misfit(space: FitSpace, jac, outline) -> dict:
    """{column of a time's yaw: (model error, deg; mean outline move of a TURN_IDENTIFIED_DEG
    turn, px)}.

    The model error is the turn whose change of that time's silhouettes is as large (in the
    residuals' norm) as its whole outline moved by the outline error delta, ``delta |U_t| /
    |J_yaw,t|``. The mean move is ``TURN_IDENTIFIED_DEG sum |J_yaw,t| / sum U_t`` (the
    outline's mean normal speed under the turn, ``U_t`` summing to its length): a
    near-symmetric fruit hardly changes as it turns, so for it both say the turn is not seen,
    however small the turn's statistical error."""
    reg = space.registration
    if reg is None or "yaw_deg" not in reg.components:
        return {}
    k = len(reg.components)
    j0 = space.n_physics + space.n_offset + list(reg.components).index("yaw_deg")
    out = {}
    for n, t in enumerate(reg.times_s):
        j = j0 + k * n
        u = outline["U"][outline["times"].index(float(t))] if float(t) in outline["times"] else np.zeros(jac.shape[0])
        norm_j = float(np.linalg.norm(jac[:, j]))
        err = outline["delta"] * float(np.linalg.norm(u)) / norm_j if norm_j > 0 else float("inf")
        move = TURN_IDENTIFIED_DEG * float(np.abs(jac[:, j]).sum()) / float(u.sum()) if u.sum() > 0 else 0.0
        out[j] = (err, move)
    return out


def _turn_identified(turn, se_yaw: float, delta: float) -> bool:
    """A turn is identified when a TURN_IDENTIFIED_DEG turn moves the outline on average by at
    least the outline's model error ``delta`` and its 95 % interval is within +-TURN_IDENTIFIED_DEG."""
    return bool(turn[1] >= delta and Z95 * se_yaw <= TURN_IDENTIFIED_DEG)


def _turn_entry(v, s_, comps, turn, delta: float) -> dict:
    """A time's turn in fit.json: its model error, what a TURN_IDENTIFIED_DEG turn moves, whether it is identified; an
    unidentified turn's ci95 is every turn (its statistical one kept as ``ci95_statistical_yaw_deg``)."""
    y = list(comps).index("yaw_deg")
    err, move = turn
    identified = _turn_identified(turn, s_[y], delta)
    out = {"turn_model_error_deg": float(err), "turn_outline_move_px": float(move), "turn_identified": identified}
    if not identified:
        out["ci95_statistical_yaw_deg"] = [float(v[y] - Z95 * s_[y]), float(v[y] + Z95 * s_[y])]
    return out
