"""The closed loop against its linearisation: the poles of ``J_i s^2 + P s + K / 4`` predict the
settling time and overshoot of a small slew about each principal axis."""

import numpy as np
import pytest

from testbed.config import PAPER
from testbed.control import AttitudeController, HoldReference, MrpFeedback, linear_poles
from testbed.control.attitude import quat_from_rotation_vector
from testbed.control.flight import ExactSensors, fly
from testbed.geometry import axes_from_theta, theta_from_axes
from testbed.physics.mujoco_plant import MujocoPlant

STEP = np.radians(0.1)  # [rad] the small slew: sigma = tan(phi / 4) within 1e-7 of phi / 4
DT = 0.1  # [s] commands held this long: omega_n DT <= 0.03, so the hold costs under 2 % of the response


def linear_response(s1, s2, t):
    """phi(t) / phi(0) of the second-order system from rest (complex poles give a real sum)."""
    if abs(s1 - s2) < 1e-12:
        return np.real((1 - s1 * t) * np.exp(s1 * t))
    return np.real((s2 * np.exp(s1 * t) - s1 * np.exp(s2 * t)) / (s2 - s1))


def settling_and_overshoot(t, err, band=0.02):
    """(last time |err| > band, largest excursion past zero) of a normalised error that starts at 1."""
    outside = np.flatnonzero(np.abs(err) > band)
    return t[outside[-1]] if outside.size else 0.0, max(-err.min(), 0.0)


@pytest.mark.parametrize("K, P", [(0.5, 10.0), (4.0, 4.0)])
@pytest.mark.parametrize("axis", [0, 1, 2])
def test_small_slew_matches_the_linear_poles(K, P, axis):
    J = PAPER.J_B_array
    s1, s2 = linear_poles(J, K, P)[axis]
    duration = np.ceil(8.0 / min(abs(s1.real), abs(s2.real)))
    phi = np.zeros(3)
    phi[axis] = STEP
    plant = MujocoPlant(PAPER, 0.01)
    ctl = AttitudeController(HoldReference(quat_from_rotation_vector(phi)), MrpFeedback(K, P), J, PAPER.I_w,
                             axes_from_theta)
    f = fly(plant, ExactSensors(), ctl, theta_from_axes(plant.G_B), duration, DT,
            PAPER.I_w)
    # Signed error about the slew axis: the sign flips where the unsigned error passes its minimum.
    err = f.pointing_error / STEP
    crossings = np.flatnonzero((err[1:-1] < err[:-2]) & (err[1:-1] <= err[2:]) & (err[1:-1] < 0.05))
    sign = np.ones_like(err)
    for c in crossings + 1:
        sign[c:] *= -1.0
    simulated = settling_and_overshoot(f.t, sign * err)
    linear = settling_and_overshoot(f.t, linear_response(s1, s2, f.t))
    assert simulated[0] == pytest.approx(linear[0], rel=0.03, abs=2 * DT)
    assert simulated[1] == pytest.approx(linear[1], abs=0.005)
    if K == 4.0:  # the underdamped gains overshoot, as their poles say
        assert linear[1] > 0.05
