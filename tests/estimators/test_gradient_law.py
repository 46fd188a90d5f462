import numpy as np
import pytest
from scipy.integrate import solve_ivp

from estimators.gradient_law import GradientAdaptation
from estimators.regressor import regressor

I_W = 1e-3


@pytest.mark.parametrize(
    "gamma, dt, nu_scale",
    [
        (10.0, 1.0, 100.0),  # the paper's gain, lam dt ~ 0.4
        (10.0, 0.01, 5.0),  # nearly an Euler step
        (1e4, 1.0, 100.0),  # lam dt ~ 400: the residual is fully absorbed
    ],
)
def test_zero_order_hold_step_matches_ode_integration(gamma, dt, nu_scale):
    rng = np.random.default_rng(int(gamma * dt))
    theta0, nu = rng.normal(size=12), rng.normal(0.0, nu_scale, 4)
    y = rng.normal(0.0, 0.05, 3)
    Y1 = regressor(nu, I_W)
    law = GradientAdaptation(theta0, I_W, gamma=gamma)
    law.update(nu, y, dt)
    sol = solve_ivp(lambda t, th: gamma * Y1.T @ (y - Y1 @ th), (0.0, dt), theta0,
                    method="Radau", rtol=1e-13, atol=1e-14, jac=lambda t, th: -gamma * Y1.T @ Y1)
    np.testing.assert_allclose(law.theta_, sol.y[:, -1], rtol=0, atol=1e-9)
    assert law.n_updates_ == 1


def test_step_tends_to_euler_for_small_rates_and_stops_at_zero_rates():
    rng = np.random.default_rng(3)
    theta0, y = rng.normal(size=12), rng.normal(0.0, 0.05, 3)
    nu = np.full(4, 1e-6)
    law = GradientAdaptation(theta0, I_W)
    law.update(nu, y, 1.0)
    Y1 = regressor(nu, I_W)
    np.testing.assert_allclose(law.theta_, theta0 + 10.0 * Y1.T @ (y - Y1 @ theta0), rtol=1e-15)
    law.update(np.zeros(4), y, 1.0)
    np.testing.assert_allclose(law.theta_, theta0 + 10.0 * Y1.T @ (y - Y1 @ theta0), rtol=1e-15)


def test_gradient_law_carries_no_covariance():
    assert GradientAdaptation(np.zeros(12), I_W).P_ is None


@pytest.mark.parametrize(
    "call, match",
    [
        (lambda law: law.update(np.ones(4), np.zeros(3), 0.0), "dt"),
        (lambda law: law.update(np.ones(3), np.zeros(3), 1.0), "3 wheel rates"),
        (lambda law: law.update(np.ones(4), np.zeros(2), 1.0), "y must"),
        (lambda law: GradientAdaptation(np.zeros(12), I_W, gamma=-1.0), "gamma"),
    ],
)
def test_bad_arguments_are_refused(call, match):
    with pytest.raises(ValueError, match=match):
        call(GradientAdaptation(np.zeros(12), I_W))
