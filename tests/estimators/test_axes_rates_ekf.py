"""The joint filter of axes and rates against direct computations: RLS, batch least squares,
Gauss-Newton of the whole problem, Monte Carlo moments and NEES over seeds.

The synthetic problem is that of :mod:`tests.estimators.test_rate_filtered_rls` (four wheels,
a few hundred rad/s, one weak wheel direction, the paper's noise, a white drive error).
"""

import numpy as np
import pytest

from estimators.axes_rates_ekf import AxesRatesEKF
from estimators.bias_compensated import BiasCompensatedLeastSquares
from estimators.consistency import chi2_band, nees
from estimators.protocol import UpdateContext
from estimators.regressor import regressor
from estimators.rls import RecursiveLeastSquares
from tests.estimators.test_rate_filtered_rls import (DT, I_W, J_B, K, P0, R_GYRO, SIGMA_DRIVE, SIGMA_GYRO, SIGMA_WHEEL,
                                                    THETA_TRUE, U_CMD, predicted_mean_nees, run_seed, standard_errors,
                                                    synthetic_data)
from tests.helpers import THETA0

SEEDS = 300  # the flat-prior Monte Carlo; the rate NEES with the testbed's prior uses 100
PAPER_P0 = 1.0 / 3.0  # the testbed's prior P(0) = I / 3


def run_filter(f, nu_meas, ys, u_cmd=U_CMD):
    """Feed samples k = 0..K with the commanded change u_cmd[k-1] dt before sample k; return ``f``."""
    for k in range(len(ys)):
        context = None if k == 0 else UpdateContext(nu_cmd_change=u_cmd[k - 1] * DT, elapsed_s=DT)
        f.update(nu_meas[k], ys[k], context=context)
    return f


def random_problem(rng, n, k, I_w):
    """Unit axes (3n,), commands (k, n) [rad/s^2], true rates (k+1, n) [rad/s] and exact momenta (k+1, 3)."""
    axes = rng.standard_normal((n, 3))
    theta = (axes / np.linalg.norm(axes, axis=1, keepdims=True)).ravel()
    u = rng.normal(0.0, 3.0, (k, n))
    nu = rng.uniform(-300, 300, n) + np.vstack([np.zeros(n), np.cumsum(u * DT, axis=0)])
    h = np.array([regressor(v, I_w) @ theta for v in nu])
    return theta, u, nu, h


def test_with_exact_tachometers_it_is_rls_on_the_true_rates():
    # sigma_wheel -> 0 makes the rates known: the joint filter must reduce to RLS (eqs. 9-10)
    # with the gyro term of R, here for five wheels of different spin inertias.
    rng = np.random.default_rng(3)
    n, I_w = 5, np.array([1e-3, 1.2e-3, 0.8e-3, 1.1e-3, 0.9e-3])
    theta, u, nu, h = random_problem(rng, n, 200, I_w)
    ys = h - SIGMA_GYRO * rng.standard_normal(h.shape) @ J_B.T
    theta0 = theta + 0.1 * rng.standard_normal(theta.size)
    ekf = run_filter(AxesRatesEKF(theta0, PAPER_P0 * np.eye(3 * n), J_B, SIGMA_GYRO, 1e-9, 0.0, I_w), nu, ys, u)
    rls = RecursiveLeastSquares(theta0, PAPER_P0 * np.eye(3 * n), R_GYRO, I_w)
    for v, y in zip(nu, ys):
        rls.update(v, y)
    np.testing.assert_allclose(ekf.theta_, rls.theta_, rtol=0, atol=1e-9)
    np.testing.assert_allclose(ekf.P_, rls.P_, rtol=0, atol=1e-9 * np.abs(rls.P_).max())
    np.testing.assert_allclose(ekf.nu_hat_, nu[-1], rtol=0, atol=1e-8)


