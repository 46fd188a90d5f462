"""The linear momentum model of the wheel array, ``h_B = Y_1(nu) theta`` (eq. 4).

``theta = [a_1; a_2; ...; a_n]`` (3n,) stacks the wheel spin axes in the bus frame B,
``nu`` (n,) [rad/s] are the wheel rates relative to the bus and ``I_w`` [kg m^2] the
(common) wheel spin inertia. This module also holds the argument checks that the rest of
the package shares, so every estimator refuses bad input with the same words.
"""

from __future__ import annotations

import numpy as np

_EYE3 = np.eye(3)
SYMMETRY_RTOL = 1e-10  # asymmetry allowed in a covariance, relative to its largest entry


def require_positive(name: str, value: float) -> float:
    """Return ``value`` as a float, or raise ValueError unless it is finite and > 0."""
    try:
        number = np.nan if isinstance(value, str) or np.ndim(value) != 0 else float(value)
    except (TypeError, ValueError):
        number = np.nan
    if not np.isfinite(number) or number <= 0:
        raise ValueError(f"{name} must be a finite number > 0, got {value!r}")
    return number


def as_wheel_rates(nu: np.ndarray, name: str = "nu") -> np.ndarray:
    """Return ``nu`` as a finite float array of shape (n,), n >= 1, or raise ValueError."""
    nu = np.asarray(nu, dtype=float)
    if nu.ndim != 1 or nu.size == 0:
        raise ValueError(f"{name} must be a 1-D array of n >= 1 wheel rates [rad/s], got shape {nu.shape}")
    if not np.all(np.isfinite(nu)):
        raise ValueError(f"{name} contains NaN or inf: {nu}")
    return nu


def as_theta(theta: np.ndarray, n_wheels: int | None = None, name: str = "theta") -> np.ndarray:
    """Return ``theta`` as a finite float array of shape (3n,), or raise ValueError.

    ``n_wheels=None`` accepts any n >= 1; otherwise n must equal ``n_wheels``.
    """
    theta = np.asarray(theta, dtype=float)
    n = theta.size // 3 if n_wheels is None else n_wheels
    if theta.shape != (3 * n,) or n == 0:
        raise ValueError(f"{name} must have shape (3n,) for n >= 1 wheels (n = {n}), got shape {theta.shape}")
    if not np.all(np.isfinite(theta)):
        raise ValueError(f"{name} contains NaN or inf")
    return theta


def regressor(nu: np.ndarray, I_w: float) -> np.ndarray:
    """Regressor ``Y_1(nu) = I_w [nu_1 I_3, ..., nu_n I_3] = I_w (nu^T kron I_3)`` (eq. 4).

    Parameters
    ----------
    nu : (n,) array
        Wheel rates relative to the bus [rad/s], n >= 1.
    I_w : float
        Wheel spin inertia [kg m^2].

    Returns
    -------
    Y1 : (3, 3n) array
        ``h_B = Y1 @ theta`` [N m s].
    """
    nu = as_wheel_rates(nu)
    # The block row [nu_1 I_3, ..., nu_n I_3] by broadcasting: np.kron costs ~50x more here,
    # and this runs once per sample.
    return (require_positive("I_w", I_w) * nu[None, :, None] * _EYE3[:, None, :]).reshape(3, 3 * nu.size)


def momentum_from_theta(nu: np.ndarray, theta: np.ndarray, I_w: float) -> np.ndarray:
    """Wheel angular momentum ``h_B = Y_1(nu) theta = I_w sum_i nu_i a_i`` [N m s] (eq. 4).

    Parameters
    ----------
    nu : (n,) array
        Wheel rates relative to the bus [rad/s].
    theta : (3n,) array
        Stacked spin axes ``[a_1; ...; a_n]`` in the bus frame.
    I_w : float
        Wheel spin inertia [kg m^2].

    Returns
    -------
    h_B : (3,) array
    """
    nu = as_wheel_rates(nu)
    theta = as_theta(theta, nu.size)
    return require_positive("I_w", I_w) * (theta.reshape(-1, 3).T @ nu)


def as_covariance(M: np.ndarray, size: int, name: str) -> np.ndarray:
    """Return ``M`` as a symmetric positive definite (size, size) float array, or raise ValueError."""
    M = np.asarray(M, dtype=float)
    if M.shape != (size, size) or not np.all(np.isfinite(M)):
        raise ValueError(f"{name} must be a finite ({size}, {size}) matrix, got shape {M.shape}")
    asymmetry = np.abs(M - M.T).max()
    if asymmetry > SYMMETRY_RTOL * np.abs(M).max():
        raise ValueError(f"{name} must be symmetric (max |{name} - {name}^T| = {asymmetry:.3g})")
    try:
        np.linalg.cholesky(M)
    except np.linalg.LinAlgError:
        raise ValueError(f"{name} must be positive definite; smallest eigenvalue {np.linalg.eigvalsh(M)[0]:.3g}") from None
    return M
