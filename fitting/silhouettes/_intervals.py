"""What a silhouette fit's intervals are made of: the sandwich's parts (the tiles' cluster-robust meat,
the statistical one, the outline's model error), the masks' variance inflation that weights them
against scale readings, and whether each day's turn is seen (`fitting.silhouettes._fit` adds them to
its covariance and report; `IntervalOptions`)."""

from __future__ import annotations


import equinox as eqx
import jax.numpy as jnp
import numpy as np

from ..solvers._options import IntervalOptions
from ..solvers._uncertainty import Z95, cluster_meat, covariance
from ._space import FitSpace, SilhouetteData


TURN_IDENTIFIED_DEG = 5.0  # the turn whose effect on the silhouettes says whether a day's turn is seen at all
#: The turns about each time's fitted one at which `turn_rivals` looks for another turn that fits as well, deg.
TURN_SCAN_DEG = tuple(float(a) for a in range(-90, 91, 5))
#: A rival turn (at least 2 TURN_IDENTIFIED_DEG from the fitted one) fits "as well" when its residual sum of
#: squares over that time's photos is below this many times the fitted turn's: within the misfit the
#: fitted turn itself leaves (the rest surface's shape error, the masks' error), it cannot be excluded.
TURN_RIVAL_RATIO = 2.0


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


@eqx.filter_jit
def _curve_of(objective, x):
    return objective._curve(x)


@eqx.filter_jit
def _residuals_on(objective, curve, x, data):
    return objective.residuals_on(curve, x, data)[0]


def turn_rivals(objective, x, data: SilhouetteData, space: FitSpace) -> dict:
    """{column of a time's yaw: (the offset from it of the best other turn, deg; that turn's residual sum
    of squares over the time's photos, over the fitted turn's)}.

    Every time's yaw is offset by each of `TURN_SCAN_DEG` at once (a time's residual rows depend on
    its own pose alone), the rest of ``x`` held, and each time's sum of squares compared with its
    own at the fit; the rival is the lowest at least 2 `TURN_IDENTIFIED_DEG` away. A near-symmetric
    fruit whose rest surface errs fits its photos about as well turned tens of degrees away, where
    the local test (`_turn_misfit`) sees a well-curved minimum: measured on a pear, turns 40-50 deg
    off with intervals of +-2 deg (benchmarks/RESULTS.md).

    Arguments:
        objective: the fit's `SilhouetteObjective` (its residuals: the silhouette rows first, observation by
            observation). A turn changes no physics, so every turn is rendered on the fit's own rollout.
        x: the fitted vector.
        data, space: the fit's.
    """
    reg = space.registration
    if reg is None or "yaw_deg" not in reg.components:
        return {}
    k = len(reg.components)
    cols = [space.n_physics + space.n_offset + list(reg.components).index("yaw_deg") + k * n for n in range(len(reg.times_s))]
    per_obs = [int(np.asarray(m).size) if data.rows is None else int(data.rows[i].shape[0]) for i, m in enumerate(data.masks)]
    start = np.concatenate([[0], np.cumsum(per_obs)])
    obs_times = np.asarray(data.times_s, np.float64)

    def by_time(r):
        r2 = np.asarray(r, np.float64)[:start[-1]] ** 2
        return np.array([sum(r2[start[i]:start[i + 1]].sum() for i in np.flatnonzero(obs_times == float(t))) for t in reg.times_s])

    dtype = jnp.asarray(x).dtype
    curve = _curve_of(objective, x)

    def residuals(z):
        return _residuals_on(objective, curve, jnp.asarray(z, dtype), data)

    x = np.asarray(x, np.float64)
    at_fit = by_time(residuals(x))
    best = {j: (float("nan"), float("inf")) for j in cols}
    for a in TURN_SCAN_DEG:
        if abs(a) < 2 * TURN_IDENTIFIED_DEG:
            continue
        z = x.copy()
        z[cols] += a
        for n, (j, rss) in enumerate(zip(cols, by_time(residuals(z)))):
            ratio = rss / at_fit[n] if at_fit[n] > 0 else float("inf")
            if ratio < best[j][1]:
                best[j] = (a, float(ratio))
    return best