def test_with_known_axes_the_rates_are_the_batch_least_squares_of_tachometers_and_momenta():
    # theta known (P0 -> 0) and sigma_drive = 0 leave a linear problem: nu_k = nu_0 + S_k with
    # S_k the integral of the commands; nu_0 from the tachometers (R = sigma_wheel^2 I) and the
    # momenta y_k - A S_k = A nu_0 + eps (A = G diag(I_w), R = R_gyro), in closed form.
    rng = np.random.default_rng(4)
    n, I_w = 4, np.array([1e-3, 1.5e-3, 0.7e-3, 1e-3])
    J_small = np.diag([0.1, 0.2, 0.3])  # a light bus: the momenta carry as much of the rates as the tachometers
    theta, u, nu, h = random_problem(rng, n, 100, I_w)
    ys = h - SIGMA_GYRO * rng.standard_normal(h.shape) @ J_small.T
    nu_meas = nu + SIGMA_WHEEL * rng.standard_normal(nu.shape)
    ekf = run_filter(AxesRatesEKF(theta, 1e-14 * np.eye(3 * n), J_small, SIGMA_GYRO, SIGMA_WHEEL, 0.0, I_w),
                     nu_meas, ys, u)
    S = nu - nu[0]  # the integral of the commands (exact drive)
    A = theta.reshape(n, 3).T * I_w
    R_inv = np.linalg.inv(J_small @ J_small.T * SIGMA_GYRO**2)
    per_sample = np.eye(n) / SIGMA_WHEEL**2 + A.T @ R_inv @ A
    info = len(ys) * per_sample
    rhs = ((nu_meas - S).sum(axis=0) / SIGMA_WHEEL**2 + A.T @ R_inv @ (ys - S @ A.T).sum(axis=0))
    nu0_hat = np.linalg.solve(info, rhs)
    P_nu = np.linalg.inv(info)
    assert np.trace(A.T @ R_inv @ A) > 0.2 * n / SIGMA_WHEEL**2  # the momenta matter here
    np.testing.assert_allclose(ekf.P_nu_, P_nu, rtol=1e-5, atol=0)
    np.testing.assert_allclose(ekf.nu_hat_, nu0_hat + S[-1], rtol=0, atol=1e-4 * np.sqrt(P_nu.diagonal().min()))


def test_second_order_moments_of_the_bilinear_term_match_monte_carlo():
    rng = np.random.default_rng(5)
    n, I_w = 4, np.array([1e-3, 2e-3, 1.5e-3, 0.5e-3])
    f = AxesRatesEKF(np.tile([0.0, 0.0, 1.0], n), np.eye(3 * n), J_B, SIGMA_GYRO, SIGMA_WHEEL, 0.0, I_w)
    L = rng.standard_normal((4 * n, 4 * n))
    f._kf.P = L @ L.T / n  # a dense joint covariance, theta and nu correlated
    mean, cov = f._bilinear_moments()
    dx = rng.standard_normal((200_000, 4 * n)) @ np.linalg.cholesky(f._kf.P).T
    q = np.einsum("i,si,sia->sa", I_w, dx[:, 3 * n:], dx[:, : 3 * n].reshape(-1, n, 3))  # sum_i I_wi dnu_i da_i
    standard_error = np.sqrt(np.diag(cov) / len(q))
    assert np.all(np.abs(q.mean(axis=0) - mean) < 4 * standard_error)
    np.testing.assert_allclose(np.cov(q.T), cov, rtol=0.03, atol=0.03 * np.abs(cov).max())


def gauss_newton(nu_meas, ys, theta0, p0, iterations=30):
    """MAP of ``[theta; nu_0]`` of the whole problem with sigma_drive = 0 (nu_k = nu_0 + S_k) by
    Gauss-Newton, and its covariance ``(J^T W J)^-1`` (16, 16)."""
    S = np.vstack([np.zeros(4), np.cumsum(U_CMD * DT, axis=0)])
    W_y = np.linalg.inv(R_GYRO)
    p = np.concatenate([theta0, nu_meas[0]])
    for _ in range(iterations):
        theta, nu = p[:12], p[12:] + S
        Y = np.array([regressor(v, I_W) for v in nu])  # (K+1, 3, 12)
        J_y = np.concatenate([Y, np.broadcast_to(theta.reshape(4, 3).T * I_W, (len(nu), 3, 4))], axis=2)
        r_y = ys - np.einsum("kaj,j->ka", Y, theta)
        info = np.einsum("kai,ab,kbj->ij", J_y, W_y, J_y)
        info[:12, :12] += np.eye(12) / p0
        info[12:, 12:] += len(nu) * np.eye(4) / SIGMA_WHEEL**2
        grad = np.einsum("kai,ab,kb->i", J_y, W_y, r_y)
        grad[:12] += (theta0 - theta) / p0
        grad[12:] += (nu_meas - nu).sum(axis=0) / SIGMA_WHEEL**2
        step = np.linalg.solve(info, grad)
        p = p + step
        if np.abs(step).max() < 1e-12:
            break
    return p, np.linalg.inv(info)


