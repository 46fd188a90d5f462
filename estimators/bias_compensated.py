"""Bias-compensated least squares for the wheel axes: measured wheel rates in the regressor.

The measurement ``y = H_B - J omega`` (eq. 8) holds the true wheel momentum ``Y_1(nu) theta``
and the gyro noise; the regressor sees the measured rates ``nu + dnu``. The normal equations
of RLS (eqs. 9-10, in information form)

    ``(c I + I_w^2 G kron R^-1) theta = c theta0 + b``,
    ``G = sum nu_m nu_m^T``,  ``b = I_w sum nu_m kron R^-1 y``,

then have ``E[b] = I_w^2 (G_true kron R^-1) theta`` but ``E[G] = G_true + k sigma^2 I_n``: the
wheel-rate noise adds information that is not there and shrinks theta toward 0 (the
attenuation bias of errors-in-variables). Bias-compensated least squares subtracts the known
term, ``G_c = G - k sigma^2 I_n``, i.e. ``k sigma^2 I_w^2 (I_n kron R^-1)`` from the
information. ``E[G_c] = G_true``, so the estimate is consistent.

Where the excitation is weak ``G_c`` is the difference of two nearly equal numbers: its
eigenvalues fluctuate by the noise spread ``sigma^2 sqrt(2k)`` and can be negative. In the
eigenbasis ``G_c = U diag(g) U^T`` the normal equations split into one 3 x 3 system per wheel
direction ``u_j`` (for ``x_j = sum_i u_ji a_i``, the combination that direction measures):

    ``(c I_3 + I_w^2 g_j R^-1) (x_j - x0_j) = I_w R^-1 C^T u_j - I_w^2 g_j R^-1 x0_j``,
    ``C = sum nu_m y^T`` (n, 3),

and a direction whose ``g_j`` does not clear ``n_spreads`` noise spreads
(:func:`estimators.identifiability.excited_directions`) is treated as unexcited: its
combination keeps the prior, ``x_j = x0_j``, rather than being fitted to noise.
"""

from __future__ import annotations

import numpy as np

from estimators.identifiability import EXCITED_NOISE_SPREADS, as_rate_history, excited_directions, noise_floor
from estimators.protocol import UpdateContext
from estimators.regressor import as_covariance, as_theta, require_positive, spin_inertia_scale


