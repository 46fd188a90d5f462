"""RLS on filtered wheel rates against RLS on the raw tachometer rates, over seeds.

A synthetic identification like the paper's: four wheels on the paper's axes, rates of a few
hundred rad/s, three well-excited wheel-space directions and one weak one (4 rad/s amplitude,
comparable to the 2 rad/s tachometer noise), the paper's gyro noise, dt = 1 s, a drive whose
mean acceleration per command is off by a white 0.01 rad/s^2.
"""

import numpy as np
import pytest

from estimators.protocol import UpdateContext
from estimators.bias_compensated import BiasCompensatedLeastSquares
from estimators.consistency import chi2_band, nees
from estimators.measurement import measurement_covariance, rate_aware_covariance
from estimators.rate_filter import WheelRateFilter
from estimators.regressor import regressor
from estimators.rls import RecursiveLeastSquares
from tests.helpers import THETA0

I_W = 1e-3
J_B = np.diag([10.0, 20.0, 60.0])
SIGMA_GYRO, SIGMA_WHEEL, SIGMA_DRIVE = 5e-4, 2.0, 0.01
THETA_TRUE = np.array([0.7037, 0.0693, 0.7071, 0.0693, 0.7037, 0.7071, 0.9952, 0.0980, 0, 0, -0.7071, 0.7071])
G_TRUE_B = THETA_TRUE.reshape(4, 3).T
R_GYRO = measurement_covariance(J_B, SIGMA_GYRO, 0.0, I_W)
R_PAPER = measurement_covariance(J_B, SIGMA_GYRO, SIGMA_WHEEL, I_W)
P0 = 1e4  # a flat prior: its pull P P0^-1 (theta0 - theta) is < 1e-3 standard errors
K, DT, SEEDS = 300, 1.0, 200


NU_BAR = np.array([300.0, -250.0, 200.0, 150.0])  # constant level of the wheel rates [rad/s]
BASIS, _ = np.linalg.qr(np.column_stack([NU_BAR, np.eye(4)[:, :3]]))  # NU_BAR's direction, then three orthogonal


def planned_rates():
    """Planned rates (K+1, 4) [rad/s]: NU_BAR plus sinusoids of 60, 40 and 4 rad/s along the other directions."""
    t = np.arange(K + 1) * DT
    swings = np.array([60.0, 40.0, 4.0]) * np.sin(np.outer(t, [0.061, 0.083, 0.047]) + [0.0, 1.0, 2.0])
    return NU_BAR + swings @ BASIS[:, 1:].T


NU_PLAN = planned_rates()
U_CMD = np.diff(NU_PLAN, axis=0) / DT  # commanded relative accelerations [rad/s^2]


def synthetic_data(seed, sigma_drive=SIGMA_DRIVE):
    """True rates (K+1, 4) [rad/s], tachometer rates (K+1, 4) [rad/s] and measurements (K+1, 3) [N m s] (eq. 8)."""
    rng = np.random.default_rng(1000 + seed)
    drive_error = sigma_drive * rng.standard_normal((K, 4))
    nu = NU_PLAN[0] + np.vstack([np.zeros(4), np.cumsum((U_CMD + drive_error) * DT, axis=0)])
    nu_meas = nu + SIGMA_WHEEL * rng.standard_normal(nu.shape)
    ys = I_W * nu @ G_TRUE_B.T - SIGMA_GYRO * rng.standard_normal((K + 1, 3)) @ J_B.T  # H_B - J omega_meas
    return nu, nu_meas, ys


def run_seed(seed):
    """One identification: true rates, tachometer rates, measurements, and RLS on the filtered rates."""
    nu, nu_meas, ys = synthetic_data(seed)
    rate_filter = WheelRateFilter(4, SIGMA_WHEEL, SIGMA_DRIVE)
    rls = RecursiveLeastSquares(THETA0, P0 * np.eye(12), R_PAPER, I_W)
    P_nu_diag = []
    for k in range(K + 1):
        rate_filter.update(nu_meas[k])
        P_nu = rate_filter.P_nu_
        P_nu_diag.append(np.diag(P_nu))
        R_k = rate_aware_covariance(J_B, SIGMA_GYRO, I_W, rls.theta_.reshape(4, 3).T, P_nu)
        rls.update(rate_filter.nu_hat_, ys[k], context=UpdateContext(R=R_k))
        if k < K:
            rate_filter.predict(U_CMD[k], DT)
    return nu, nu_meas, ys, rls, np.array(P_nu_diag)


@pytest.fixture(scope="module")
def monte_carlo():
    """Errors and NEES over the seeds for RLS on filtered, raw and true rates."""
    out = {name: {"err": [], "nees": []} for name in ("filtered", "raw", "true")}
    for seed in range(SEEDS):
        nu, nu_meas, ys, rls, P_nu_diag = run_seed(seed)
        # RLS with a constant R in information form (equal to RecursiveLeastSquares: test_bias_compensated).
        raw = BiasCompensatedLeastSquares(THETA0, P0, R_PAPER, I_W, sigma_wheel=0.0)
        raw.absorb(nu_meas, ys)
        true = BiasCompensatedLeastSquares(THETA0, P0, R_GYRO, I_W, sigma_wheel=0.0)
        true.absorb(nu, ys)
        for name, est in (("filtered", rls), ("raw", raw), ("true", true)):
            out[name]["err"].append(est.theta_ - THETA_TRUE)
            out[name]["nees"].append(nees(est.theta_, THETA_TRUE, est.P_))
    out["P_nu_diag"] = P_nu_diag  # the same for every seed: the filter's covariance ignores the data
    return {name: {k: np.array(v) for k, v in d.items()} if isinstance(d, dict) else d for name, d in out.items()}


