"""Identification of reaction-wheel spin axes from momentum measurements.

Usable on flight or lab data without the simulator (this package never imports ``testbed``):

* :mod:`estimators.regressor` -- ``h_B = Y_1(nu) theta`` (eq. 4) and shared argument checks;
* :mod:`estimators.measurement` -- ``y = H_B - J omega`` and its covariance ``R`` (eq. 8),
  also with estimated wheel rates in the regressor (``rate_aware_covariance``);
* :mod:`estimators.rate_filter` -- wheel rates from the commanded accelerations and the
  tachometers (a Kalman filter on filterpy), so that the regressor does not carry the raw
  tachometer noise;
* :mod:`estimators.axes_rates_ekf` -- one extended Kalman filter of the axes and the wheel
  rates together (the rate errors' correlation between samples carried in the state);
* :mod:`estimators.rls` -- recursive least squares on filterpy (eqs. 9-10), with an optional
  covariance per sample;
* :mod:`estimators.gradient_law` -- the gradient adaptation law (eq. 12);
* :mod:`estimators.covariance` -- covariance prediction over a horizon (eq. 9) for RH-NME;
* :mod:`estimators.identifiability` -- the information of theta from the wheel rates and its
  Kronecker eigen-structure (wheel-space directions x bus axes);
* :mod:`estimators.bias_compensated` -- least squares with the wheel-rate noise in the
  regressor compensated (errors in variables);
* :mod:`estimators.augmented_momentum` -- RLS over theta and an unknown total momentum H_N;
* :mod:`estimators.unit_axes` -- estimates that respect ``|a_i| = 1``;
* :mod:`estimators.consistency` -- NEES of an estimate and its chi-square band.

Every estimator of ``theta`` exposes ``theta_``, ``P_`` (None for the gradient law) and
``update(nu, y, dt)`` (the augmented filter also takes the attitude ``C_BN``); the rate filter
exposes ``nu_``, ``P_``, ``predict(u, dt)`` and ``update(nu_meas)``.
"""
