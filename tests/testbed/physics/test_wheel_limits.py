"""Wheel torque/speed limits and hinge friction in the MuJoCo plant (beyond the paper)."""

import dataclasses

import numpy as np
import pytest

from testbed.physics.mujoco_plant import MujocoPlant
from testbed.config.spacecraft import PAPER

COULOMB, VISCOUS = 2e-4, 1e-5  # [N m], [N m s/rad]


def test_paper_presets_have_no_limits_or_friction():
    assert PAPER.max_wheel_torque == np.inf and PAPER.max_wheel_speed == np.inf
    assert PAPER.wheel_coulomb_friction == 0 and PAPER.wheel_viscous_friction == 0


def test_drive_compensates_friction():
    plant = MujocoPlant(dataclasses.replace(PAPER, wheel_coulomb_friction=COULOMB, wheel_viscous_friction=VISCOUS))
    nu0 = np.array([50.0, -80.0, 120.0, 30.0])
    plant.reset(nu=nu0)
    H0 = plant.state.H_N
    s = plant.step(np.zeros(4), 1.0)  # hold the speeds against friction
    assert np.abs(s.nu - nu0).max() < 1e-6
    # The motor torque balances the friction torque (coupling to the bus is ~1e-4 relative).
    friction = COULOMB * np.sign(nu0) + VISCOUS * nu0
    assert np.allclose(plant.data.ctrl, friction, rtol=2e-3)
    for _ in range(5):
        s = plant.step(np.array([1.0, 0.5, -0.5, 0.2]), 1.0)
    assert np.abs(s.nu - (nu0 + 5 * np.array([1.0, 0.5, -0.5, 0.2]))).max() < 1e-6
    assert plant.clipped_commands_ == 0
    # Friction is internal, but MuJoCo's frictionloss is a soft constraint that RK4 integrates
    # less exactly than smooth forces: measured 1.3e-5 relative drift over these 6 s (1e-14
    # with viscous friction alone). Bound it so a regression shows.
    assert np.linalg.norm(s.H_N - H0) < 1e-4 * np.linalg.norm(plant.cfg.I_w * nu0)


def test_viscous_friction_alone_conserves_momentum_to_roundoff():
    plant = MujocoPlant(dataclasses.replace(PAPER, wheel_viscous_friction=VISCOUS))
    H0 = plant.reset(nu=[50.0, -80.0, 120.0, 30.0]).H_N
    for _ in range(6):
        s = plant.step(np.array([1.0, 0.5, -0.5, 0.2]), 1.0)
    assert np.linalg.norm(s.H_N - H0) < 1e-12


def test_torque_limit_clips_and_reports_shortfall():
    tmax = 1e-3  # [N m]: at most ~1 rad/s^2 on a 0.001 kg m^2 wheel
    plant = MujocoPlant(dataclasses.replace(PAPER, max_wheel_torque=tmax))
    u = np.array([5.0, 0.0, 0.0, 0.0])
    s = plant.step(u, 1.0)
    assert np.abs(plant.data.ctrl).max() <= tmax
    assert plant.clipped_commands_ == 1
    assert 0.8 < s.nu[0] < 1.05  # tau_max / I_w over 1 s, less the bus coupling
    assert plant.last_drive_error_ == pytest.approx(5.0 - s.nu[0], rel=1e-9)
    # A command within the limit is met exactly again (anti-windup: no catch-up burst).
    s2 = plant.step(np.array([0.1, 0, 0, 0]), 1.0)
    assert s2.nu[0] - s.nu[0] == pytest.approx(0.1, abs=1e-9)


def test_speed_limit_stops_the_wheel():
    vmax = 10.0
    plant = MujocoPlant(dataclasses.replace(PAPER, max_wheel_speed=vmax))
    for _ in range(15):
        s = plant.step(np.array([0.0, 1.0, -2.0, 0.0]), 1.0)
    assert s.nu[1] == pytest.approx(vmax, abs=1e-9) and s.nu[2] == pytest.approx(-vmax, abs=1e-9)
    assert plant.clipped_commands_ > 0 and plant.drive_error_max_ > 0.5


@pytest.mark.parametrize("change, match", [
    ({"max_wheel_torque": 0.0}, r"\[wheels\] max_torque must be a number in \[1e-9, 1000\] N m, or inf"),
    ({"max_wheel_speed": float("nan")}, r"\[wheels\] max_speed must be"),
    ({"wheel_coulomb_friction": -1.0}, r"\[wheels\] coulomb_friction must be"),
    ({"wheel_viscous_friction": float("inf")}, r"\[wheels\] viscous_friction must be"),
    ({"wheel_coulomb_friction": 0.01, "max_wheel_torque": 0.005}, "can never turn"),
])
def test_bad_limits_refused(change, match):
    with pytest.raises(ValueError, match=match):
        dataclasses.replace(PAPER, **change)
