"""The identification measurement ``y = H_B - J omega`` and its noise covariance (eq. 8)."""

from __future__ import annotations

import numpy as np

from estimators.regressor import SYMMETRY_RTOL, all_finite, as_spin_inertia


def as_inertia(J_B: np.ndarray) -> np.ndarray:
    """Return ``J_B`` as a finite (3, 3) float array, or raise ValueError."""
    J_B = np.asarray(J_B, dtype=float)
    if J_B.shape != (3, 3) or not all_finite(J_B):
        raise ValueError(f"J_B must be a finite (3, 3) inertia matrix [kg m^2], got shape {J_B.shape}")
    return J_B


def as_measurement(y: np.ndarray) -> np.ndarray:
    """Return ``y`` (eq. 8) as a finite (3,) float array [N m s], or raise ValueError."""
    y = np.asarray(y, dtype=float)
    if y.shape != (3,) or not all_finite(y):
        raise ValueError(f"y must be a finite (3,) measurement [N m s], got {y!r}")
    return y


def measurement(H_B: np.ndarray, J_B: np.ndarray, omega_meas_B: np.ndarray) -> np.ndarray:
    """Measured wheel momentum ``y = H_B - J omega`` [N m s] (eq. 8).

    By (1), ``H_B = J omega + h``, so ``y = Y_1(nu) theta + eps`` with the gyro noise
    entering through ``omega``.

    Parameters
    ----------
    H_B : (3,) array
        Total angular momentum in the bus frame [N m s] (zero in the paper).
    J_B : (3, 3) array
        Locked inertia of bus plus wheels [kg m^2].
    omega_meas_B : (3,) array
        Measured bus angular rate relative to inertial space, bus frame [rad/s].

    Returns
    -------
    y : (3,) array
    """
    H_B = np.asarray(H_B, dtype=float)
    omega_meas_B = np.asarray(omega_meas_B, dtype=float)
    for name, v in (("H_B", H_B), ("omega_meas_B", omega_meas_B)):
        if v.shape != (3,):
            raise ValueError(f"{name} must have shape (3,), got shape {v.shape}")
    return H_B - as_inertia(J_B) @ omega_meas_B


def measurement_covariance(
    J_B: np.ndarray,
    sigma_gyro: float | np.ndarray,
    sigma_wheel: float,
    I_w: float | np.ndarray,
    G_B: np.ndarray | None = None,
) -> np.ndarray:
    """Covariance ``R = E[eps eps^T]`` (3, 3) of the measurement error in (8).

    ``R = J diag(sigma_gyro^2) J^T + I_w^2 sigma_wheel^2 W``; with per-wheel inertias the
    exact wheel term is ``sigma_wheel^2 sum_i I_wi^2 a_i a_i^T`` and the paper's ``W = I_3``
    carries the mean ``I_wi^2``.

    The second term is the wheel-rate noise seen through the regressor: with measured rates
    ``nu + dnu``, the momentum ``Y_1 theta`` is off by ``I_w sum_i a_i dnu_i``, whose exact
    covariance is ``I_w^2 sigma_wheel^2 G_B G_B^T`` (``W = G_B G_B^T``). The paper's value
    ``R = 1e-3 diag(0.0290, 0.1040, 0.9040)`` for ``J = diag(10, 20, 60)``,
    ``sigma_gyro = 5e-4 rad/s``, ``sigma_wheel = 2 rad/s``, ``I_w = 1e-3`` is
    ``diag(J_ii^2 sigma_gyro^2) + 4e-6 I_3``: every bus axis gets exactly one wheel's worth of
    noise, ``I_w^2 sigma_wheel^2 = 4e-6``, so the paper uses ``W = I_3`` (as for one wheel per
    axis; ``G_B G_B^T`` has trace n = 4 and off-diagonal terms). ``G_B=None`` reproduces it.

    Parameters
    ----------
    J_B : (3, 3) array
        Locked inertia [kg m^2].
    sigma_gyro : float or (3,) array
        Gyro noise standard deviation per bus axis [rad/s], >= 0.
    sigma_wheel : float
        Wheel-rate noise standard deviation per wheel [rad/s], >= 0.
    I_w : float or (n,) array
        Wheel spin inertia [kg m^2], common or per wheel.
    G_B : (3, n) array, optional
        Spin axes (columns, bus frame) for the exact wheel term; None for the paper's
        ``W = I_3``.

    Returns
    -------
    R : (3, 3) array [(N m s)^2]
    """
    R_gyro = _gyro_covariance(J_B, sigma_gyro)
    if np.ndim(sigma_wheel) != 0 or not np.isfinite(sigma_wheel) or sigma_wheel < 0:
        raise ValueError(f"sigma_wheel must be a finite number >= 0 [rad/s], got {sigma_wheel!r}")
    I_w = as_spin_inertia(I_w)
    if G_B is None:  # the paper's W = I_3: one wheel's worth per axis (per-wheel inertias: the mean wheel's)
        wheel = (I_w * sigma_wheel) ** 2 if np.ndim(I_w) == 0 else sigma_wheel**2 * float(np.mean(I_w**2))
        return R_gyro + wheel * np.eye(3)
    G_B = np.asarray(G_B, dtype=float)
    if G_B.ndim != 2 or G_B.shape[0] != 3 or not np.all(np.isfinite(G_B)):
        raise ValueError(f"G_B must be a finite (3, n) array of spin axes, got shape {G_B.shape}")
    if np.ndim(I_w) == 0:
        return R_gyro + (I_w * sigma_wheel) ** 2 * (G_B @ G_B.T)
    A = G_B * as_spin_inertia(I_w, G_B.shape[1])  # columns I_wi a_i
    return R_gyro + sigma_wheel**2 * (A @ A.T)


