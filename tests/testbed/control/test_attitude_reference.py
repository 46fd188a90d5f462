"""MRPs and shadow sets against Basilisk's kinematics where installed and a closed form; slews
against their own integrated rates."""

import numpy as np
import pytest

from testbed.control.attitude import (mrp_from_quat, pointing_error, quat_from_mrp, quat_from_rotation_vector,
                                      tracking_error)
from testbed.control.reference import SlewSequence, trapezoid
from testbed.geometry import quat_mul, quat_to_dcm

RNG = np.random.default_rng(7)


def random_quats(n):
    q = RNG.standard_normal((n, 4))
    return q / np.linalg.norm(q, axis=1, keepdims=True)


def test_mrp_is_the_short_rotation_and_round_trips():
    for q in random_quats(200):
        s = mrp_from_quat(q)
        assert np.linalg.norm(s) <= 1.0 + 1e-15  # the shadow set switch
        back = quat_from_mrp(s)
        assert np.allclose(back, q if q[0] >= 0 else -q, atol=1e-14)
        # Principal angle of the MRP: 4 atan |sigma|, the same rotation as the quaternion's.
        assert 4 * np.arctan(np.linalg.norm(s)) == pytest.approx(pointing_error(q, [1, 0, 0, 0]), abs=1e-12)


def test_mrp_matches_basilisk_on_the_dcm_convention():
    rbk = pytest.importorskip("Basilisk.utilities.RigidBodyKinematics")
    for q in random_quats(50):
        s = mrp_from_quat(q)
        # Basilisk's [BN] maps N components to B: the transpose of the testbed's C(q_BN).
        assert np.allclose(np.array(rbk.MRP2C(s)), quat_to_dcm(q).T, atol=1e-13)
        assert np.allclose(np.array(rbk.EP2MRP(q if q[0] >= 0 else -q)), s, atol=1e-14)


def test_tracking_error_of_a_known_offset():
    phi = np.radians([0.0, 0.0, 10.0])
    q_RN = quat_from_rotation_vector([0.3, -0.2, 0.1])
    q_BN = quat_mul(q_RN, quat_from_rotation_vector(phi))  # B turned 10 deg about R's z
    w_R = np.array([0.0, 0.0, 0.01])
    sigma, w_BR, w_RN_B, dw = tracking_error(q_BN, np.zeros(3), q_RN, w_R, np.zeros(3))
    assert np.allclose(sigma, [0, 0, np.tan(np.radians(10) / 4)], atol=1e-15)
    assert np.allclose(w_RN_B, quat_to_dcm(quat_from_rotation_vector(phi)).T @ w_R, atol=1e-16)
    assert np.allclose(w_BR, -w_RN_B)


@pytest.mark.parametrize("slews", [[[0, 0, 30.0], [0, 20.0, 0]], [[170.0, 30.0, -20.0]], [[0.5, 0, 0], [0, 0, -3.0]]])
def test_slew_rates_integrate_to_the_attitudes(slews):
    ref = SlewSequence(slews, max_rate=0.01, max_accel=5e-4, dwell=50.0, grid=1.0)
    h, q = 0.01, ref(0.0).q_RN
    for t in np.arange(0.0, ref.end_s + 20.0, h):
        s = ref(t)
        assert np.linalg.norm(s.omega_RN_R) <= 0.01 + 1e-15 and np.linalg.norm(s.omega_dot_RN_R) <= 5e-4 + 1e-15
        # Midpoint rule: the rate is piecewise linear in time.
        mid = 0.5 * (s.omega_RN_R + ref(t + h).omega_RN_R)
        q = quat_mul(q, quat_from_rotation_vector(mid * h))
    assert pointing_error(q, ref(ref.end_s + 20.0).q_RN) < 1e-9
    end = quat_from_rotation_vector([0, 0, 0])
    for phi in slews:
        end = quat_mul(end, quat_from_rotation_vector(np.radians(phi)))
    assert pointing_error(end, ref.q_end_RN) < 1e-12
    for start, stop in ref.slew_windows():  # every corner on the control grid
        assert start == pytest.approx(round(start), abs=1e-9) and stop == pytest.approx(round(stop), abs=1e-9)


def test_trapezoid_limits_and_triangle():
    ramp, coast, peak = trapezoid(np.radians(30), 0.01, 5e-4)
    assert (ramp, peak) == pytest.approx((20.0, 0.01)) and peak * (ramp + coast) == pytest.approx(np.radians(30))
    ramp, coast, peak = trapezoid(1e-3, 0.01, 5e-4)  # too short to reach the rate
    assert coast == 0 and peak < 0.01 and peak * ramp == pytest.approx(1e-3)
