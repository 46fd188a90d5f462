"""The linear momentum model of the wheel array, ``h_B = Y_1(nu) theta`` (eq. 4).

``theta = [a_1; a_2; ...; a_n]`` (3n,) stacks the wheel spin axes in the bus frame B,
``nu`` (n,) [rad/s] are the wheel rates relative to the bus and ``I_w`` [kg m^2] the wheel
spin inertia: one number for every wheel (the paper) or one per wheel, (n,), in which case
``Y_1 = [I_w1 nu_1 I_3, ..., I_wn nu_n I_3]``. This module also holds the argument checks that
the rest of the package shares, so every estimator refuses bad input with the same words.

Per-wheel inertias and the information algebra
----------------------------------------------
Every information-form result of the package (``Y_1^T R^-1 Y_1 = I_w^2 (nu nu^T) kron R^-1``,
its Kronecker eigen-structure, the planners' covariance prediction) holds for per-wheel
inertias with the *scaled rates* ``s * nu`` and one reference inertia ``I_ref``:
``I_w = I_ref s`` gives ``Y_1(nu; I_w) = Y_1(s nu; I_ref)`` (:func:`spin_inertia_scale`). A common
``I_w`` has ``s = 1.0``, so the scaled rates are the rates themselves, bit for bit.
"""

from __future__ import annotations

import math

import numpy as np

SYMMETRY_RTOL = 1e-10  # asymmetry allowed in a covariance, relative to its largest entry


def all_finite(x: np.ndarray) -> bool:
    """Whether every entry of the float array ``x`` is finite. A finite ``x . x`` proves it (a
    NaN or inf entry makes it NaN or inf, and BLAS raises no floating-point warning); only where
    it is not (or overflowed, entries beyond ~1e154) does the entrywise test decide, which
    costs twice as much on the small arrays checked every control step."""
    return math.isfinite(np.vdot(x, x)) or bool(np.isfinite(x).all())


def require_positive(name: str, value: float) -> float:
    """Return ``value`` as a float, or raise ValueError unless it is finite and > 0."""
    if type(value) is float and 0.0 < value < math.inf:  # the common case, in ~0.1 us (NaN fails it)
        return value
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
    if not all_finite(nu):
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
    if not all_finite(theta):
        raise ValueError(f"{name} contains NaN or inf")
    return theta


def as_spin_inertia(I_w, n_wheels: int | None = None) -> float | np.ndarray:
    """``I_w`` as a float (one spin inertia for every wheel) or a (n,) array (one per wheel).

    Every entry must be finite and > 0 [kg m^2]; with ``n_wheels`` given, an array must have
    that many entries. Raise ValueError otherwise.
    """
    if type(I_w) is float or np.ndim(I_w) == 0:  # the first test is the fast one
        return require_positive("I_w", I_w)
    try:
        a = np.array(I_w, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"I_w must be a number or a list of numbers > 0 [kg m^2], got {I_w!r}") from None
    if a.ndim != 1 or a.size == 0 or not np.all(np.isfinite(a)) or np.any(a <= 0):
        raise ValueError(f"I_w must be a number or a 1-D list of finite numbers > 0 [kg m^2], got {I_w!r}")
    if n_wheels is not None and a.size != n_wheels:
        raise ValueError(f"I_w has {a.size} spin inertias for {n_wheels} wheels")
    return a


def spin_inertia_scale(I_w) -> tuple[float, float | np.ndarray]:
    """``(I_ref, s)`` with ``I_w = I_ref s``, so that ``Y_1(nu; I_w) = Y_1(s nu; I_ref)`` (eq. 4).

    One inertia (a float, or an array whose entries are all equal) gives ``(I_w, 1.0)``;
    unequal per-wheel inertias give ``I_ref = max(I_w)`` and ``s = I_w / I_ref`` (n,), in (0, 1].
    """
    I_w = as_spin_inertia(I_w)
    if np.ndim(I_w) == 0:
        return I_w, 1.0
    if np.all(I_w == I_w[0]):
        return float(I_w[0]), 1.0
    I_ref = float(I_w.max())
    return I_ref, I_w / I_ref


def regressor(nu: np.ndarray, I_w: float | np.ndarray) -> np.ndarray:
    """Regressor ``Y_1(nu) = [I_w1 nu_1 I_3, ..., I_wn nu_n I_3] = (I_w nu)^T kron I_3`` (eq. 4).

    Parameters
    ----------
    nu : (n,) array
        Wheel rates relative to the bus [rad/s], n >= 1.
    I_w : float or (n,) array
        Wheel spin inertia [kg m^2], common or per wheel.

    Returns
    -------
    Y1 : (3, 3n) array
        ``h_B = Y1 @ theta`` [N m s].
    """
    nu = as_wheel_rates(nu)
    # The block row [I_w1 nu_1 I_3, ...] filled in by strides: np.kron costs ~50x more here,
    # and this runs once per sample.
    w = as_spin_inertia(I_w, nu.size) * nu
    Y1 = np.zeros((3, 3 * nu.size))
    Y1[0, 0::3], Y1[1, 1::3], Y1[2, 2::3] = w, w, w
    return Y1


def regressor_gain(nu: np.ndarray, I_w: float | np.ndarray) -> float:
    """``|I_w nu|`` [N m s], so that ``Y_1(nu) Y_1(nu)^T = |I_w nu|^2 I_3`` (eq. 4)."""
    nu = as_wheel_rates(nu)
    I_w = as_spin_inertia(I_w, nu.size)
    return float(I_w * np.linalg.norm(nu)) if np.ndim(I_w) == 0 else float(np.linalg.norm(I_w * nu))


def momentum_from_theta(nu: np.ndarray, theta: np.ndarray, I_w: float | np.ndarray) -> np.ndarray:
    """Wheel angular momentum ``h_B = Y_1(nu) theta = sum_i I_wi nu_i a_i`` [N m s] (eq. 4).

    Parameters
    ----------
    nu : (n,) array
        Wheel rates relative to the bus [rad/s].
    theta : (3n,) array
        Stacked spin axes ``[a_1; ...; a_n]`` in the bus frame.
    I_w : float or (n,) array
        Wheel spin inertia [kg m^2], common or per wheel.

    Returns
    -------
    h_B : (3,) array
    """
    nu = as_wheel_rates(nu)
    theta = as_theta(theta, nu.size)
    I_w = as_spin_inertia(I_w, nu.size)
    if np.ndim(I_w) == 0:
        return I_w * (theta.reshape(-1, 3).T @ nu)
    return theta.reshape(-1, 3).T @ (I_w * nu)


def as_covariance(M: np.ndarray, size: int, name: str, symmetry_rtol: float = SYMMETRY_RTOL) -> np.ndarray:
    """Return ``M`` as a symmetric positive definite (size, size) float array, or raise ValueError.

    ``symmetry_rtol``: the asymmetry accepted, relative to the largest entry."""
    M = np.asarray(M, dtype=float)
    if M.shape != (size, size) or not np.all(np.isfinite(M)):
        raise ValueError(f"{name} must be a finite ({size}, {size}) matrix, got shape {M.shape}")
    asymmetry = np.abs(M - M.T).max()
    if asymmetry > symmetry_rtol * np.abs(M).max():
        raise ValueError(f"{name} must be symmetric (max |{name} - {name}^T| = {asymmetry:.3g})")
    try:
        np.linalg.cholesky(M)
    except np.linalg.LinAlgError:
        raise ValueError(f"{name} must be positive definite; smallest eigenvalue {np.linalg.eigvalsh(M)[0]:.3g}") from None
    return M