def _gyro_covariance(J_B: np.ndarray, sigma_gyro: float | np.ndarray) -> np.ndarray:
    """``J diag(sigma_gyro^2) J^T`` (3, 3), the gyro noise seen through ``J omega`` in (8)."""
    J_B = as_inertia(J_B)
    sigma_gyro_B = np.asarray(sigma_gyro, dtype=float)
    if sigma_gyro_B.shape not in ((), (3,)) or not np.all(np.isfinite(sigma_gyro_B)) or np.any(sigma_gyro_B < 0):
        raise ValueError(f"sigma_gyro must be a finite number or (3,) array >= 0 [rad/s], got {sigma_gyro!r}")
    return (J_B * np.broadcast_to(sigma_gyro_B, (3,)) ** 2) @ J_B.T


def rate_aware_covariance(
    J_B: np.ndarray,
    sigma_gyro: float | np.ndarray,
    I_w: float | np.ndarray,
    G_hat_B: np.ndarray,
    P_nu: np.ndarray,
) -> np.ndarray:
    """Covariance ``R_k`` (3, 3) of the error in (8) with estimated wheel rates in the regressor.

    ``R_k = J diag(sigma_gyro^2) J^T + I_w^2 G P_nu G^T``.

    With the measured bus rate ``omega + domega`` and the rate estimate ``nu_hat = nu + dnu``
    (e.g. :class:`estimators.rate_filter.WheelRateFilter`, error covariance ``P_nu``),
    ``y = H_B - J (omega + domega) = Y_1(nu) theta - J domega``, so the residual of the regressor
    ``Y_1(nu_hat)`` is ``y - Y_1(nu_hat) theta = -Y_1(dnu) theta - J domega =
    -I_w sum_i a_i dnu_i - J domega`` (eq. 4), whose covariance is ``R_k`` with ``G = [a_1 ... a_n]``.
    For ``P_nu = sigma_wheel^2 I`` (raw tachometer rates) it is
    :func:`measurement_covariance` with ``G_B = G``. ``R_k`` is the covariance of one sample;
    filtered rate errors of successive samples are correlated (:mod:`estimators.rate_filter`).

    Parameters
    ----------
    J_B : (3, 3) array
        Locked inertia [kg m^2].
    sigma_gyro : float or (3,) array
        Gyro noise standard deviation per bus axis [rad/s], >= 0.
    I_w : float or (n,) array
        Wheel spin inertia [kg m^2], common or per wheel (then ``I_w^2 G`` is ``G diag(I_w)``).
    G_hat_B : (3, n) array
        Spin axes (columns, bus frame), e.g. the current estimate ``theta_hat.reshape(n, 3).T``.
    P_nu : (n, n) array
        Error covariance of the wheel rates in the regressor [(rad/s)^2], symmetric positive
        semi-definite.

    Returns
    -------
    R : (3, 3) array [(N m s)^2]
    """
    G_hat_B = np.asarray(G_hat_B, dtype=float)
    if G_hat_B.ndim != 2 or G_hat_B.shape[0] != 3 or G_hat_B.shape[1] == 0 or not np.isfinite(G_hat_B).all():
        raise ValueError(f"G_hat_B must be a finite (3, n) array of spin axes, n >= 1, got shape {G_hat_B.shape}")
    n = G_hat_B.shape[1]
    P_nu = np.asarray(P_nu, dtype=float)
    if P_nu.shape != (n, n) or not np.isfinite(P_nu).all():
        raise ValueError(f"P_nu must be a finite ({n}, {n}) covariance [(rad/s)^2], got shape {P_nu.shape}")
    scale = np.abs(P_nu).max()
    if np.abs(P_nu - P_nu.T).max() > SYMMETRY_RTOL * scale:
        raise ValueError(f"P_nu must be symmetric, got {P_nu!r}")
    smallest = np.linalg.eigvalsh(P_nu)[0]
    if smallest < -SYMMETRY_RTOL * scale:
        raise ValueError(f"P_nu must be positive semi-definite; smallest eigenvalue {smallest:.3g}")
    I_w = as_spin_inertia(I_w, n)
    if np.ndim(I_w) == 0:
        return _gyro_covariance(J_B, sigma_gyro) + I_w**2 * (G_hat_B @ P_nu @ G_hat_B.T)
    A = G_hat_B * I_w  # columns I_wi a_i
    return _gyro_covariance(J_B, sigma_gyro) + A @ P_nu @ A.T
