import numpy as np
import pytest

from estimators.protocol import UpdateContext
from estimators.measurement import measurement_covariance
from estimators.regressor import regressor
from estimators.rls import RecursiveLeastSquares
from tests.helpers import THETA0

I_W = 1e-3
R_PAPER = measurement_covariance(np.diag([10.0, 20.0, 60.0]), 5e-4, 2.0, I_W)
THETA_TRUE = np.array([0.7037, 0.0693, 0.7071, 0.0693, 0.7037, 0.7071, 0.9952, 0.0980, 0, 0, -0.7071, 0.7071])
P0 = np.eye(12) / 3


def samples(seed, k):
    rng = np.random.default_rng(seed)
    nus = rng.normal(0.0, 100.0, (k, 4))
    Rs = []
    for _ in range(k):
        A = rng.normal(size=(3, 3))
        Rs.append(R_PAPER + 1e-4 * A @ A.T)  # a different, correlated R every sample
    ys = [regressor(nu, I_W) @ THETA_TRUE + rng.multivariate_normal(np.zeros(3), R) for nu, R in zip(nus, Rs)]
    return nus, Rs, ys


def test_without_a_sample_covariance_the_bits_are_those_of_the_constructor_R():
    nus, _, ys = samples(0, 50)
    default, explicit = (RecursiveLeastSquares(THETA0, P0, R_PAPER, I_W) for _ in range(2))
    for nu, y in zip(nus, ys):
        default.update(nu, y, 1.0)
        explicit.update(nu, y, 1.0, UpdateContext(R=R_PAPER))
    np.testing.assert_array_equal(default.theta_, explicit.theta_)
    np.testing.assert_array_equal(default.P_, explicit.P_)
    np.testing.assert_array_equal(default.R, R_PAPER)  # the per-sample R does not replace it


def test_per_sample_covariances_give_weighted_batch_least_squares():
    nus, Rs, ys = samples(1, 60)
    rls = RecursiveLeastSquares(THETA0, P0, R_PAPER, I_W)
    info, b = np.linalg.inv(P0), np.linalg.solve(P0, THETA0)
    for nu, R, y in zip(nus, Rs, ys):
        rls.update(nu, y, context=UpdateContext(R=R))
        Y1 = regressor(nu, I_W)
        info += Y1.T @ np.linalg.solve(R, Y1)
        b += Y1.T @ np.linalg.solve(R, y)
    P_ref = np.linalg.inv(info)
    np.testing.assert_allclose(rls.theta_, P_ref @ b, rtol=0, atol=1e-9 * np.abs(P_ref @ b).max())
    np.testing.assert_allclose(rls.P_, P_ref, rtol=0, atol=1e-9 * np.abs(P_ref).max())
    # and differ from the constructor's R
    fixed = RecursiveLeastSquares(THETA0, P0, R_PAPER, I_W)
    for nu, y in zip(nus, ys):
        fixed.update(nu, y)
    assert np.abs(fixed.P_ - P_ref).max() > 1e-3 * np.abs(P_ref).max()


@pytest.mark.parametrize("R", [np.eye(2), -np.eye(3), np.array([[1.0, 1.0, 0], [0, 1.0, 0], [0, 0, 1.0]])])
def test_refuses_a_bad_sample_covariance(R):
    rls = RecursiveLeastSquares(THETA0, P0, R_PAPER, I_W)
    with pytest.raises(ValueError, match="R"):
        rls.update(np.ones(4), np.zeros(3), context=UpdateContext(R=R))
    assert rls.n_updates_ == 0
