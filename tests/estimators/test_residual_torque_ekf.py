"""The residual-torque filter on a synthetic problem with a known truth: the torque and the
momentum it moves are recovered, and the covariance is honest (NEES over seeds); the
disturbance-blind filter on the same data is not.

The problem is that of :mod:`tests.estimators.test_rate_filtered_rls` (four wheels, the paper's
noise) with wheel rates that oscillate about a constant level (a ramp of the rates would look
like a constant torque), in a bus that turns at a constant rate under a constant unmodelled torque ``d_B`` drawn
from the filter's own prior: the true momentum moves by ``Delta_N(t) = int C(s) d_B ds``.
"""

import numpy as np
import pytest

from estimators.axes_rates_ekf import AxesRatesEKF
from estimators.consistency import chi2_band, nees
from estimators.protocol import UpdateContext
from estimators.regressor import regressor
from estimators.residual_torque_ekf import ResidualTorqueEKF
from tests.estimators.test_gravity_gradient import rotation
from tests.estimators.test_rate_filtered_rls import DT, I_W, J_B, K, NU_BAR, SIGMA_GYRO, SIGMA_WHEEL, THETA_TRUE

SIGMA_TORQUE0 = 1e-3  # [N m]: moves the momentum by ~0.3 N m s over the run, ten times the gyro noise J sigma
AXIS, RATE = np.array([0.2, -0.6, 0.77]), 0.003  # the bus's turn [rad/s]
SEEDS = 40
# Wheel rates about NU_BAR, each wheel at its own period: no ramp, every direction visited.
NU_PLAN = NU_BAR + 60.0 * np.sin(2 * np.pi * np.outer(np.arange(K + 1) * DT, 1.0 / np.array([70.0, 110.0, 45.0, 160.0])))
U_CMD = np.diff(NU_PLAN, axis=0) / DT
P0 = 1e4  # a flat prior of theta


def C_of(t):
    return rotation(RATE * t, AXIS)


def synthetic(seed):
    """Tachometer rates (K+1, 4), measurements (K+1, 3) of eq. (8) with the momentum known at t = 0
    (zero) and the true residual torque d_B (3,)."""
    rng = np.random.default_rng(500 + seed)
    d_B = SIGMA_TORQUE0 * rng.standard_normal(3)
    ts = np.arange(K + 1) * DT
    # Delta_N(t_k) by the midpoint rule on 20 sub-steps per sample (error ~1e-16 N m s).
    sub = (np.arange(20) + 0.5) / 20 * DT
    steps = np.array([sum(C_of(t + s) @ d_B for s in sub) * DT / 20 for t in ts[:-1]])
    Delta_N = np.vstack([np.zeros(3), np.cumsum(steps, axis=0)])
    nu = NU_PLAN
    ys = np.array([regressor(v, I_W) @ THETA_TRUE - C_of(t).T @ D for v, t, D in zip(nu, ts, Delta_N)])
    ys -= SIGMA_GYRO * rng.standard_normal(ys.shape) @ J_B.T
    nu_meas = nu + SIGMA_WHEEL * rng.standard_normal(nu.shape)
    return nu_meas, ys, d_B


def run(f, nu_meas, ys):
    for k in range(K + 1):
        t = k * DT
        f.update(nu_meas[k], ys[k], context=UpdateContext(
            C_BN=C_of(t), nu_cmd_change=None if k == 0 else U_CMD[k - 1] * DT, elapsed_s=None if k == 0 else DT))
    return f


def make(cls=ResidualTorqueEKF, **kw):
    args = (np.zeros(12) + 0.5, P0 * np.eye(12), J_B, SIGMA_GYRO, SIGMA_WHEEL, 0.0, I_W)
    return cls(*args, **kw) if cls is AxesRatesEKF else cls(*args, SIGMA_TORQUE0, **kw)


def test_torque_and_axes_recovered_and_the_covariance_is_honest():
    nees_all, nees_blind, z = [], [], []
    for seed in range(SEEDS):
        nu_meas, ys, d_B = synthetic(seed)
        f = run(make(), nu_meas, ys)
        nees_all.append(nees(f.parameters_, np.concatenate([THETA_TRUE, d_B]), f.P_parameters_))
        z.append((f.residual_torque_ - d_B) / np.sqrt(np.diag(f.P_residual_torque_)))
        blind = run(make(AxesRatesEKF), nu_meas, ys)
        nees_blind.append(nees(blind.theta_, THETA_TRUE, blind.P_))
    low, high = chi2_band(15, SEEDS)
    assert low <= np.mean(nees_all) <= high, (np.mean(nees_all), low, high)
    # The torque is learned: its error is a small fraction of the prior's.
    assert np.sqrt(np.mean(np.square(z))) == pytest.approx(1.0, abs=0.35)
    assert np.sqrt(f.P_residual_torque_.diagonal()).max() < 0.2 * SIGMA_TORQUE0
    # Blind to the torque, the same filter claims what it does not have.
    low12, high12 = chi2_band(12, SEEDS)
    assert np.mean(nees_blind) > 3 * high12, np.mean(nees_blind)


