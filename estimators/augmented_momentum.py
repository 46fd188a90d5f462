"""RLS over the wheel axes and an unknown total momentum, ``x = [theta; H_N]`` (the paper's footnote).

The paper assumes ``H_N`` known (zero). When it is not, (1) rotated to the bus frame,
``C(q_BN)^T H_N = J omega + Y_1(nu) theta``, gives with the measured rate the measurement

    ``y0 = -J omega_meas = Y_1(nu) theta - C(q_BN)^T H_N + eps``          (eq. 8 with H_N = 0)

linear in ``x = [theta; H_N]`` (3n + 3) with the 3 x (3n + 3) measurement matrix
``[Y_1(nu), -C(q_BN)^T]``. ``H_N`` is constant in N (no external torque), so the state is
constant and RLS (eqs. 9-10) applies unchanged. ``H_N`` and ``theta`` separate only as far as
the attitude moves: a bus at rest sees ``C^T H_N`` as a constant offset that an unexcited
wheel direction can imitate.
"""

from __future__ import annotations

import numpy as np
from scipy.linalg import block_diag

from estimators.measurement import as_measurement
from estimators.protocol import UpdateContext
from estimators.regressor import as_covariance, as_theta, regressor, require_positive
from estimators.rls import LeadingAxesBlock, RecursiveLeastSquares


class AugmentedMomentumRLS(LeadingAxesBlock, RecursiveLeastSquares):
    """RLS estimate of ``theta`` and the total momentum ``H_N`` (inertial frame).

    Parameters
    ----------
    theta0 : (3n,) array
        Initial estimate of the axes ``[a_1; ...; a_n]`` (bus frame).
    P0 : (3n, 3n) array
        Initial covariance of ``theta``.
    R : (3, 3) array
        Measurement noise covariance [(N m s)^2].
    I_w : float or (n,) array
        Wheel spin inertia [kg m^2], common or per wheel.
    H0_N : (3,) array
        Initial estimate of the total momentum in N [N m s].
    pH0 : float
        Initial variance of each component of ``H_N`` [(N m s)^2]; uncorrelated with theta.

    Attributes
    ----------
    theta_ : (3n,) array
        Current estimate of the axes.
    P_ : (3n, 3n) array
        Covariance of ``theta_`` (the marginal block, what a planner of theta needs).
    H_N_ : (3,) array
        Current estimate of the total momentum [N m s].
    P_full_ : (3n + 3, 3n + 3) array
        Joint covariance of ``[theta; H_N]``.
    """

    estimates_momentum = True

    def __init__(self, theta0: np.ndarray, P0: np.ndarray, R: np.ndarray, I_w: float | np.ndarray,
                 H0_N: np.ndarray = (0.0, 0.0, 0.0), pH0: float = 1.0):
        theta0 = as_theta(theta0, name="theta0")
        H0_N = np.asarray(H0_N, dtype=float)
        if H0_N.shape != (3,) or not np.all(np.isfinite(H0_N)):
            raise ValueError(f"H0_N must be a finite (3,) momentum [N m s], got {H0_N!r}")
        P0 = as_covariance(P0, theta0.size, "P0")
        self.m = theta0.size  # the first m states are theta, the last 3 H_N
        super().__init__(np.concatenate([theta0, H0_N]), block_diag(P0, require_positive("pH0", pH0) * np.eye(3)),
                         R, I_w)

    @property
    def H_N_(self) -> np.ndarray:
        return self._kf.x[self.m:, 0].copy()

    @property
    def P_full_(self) -> np.ndarray:
        return self._kf.P.copy()

    def update(self, nu: np.ndarray, y: np.ndarray, dt: float | None = None,
               context: UpdateContext | None = None) -> None:
        """Absorb one measurement.

        Parameters
        ----------
        nu : (n,) array
            Wheel rates used in the regressor [rad/s].
        y : (3,) array
            ``-J omega_meas`` [N m s]: eq. (8) without the momentum term.
        dt : float, optional
            Ignored (the common estimator call).
        context : UpdateContext
            ``context.C_BN``, ``C(q_BN)`` bus to inertial (``v_N = C_BN v_B``) at the sample,
            is required; ``context.R`` replaces ``R`` for this sample.
        """
        y = as_measurement(y)
        C_BN = None if context is None or context.C_BN is None else np.asarray(context.C_BN, dtype=float)
        if C_BN is None or C_BN.shape != (3, 3) or not np.all(np.isfinite(C_BN)):
            raise ValueError("C_BN must be the finite (3, 3) attitude matrix C(q_BN) of the sample")
        Y1 = regressor(nu, self.I_w)
        if Y1.shape[1] != self.m:
            raise ValueError(f"nu has {Y1.shape[1] // 3} wheel rates; the estimate has {self.m // 3} wheels")
        R = self.R if context.R is None else as_covariance(context.R, 3, "context.R")
        self._kf.update(y.reshape(3, 1), R=R, H=np.hstack([Y1, -C_BN.T]))
        self.n_updates_ += 1
