"""Identification of reaction-wheel spin axes from momentum measurements, as a library.

Needs numpy, scipy and filterpy only, and never imports ``testbed``: usable on flight or lab
data without the simulator. The public names are in ``__all__``; the modules:

* :mod:`estimators.regressor` -- ``h_B = Y_1(nu) theta`` (eq. 4) and shared argument checks;
* :mod:`estimators.measurement` -- ``y = H_B - J omega`` and its covariance ``R`` (eq. 8),
  also with estimated wheel rates in the regressor (``rate_aware_covariance``);
* :mod:`estimators.rls` -- recursive least squares on filterpy (eqs. 9-10), with an optional
  covariance per sample;
* :mod:`estimators.rate_filter` -- wheel rates from the commanded accelerations and the
  tachometers (a Kalman filter on filterpy), so that the regressor does not carry the raw
  tachometer noise; :mod:`estimators.rate_filtered_rls` -- RLS on those rates;
* :mod:`estimators.axes_rates_ekf` -- one extended Kalman filter of the axes and the wheel
  rates together (the rate errors' correlation between samples carried in the state);
* :mod:`estimators.gradient_law` -- the gradient adaptation law (eq. 12);
* :mod:`estimators.bias_compensated` -- least squares with the wheel-rate noise in the
  regressor compensated (errors in variables);
* :mod:`estimators.augmented_momentum` -- RLS over theta and an unknown total momentum H_N;
* :mod:`estimators.gravity_gradient` -- in orbit: the circular orbit, the gravity-gradient
  torque and the total momentum it moves, propagated from the measured attitude;
* :mod:`estimators.residual_torque_ekf` -- in orbit: the axes-and-rates filter with an
  unmodelled residual torque and the momentum it moves as states;
* :mod:`estimators.batch` -- a whole log of samples through any estimator, the same calls as
  a simulated run (the posterior equals the online filter's);
* :mod:`estimators.covariance` -- covariance prediction over a horizon (eq. 9) for RH-NME;
* :mod:`estimators.identifiability` -- the information of theta from the wheel rates and its
  Kronecker eigen-structure (wheel-space directions x bus axes);
* :mod:`estimators.unit_axes` -- estimates that respect ``|a_i| = 1``;
* :mod:`estimators.consistency` -- NEES of an estimate and its chi-square band.

Every estimator of ``theta`` follows :class:`Estimator`: ``update(nu, y, dt, context)``
absorbs one sample (``context``, an :class:`UpdateContext`, carries what only some use: the
attitude, a per-sample ``R``, the commanded rate change); ``theta_`` (3n,) and ``P_``
(3n, 3n, None for the gradient law) are the estimate; ``nu_hat_`` (n,) is the estimator's own
wheel-rate estimate where it has one (None otherwise), with its covariance ``P_nu_``;
``repair_covariance()`` restores a positive-definite ``P_`` after round-off. The rate filter
alone (:class:`WheelRateFilter`) exposes ``nu_hat_``, ``P_nu_``, ``predict(u, dt)`` and
``update(nu_meas)``.

Example: a log of tachometer rates ``nu`` (k, n), measurements ``y`` (k, 3) and intervals
``dt`` (k,)::

    import numpy as np
    import estimators

    R = estimators.measurement_covariance(J_B, sigma_gyro, sigma_wheel, I_w)
    rls = estimators.RecursiveLeastSquares(theta0, np.eye(3 * n) / 3, R, I_w)
    posterior = estimators.identify_log(rls, nu, y, dt)
    posterior.theta_hat, posterior.P, posterior.nees(theta_true)
"""

from estimators.augmented_momentum import AugmentedMomentumRLS
from estimators.axes_rates_ekf import AxesRatesEKF
from estimators.batch import LogIdentification, Posterior, identify_log
from estimators.bias_compensated import BiasCompensatedLeastSquares
from estimators.consistency import chi2_band, nees
from estimators.covariance import predict_covariance_joseph
from estimators.gradient_law import GradientAdaptation
from estimators.gravity_gradient import CircularOrbit, PropagatedMomentum, gravity_gradient_torque_B
from estimators.identifiability import InformationEigen, cumulative_gram, information_eigen, weakest_information
from estimators.measurement import measurement, measurement_covariance, rate_aware_covariance
from estimators.protocol import Estimator, UpdateContext
from estimators.rate_filter import WheelRateFilter
from estimators.rate_filtered_rls import RateFilteredRLS
from estimators.regressor import momentum_from_theta, regressor
from estimators.residual_torque_ekf import ResidualTorqueEKF
from estimators.rls import RecursiveLeastSquares
from estimators.unit_axes import normalised_axes, project_unit_axes

__all__ = [
    # the protocol every estimator of the axes follows
    "Estimator", "UpdateContext",
    # estimators of the axes
    "RecursiveLeastSquares", "RateFilteredRLS", "AxesRatesEKF", "GradientAdaptation",
    "BiasCompensatedLeastSquares", "AugmentedMomentumRLS", "ResidualTorqueEKF",
    # in orbit: the modelled torque and the momentum it moves
    "CircularOrbit", "gravity_gradient_torque_B", "PropagatedMomentum",
    # the wheel rates from the commands
    "WheelRateFilter",
    # a log through an estimator
    "LogIdentification", "Posterior", "identify_log",
    # the measurement model (eqs. 4, 8)
    "regressor", "momentum_from_theta", "measurement", "measurement_covariance", "rate_aware_covariance",
    # covariance, information and consistency
    "predict_covariance_joseph", "InformationEigen", "information_eigen", "cumulative_gram",
    "weakest_information", "nees", "chi2_band", "normalised_axes", "project_unit_axes",
]
