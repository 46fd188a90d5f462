"""The report of an identification from a log: directions of the unit axes and the identifiability
of measured rates whose noise floor exceeds what a direction received."""

import numpy as np

from estimators.batch import Posterior
from estimators.measurement import measurement_covariance
from testbed.analysis.log_report import direction_sigma_deg, log_report


def test_a_direction_below_the_noise_floor_is_never_learned_and_every_sigma_is_finite():
    k, sigma, n = 400, 2.0, 4
    # Wheel direction (1, 1, 1, 1)/2 received only noise, and less than its floor (by 0.1 k sigma^2, 1.4 noise spreads).
    u = np.full(n, 0.5)
    G_meas = 1e5 * (np.eye(n) - np.outer(u, u)) + 0.9 * k * sigma**2 * np.outer(u, u) \
        + k * sigma**2 * (np.eye(n) - np.outer(u, u))
    theta = np.tile([1.0, 0.0, 0.0], n)
    post = Posterior(theta_hat=theta, P=np.eye(3 * n) / 3, n_absorbed=k, n_lost=0, covariance_repairs=0,
                     nu_hat=None, H_N_hat=None, regressor_gram=G_meas)
    R = measurement_covariance(np.diag([10.0, 20.0, 60.0]), 5e-4, sigma, 1e-3)
    report = log_report(post, label="x", estimator="rls", n_rows=k + 1, R=R, I_w=1e-3, prior_precision=3.0,
                        sigma_regressor=sigma, notes=[])
    ident = report["identifiability"]
    assert all(np.isfinite(row["posterior_sigma"]) for row in ident["information"])
    assert ident["counts"]["never"] == 3 and ident["wheel_directions"][0]["status"] == "never"
    assert abs(ident["wheel_directions"][0]["g"]) < 1e-9 * 1e5  # clipped to 0, less round-off


def test_direction_sigma_is_the_spread_normal_to_the_axis():
    theta = np.array([2.0, 0.0, 0.0])
    P = np.diag([9.0, 0.04, 0.01])  # along the axis (x) it does not turn it
    expected = np.degrees(np.sqrt(0.05) / 2.0)
    np.testing.assert_allclose(direction_sigma_deg(theta, P), [expected], rtol=1e-12)
