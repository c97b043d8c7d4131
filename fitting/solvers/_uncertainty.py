"""How sure a least-squares fit is: Gauss-Newton and cluster-robust covariances.

Gauss-Newton (Laplace): ``Cov(x) = (J^T J)^-1 sigma^2``, right when the residuals
are independent with one variance. Silhouette residuals are not: a mask's outline
pixels move together (a jittered boundary is filled, a coarse mesh misses the
outline along a whole face), so counting them as independent makes intervals too
narrow. The cluster-robust ("sandwich") covariance

    Cov(x) = B^-1 M B^-1,  B = J^T J,  M = G/(G-1) sum_c (s_c - s_mean)(s_c - s_mean)^T,

with ``s_c = sum_{i in c} J_i r_i`` the score of cluster ``c`` (e.g. one image
tile of one camera, over all times), lets residuals correlate freely inside a
cluster and takes their size from the residuals themselves (White 1980; Liang &
Zeger 1986). Rows of a prior (regulariser) stay in ``B`` and out of ``M``.
"""

from __future__ import annotations

import numpy as np

CONDITION_LIMIT = 1e10
Z95 = 1.959963984540054


def cluster_meat(jac, r, clusters):
    """The sandwich's middle: the spread of the clusters' scores.

    Arguments:
        jac: (m, p) Jacobian of the residuals.
        r: (m,) residuals.
        clusters: (m,) integer cluster of each row; negative rows (a prior's) are left out.

    Returns:
        ``(meat (p, p), n_clusters)``; clusters whose rows neither move nor miss
        (zero score) carry nothing and are not counted.
    """
    jac, r, clusters = np.asarray(jac, np.float64), np.asarray(r, np.float64), np.asarray(clusters)
    keep = (clusters >= 0) & (r != 0)  # a row with no residual adds nothing to its cluster's score
    _, inv = np.unique(clusters[keep], return_inverse=True)
    scores = np.zeros((int(inv.max()) + 1 if inv.size else 0, jac.shape[1]))
    np.add.at(scores, inv, jac[keep] * r[keep, None])
    scores = scores[np.any(scores != 0, axis=1)]
    g = len(scores)
    if g < 2:
        return np.full((jac.shape[1],) * 2, np.nan), g
    centred = scores - scores.mean(axis=0)
    return centred.T @ centred * (g / (g - 1)), g


def covariance(jtj, sigma2: float, meat=None):
    """``(J^T J)^+ sigma2``, or with ``meat`` the sandwich ``(J^T J)^+ meat (J^T J)^+`` (NaN if not finite).

    Takes the (p, p) ``J^T J`` rather than J, so that callers needing both covariances
    form the (n, p) product once."""
    if not np.all(np.isfinite(jtj)):
        return np.full(jtj.shape, np.nan)
    inv = np.linalg.pinv(jtj)
    return inv * sigma2 if meat is None else inv @ meat @ inv


def standard_errors(cov):
    """Square roots of a covariance's diagonal (rounding's tiny negatives read as 0)."""
    return np.sqrt(np.clip(np.diag(cov), 0, None))


def gauss_newton_uncertainty(jac, sigma2: float, labels: list[str], what: str, warnings: list[str], *, meat=None,
                             jtj=None):
    """Covariance of the fitted vector, and what it can say.

    Arguments:
        jac: (n, p) Jacobian of the residuals at the fit, in the solver's coordinates.
        sigma2: residual variance (1 when residuals are already divided by their sigma).
        labels: parameter labels, for the warnings.
        what: what was fitted ("the curve", "the silhouettes"), for the warnings.
        warnings: list the identifiability warning is appended to.
        meat: optional (p, p) `cluster_meat`: gives the cluster-robust
            ``(J^T J)^-1 meat (J^T J)^-1`` instead of ``(J^T J)^-1 sigma2``.
        jtj: ``jac.T @ jac`` if the caller already has it.

    Returns:
        ``(condition_number, identifiable, stderr (p,), correlation (p, p))``; the
        standard error is inf along directions J^T J does not determine.
    """
    p = jac.shape[1]
    jtj = jac.T @ jac if jtj is None else jtj
    finite = bool(np.all(np.isfinite(jtj)))
    eig = np.linalg.eigvalsh(jtj) if finite else np.array([np.nan])
    cond = float(eig.max() / eig.min()) if np.all(np.isfinite(eig)) and eig.min() > 0 else float("inf")
    zero_cols = [labels[j] for j in range(p) if not np.any(jac[:, j])]
    identifiable = cond < CONDITION_LIMIT and not zero_cols
    if not identifiable:
        worst = np.linalg.eigh(jtj)[1][:, 0] if finite else np.zeros(p)
        combo = " and ".join(lab for lab, w in zip(labels, worst) if abs(w) > 0.3) or "some parameters"
        plural = what.endswith("s")  # "the silhouettes", "the curve"
        msg = f"identifiability: J^T J is near singular (condition number {cond:.3g}); {what} {'do' if plural else 'does'} not determine {combo}"
        if zero_cols:
            msg += f" ({', '.join(zero_cols)} {'have' if len(zero_cols) > 1 else 'has'} no effect on {what})"
        many = " and " in combo or combo == "some parameters"
        warnings.append(msg + f"; {'their intervals are' if many else 'its interval is'} not meaningful")
    cov = covariance(jtj, sigma2, meat)
    se = standard_errors(cov)
    if not identifiable:
        se = np.where(np.diag(jtj) <= (eig.max() if np.all(np.isfinite(eig)) else 0) / CONDITION_LIMIT, np.inf, se)
    with np.errstate(invalid="ignore", divide="ignore"):
        corr = cov / np.outer(se, se)
    np.fill_diagonal(corr, 1.0)
    return cond, identifiable, se, corr
