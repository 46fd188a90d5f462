import numpy as np
import pytest

from estimators.measurement import measurement, measurement_covariance, rate_aware_covariance

I_W = 1e-3
J_B = np.diag([10.0, 20.0, 60.0])
SIGMA_GYRO = 5e-4
THETA_TRUE = np.array([0.7037, 0.0693, 0.7071, 0.0693, 0.7037, 0.7071, 0.9952, 0.0980, 0, 0, -0.7071, 0.7071])
G_B = THETA_TRUE.reshape(4, 3).T  # spin axes as columns


def test_raw_rates_reduce_to_the_measurement_covariance():
    for sigma_wheel in (0.0, 2.0, 7.5):
        np.testing.assert_allclose(
            rate_aware_covariance(J_B, SIGMA_GYRO, I_W, G_B, sigma_wheel**2 * np.eye(4)),
            measurement_covariance(J_B, SIGMA_GYRO, sigma_wheel, I_W, G_B=G_B),
            rtol=1e-14, atol=0,
        )


def test_is_the_covariance_of_the_regressor_residual():
    # Monte Carlo of the derivation: truth H_B = J omega + I_w sum nu_i a_i, measured
    # omega + domega, estimated rates nu + dnu with a correlated P_nu; the residual
    # y - Y_1(nu_hat) theta must have covariance R_k.
    rng = np.random.default_rng(0)
    m = 100_000
    A = rng.normal(size=(4, 4))
    P_nu = 2.0 * (A @ A.T) + 0.5 * np.eye(4)
    sigma_gyro_B = np.array([1e-4, 1e-4, 3e-5])  # per axis; both terms of comparable size
    omega_B = rng.normal(0.0, 1e-3, 3)
    nu = rng.uniform(-300.0, 300.0, 4)
    H_B = J_B @ omega_B + I_W * G_B @ nu
    nu_hat = nu + rng.multivariate_normal(np.zeros(4), P_nu, m)
    omega_meas = omega_B + sigma_gyro_B * rng.standard_normal((m, 3))
    y = np.array([measurement(H_B, J_B, w) for w in omega_meas])
    residual = y - I_W * nu_hat @ G_B.T
    R_k = rate_aware_covariance(J_B, sigma_gyro_B, I_W, G_B, P_nu)
    assert np.abs(residual.mean(axis=0)).max() < 4 * np.sqrt(np.diag(R_k).max() / m)
    # sample covariance: relative standard error ~ sqrt(2 / m) = 0.45 %
    np.testing.assert_allclose(np.cov(residual.T), R_k, rtol=0, atol=0.02 * np.abs(R_k).max())
    # both terms are of comparable size here, so neither alone passes
    R_gyro = rate_aware_covariance(J_B, sigma_gyro_B, I_W, G_B, np.zeros((4, 4)))
    assert np.abs(np.cov(residual.T) - R_gyro).max() > 0.2 * np.abs(R_k).max()


@pytest.mark.parametrize(
    "kwargs, needle",
    [
        ({"G_hat_B": np.ones((4, 3))}, "G_hat_B"),
        ({"G_hat_B": np.ones((3, 0)), "P_nu": np.eye(0)}, "G_hat_B"),
        ({"P_nu": np.eye(3)}, "P_nu"),
        ({"P_nu": np.diag([1.0, 1.0, 1.0, -1.0])}, "P_nu"),
        ({"P_nu": np.triu(np.ones((4, 4)))}, "P_nu"),
        ({"sigma_gyro": -1.0}, "sigma_gyro"),
        ({"I_w": 0.0}, "I_w"),
        ({"J_B": np.eye(2)}, "J_B"),
    ],
)
def test_refuses_bad_arguments(kwargs, needle):
    args = {"J_B": J_B, "sigma_gyro": SIGMA_GYRO, "I_w": I_W, "G_hat_B": G_B, "P_nu": np.eye(4), **kwargs}
    with pytest.raises(ValueError, match=needle):
        rate_aware_covariance(**args)
