"""Nadir pointing in the loop: inorbit-nadir-case3-best's controller, plant and environment recover from a rate
offset onto the orbit's nadir, turning at the orbit rate sqrt(mu / r^3); the run starts on its reference; the
estimator's propagated momentum holds while the bus turns."""

import dataclasses

import numpy as np
import pytest

from estimators.gravity_gradient import MU_EARTH, R_EARTH, PropagatedMomentum
from testbed.config import get_scenario
from testbed.geometry import quat_to_dcm
from testbed.run import run

ARCSEC = np.radians(1.0 / 3600.0)
OFFSET_B = (2e-3, -1e-3, 1.5e-3)  # [rad/s] beyond the reference's rate at t = 0


def nadir_N(scn, t):
    """-r_hat (3,) from the scenario's orbit: r_N = R3(-raan) R1(-i) [cos u, sin u, 0] r, u = u0 + n t."""
    o = scn.orbit
    r = R_EARTH + 1e3 * o.altitude_km
    u = np.radians(o.arg_latitude0_deg) + np.sqrt(MU_EARTH / r**3) * t
    i, raan = np.radians(o.inclination_deg), np.radians(o.raan_deg)
    p = np.array([np.cos(u), np.cos(i) * np.sin(u), np.sin(i) * np.sin(u)])  # R1(-i) [cos u, sin u, 0]
    return -np.array([np.cos(raan) * p[0] - np.sin(raan) * p[1], np.sin(raan) * p[0] + np.cos(raan) * p[1], p[2]])


@pytest.fixture(scope="module")
def recovery():
    base = get_scenario("inorbit-nadir-case3-best")
    # Quiet sensors and no excitation: what is left is the loop against the residual torque.
    scn = base.replace(duration=700.0, omega0_BN_B=OFFSET_B, planner=dataclasses.replace(base.planner, kind="none"),
                       control=dataclasses.replace(base.control, payoff=False),
                       sensors=dataclasses.replace(base.sensors, sigma_gyro=1e-7, sigma_wheel=1e-3))
    return scn, run(scn)


def test_the_run_starts_on_the_reference_turning_with_it(recovery):
    scn, r = recovery
    S = r.series
    n = np.sqrt(MU_EARTH / (R_EARTH + 1e3 * scn.orbit.altitude_km) ** 3)
    C_BN = quat_to_dcm(S.q_BN[0])
    assert np.degrees(np.arccos(np.clip(-C_BN[:, 0] @ nadir_N(scn, 0.0), -1, 1))) < 1e-10  # -x_B on nadir
    assert np.allclose(S.omega_BN_B[0], np.array(OFFSET_B) + [0.0, 0.0, n], atol=1e-15, rtol=0)


def test_after_settling_the_bus_points_at_nadir_and_turns_at_the_orbit_rate(recovery):
    scn, r = recovery
    S = r.series
    assert r.summary.status == "completed"
    n = np.sqrt(MU_EARTH / (R_EARTH + 1e3 * scn.orbit.altitude_km) ** 3)  # analytic, not the code's orbit
    settled = S.t >= 600.0  # the slow pole, about -K / (4 P) = -0.0125 1/s, has taken the excursion below 1e-3
    nadir_error = [np.arccos(np.clip(-quat_to_dcm(q)[:, 0] @ nadir_N(scn, t), -1, 1)) for q, t in
                   zip(S.q_BN[settled], S.t[settled])]
    # The steady error balances the residual torque d (|d| ~ 9e-7 N m): K sigma = d, angle 4 |d| / K ~ 1.5 arcsec (1.7 measured).
    d = np.linalg.norm(scn.environment.residual_torque_B)
    assert max(nadir_error) < 3 * 4 * d / scn.control.K
    assert S.pointing_error[settled].max() < 3 * 4 * d / scn.control.K
    assert S.pointing_error[0] == 0.0 and S.pointing_error.max() > 100 * ARCSEC  # it did have to recover
    # turning at n about the orbit normal, the bus's z axis on the reference; what is left of the recovery turns at
    # about the slow pole times the angle left (0.0125 1/s x 1e-5 rad): 1.3e-7 rad/s measured
    assert np.allclose(S.omega_BN_B[settled], [0.0, 0.0, n], atol=3e-7, rtol=0)


def test_the_filters_momentum_model_holds_while_the_bus_turns_at_the_orbit_rate(recovery):
    """H_N propagated as the estimator propagates it (the modelled gravity gradient from the measured attitudes, the
    orbit and the model J; estimators.gravity_gradient), plus the integral of the true residual torque, against the
    truth's H_N: the trapezoid rule's error of the recovery's first seconds (sum of dt |second difference of tau_N|
    / 12 over them: 9.5e-9 N m s), and next to nothing once the bus turns on nadir."""
    scn, r = recovery
    S = r.series
    model = PropagatedMomentum(S.H_N_true[0], scn.orbit.circular_orbit, scn.model_J_B)
    residual_N = np.array([quat_to_dcm(q) @ d for q, d in zip(S.q_meas_BN, S.residual_torque_true)])
    residual_H = np.vstack([np.zeros(3), np.cumsum(0.5 * np.diff(S.t)[:, None] * (residual_N[1:] + residual_N[:-1]),
                                                   axis=0)])
    H = np.array([model.advance(t, quat_to_dcm(q)) for t, q in zip(S.t, S.q_meas_BN)]) + residual_H
    error = np.linalg.norm(H - S.H_N_true, axis=1)
    assert error.max() < 2e-8  # against |H_N| ~ 0.17 N m s and an integrated residual of 6e-4 N m s
    assert np.ptp(error[S.t >= 300.0]) < 1e-10  # on nadir (pointing error < 50 arcsec): 2.3e-11 N m s over 400 s
