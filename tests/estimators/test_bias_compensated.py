import numpy as np
import pytest

from estimators.bias_compensated import BiasCompensatedLeastSquares
from estimators.regressor import regressor
from estimators.rls import RecursiveLeastSquares
from tests.helpers import THETA0

I_W = 1e-3
THETA_TRUE = np.array([0.7037, 0.0693, 0.7071, 0.0693, 0.7037, 0.7071, 0.9952, 0.0980, 0, 0, -0.7071, 0.7071])
R_GYRO = np.diag([2.5e-5, 1e-4, 9e-4])  # (J sigma_gyro)^2 of the paper, per axis [(N m s)^2]
SIGMA_WHEEL = 2.0


def synthetic(seed, k, amplitude):
    """True rates (k, 4) on incommensurate sinusoids, measured ones, and y = Y_1(nu_true) theta + gyro noise."""
    rng = np.random.default_rng(seed)
    t = np.arange(k, dtype=float)
    nu_true = amplitude * np.sin(np.outer(t, [0.031, 0.047, 0.013, 0.071]) + np.array([0.0, 1.0, 2.0, 3.0]))
    nu_meas = nu_true + SIGMA_WHEEL * rng.standard_normal(nu_true.shape)
    ys = I_W * nu_true @ THETA_TRUE.reshape(4, 3) + rng.multivariate_normal(np.zeros(3), R_GYRO, size=k)
    return nu_true, nu_meas, ys


def test_without_noise_to_compensate_it_is_rls():
    rng = np.random.default_rng(0)
    R = R_GYRO + 1e-6 * np.ones((3, 3))  # non-diagonal R
    bc = BiasCompensatedLeastSquares(THETA0, 1 / 3, R, I_W, sigma_wheel=0.0)
    rls = RecursiveLeastSquares(THETA0, np.eye(12) / 3, R, I_W)
    for nu in rng.normal(0.0, 50.0, (40, 4)):
        y = regressor(nu, I_W) @ THETA_TRUE + rng.multivariate_normal(np.zeros(3), R)
        bc.update(nu, y, 1.0)
        rls.update(nu, y, 1.0)
    assert bc.excited_.all() and bc.n_updates_ == 40
    np.testing.assert_allclose(bc.theta_, rls.theta_, rtol=0, atol=1e-12)
    np.testing.assert_allclose(bc.P_, rls.P_, rtol=0, atol=1e-14)


def test_batch_absorb_equals_sample_updates():
    _, nu_meas, ys = synthetic(1, 300, 4.0)
    one, batch = (BiasCompensatedLeastSquares(THETA0, 1 / 3, R_GYRO, I_W, SIGMA_WHEEL) for _ in range(2))
    for nu, y in zip(nu_meas, ys):
        one.update(nu, y)
    batch.absorb(nu_meas, ys)
    np.testing.assert_allclose(batch.theta_, one.theta_, rtol=0, atol=1e-10)
    np.testing.assert_allclose(batch.P_, one.P_, rtol=0, atol=1e-14)


def test_unbiased_where_rls_is_biased():
    # Weak excitation (rates of order 2 sigma): least squares on the measured rates shrinks
    # theta by g / (g + k sigma^2) ~ 0.67; the compensated estimate must be unbiased.
    k, seeds, p0 = 2000, 200, 1e6  # a flat prior: no pull toward theta0
    errors = {"rls": [], "bc": []}
    for seed in range(seeds):
        _, nu_meas, ys = synthetic(100 + seed, k, 4.0)
        for name, sigma in (("rls", 0.0), ("bc", SIGMA_WHEEL)):
            est = BiasCompensatedLeastSquares(THETA0, p0, R_GYRO + (I_W * SIGMA_WHEEL) ** 2 * np.eye(3), I_W, sigma)
            est.absorb(nu_meas, ys)
            assert est.excited_.all()
            errors[name].append(est.theta_ - THETA_TRUE)
    z = {}
    for name, e in errors.items():
        e = np.array(e)
        z[name] = e.mean(axis=0) / (e.std(axis=0, ddof=1) / np.sqrt(seeds))  # mean error in standard errors
    assert np.abs(z["bc"]).max() < 4.0, z["bc"]
    assert np.abs(z["rls"]).max() > 50.0, z["rls"]
    # RLS shrinks: its mean estimate is about 2/3 of the truth along every nonzero component.
    mean_rls = THETA_TRUE + np.mean(errors["rls"], axis=0)
    big = np.abs(THETA_TRUE) > 0.5
    np.testing.assert_allclose(mean_rls[big] / THETA_TRUE[big], 2 / 3, atol=0.05)


def test_unexcited_wheels_keep_the_prior_where_rls_shrinks_them():
    # Wheels 1 and 4 stand still (the paper's D drives wheels 2 and 3 only): their measured
    # rates are noise, which pulls RLS's a_1 and a_4 toward 0.
    nu_true, nu_meas, ys = synthetic(7, 3000, 60.0)
    nu_true[:, [0, 3]] = 0.0
    nu_meas[:, [0, 3]] = SIGMA_WHEEL * np.random.default_rng(8).standard_normal((3000, 2))
    gyro = np.random.default_rng(9).multivariate_normal(np.zeros(3), R_GYRO, 3000)
    ys = I_W * nu_true @ THETA_TRUE.reshape(4, 3) + gyro
    R = R_GYRO + (I_W * SIGMA_WHEEL) ** 2 * np.eye(3)
    bc = BiasCompensatedLeastSquares(THETA0, 1 / 3, R, I_W, SIGMA_WHEEL)
    rls = RecursiveLeastSquares(THETA0, np.eye(12) / 3, R, I_W)
    bc.absorb(nu_meas, ys)
    for nu, y in zip(nu_meas, ys):
        rls.update(nu, y)
    assert bc.excited_.sum() == 2
    A_bc, A_rls, A0 = bc.theta_.reshape(4, 3), rls.theta_.reshape(4, 3), THETA0.reshape(4, 3)
    np.testing.assert_allclose(A_bc[[0, 3]], A0[[0, 3]], atol=0.02)
    assert np.linalg.norm(A_rls[[0, 3]], axis=1).max() < 0.5
    np.testing.assert_allclose(A_bc[[1, 2]], THETA_TRUE.reshape(4, 3)[[1, 2]], atol=0.02)
    # Unexcited directions keep the prior's covariance.
    assert np.isclose(np.trace(bc.P_), 6 / 3 + np.trace(bc.P_[3:9, 3:9]), rtol=1e-3)


@pytest.mark.parametrize("kwargs, needle", [({"p0": 0.0}, "p0"), ({"sigma_wheel": -1.0}, "sigma_wheel"),
                                            ({"R": np.eye(2)}, "R")])
def test_refuses_bad_arguments(kwargs, needle):
    args = {"theta0": THETA0, "p0": 1 / 3, "R": R_GYRO, "I_w": I_W, "sigma_wheel": SIGMA_WHEEL, **kwargs}
    with pytest.raises(ValueError, match=needle):
        BiasCompensatedLeastSquares(**args)