class BiasCompensatedLeastSquares:
    """Recursive bias-compensated least squares of ``theta`` from ``y = Y_1(nu) theta + eps``.

    Keeps the sufficient statistics ``G``, ``C`` and ``k`` and solves the compensated normal
    equations (module docstring) after every update: one n x n eigen-decomposition and n
    3 x 3 solves. With ``sigma_wheel = 0`` and every direction excited it is RLS (eqs. 9-10).

    Parameters
    ----------
    theta0 : (3n,) array
        Initial estimate ``[a_1; ...; a_n]`` (bus frame), the prior mean.
    p0 : float
        Prior covariance ``P(0) = p0 I`` (the paper: 1/3); the Kronecker split needs it isotropic.
    R : (3, 3) array
        Measurement noise covariance [(N m s)^2], the weight of the normal equations.
    I_w : float
        Wheel spin inertia [kg m^2], one for every wheel (an array of equal values is accepted).
    sigma_wheel : float
        Standard deviation of the wheel-rate noise in the regressor [rad/s], >= 0 (0: the
        regressor has the true rates, nothing to compensate).
    n_spreads : float
        Excitation threshold in noise spreads.

    Attributes
    ----------
    theta_ : (3n,) array
        Current estimate.
    P_ : (3n, 3n) array
        ``(c I + I_w^2 G_c+ kron R^-1)^-1``, ``G_c+`` the compensated Gram with its
        unexcited directions set to 0: the covariance of the estimate to first order.
    n_updates_ : int
        Number of measurements absorbed (k).
    excited_ : (n,) bool array
        Which eigen-directions of ``G_c`` (ascending) count as excited.
    """

    estimates_momentum = False
    nu_hat_ = None  # uses the rates it is given

    def __init__(self, theta0: np.ndarray, p0: float, R: np.ndarray, I_w: float | np.ndarray, sigma_wheel: float,
                 n_spreads: float = EXCITED_NOISE_SPREADS):
        theta0 = as_theta(theta0, name="theta0")
        self.n = theta0.size // 3
        self.c = 1.0 / require_positive("p0", p0)
        self.R = as_covariance(R, 3, "R")
        self.R_inv = np.linalg.inv(self.R)
        self.I_w, scale = spin_inertia_scale(I_w)
        if np.ndim(scale):  # the compensation k sigma^2 I_w^2 (I_n kron R^-1) needs one inertia
            raise ValueError(f"I_w: the bias compensation needs one spin inertia for every wheel, got {I_w!r}")
        if np.ndim(sigma_wheel) != 0 or not np.isfinite(sigma_wheel) or sigma_wheel < 0:
            raise ValueError(f"sigma_wheel must be a finite number >= 0 [rad/s], got {sigma_wheel!r}")
        self.sigma_wheel = float(sigma_wheel)
        self.n_spreads = require_positive("n_spreads", n_spreads)
        self.A0 = theta0.reshape(self.n, 3)  # rows a_i of the prior mean
        self.G = np.zeros((self.n, self.n))
        self.C = np.zeros((self.n, 3))
        self.n_updates_ = 0
        self._solve()

    def update(self, nu: np.ndarray, y: np.ndarray, dt: float | None = None,
               context: UpdateContext | None = None) -> None:
        """Absorb one measurement: ``nu`` (n,) measured rates [rad/s], ``y`` (3,) [N m s] (eq. 8).

        ``dt`` and ``context`` are accepted for the common call and ignored: the compensation
        subtracts a noise term computed with the one constant ``R``."""
        self.absorb(np.asarray(nu, dtype=float)[None, :], np.asarray(y, dtype=float)[None, :])

    def absorb(self, nus: np.ndarray, ys: np.ndarray) -> None:
        """Absorb a batch of k measurements at once (the same result as k :meth:`update` calls).

        Parameters
        ----------
        nus : (k, n) array
            Measured wheel rates [rad/s].
        ys : (k, 3) array
            Measurements ``H_B - J omega`` [N m s].
        """
        nus, ys = as_rate_history(nus), np.asarray(ys, dtype=float)
        if nus.shape[1] != self.n:
            raise ValueError(f"nus has {nus.shape[1]} wheel rates per sample; the estimate has {self.n} wheels")
        if ys.shape != (nus.shape[0], 3) or not np.all(np.isfinite(ys)):
            raise ValueError(f"ys must be a finite ({nus.shape[0]}, 3) array of measurements [N m s], got {ys.shape}")
        self.G += nus.T @ nus
        self.C += nus.T @ ys
        self.n_updates_ += nus.shape[0]
        self._solve()

    def _solve(self) -> None:
        k, sigma = self.n_updates_, self.sigma_wheel
        g, U = np.linalg.eigh(self.G - noise_floor(k, sigma) * np.eye(self.n))
        self.excited_ = excited_directions(g, k, sigma, self.n_spreads)
        g_used = np.where(self.excited_, g, 0.0)
        X0 = U.T @ self.A0  # rows x0_j = sum_i u_ji a0_i
        X, P_blocks = X0.copy(), []
        for j in range(self.n):
            M = self.c * np.eye(3) + self.I_w**2 * g_used[j] * self.R_inv
            if self.excited_[j]:
                rhs = self.I_w * self.R_inv @ (self.C.T @ U[:, j]) - self.I_w**2 * g_used[j] * self.R_inv @ X0[j]
                X[j] = X0[j] + np.linalg.solve(M, rhs)
            P_blocks.append(np.linalg.inv(M))
        self._theta = (U @ X).ravel()
        self._P = sum(np.kron(np.outer(U[:, j], U[:, j]), P_blocks[j]) for j in range(self.n))

    @property
    def theta_(self) -> np.ndarray:
        return self._theta.copy()

    @property
    def P_(self) -> np.ndarray:
        return self._P.copy()

    def repair_covariance(self, min_eigenvalue: float = 1e-15) -> bool:
        """Nothing to repair: ``P_`` is rebuilt positive definite from its factors every update."""
        return False