def test_it_is_within_a_fraction_of_a_standard_error_of_gauss_newton_of_the_whole_problem():
    # The EKF linearises each sample once, at its prior; the batch Gauss-Newton solution is the
    # MAP of all samples together. With the testbed's prior (measured over 100 seeds: median of
    # the largest deviation 0.19 standard errors, largest 0.72) they agree; the standard errors
    # agree within 10 % (the weak direction's depends on the axes where it is evaluated).
    deviations = []
    for seed in range(20):
        nu, nu_meas, ys = synthetic_data(seed, sigma_drive=0.0)
        ekf = run_filter(AxesRatesEKF(THETA0, PAPER_P0 * np.eye(12), J_B, SIGMA_GYRO, SIGMA_WHEEL, 0.0, I_W), nu_meas, ys)
        p, C = gauss_newton(nu_meas, ys, THETA0, PAPER_P0)
        sigma = np.sqrt(C.diagonal())
        deviations.append(np.abs(ekf.theta_ - p[:12]) / sigma[:12])
        np.testing.assert_allclose(np.sqrt(ekf.P_.diagonal()), sigma[:12], rtol=0.1)
        assert np.all(np.abs(ekf.nu_hat_ - p[12:] - U_CMD.sum(axis=0) * DT) < 0.5 * sigma[12:])
    deviations = np.array(deviations).max(axis=1)
    assert np.median(deviations) < 0.35 and deviations.max() < 1.0, deviations


def monte_carlo(p0, seeds=SEEDS):
    """Over the seeds, for the joint filter from ``P(0) = p0 I``: errors of theta (SEEDS, 12), the
    NEES of theta and of the final rates, and the NEES of RLS on the true rates (same noise)."""
    out = {"err": [], "nees": [], "nees_nu": [], "nees_true": []}
    for seed in range(seeds):
        nu, nu_meas, ys = synthetic_data(seed)
        ekf = run_filter(AxesRatesEKF(THETA0, p0 * np.eye(12), J_B, SIGMA_GYRO, SIGMA_WHEEL, SIGMA_DRIVE, I_W),
                         nu_meas, ys)
        true = BiasCompensatedLeastSquares(THETA0, p0, R_GYRO, I_W, sigma_wheel=0.0)
        true.absorb(nu, ys)
        out["err"].append(ekf.theta_ - THETA_TRUE)
        out["nees"].append(nees(ekf.theta_, THETA_TRUE, ekf.P_))
        out["nees_nu"].append(nees(ekf.nu_hat_, nu[-1], ekf.P_nu_))
        out["nees_true"].append(nees(true.theta_, THETA_TRUE, true.P_))
    return {k: np.array(v) for k, v in out.items()}


@pytest.fixture(scope="module")
def flat_prior():
    """The problem of test_rate_filtered_rls as it is there: a flat prior of theta."""
    return monte_carlo(P0)


def test_theta_is_unbiased(flat_prior):
    z = standard_errors(flat_prior["err"])
    assert np.abs(z).max() < 4.0, z


def test_theta_nees_is_in_the_chi2_band_where_rate_filtered_rls_is_over_it(flat_prior):
    # RLS on filtered rates leaves out the time correlation of the rate errors; its predicted
    # excess over dof = 12 is 0.68 (test_rate_filtered_rls). The joint filter carries it in the
    # cross-covariance of theta and nu: its paired excess over RLS on the true rates is ~0
    # (measured -0.13 +- 0.09 and mean NEES 11.63 over 400 seeds).
    low, high = chi2_band(12, SEEDS)
    assert low <= flat_prior["nees"].mean() <= high, flat_prior["nees"].mean()
    excess = flat_prior["nees"] - flat_prior["nees_true"]
    standard_error = excess.std(ddof=1) / np.sqrt(SEEDS)
    assert abs(excess.mean()) < 3 * standard_error, (excess.mean(), standard_error)
    rls_excess = predicted_mean_nees(run_seed(0)[4]) - 12
    assert excess.mean() < rls_excess - 3 * standard_error, (excess.mean(), rls_excess)


def test_rate_nees_is_in_the_chi2_band_with_the_testbed_prior():
    # With the paper's P(0) = I/3 the rates are as good as the filter says. (With a flat prior
    # of theta, the rates' mean NEES is 4.58 over 400 seeds, above the band [3.73, 4.28]: the
    # Jacobians of the first samples, taken at axes not yet known, leave a little spurious
    # information on the rates; theta's NEES stays in its band.)
    nees_nu = monte_carlo(PAPER_P0, 100)["nees_nu"]
    low, high = chi2_band(4, 100)
    assert low <= nees_nu.mean() <= high, nees_nu.mean()


def test_the_commands_are_required_after_the_first_sample():
    f = AxesRatesEKF(THETA0, np.eye(12), J_B, SIGMA_GYRO, SIGMA_WHEEL, 0.0, I_W)
    assert f.nu_hat_ is None and f.P_nu_ is None
    f.update(np.full(4, 100.0), np.zeros(3))
    np.testing.assert_allclose(f.P_nu_.diagonal(), SIGMA_WHEEL**2, rtol=0.05)  # the tachometers, nearly alone
    with pytest.raises(ValueError, match="nu_cmd_change"):
        f.update(np.full(4, 100.0), np.zeros(3), context=UpdateContext(elapsed_s=1.0))
