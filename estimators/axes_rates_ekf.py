"""One extended Kalman filter of the wheel axes and the wheel rates, ``x = [theta; nu]``.

:class:`~estimators.rate_filtered_rls.RateFilteredRLS` estimates the rates in one filter and
the axes in another, and gives every RLS sample its own ``R_k`` for the rate uncertainty. The
rate errors of successive samples are correlated (with ``sigma_drive = 0`` the rate error is
the error of the tachometer average, shared by every later sample), which a per-sample ``R_k``
cannot express: its covariance of ``theta`` is optimistic. Here both are states of one filter,
so the correlation lives in the cross-covariance of ``theta`` and ``nu`` and nothing is left
out.

Model (state ``x = [theta; nu]`` (4n,): ``theta = [a_1; ...; a_n]`` the spin axes in the bus
frame, ``nu`` (n,) the wheel rates relative to the bus [rad/s]):

* prediction over the commanded rate change ``dnu_cmd`` (the integral of the commanded
  relative accelerations over ``dt``): ``theta+ = theta``, ``nu+ = nu + dnu_cmd + w``,
  ``Q = blockdiag(0, (sigma_drive dt)^2 I_n)`` (the drive error, as in
  :mod:`estimators.rate_filter`, which explains the choice of ``sigma_drive``);
* one joint update per sample with ``z = [y; nu_meas]`` (3 + n):

  - the momentum ``y = H_B - J omega_meas = Y_1(nu) theta + eps`` (eq. 8), ``eps`` the gyro
    noise only, ``R_y = J diag(sigma_gyro^2) J^T`` (the rate uncertainty is in the state);
  - the tachometers ``nu_meas = nu + v``, ``R_nu = diag(sigma_wheel^2)``;

  ``h(x) = [Y_1(nu) theta; nu]`` with the Jacobian
  ``H = [[Y_1(nu_hat), G_hat diag(I_w)], [0, I_n]]``, ``G_hat = [a_1 ... a_n]`` (eq. 4:
  ``Y_1(nu) theta = sum_i I_wi nu_i a_i`` is linear in each of ``theta`` and ``nu``).

The momentum is bilinear: about the prior ``(theta_hat, nu_hat)`` with errors ``(dtheta, dnu)``,
``Y_1(nu) theta = Y_1(nu_hat) theta_hat + H_y [dtheta; dnu] + q``, and the first-order EKF leaves
out ``q_a = sum_i I_wi dnu_i da_ia`` (bus axis ``a``), whose size ``I_w sigma_nu sigma_a`` is not
small while the axes are poorly known: with a flat prior of theta the first-order filter
claims rates and axes it does not have (mean NEES of theta 18.6 instead of 12 on the
synthetic problem of the tests). The update therefore uses the exact Gaussian moments of the
bilinear term (the second-order EKF, Bar-Shalom, Li, Kirubarajan 2001, sec. 10.3.2), from the
prior's blocks ``P_tt`` (theta), ``P_tn`` (theta-nu), ``P_nn`` (nu):

* predicted momentum ``Y_1(nu_hat) theta_hat + E[q]``, ``E[q_a] = sum_i I_wi P_tn[ia, i]``;
* ``R_y + C_q`` in place of ``R_y``, ``C_q[a, b] = Cov(q_a, q_b) =
  sum_ij I_wi I_wj (P_tn[ia, j] P_tn[jb, i] + P_nn[i, j] P_tt[ia, jb])``
  (``q`` is uncorrelated with the linear part: the third moments of a Gaussian vanish).

Relinearising within a sample (the iterated EKF) does not help here: it moves the
linearisation point of the current sample, while the error comes from the Jacobians of the
first samples. :mod:`tests.estimators.test_axes_rates_ekf` compares the filter with the batch
Gauss-Newton solution of the whole problem. The covariance update is Joseph's form (filterpy).

Without a prior of the rates the first tachometer sample initialises them (``nu = nu_meas``,
``P_nu = R_nu``, uncorrelated with ``theta``: the update from a flat prior) and the first
momentum sample is absorbed at those rates, as :class:`~estimators.rate_filter.WheelRateFilter`
does.
"""

from __future__ import annotations