def standard_errors(err):
    """Mean error per component in standard errors of the mean over the seeds."""
    return err.mean(axis=0) / (err.std(axis=0, ddof=1) / np.sqrt(len(err)))


def test_rls_on_filtered_rates_is_unbiased_where_raw_rates_shrink_theta(monte_carlo):
    z_filtered = standard_errors(monte_carlo["filtered"]["err"])
    z_raw = standard_errors(monte_carlo["raw"]["err"])
    assert np.abs(z_filtered).max() < 4.0, z_filtered
    assert np.abs(z_raw).max() > 10.0, z_raw
    # The raw estimate is the errors-in-variables attenuation per bus axis:
    # E[A_raw] ~ (G + k sigma^2 I)^-1 G A, G = sum nu nu^T (A: rows a_i; k samples).
    G = NU_PLAN.T @ NU_PLAN
    A_attenuated = np.linalg.solve(G + (K + 1) * SIGMA_WHEEL**2 * np.eye(4), G @ THETA_TRUE.reshape(4, 3))
    z_attenuation = standard_errors(monte_carlo["raw"]["err"] + THETA_TRUE - A_attenuated.ravel())
    assert np.abs(z_attenuation).max() < 4.0, z_attenuation


def test_raw_rate_rls_is_overconfident_and_true_rate_rls_is_consistent(monte_carlo):
    low, high = chi2_band(12, SEEDS)
    assert low <= monte_carlo["true"]["nees"].mean() <= high, monte_carlo["true"]["nees"].mean()
    assert monte_carlo["raw"]["nees"].mean() > 1.3 * high, monte_carlo["raw"]["nees"].mean()


def predicted_mean_nees(P_nu_diag):
    """First-order ``E[NEES] = tr(P^-1 C)`` of RLS on filtered rates, with the rate errors correlated in time.

    The residual of sample k is ``-I_w G dnu_k - J domega_k``. Per wheel the filter's error obeys
    ``dnu_k = (1 - K_k)(dnu_{k-1} - e_{k-1} dt) + K_k v_k`` (drive error e, tachometer noise v),
    so ``dnu = L xi`` in the unit noises xi and ``E[dnu_k dnu_l] = (L L^T)_kl`` per wheel. RLS
    assumes ``(L L^T)_kl = 0`` for k != l; ``C`` is the covariance of its estimate without that
    assumption: ``P (sum_k Y_k^T R_k^-1 R_gyro R_k^-1 Y_k + I_w^2 sum_kl (L L^T)_kl M_k M_l^T) P``,
    ``M_k = Y_k^T R_k^-1 G``.
    """
    L = np.zeros((K + 1, 2 * K + 1))  # columns: v_0..v_K, then e_0..e_{K-1}
    L[0, 0] = SIGMA_WHEEL  # the first sample initializes the state
    p = SIGMA_WHEEL**2
    for k in range(1, K + 1):
        m = p + (SIGMA_DRIVE * DT) ** 2
        gain = m / (m + SIGMA_WHEEL**2)
        p = (1 - gain) * m
        L[k] = (1 - gain) * L[k - 1]
        L[k, K + k] = -(1 - gain) * SIGMA_DRIVE * DT
        L[k, k] += gain * SIGMA_WHEEL
    C_nu = L @ L.T
    np.testing.assert_allclose(np.diag(C_nu), P_nu_diag[:, 0], rtol=1e-10)  # the same Riccati as the filter
    Y = np.array([regressor(nu, I_W) for nu in NU_PLAN])
    R_inv = np.array([np.linalg.inv(rate_aware_covariance(J_B, SIGMA_GYRO, I_W, G_TRUE_B, c * np.eye(4)))
                      for c in np.diag(C_nu)])
    P = np.linalg.inv(np.eye(12) / P0 + np.einsum("kai,kab,kbj->ij", Y, R_inv, Y))
    M = np.einsum("kai,kab,bw->kiw", Y, R_inv, G_TRUE_B)
    inner = (np.einsum("kai,kab,bc,kcd,kdj->ij", Y, R_inv, R_GYRO, R_inv, Y)
             + I_W**2 * np.einsum("kl,kiw,ljw->ij", C_nu, M, M))
    return np.trace(inner @ P)  # tr(P^-1 P inner P)


def test_rls_on_filtered_rates_is_overconfident_by_the_time_correlation_of_the_rate_errors(monte_carlo):
    # RLS takes the samples' rate errors as independent with covariance P_nu,k (in R_k); the
    # filter's errors are not: the level of the rates is known only from the tachometer average,
    # whose error every later sample shares. The predicted excess over dof = 12 (0.68 here; 0.8
    # at K = 100, 0.6 at K = 2000) puts the mean NEES at the upper edge of the 200-run chi2(12)
    # band, so the band cannot tell it; the paired difference to RLS on the true rates (same
    # noise) measures it to ~0.13 and must match the prediction, not 0.
    predicted = predicted_mean_nees(monte_carlo["P_nu_diag"])
    excess = monte_carlo["filtered"]["nees"] - monte_carlo["true"]["nees"]
    standard_error = excess.std(ddof=1) / np.sqrt(SEEDS)
    assert 0.3 < predicted - 12 < 1.0, predicted
    assert abs(excess.mean() - (predicted - 12)) < 3 * standard_error, (excess.mean(), standard_error, predicted)