def test_without_a_torque_and_a_tiny_prior_it_is_the_axes_and_rates_filter():
    """d_B's prior -> 0 (and no walk) leaves nothing to estimate: the same estimate as AxesRatesEKF
    (to the weight (sigma_torque0 t)^2 / R of what is left)."""
    rng = np.random.default_rng(9)
    nu = NU_PLAN
    ys = np.array([regressor(v, I_W) @ THETA_TRUE for v in nu]) - SIGMA_GYRO * rng.standard_normal((K + 1, 3)) @ J_B.T
    nu_meas = nu + SIGMA_WHEEL * rng.standard_normal(nu.shape)
    args = (np.zeros(12) + 0.5, P0 * np.eye(12), J_B, SIGMA_GYRO, SIGMA_WHEEL, 0.0, I_W)
    a = run(ResidualTorqueEKF(*args, sigma_torque0=1e-9), nu_meas, ys)
    b = run(AxesRatesEKF(*args), nu_meas, ys)
    assert np.allclose(a.theta_, b.theta_, rtol=0, atol=1e-9)
    assert np.allclose(a.P_, b.P_, rtol=0, atol=1e-8 * np.abs(b.P_).max())


def test_a_random_walk_is_followed_within_its_band():
    """d_B a random walk of the filter's own intensity: the estimate stays within 3 sigma of it."""
    walk = 2e-6  # [N m / sqrt(s)]
    rng = np.random.default_rng(4)
    d = np.cumsum(np.vstack([SIGMA_TORQUE0 * rng.standard_normal(3), walk * np.sqrt(DT) * rng.standard_normal((K, 3))]),
                  axis=0)  # d_B on [t_k, t_k+1): piecewise constant
    ts = np.arange(K + 1) * DT
    sub = (np.arange(20) + 0.5) / 20 * DT
    steps = np.array([sum(C_of(t + s) @ d[k] for s in sub) * DT / 20 for k, t in enumerate(ts[:-1])])
    Delta_N = np.vstack([np.zeros(3), np.cumsum(steps, axis=0)])
    ys = np.array([regressor(v, I_W) @ THETA_TRUE - C_of(t).T @ D for v, t, D in zip(NU_PLAN, ts, Delta_N)])
    ys -= SIGMA_GYRO * rng.standard_normal(ys.shape) @ J_B.T
    nu_meas = NU_PLAN + SIGMA_WHEEL * rng.standard_normal(NU_PLAN.shape)
    f = run(make(torque_walk=walk), nu_meas, ys)
    err = f.residual_torque_ - d[K - 1]
    assert np.all(np.abs(err) < 3 * np.sqrt(np.diag(f.P_residual_torque_))), err


def test_refusals():
    with pytest.raises(ValueError, match="sigma_torque0"):
        make(cls=ResidualTorqueEKF.__mro__[0]) if False else ResidualTorqueEKF(
            np.zeros(12) + 0.5, np.eye(12), J_B, SIGMA_GYRO, SIGMA_WHEEL, 0.0, I_W, 0.0)
    f = make()
    with pytest.raises(ValueError, match="C_BN"):
        f.update(NU_PLAN[0], np.zeros(3), context=UpdateContext())


def test_a_torque_fixed_in_N_is_estimated_in_N():
    """The bus turns 0.9 rad: a constant torque in N is no constant in B; the N-frame filter holds it."""
    rng = np.random.default_rng(11)
    d_N = SIGMA_TORQUE0 * rng.standard_normal(3)
    ts = np.arange(K + 1) * DT
    Delta_N = d_N * ts[:, None]
    ys = np.array([regressor(v, I_W) @ THETA_TRUE - C_of(t).T @ D for v, t, D in zip(NU_PLAN, ts, Delta_N)])
    ys -= SIGMA_GYRO * rng.standard_normal(ys.shape) @ J_B.T
    nu_meas = NU_PLAN + SIGMA_WHEEL * rng.standard_normal(NU_PLAN.shape)
    f = run(make(frame="N"), nu_meas, ys)
    sigma = np.sqrt(np.diag(f.P_residual_torque_))
    assert np.all(np.abs(f.residual_torque_ - d_N) < 3 * sigma) and sigma.max() < 0.3 * SIGMA_TORQUE0
    assert nees(f.parameters_, np.concatenate([THETA_TRUE, d_N]), f.P_parameters_) < 40.0  # chi2(15) 99.9 %: 37.7