import numpy as np
from filterpy.kalman import ExtendedKalmanFilter

from estimators.measurement import as_measurement, measurement_covariance
from estimators.protocol import UpdateContext
from estimators.rate_filter import finite_vector, per_wheel_values
from estimators.regressor import as_covariance, as_spin_inertia, as_theta, regressor
from estimators.rls import LeadingAxesBlock, repair_filter_covariance


class AxesRatesEKF(LeadingAxesBlock):
    """Extended Kalman filter of ``[theta; nu]`` from the momentum, the tachometers and the commands.

    Model and linearisation: module docstring.

    Parameters
    ----------
    theta0 : (3n,) array
        Initial estimate ``[a_1; ...; a_n]`` (bus frame).
    P0 : (3n, 3n) array
        Initial covariance of theta.
    J_B : (3, 3) array
        Locked inertia [kg m^2] (the gyro noise seen through ``J omega``).
    sigma_gyro : float or (3,) array
        Gyro noise [rad/s] per bus axis.
    sigma_wheel : float or (n,) array
        Tachometer noise per wheel [rad/s], > 0.
    sigma_drive : float or (n,) array
        Drive error per wheel and command [rad/s^2], >= 0 (see :mod:`estimators.rate_filter`).
    I_w : float or (n,) array
        Wheel spin inertia [kg m^2], common or per wheel.

    Attributes
    ----------
    theta_ : (3n,) array
        Estimate of the axes (a copy).
    P_ : (3n, 3n) array
        Its covariance, the theta block of the joint covariance (a copy).
    nu_hat_ : (n,) array or None
        Estimate of the wheel rates after the last update [rad/s] (None before the first).
    P_nu_ : (n, n) array or None
        Its covariance [(rad/s)^2].
    P_full_ : (4n, 4n) array
        Joint covariance of ``[theta; nu]`` (the rate block meaningless before the first sample).
    n_updates_ : int
        Number of samples absorbed.
    """

    estimates_momentum = False

    def __init__(self, theta0: np.ndarray, P0: np.ndarray, J_B: np.ndarray, sigma_gyro,
                 sigma_wheel: float | np.ndarray, sigma_drive: float | np.ndarray, I_w: float | np.ndarray):
        theta0 = as_theta(theta0, name="theta0")
        self.m = theta0.size  # the first m states are theta, the next n the rates
        self.n_wheels = n = self.m // 3
        self._r = slice(self.m, self.m + n)  # the rates' states (a subclass may append more)
        self.I_w = as_spin_inertia(I_w, n)
        self.sigma_wheel = per_wheel_values("sigma_wheel", sigma_wheel, n, positive=True)
        self.sigma_drive = per_wheel_values("sigma_drive", sigma_drive, n, positive=False)
        self.R_y = measurement_covariance(J_B, sigma_gyro, 0.0, I_w)  # the gyro term of eq. (8)
        self._R_joint = np.zeros((3 + n, 3 + n))
        self._R_joint[:3, :3] = self.R_y
        self._R_joint[3:, 3:] = np.diag(self.sigma_wheel**2)
        self._kf = ExtendedKalmanFilter(dim_x=self.m + n, dim_z=3 + n)
        self._kf.x = np.concatenate([theta0, np.zeros(n)]).reshape(-1, 1)
        P = np.zeros((self.m + n, self.m + n))
        P[: self.m, : self.m] = as_covariance(P0, self.m, "P0")
        self._kf.P = P
        self._kf.B = np.vstack([np.zeros((self.m, n)), np.eye(n)])  # the command moves the rates only
        self.n_updates_ = 0

    @property
    def nu_hat_(self) -> np.ndarray | None:
        return self._kf.x[self._r, 0].copy() if self.n_updates_ else None

    @property
    def P_nu_(self) -> np.ndarray | None:
        return self._kf.P[self._r, self._r].copy() if self.n_updates_ else None

    @property
    def P_full_(self) -> np.ndarray:
        return self._kf.P.copy()

    def _linearisation(self, rows: int) -> tuple[np.ndarray, np.ndarray]:
        """At the current state: the Jacobian ``H`` (rows, 4n) and ``h(x)`` (rows, 1), the momentum
        ``Y_1(nu) theta`` (eq. 4) first, then the tachometers' ``nu`` where ``rows = 3 + n``."""
        theta, nu = self._kf.x[: self.m, 0], self._kf.x[self._r, 0]
        H = np.zeros((rows, self._kf.dim_x))
        H[:3, : self.m] = regressor(nu, self.I_w)
        H[:3, self._r] = theta.reshape(-1, 3).T * self.I_w  # columns I_wi a_i
        h = np.empty((rows, 1))
        h[:3, 0] = H[:3, : self.m] @ theta
        if rows > 3:
            H[3:, self._r] = np.eye(self.n_wheels)
            h[3:, 0] = nu
        return H, h

    def _bilinear_moments(self) -> tuple[np.ndarray, np.ndarray]:
        """Mean (3,) and covariance (3, 3) [N m s, (N m s)^2] of the second-order term ``q`` of the
        momentum under the current (prior) covariance: module docstring."""
        m, n, P = self.m, self.n_wheels, self._kf.P
        P_tt = P[:m, :m].reshape(n, 3, n, 3)
        P_tn = P[:m, self._r].reshape(n, 3, n)
        P_nn = P[self._r, self._r]
        I_w = np.broadcast_to(self.I_w, (n,))
        mean = np.einsum("i,iai->a", I_w, P_tn)
        cov = (np.einsum("i,j,iaj,jbi->ab", I_w, I_w, P_tn, P_tn)
               + np.einsum("i,j,ij,iajb->ab", I_w, I_w, P_nn, P_tt))
        return mean, cov

    def update(self, nu: np.ndarray, y: np.ndarray, dt: float | None = None,
               context: UpdateContext | None = None) -> None:
        """Absorb one sample: ``nu`` (n,) the tachometer rates [rad/s], ``y`` (3,) [N m s] (eq. 8).

        ``context.nu_cmd_change`` (n,) [rad/s] is the integral of the commanded relative wheel
        accelerations since the previous absorbed sample, over ``context.elapsed_s`` [s]; both
        are required after the first sample. ``dt`` is not used.
        """
        nu_meas = finite_vector("nu", nu, self.n_wheels, "rad/s")
        y = as_measurement(y)
        kf = self._kf
        if self.n_updates_:
            if context is None or context.nu_cmd_change is None or not context.elapsed_s:
                raise ValueError("context.nu_cmd_change and context.elapsed_s are required after the first sample")
            dnu_cmd = finite_vector("context.nu_cmd_change", context.nu_cmd_change, self.n_wheels, "rad/s")
            kf.Q = np.zeros_like(kf.P)
            kf.Q[self._r, self._r] = np.diag((self.sigma_drive * context.elapsed_s) ** 2)
            self._process_model(context)
            kf.predict(u=dnu_cmd.reshape(-1, 1))
            z, R = np.concatenate([y, nu_meas]).reshape(-1, 1), self._R_joint
        else:  # a flat prior of the rates: the tachometers initialise them, the momentum follows
            kf.x[self._r, 0] = nu_meas
            kf.P[self._r, self._r] = np.diag(self.sigma_wheel**2)
            z, R = y.reshape(3, 1), self.R_y
        mean_q, cov_q = self._bilinear_moments()
        R = R.copy()
        R[:3, :3] += cov_q
        H, predicted = self._linearisation(z.shape[0])
        predicted[:3, 0] += mean_q
        self._measurement_terms(H, predicted, context)
        kf.update(z, lambda x: H, lambda x: predicted, R=R)
        self.n_updates_ += 1

    def _process_model(self, context: UpdateContext) -> None:
        """Hook: the transition ``kf.F`` and noise ``kf.Q`` of the states a subclass appends (none here)."""

    def _measurement_terms(self, H: np.ndarray, predicted: np.ndarray, context: UpdateContext | None) -> None:
        """Hook: the momentum rows' terms of the states a subclass appends (none here)."""

    def repair_covariance(self) -> bool:
        """Restore a symmetric positive-definite joint covariance after round-off (see
        :func:`estimators.rls.repaired_covariance`); returns whether anything had to change."""
        return repair_filter_covariance(self._kf)
