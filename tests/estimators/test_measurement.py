import numpy as np
import pytest

from estimators.measurement import measurement, measurement_covariance
from estimators.regressor import momentum_from_theta

J_B = np.diag([10.0, 20.0, 60.0])  # the paper's locked inertia [kg m^2]
I_W = 1e-3
SIGMA_GYRO, SIGMA_WHEEL = 5e-4, 2.0  # [rad/s]


def test_paper_covariance_is_reproduced_with_isotropic_wheel_term():
    R = measurement_covariance(J_B, SIGMA_GYRO, SIGMA_WHEEL, I_W)
    np.testing.assert_allclose(R, 1e-3 * np.diag([0.0290, 0.1040, 0.9040]), rtol=5e-4, atol=0)


def test_per_axis_gyro_noise_equals_scalar_when_equal():
    np.testing.assert_array_equal(
        measurement_covariance(J_B, [SIGMA_GYRO] * 3, SIGMA_WHEEL, I_W),
        measurement_covariance(J_B, SIGMA_GYRO, SIGMA_WHEEL, I_W),
    )


def test_exact_wheel_term_matches_monte_carlo_residual_covariance():
    rng = np.random.default_rng(7)
    G_B = rng.normal(size=(3, 4))
    G_B /= np.linalg.norm(G_B, axis=0)
    theta = G_B.T.ravel()
    J_full = J_B + 0.5 * np.ones((3, 3))  # off-diagonal inertia exercises the J Sigma J^T term
    sigma_gyro_B = np.array([5e-4, 2e-4, 1e-4])
    nu, omega_B = rng.normal(0.0, 50.0, 4), rng.normal(0.0, 0.01, 3)
    H_B = J_full @ omega_B + momentum_from_theta(nu, theta, I_W)
    m = 200_000
    d_omega = rng.normal(size=(m, 3)) * sigma_gyro_B
    d_nu = rng.normal(0.0, SIGMA_WHEEL, (m, 4))
    # residual of y from noisy omega against Y_1 theta from noisy nu
    eps = (H_B - (omega_B + d_omega) @ J_full.T) - (nu + d_nu) @ G_B.T * I_W
    R = measurement_covariance(J_full, sigma_gyro_B, SIGMA_WHEEL, I_W, G_B=G_B)
    np.testing.assert_allclose(np.cov(eps.T), R, rtol=0, atol=0.02 * np.abs(R).max())


def test_measurement_is_wheel_momentum_when_H_is_known():
    rng = np.random.default_rng(2)
    theta, nu, omega_B = rng.normal(size=12), rng.normal(0.0, 50.0, 4), rng.normal(0.0, 0.01, 3)
    h_B = momentum_from_theta(nu, theta, I_W)
    H_B = J_B @ omega_B + h_B  # eq. (1)
    np.testing.assert_allclose(measurement(H_B, J_B, omega_B), h_B, rtol=1e-12)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"sigma_gyro": -1e-4}, "sigma_gyro"),
        ({"sigma_gyro": [1e-4, 1e-4]}, "sigma_gyro"),
        ({"sigma_wheel": np.inf}, "sigma_wheel"),
        ({"I_w": -1.0}, "I_w"),
        ({"G_B": np.ones((4, 3))}, "G_B"),
        ({"J_B": np.eye(2)}, "J_B"),
    ],
)
def test_bad_covariance_arguments_are_refused(kwargs, match):
    args = {"J_B": J_B, "sigma_gyro": SIGMA_GYRO, "sigma_wheel": SIGMA_WHEEL, "I_w": I_W} | kwargs
    with pytest.raises(ValueError, match=match):
        measurement_covariance(**args)


def test_bad_measurement_shape_is_refused():
    with pytest.raises(ValueError, match="omega_meas_B"):
        measurement(np.zeros(3), J_B, np.zeros(4))