def _turn_identified(turn, se_yaw: float, delta: float, rival) -> bool:
    """A turn is identified when a TURN_IDENTIFIED_DEG turn moves the outline on average by at
    least the outline's model error ``delta``, its 95 % interval is within +-TURN_IDENTIFIED_DEG,
    and no rival turn (`turn_rivals`: ``(offset, ratio)``) fits within TURN_RIVAL_RATIO of it."""
    return bool(turn[1] >= delta and Z95 * se_yaw <= TURN_IDENTIFIED_DEG and rival[1] >= TURN_RIVAL_RATIO)


def _turn_entry(v, s_, comps, turn, delta: float, rival) -> dict:
    """A time's turn in fit.json: its model error, what a TURN_IDENTIFIED_DEG turn moves, the best rival turn,
    whether it is identified; an unidentified turn's ci95 is every turn (its statistical one kept as
    ``ci95_statistical_yaw_deg``)."""
    y = list(comps).index("yaw_deg")
    err, move = turn
    identified = _turn_identified(turn, s_[y], delta, rival)
    out = {"turn_model_error_deg": float(err), "turn_outline_move_px": float(move), "turn_identified": identified,
           "turn_rival_offset_deg": float(rival[0]), "turn_rival_misfit_ratio": float(rival[1])}
    if not identified:
        out["ci95_statistical_yaw_deg"] = [float(v[y] - Z95 * s_[y]), float(v[y] + Z95 * s_[y])]
    return out


def _interval_meat(objective, data: SilhouetteData, silhouettes, r, jac, jtj, sigma2: float, options: IntervalOptions):
    """The intervals' sandwich parts at ``(r, jac)``: ``(meat, n_clusters, robust, stat_meat, outline)``, the
    tiles' cluster-robust meat and count, whether it is used (``options.kind == "cluster"`` with at least
    two tiles a column), the statistical meat (that, or ``sigma2 J^T J``) and the outline's model error
    (`_outline_error`, None where ``options.outline_error`` is off)."""
    meat, n_clusters = cluster_meat(jac, r, objective.row_clusters(data, options.cluster_px))
    robust = options.kind == "cluster" and n_clusters >= 2 * jac.shape[1]
    stat_meat = meat if robust else sigma2 * jtj
    outline = (_outline_error(data, silhouettes, r, jac, floor_px=options.outline_floor_px,
                              rest_from_first=options.rest_from_first) if options.outline_error else None)
    return meat, n_clusters, robust, stat_meat, outline


def _masks_variance_inflation(objective, data: SilhouetteData, r, jac, silhouettes, sigma_s: float, p: int,
                              options: IntervalOptions) -> float | None:
    """How much the masks' correlated errors widen what they say of the physics, at the masks-alone fit
    (its residuals ``r`` and Jacobian ``jac``, the physics' ``p`` columns first).

    The ratio, largest over the physics' parameters, of each one's variance by the intervals' own
    sandwich (the tiles' cluster-robust spread, plus the outline's model error) to its variance with
    every informative pixel independent at noise ``sigma_s``. The joint fit weights the masks by
    ``sigma_s`` times its root, so that each block counts by its honest variance (inverse-variance
    weighting); at least 1. None where no parameter's ratio is finite (the fit then counts the
    pixels as independent, and ``stats["mass"]["masks_variance_inflation"]`` says None).
    """
    jtj = jac.T @ jac
    _, _, _, total, outline = _interval_meat(objective, data, silhouettes, r, jac, jtj, sigma_s ** 2, options)
    if outline is not None:
        total = total + outline["meat"]
    white = np.diag(covariance(jtj, sigma_s ** 2))[:p]
    honest = np.diag(covariance(jtj, sigma_s ** 2, total))[:p]
    seen = np.isfinite(honest) & (white > 0)
    ratio = honest[seen] / white[seen]
    return float(max(1.0, ratio.max())) if ratio.size else None
