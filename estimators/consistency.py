"""Consistency of an estimate with its covariance: NEES and its chi-square band.

An estimator is consistent when its error ``e = x_hat - x`` is as large as its covariance
``P`` says. For Gaussian errors with covariance ``P`` the normalized estimation error squared
``NEES = e^T P^-1 e`` is chi-square distributed with ``dof = dim(x)`` degrees of freedom; the
mean NEES over ``n_runs`` independent runs, times ``n_runs``, is chi-square with
``n_runs dof`` degrees of freedom (Bar-Shalom, Li, Kirubarajan, *Estimation with Applications
to Tracking and Navigation*, 2001, sec. 5.4.2). A mean above the band: the covariance is too
small (overconfident); below: too large.
"""

from __future__ import annotations

import numpy as np
from scipy import linalg, stats

from estimators.regressor import as_covariance, require_positive

# A filter's covariance is symmetric only to round-off, which grows with its condition number
# (RLS with a weak wheel direction: ~1e-10 of the largest entry after a few hundred updates).
ROUND_OFF_ASYMMETRY = 1e-6


def nees(x_hat: np.ndarray, x_true: np.ndarray, P: np.ndarray) -> float:
    """Normalized estimation error squared ``e^T P^-1 e``, ``e = x_hat - x_true``.

    Solved with the Cholesky factor ``P = L L^T`` (``|L^-1 e|^2``), never with ``P^-1``: an
    ill-conditioned ``P`` (well-known and poorly known directions together, as for ``theta``
    with a weakly excited wheel direction) loses less precision.

    Parameters
    ----------
    x_hat, x_true : (d,) arrays
        Estimate and truth (e.g. ``theta_hat`` and ``theta``), same units.
    P : (d, d) array
        Error covariance of ``x_hat``, symmetric positive definite; asymmetry up to
        ``ROUND_OFF_ASYMMETRY`` of its largest entry is round-off and is averaged out.

    Returns
    -------
    nees : float
    """
    x_hat, x_true = np.asarray(x_hat, dtype=float), np.asarray(x_true, dtype=float)
    if x_hat.ndim != 1 or x_hat.size == 0 or not np.all(np.isfinite(x_hat)):
        raise ValueError(f"x_hat must be a finite 1-D array, got shape {x_hat.shape}")
    d = x_hat.size
    if x_true.shape != (d,) or not np.all(np.isfinite(x_true)):
        raise ValueError(f"x_true must be a finite ({d},) array like x_hat, got shape {x_true.shape}")
    P = as_covariance(P, d, "P", symmetry_rtol=ROUND_OFF_ASYMMETRY)
    L = np.linalg.cholesky(0.5 * (P + P.T))
    z = linalg.solve_triangular(L, x_hat - x_true, lower=True)
    return float(z @ z)


def chi2_band(dof: int, n_runs: int, level: float = 0.95) -> tuple[float, float]:
    """Two-sided acceptance band of the mean NEES over ``n_runs`` independent runs.

    ``n_runs * mean ~ chi2(n_runs * dof)``, so the band is
    ``chi2.ppf((1 -+ level) / 2, n_runs dof) / n_runs``; it narrows around ``dof`` as
    ``n_runs`` grows.

    Parameters
    ----------
    dof : int
        Degrees of freedom of one NEES (the state dimension), >= 1.
    n_runs : int
        Number of independent runs averaged, >= 1.
    level : float
        Probability that a consistent estimator's mean NEES falls inside, in (0, 1).

    Returns
    -------
    (low, high) : tuple of float
    """
    for name, value in (("dof", dof), ("n_runs", n_runs)):
        if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
            raise ValueError(f"{name} must be an integer >= 1, got {value!r}")
    level = require_positive("level", level)
    if level >= 1:
        raise ValueError(f"level must lie in (0, 1), got {level!r}")
    low, high = stats.chi2.ppf([(1 - level) / 2, (1 + level) / 2], n_runs * dof) / n_runs
    return float(low), float(high)
