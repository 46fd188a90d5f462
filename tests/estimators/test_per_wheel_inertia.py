"""Per-wheel spin inertias: Y_1 = [I_w1 nu_1 I_3, ...] against hand-built blocks, the scaled-rate
identity behind the information algebra, and RLS, the gradient law and R built on them against
independent references (batch least squares, an ODE integration, a Monte Carlo covariance)."""

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from estimators.bias_compensated import BiasCompensatedLeastSquares
from estimators.gradient_law import GradientAdaptation
from estimators.measurement import measurement_covariance
from estimators.regressor import (as_spin_inertia, momentum_from_theta, regressor, regressor_gain,
                                  spin_inertia_scale)
from estimators.rls import RecursiveLeastSquares

I_W6 = np.array([1.00, 1.02, 0.98, 1.01, 0.99, 1.03]) * 1e-3  # [kg m^2]


def hand_regressor(nu, I_w):
    return np.hstack([I * v * np.eye(3) for I, v in zip(I_w, nu)])


def test_per_wheel_regressor_and_momentum_are_the_hand_sums():
    rng = np.random.default_rng(0)
    nu, G_B = rng.normal(0.0, 50.0, 6), rng.normal(size=(3, 6))
    np.testing.assert_array_equal(regressor(nu, I_W6), hand_regressor(nu, I_W6))
    h_B = sum(I_W6[i] * nu[i] * G_B[:, i] for i in range(6))
    np.testing.assert_allclose(momentum_from_theta(nu, G_B.T.ravel(), I_W6), h_B, rtol=1e-14)
    Y1 = regressor(nu, I_W6)
    np.testing.assert_allclose(Y1 @ Y1.T, regressor_gain(nu, I_W6) ** 2 * np.eye(3), rtol=1e-14)


def test_scaled_rates_with_one_reference_inertia_give_the_same_regressor():
    nu = np.random.default_rng(1).normal(0.0, 50.0, 6)
    I_ref, s = spin_inertia_scale(I_W6)
    assert I_ref == I_W6.max() and s.shape == (6,) and np.all(s <= 1.0)
    np.testing.assert_allclose(regressor(s * nu, I_ref), regressor(nu, I_W6), rtol=1e-15)
    # One inertia, as a number or as equal entries: the reference itself and s = 1.0 exactly.
    assert spin_inertia_scale(1e-3) == (1e-3, 1.0) and spin_inertia_scale(np.full(4, 2e-3)) == (2e-3, 1.0)


@pytest.mark.parametrize("I_w, match", [(np.full(5, 1e-3), "5 spin inertias for 6 wheels"),
                                        ([1e-3, -1e-3, 1e-3, 1e-3, 1e-3, 1e-3], "I_w must be"),
                                        ("heavy", "I_w must be")])
def test_bad_per_wheel_inertias_are_refused(I_w, match):
    with pytest.raises(ValueError, match=match):
        as_spin_inertia(I_w, 6)


def test_rls_with_per_wheel_inertias_equals_batch_least_squares():
    rng = np.random.default_rng(2)
    theta_true = rng.normal(size=18)
    theta0, P0 = theta_true + rng.normal(0.0, 0.1, 18), np.eye(18) / 3
    R = np.diag([3e-5, 1e-4, 9e-4]) + 1e-6
    nus = rng.normal(0.0, 50.0, (60, 6))
    ys = [hand_regressor(nu, I_W6) @ theta_true + rng.multivariate_normal(np.zeros(3), R) for nu in nus]
    rls = RecursiveLeastSquares(theta0, P0, R, I_W6)
    Lambda, b = np.linalg.inv(P0), np.linalg.inv(P0) @ theta0
    for nu, y in zip(nus, ys):
        rls.update(nu, y)
        Y1 = hand_regressor(nu, I_W6)
        Lambda, b = Lambda + Y1.T @ np.linalg.solve(R, Y1), b + Y1.T @ np.linalg.solve(R, y)
    P_ref = np.linalg.inv(Lambda)
    assert np.linalg.norm(rls.theta_ - P_ref @ b) <= 1e-9 * np.linalg.norm(P_ref @ b)
    assert np.linalg.norm(rls.P_ - P_ref) <= 1e-9 * np.linalg.norm(P_ref)


def test_gradient_law_with_per_wheel_inertias_matches_ode_integration():
    rng = np.random.default_rng(3)
    theta0, nu, y = rng.normal(size=18), rng.normal(0.0, 100.0, 6), rng.normal(0.0, 0.05, 3)
    Y1 = hand_regressor(nu, I_W6)
    law = GradientAdaptation(theta0, I_W6, gamma=10.0)
    law.update(nu, y, 1.0)
    sol = solve_ivp(lambda t, th: 10.0 * Y1.T @ (y - Y1 @ th), (0.0, 1.0), theta0, method="Radau",
                    rtol=1e-13, atol=1e-14, jac=lambda t, th: -10.0 * Y1.T @ Y1)
    np.testing.assert_allclose(law.theta_, sol.y[:, -1], rtol=0, atol=1e-9)


def test_exact_wheel_term_of_R_with_per_wheel_inertias_matches_monte_carlo():
    rng = np.random.default_rng(4)
    G_B = rng.normal(size=(3, 6))
    G_B /= np.linalg.norm(G_B, axis=0)
    R = measurement_covariance(np.diag([10.0, 20.0, 60.0]), 0.0, 2.0, I_W6, G_B=G_B)
    eps = (G_B * I_W6) @ rng.normal(0.0, 2.0, (6, 200_000))  # -I_w sum a_i dnu_i, sign irrelevant
    np.testing.assert_allclose(R, np.cov(eps), rtol=0, atol=2e-2 * np.abs(R).max())
    paper = measurement_covariance(np.diag([10.0, 20.0, 60.0]), 0.0, 2.0, I_W6)
    np.testing.assert_allclose(paper, 4.0 * np.mean(I_W6**2) * np.eye(3), rtol=1e-15)


def test_bias_compensation_refuses_unequal_inertias_and_takes_equal_ones():
    R = np.eye(3) * 1e-4
    with pytest.raises(ValueError, match="one spin inertia for every wheel"):
        BiasCompensatedLeastSquares(np.zeros(18), 1 / 3, R, I_W6, 2.0)
    assert BiasCompensatedLeastSquares(np.zeros(12), 1 / 3, R, np.full(4, 1e-3), 2.0).I_w == 1e-3
