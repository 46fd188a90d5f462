import numpy as np
import pytest
from scipy.spatial.transform import Rotation
from scipy.stats import chi2

from estimators.protocol import UpdateContext
from estimators.augmented_momentum import AugmentedMomentumRLS
from estimators.regressor import regressor
from tests.helpers import THETA0

I_W = 1e-3
R = np.diag([2.9e-5, 1.04e-4, 9.04e-4]) + 1e-6 * np.ones((3, 3))
THETA_TRUE = np.array([0.7037, 0.0693, 0.7071, 0.0693, 0.7037, 0.7071, 0.9952, 0.0980, 0, 0, -0.7071, 0.7071])
H_N_TRUE = np.array([0.1, -0.4, 0.9])


def samples(k, seed):
    """Wheel rates, tumbling attitudes C(q_BN) and y0 = Y_1 theta - C^T H_N + noise (the eq. 8 without H)."""
    rng = np.random.default_rng(seed)
    nus = rng.normal(0.0, 50.0, (k, 4))
    Cs = Rotation.from_rotvec(np.outer(np.arange(k), [0.011, -0.023, 0.017])).as_matrix()
    ys = np.array([regressor(nu, I_W) @ THETA_TRUE - C.T @ H_N_TRUE for nu, C in zip(nus, Cs)])
    return nus, Cs, ys + rng.multivariate_normal(np.zeros(3), R, size=k)


def test_augmented_filter_equals_the_batch_least_squares_solution():
    nus, Cs, ys = samples(80, 0)
    P0 = np.eye(12) / 3
    f = AugmentedMomentumRLS(THETA0, P0, R, I_W, H0_N=np.zeros(3), pH0=2.0)
    for nu, C, y in zip(nus, Cs, ys):
        f.update(nu, y, 1.0, UpdateContext(C_BN=C))
    # Batch: the regularised normal equations over x = [theta; H_N].
    R_inv = np.linalg.inv(R)
    Lam = np.diag(np.r_[np.full(12, 3.0), np.full(3, 0.5)])
    b = Lam @ np.r_[THETA0, np.zeros(3)]
    for nu, C, y in zip(nus, Cs, ys):
        H = np.hstack([regressor(nu, I_W), -C.T])
        Lam, b = Lam + H.T @ R_inv @ H, b + H.T @ R_inv @ y
    x = np.linalg.solve(Lam, b)
    np.testing.assert_allclose(f.theta_, x[:12], rtol=0, atol=1e-9)
    np.testing.assert_allclose(f.H_N_, x[12:], rtol=0, atol=1e-9)
    np.testing.assert_allclose(f.P_full_, np.linalg.inv(Lam), rtol=1e-7, atol=1e-12)
    np.testing.assert_allclose(f.P_, f.P_full_[:12, :12], rtol=0, atol=0)
    assert f.n_updates_ == 80


def test_tumbling_bus_separates_momentum_and_axes():
    nus, Cs, ys = samples(2000, 1)
    f = AugmentedMomentumRLS(THETA0, np.eye(12) / 3, R, I_W, pH0=1.0)
    for nu, C, y in zip(nus, Cs, ys):
        f.update(nu, y, 1.0, UpdateContext(C_BN=C))
    assert np.linalg.norm(f.H_N_ - H_N_TRUE) < 2e-3
    # The joint error is as small as the filter's own covariance says: chi^2(15) below its 0.999 quantile.
    e = np.r_[f.theta_ - THETA_TRUE, f.H_N_ - H_N_TRUE]
    assert e @ np.linalg.solve(f.P_full_, e) < chi2.ppf(0.999, 15)
    assert np.linalg.norm(f.theta_ - THETA_TRUE) < 0.05 < np.linalg.norm(THETA0 - THETA_TRUE)


def test_update_needs_the_attitude():
    f = AugmentedMomentumRLS(THETA0, np.eye(12) / 3, R, I_W)
    with pytest.raises(ValueError, match="C_BN"):
        f.update(np.ones(4), np.zeros(3), 1.0)
