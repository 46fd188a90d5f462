import numpy as np
import pytest

from estimators.measurement import measurement_covariance
from estimators.regressor import regressor
from estimators.rls import RecursiveLeastSquares
from tests.helpers import THETA0

I_W = 1e-3
R_PAPER = measurement_covariance(np.diag([10.0, 20.0, 60.0]), 5e-4, 2.0, I_W)
THETA_TRUE = np.array([0.7037, 0.0693, 0.7071, 0.0693, 0.7037, 0.7071, 0.9952, 0.0980, 0, 0, -0.7071, 0.7071])
P0 = np.eye(12) / 3


def batch_least_squares(theta0, P0, R, nus, ys):
    """Posterior mean and covariance with the prior in information form."""
    R_inv = np.linalg.inv(R)
    Lambda = np.linalg.inv(P0)
    b = Lambda @ theta0
    for nu, y in zip(nus, ys):
        Y1 = regressor(nu, I_W)
        Lambda = Lambda + Y1.T @ R_inv @ Y1
        b = b + Y1.T @ R_inv @ y
    P = np.linalg.inv(Lambda)
    return P @ b, P


def rel_err(a, b):
    return np.linalg.norm(a - b) / np.linalg.norm(b)


@pytest.mark.parametrize("n_wheels", [4, 6])
def test_rls_equals_batch_least_squares(n_wheels):
    rng = np.random.default_rng(n_wheels)
    theta_true = rng.normal(size=3 * n_wheels)
    theta0 = theta_true + rng.normal(0.0, 0.1, 3 * n_wheels)
    P0 = np.eye(3 * n_wheels) / 3
    R = R_PAPER + 1e-5 * np.ones((3, 3))  # non-diagonal R
    nus = rng.normal(0.0, 50.0, (60, n_wheels))
    ys = [regressor(nu, I_W) @ theta_true + rng.multivariate_normal(np.zeros(3), R) for nu in nus]
    rls = RecursiveLeastSquares(theta0, P0, R, I_W)
    for nu, y in zip(nus, ys):
        rls.update(nu, y, 1.0)
    theta_ref, P_ref = batch_least_squares(theta0, P0, R, nus, ys)
    assert rls.theta_.shape == (3 * n_wheels,)
    assert rls.n_updates_ == len(nus)
    assert rel_err(rls.theta_, theta_ref) < 1e-9
    assert rel_err(rls.P_, P_ref) < 1e-9


def test_noise_free_error_is_the_prior_pull_on_paper_axes():
    rng = np.random.default_rng(0)
    rls = RecursiveLeastSquares(THETA0, P0, R_PAPER, I_W)
    for nu in rng.normal(0.0, 100.0, (50, 4)):
        rls.update(nu, regressor(nu, I_W) @ THETA_TRUE)
    # exact without noise: theta_N - theta = P_N P0^-1 (theta0 - theta)
    pull = rls.P_ @ np.linalg.solve(P0, THETA0 - THETA_TRUE)
    np.testing.assert_allclose(rls.theta_ - THETA_TRUE, pull, rtol=0, atol=1e-9 * np.abs(pull).max())
    assert np.abs(pull).max() < 0.01


def test_dt_is_ignored_and_state_is_not_aliased():
    a = RecursiveLeastSquares(THETA0, P0, R_PAPER, I_W)
    b = RecursiveLeastSquares(THETA0, P0, R_PAPER, I_W)
    nu, y = np.array([10.0, 20.0, -5.0, 0.0]), np.array([0.01, 0.02, 0.0])
    a.update(nu, y)
    b.update(nu, y, 123.0)
    np.testing.assert_array_equal(a.theta_, b.theta_)
    a.theta_[:] = 0.0
    a.P_[:] = 0.0
    np.testing.assert_array_equal(a.theta_, b.theta_)
    np.testing.assert_array_equal(a.P_, b.P_)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"theta0": np.ones(11)}, "theta0"),
        ({"P0": -P0}, "P0"),
        ({"P0": np.eye(9)}, "P0"),
        ({"R": np.ones((3, 3))}, "R"),
        ({"I_w": 0.0}, "I_w"),
    ],
)
def test_bad_construction_is_refused(kwargs, match):
    args = {"theta0": THETA0, "P0": P0, "R": R_PAPER, "I_w": I_W} | kwargs
    with pytest.raises(ValueError, match=match):
        RecursiveLeastSquares(**args)


def test_bad_update_is_refused():
    rls = RecursiveLeastSquares(THETA0, P0, R_PAPER, I_W)
    with pytest.raises(ValueError, match="y must"):
        rls.update(np.ones(4), np.ones(4))
    with pytest.raises(ValueError, match="5 wheel rates"):
        rls.update(np.ones(5), np.ones(3))


def test_repair_covariance_leaves_a_good_P_alone_and_fixes_a_broken_one():
    from estimators.rls import RecursiveLeastSquares

    rls = RecursiveLeastSquares(np.zeros(12), np.eye(12) / 3, 1e-3 * np.eye(3), 1e-3)
    before = rls.P_
    assert not rls.repair_covariance()
    assert np.array_equal(rls.P_, before)
    rls._kf.P[2, 7] += 0.9  # breaks symmetry; with it the matrix is indefinite
    assert rls.repair_covariance()
    P = rls.P_
    assert np.array_equal(P, P.T) and np.linalg.eigvalsh(P).min() > 0
