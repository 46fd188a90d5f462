"""RLS of the wheel axes with the wheel rates estimated from the commands (errors in variables removed).

The paper's RLS (eqs. 9-10) puts the tachometer rates, 2 rad/s of noise each, into the
regressor ``Y_1(nu)``: the estimate is shrunk toward 0 where the excitation is weak and ``P``
is overconfident. Here a :class:`~estimators.rate_filter.WheelRateFilter` estimates the rates
from the relative wheel accelerations the flight computer commanded (it sent them) and the
tachometers, and each RLS update uses

* the filtered rates ``nu_hat`` in ``Y_1``, and
* the sample's own ``R_k = J diag(sigma_gyro^2) J^T + I_w^2 G_hat P_nu G_hat^T``
  (:func:`~estimators.measurement.rate_aware_covariance`), with ``G_hat`` the current estimate
  of the axes: the remaining rate uncertainty enters the measurement covariance, so ``P``
  stays honest.

What is left is the correlation of the rate errors between samples (the offset of the
tachometer average is shared by every later sample), which a per-sample ``R_k`` cannot carry:
:mod:`estimators.rate_filter` measures its effect on the NEES (about 12.7 instead of 12 for the
12 axis parameters in a synthetic test).
"""

from __future__ import annotations

import numpy as np

from estimators.measurement import measurement_covariance, rate_aware_covariance
from estimators.protocol import UpdateContext
from estimators.rate_filter import WheelRateFilter
from estimators.rls import RecursiveLeastSquares


class RateFilteredRLS:
    """RLS (eqs. 9-10) on rates estimated by a Kalman filter driven by the commanded accelerations.

    Parameters
    ----------
    theta0 : (3n,) array
        Initial estimate ``[a_1; ...; a_n]`` (bus frame).
    P0 : (3n, 3n) array
        Initial covariance of theta.
    J_B : (3, 3) array
        Locked inertia [kg m^2] (for the gyro term of ``R_k``).
    sigma_gyro : float or (3,) array
        Gyro noise [rad/s].
    sigma_wheel : float
        Tachometer noise per wheel [rad/s], > 0.
    sigma_drive : float
        Drive error per wheel [rad/s^2], >= 0: the process noise of the rate filter (see
        :mod:`estimators.rate_filter` for how to choose it).
    I_w : float or (n,) array
        Wheel spin inertia [kg m^2], common or per wheel.

    Attributes
    ----------
    theta_ : (3n,) array
        The RLS estimate of the axes (a copy).
    P_ : (3n, 3n) array
        Its covariance (a copy).
    nu_hat_ : (n,) array or None
        The filtered wheel rates after the last update [rad/s] (None before the first).
    P_nu_ : (n, n) array or None
        Their covariance [rad^2/s^2].
    """

    estimates_momentum = False

    def __init__(self, theta0: np.ndarray, P0: np.ndarray, J_B: np.ndarray, sigma_gyro, sigma_wheel: float,
                 sigma_drive: float, I_w: float | np.ndarray):
        theta0 = np.asarray(theta0, dtype=float)
        self.J_B = np.asarray(J_B, dtype=float)
        self.sigma_gyro = sigma_gyro
        self.I_w = I_w
        # Every sample brings its own R_k; the paper's R only stands in as the filter's default.
        self._rls = RecursiveLeastSquares(theta0, P0, measurement_covariance(self.J_B, sigma_gyro, sigma_wheel, I_w),
                                          I_w)
        self._rates = WheelRateFilter(theta0.size // 3, sigma_wheel, sigma_drive)

    @property
    def theta_(self) -> np.ndarray:
        return self._rls.theta_

    @property
    def P_(self) -> np.ndarray:
        return self._rls.P_

    @property
    def nu_hat_(self) -> np.ndarray | None:
        return self._rates.nu_hat_

    @property
    def P_nu_(self) -> np.ndarray | None:
        return self._rates.P_nu_

    def update(self, nu: np.ndarray, y: np.ndarray, dt: float | None = None,
               context: UpdateContext | None = None) -> None:
        """Absorb one sample: ``nu`` (n,) the tachometer rates [rad/s], ``y`` (3,) [N m s] (eq. 8).

        ``context.nu_cmd_change`` (n,) [rad/s] is the integral of the commanded relative wheel
        accelerations since the previous absorbed sample, over ``context.elapsed_s`` [s]; both
        are required after the first sample.
        """
        if self._rates.nu_hat_ is not None:
            if context is None or context.nu_cmd_change is None or not context.elapsed_s:
                raise ValueError("context.nu_cmd_change and context.elapsed_s are required after the first sample")
            self._rates.predict(np.asarray(context.nu_cmd_change, dtype=float) / context.elapsed_s,
                                context.elapsed_s)
        self._rates.update(nu)
        G_hat = self._rls.theta_.reshape(-1, 3).T
        R_k = rate_aware_covariance(self.J_B, self.sigma_gyro, self.I_w, G_hat, self._rates.P_nu_)
        self._rls.update(self._rates.nu_hat_, y, dt, UpdateContext(R=R_k))

    def repair_covariance(self) -> bool:
        """Restore a symmetric positive-definite ``P_`` of the RLS after round-off (see
        :func:`estimators.rls.repaired_covariance`); returns whether anything had to change."""
        return self._rls.repair_covariance()
