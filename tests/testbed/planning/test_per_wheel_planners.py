"""Planners with per-wheel spin inertias: the scaled-rate prediction against the plain Joseph
recursion with the per-wheel regressor, gradients against central differences, and the
excitation in the null space of G diag(I_w)."""

import numpy as np
import pytest

from estimators.covariance import predict_covariance_joseph
from estimators.measurement import measurement_covariance
from estimators.regressor import regressor
from testbed.geometry import axes_from_theta, nullspace_projector
from testbed.planning import LocalGradient, RecedingHorizon, RhoSchedule
from testbed.planning.reference import joseph_cost, solve_naive
from tests.testbed.planning.test_planners import central_differences, rel

I_W6 = np.array([1.00, 1.02, 0.98, 1.01, 0.99, 1.03]) * 1e-3  # [kg m^2]
R = measurement_covariance(np.diag([10.0, 20.0, 60.0]), 5e-4, 2.0, I_W6)
RHO = RhoSchedule(0.05, 0.05, 1.0)


def six_wheel_state():
    rng = np.random.default_rng(6)
    P = predict_covariance_joseph(np.eye(18) / 3, rng.normal(0.0, 30.0, (20, 6)), R, I_W6)[-1]
    return rng.normal(size=18), P, rng.normal(0.0, 30.0, 6), np.resize([0.0, 1.0, 0.7, 0.0], 6)


def test_null_space_of_per_wheel_momentum():
    G = np.random.default_rng(0).normal(size=(3, 6))
    Gamma = nullspace_projector(G, I_W6 / I_W6.max())
    np.testing.assert_allclose((G * I_W6) @ Gamma, 0.0, atol=1e-16)
    np.testing.assert_allclose(Gamma @ Gamma, Gamma, atol=1e-14)
    np.testing.assert_allclose(Gamma, Gamma.T, atol=1e-15)
    assert np.linalg.matrix_rank(Gamma) == 3 and not np.allclose(Gamma, nullspace_projector(G))


def test_rh_cost_equals_the_joseph_recursion_with_the_per_wheel_regressor():
    theta_hat, P, nu, D = six_wheel_state()
    problem = RecedingHorizon(I_W6, R, rho=RHO).problem(0.0, theta_hat, P, nu, D)
    n_seq = np.random.default_rng(3).normal(0.0, 1.0, (10, 6))
    Gamma = nullspace_projector(axes_from_theta(theta_hat) * I_W6)
    np.testing.assert_allclose(problem.Gamma, Gamma, atol=1e-14)
    assert problem.cost_and_grad(n_seq.ravel())[0] == pytest.approx(
        joseph_cost(P, nu, D, Gamma, R, I_W6, 0.05, 1.0, n_seq), rel=1e-9)
    x = n_seq.ravel()
    fd = central_differences(lambda v: problem.cost_and_grad(v)[0], x, 1e-4)
    assert rel(problem.cost_and_grad(x)[1], fd) < 1e-6


def test_rh_plan_with_per_wheel_inertias_is_a_null_motion_and_matches_the_naive_solve():
    theta_hat, P, nu, D = six_wheel_state()
    planner = RecedingHorizon(I_W6, R, horizon=3, rho=RHO)
    n = planner.plan(0.0, theta_hat, P, nu, D)
    assert planner.last_result_.solver == "lbfgs" and np.linalg.norm(n) > 0
    G = axes_from_theta(theta_hat)
    np.testing.assert_allclose((G * I_W6) @ n, 0.0, atol=1e-12 * np.linalg.norm(n))
    n_naive, cost_naive = solve_naive(planner, 0.0, theta_hat, P, nu, D)
    Gamma = nullspace_projector(G * I_W6)
    cost = joseph_cost(P, nu, D, Gamma, R, I_W6, 0.05, 1.0, planner.last_result_.n_seq)
    assert cost <= cost_naive * (1 + 1e-6)


def test_local_gradient_with_per_wheel_inertias_climbs_the_explicit_objective():
    nus = np.random.default_rng(1).normal(0.0, 50.0, (5, 6))

    def f(nu):  # eq. (13) from Q = sum Y^T Y with the per-wheel regressor
        Q = sum(regressor(v, I_W6).T @ regressor(v, I_W6) for v in np.vstack([nus[:-1], nu]))
        return float(np.sum(Q @ Q))

    planner = LocalGradient(I_W6, gain=0.7, window=5)
    for nu in nus:
        n = planner.plan(0.0, np.zeros(18), None, nu, np.zeros(6))
    grad = central_differences(f, nus[-1], 1e-3)
    np.testing.assert_allclose(n, -0.7 * grad / np.linalg.norm(grad), rtol=1e-6)
