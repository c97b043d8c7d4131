"""Crank's sphere solutions (J. Crank, The Mathematics of Diffusion, 2nd ed. 1975, §6.3).

Sphere of radius a, uniform initial concentration, Fourier number Fo = D t / a².
All functions return M_t / M_inf, the fraction of the initial content *removed*
(fraction remaining = 1 - M_t/M_inf).

* :func:`sphere_dirichlet` — surface held at zero (eq. 6.20)::

      M_t/M_inf = 1 - (6/pi²) sum_{n>=1} exp(-n² pi² Fo) / n²

* :func:`sphere_dirichlet_short_time` — the same solution by the error-function
  series (eq. 6.21), convergent fast for small Fo::

      M_t/M_inf = 6 sqrt(Fo) (1/sqrt(pi) + 2 sum_{n>=1} ierfc(n / sqrt(Fo))) - 3 Fo

* :func:`sphere_evaporation` — surface evaporation into zero ambient,
  -D dC/dr = alpha C at r = a (eq. 6.23), L = a alpha / D::

      M_t/M_inf = 1 - sum_{n>=1} 6 L² exp(-beta_n² Fo) / (beta_n² (beta_n² + L (L - 1)))

  with beta_n the positive roots of ``beta cot beta + L - 1 = 0``, one in each
  interval ((n-1) pi, n pi) (:func:`evaporation_roots`).

The number of series terms is chosen so that the truncated tail is below
exp(-45) * (6/pi²) sum 1/n² ~ 1e-19 at the smallest Fo asked for; that gives
far better than 1e-8 for Fo >= 0.005 (about 30 terms there).
"""

from __future__ import annotations

import numpy as np
from scipy.optimize import brentq
from scipy.special import erfc

_TAIL_EXPONENT = 45.0
_MAX_TERMS = 200_000


def _n_terms(fo_min: float) -> int:
    """Terms n such that (n-1)² pi² Fo >= 45 for every requested Fo."""
    if fo_min <= 0:
        raise ValueError("the series need Fo > 0 (use Fo = 0 -> 0 separately)")
    n = int(np.ceil(np.sqrt(_TAIL_EXPONENT / fo_min) / np.pi)) + 2
    return min(max(n, 5), _MAX_TERMS)


def _as_fo(fo):
    fo = np.asarray(fo, dtype=np.float64)
    if np.any(fo < 0):
        raise ValueError("Fourier number must be >= 0")
    return fo


def sphere_dirichlet(fo, n_terms: int | None = None):
    """Eq. 6.20: fraction removed, surface concentration held at zero."""
    fo = _as_fo(fo)
    out = np.zeros_like(fo)
    pos = fo > 0
    if np.any(pos):
        f = fo[pos]
        N = n_terms or _n_terms(float(f.min()))
        n = np.arange(1, N + 1, dtype=np.float64)
        s = np.exp(-np.multiply.outer(f, n**2 * np.pi**2)) / n**2
        out[pos] = 1.0 - 6.0 / np.pi**2 * s.sum(axis=-1)
    return out if out.ndim else float(out)


def _ierfc(x):
    return np.exp(-x * x) / np.sqrt(np.pi) - x * erfc(x)


def sphere_dirichlet_short_time(fo, n_terms: int = 20):
    """Eq. 6.21 (error-function series of eq. 6.20); accurate for small Fo."""
    fo = _as_fo(fo)
    out = np.zeros_like(fo)
    pos = fo > 0
    if np.any(pos):
        f = fo[pos]
        n = np.arange(1, n_terms + 1, dtype=np.float64)
        s = _ierfc(np.multiply.outer(1.0 / np.sqrt(f), n)).sum(axis=-1)
        out[pos] = 6.0 * np.sqrt(f) * (1.0 / np.sqrt(np.pi) + 2.0 * s) - 3.0 * f
    return out if out.ndim else float(out)


def evaporation_roots(L: float, n: int) -> np.ndarray:
    """First ``n`` positive roots of beta cot beta + L - 1 = 0 (L > 0).

    Solved as beta cos beta + (L - 1) sin beta = 0 (same roots in the open
    intervals, no poles), bracketed in ((k-1) pi, k pi) with brentq.
    """
    if not L > 0:
        raise ValueError("L = a alpha / D must be > 0")

    def g(b):
        return b * np.cos(b) + (L - 1.0) * np.sin(b)

    roots = np.empty(n)
    for k in range(1, n + 1):
        lo = (k - 1) * np.pi if k > 1 else 0.0
        hi = k * np.pi
        if k == 1:
            # g(b) ~ L b near 0: start just above 0, where g > 0.
            lo = min(1e-6, np.sqrt(3.0 * L) * 1e-3) if L < 1 else 1e-6
        roots[k - 1] = brentq(g, lo, hi, xtol=1e-15, rtol=4 * np.finfo(float).eps, maxiter=200)
    return roots


def sphere_evaporation(fo, L: float, n_terms: int | None = None):
    """Eq. 6.23: fraction removed with surface evaporation, L = a alpha / D.

    ``L = inf`` gives the Dirichlet solution (eq. 6.20).
    """
    if np.isinf(L):
        return sphere_dirichlet(fo, n_terms)
    fo = _as_fo(fo)
    out = np.zeros_like(fo)
    pos = fo > 0
    if np.any(pos):
        f = fo[pos]
        N = n_terms or _n_terms(float(f.min()))
        b = evaporation_roots(L, N)
        coef = 6.0 * L**2 / (b**2 * (b**2 + L * (L - 1.0)))
        s = np.exp(-np.multiply.outer(f, b**2)) * coef
        out[pos] = 1.0 - s.sum(axis=-1)
    return out if out.ndim else float(out)
