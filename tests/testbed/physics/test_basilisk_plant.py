"""The Basilisk plant against closed forms, conservation laws and the analytic twin."""

import dataclasses

import numpy as np
import pytest

pytest.importorskip("Basilisk")

from Basilisk.architecture.bskLogging import BasiliskError  # noqa: E402

import testbed.physics.basilisk_plant as basilisk_plant  # noqa: E402
from testbed.geometry import quat_angle, quat_to_dcm  # noqa: E402
from testbed.physics.analytic_plant import AnalyticPlant  # noqa: E402
from testbed.physics.basilisk_plant import BasiliskPlant  # noqa: E402
from testbed.physics.plant import PlantState  # noqa: E402
from testbed.config.spacecraft import PAPER, REALIZABLE  # noqa: E402

CFG = REALIZABLE
TUMBLE = {"omega_BN_B": [0.01, -0.02, 0.015], "nu": [20.0, -30.0, 40.0, 10.0]}
STARTS = {"rest": {}, "tumble": TUMBLE}


def varying_commands(seed: int, count: int) -> np.ndarray:
    """``count`` wheel commands (count, 4) [rad/s^2] of order 1, all wheels, all different."""
    return np.random.default_rng(seed).uniform(-1.0, 1.0, size=(count, CFG.n_wheels))


def closed_form_residual(cfg, s) -> float:
    """|J omega + I_w G nu| / |I_w G nu|: zero from rest, where H = 0 (eq. 1)."""
    h_B = cfg.I_w * cfg.G_B @ s.nu
    return float(np.linalg.norm(cfg.J_B_array @ s.omega_BN_B + h_B) / np.linalg.norm(h_B))


def test_answers_the_plant_protocol():
    plant = BasiliskPlant(CFG)
    assert plant.engine == "basilisk" and plant.cfg is CFG and plant.dt == 0.01
    np.testing.assert_allclose(plant.G_B, CFG.G_B, atol=1e-15)  # the axes as Basilisk holds them
    s0 = plant.reset(np.zeros(3), np.zeros(4))
    s1 = plant.step(np.array([0.0, 1.0, 0.5, 0.0]), 1.0)
    assert isinstance(s0, PlantState) and isinstance(s1, PlantState) and plant.state.t == pytest.approx(1.0)
    assert plant.last_drive_error_ < 1e-12 and plant.clipped_commands_ == 0


def test_from_rest_momentum_stays_zero_in_closed_form():
    plant = BasiliskPlant(CFG)
    nu = np.zeros(CFG.n_wheels)
    for u in varying_commands(1, 5):
        s = plant.step(u, 1.0)
        nu += u  # nu_dot held for 1 s
        assert closed_form_residual(CFG, s) <= 1e-12
        assert np.abs(s.nu - nu).max() <= 1e-12 * np.abs(nu).max()
    assert s.t == pytest.approx(5.0, abs=1e-12)


def test_hub_inertia_less_the_spin_inertia_breaks_the_closed_form(monkeypatch):
    # The other reading of IHubPntBc_B misses J omega = -I_w G nu by about I_w / J: the
    # closed-form test above can tell the two apart.
    def J_minus_spin(cfg):
        return cfg.J_B_array - cfg.I_w * cfg.G_B @ cfg.G_B.T

    monkeypatch.setattr(basilisk_plant, "hub_inertia_B", J_minus_spin)
    plant = BasiliskPlant(CFG)
    for u in varying_commands(1, 5):
        s = plant.step(u, 1.0)
    assert 1e-6 <= closed_form_residual(CFG, s) <= 1e-3


def test_no_hidden_wheel_acceleration_limit():
    # Basilisk's default guard would clamp this command at 1e6 rad/s^2.
    plant = BasiliskPlant(CFG)
    s = plant.step([2e6, 0.0, 0.0, 0.0], 0.01)
    assert s.nu == pytest.approx([2e4, 0.0, 0.0, 0.0], rel=1e-12, abs=1e-9)
    assert closed_form_residual(CFG, s) <= 1e-12


def test_single_skew_wheel_turns_bus_about_fixed_axis():
    # H = 0: omega = -I_w nu J^-1 a stays along one body axis, which is then fixed in N.
    plant = BasiliskPlant(CFG)
    a = CFG.G_B[:, 3]
    c, T = 1.5, 6.0
    for _ in range(int(T)):
        s = plant.step([0, 0, 0, c], 1.0)
    v = np.linalg.solve(CFG.J_B_array, a)
    assert np.abs(s.omega_BN_B + CFG.I_w * c * T * v).max() <= 1e-12 * CFG.I_w * c * T * np.abs(v).max()
    phi = -CFG.I_w * np.linalg.norm(v) * c * T**2 / 2
    e = v / np.linalg.norm(v)
    assert quat_angle(s.q_BN, np.concatenate([[np.cos(phi / 2)], np.sin(phi / 2) * e])) <= 1e-10 * abs(phi)


@pytest.mark.parametrize("start", STARTS)
def test_agrees_with_analytic_twin(start):
    q0 = np.array([0.8, 0.2, -0.5, 0.25])
    truth, twin = BasiliskPlant(CFG), AnalyticPlant(CFG)
    sb = truth.reset(**STARTS[start], q_BN=q0)
    sa = twin.reset(**STARTS[start], q_BN=q0)
    for u in varying_commands(2, 8):
        sb, sa = truth.step(u, 1.0), twin.step(u, 1.0)
        assert sb.t == pytest.approx(sa.t, abs=1e-12)
        # Holding the torque from the start of each step instead of its midpoint misses
        # nu by ~1e-10 on the tumble.
        assert np.abs(sb.nu - sa.nu).max() <= 3e-12
        assert np.abs(sb.omega_BN_B - sa.omega_BN_B).max() <= 2e-15
        assert quat_angle(sb.q_BN, sa.q_BN) <= 1e-13
        assert np.abs(sb.H_N - sa.H_N).max() <= 2e-14
    assert truth.drive_error_max_ <= 5e-12
    assert truth.clipped_commands_ == 0


def test_momentum_conserved_while_tumbling_and_reported_consistently():
    plant = BasiliskPlant(CFG)
    H0 = plant.reset(**TUMBLE).H_N
    for u in varying_commands(3, 8):
        s = plant.step(u, 1.0)
        assert np.linalg.norm(s.H_N - H0) <= 1e-14 * np.linalg.norm(H0)
        # Basilisk's own momentum against eq. (1) from the reported state.
        H_N = quat_to_dcm(s.q_BN) @ (CFG.J_B_array @ s.omega_BN_B + CFG.I_w * CFG.G_B @ s.nu)
        assert np.linalg.norm(s.H_N - H_N) <= 1e-14 * np.linalg.norm(H0)


def test_attitude_sign_continuous_across_mrp_switch():
    # Start 179.9 deg from N about the spin direction: Basilisk switches to the MRP shadow
    # set within the first seconds, and the reported quaternion must not jump sign.
    plant = BasiliskPlant(CFG)
    omega = np.array([0.0, 0.0, 0.02])
    angle = np.radians(179.9)
    q0 = np.array([np.cos(angle / 2), 0.0, 0.0, np.sin(angle / 2)])
    prev = plant.reset(omega_BN_B=omega, q_BN=q0).q_BN
    twin = AnalyticPlant(CFG)
    twin.reset(omega_BN_B=omega, q_BN=q0)
    for _ in range(3):
        s = plant.step(np.zeros(CFG.n_wheels), 1.0)
        assert s.q_BN @ prev > 0.99
        assert quat_angle(s.q_BN, twin.step(np.zeros(CFG.n_wheels), 1.0).q_BN) <= 1e-12
        prev = s.q_BN
    assert np.degrees(quat_angle(q0, s.q_BN)) > 3.0  # it did turn through 180 deg


def test_reset_restarts_deterministically():
    plant = BasiliskPlant(CFG)
    runs = []
    for _ in range(2):
        assert plant.reset(**TUMBLE).t == 0.0
        for u in varying_commands(4, 3):
            s = plant.step(u, 0.5)
        runs.append(np.concatenate([s.omega_BN_B, s.nu, s.q_BN, s.H_N]))
    assert np.array_equal(runs[0], runs[1])
    assert s.t == pytest.approx(1.5, abs=1e-12)


def test_refuses_paper_inertia_and_says_why():
    with pytest.raises(ValueError, match="triangle inequality.*realizable"):
        BasiliskPlant(PAPER)


def test_basilisk_itself_refuses_paper_inertia(monkeypatch):
    monkeypatch.setattr(basilisk_plant, "basilisk_problem", lambda cfg: None)
    with pytest.raises(BasiliskError, match="not a valid inertia tensor"):
        BasiliskPlant(PAPER)


@pytest.mark.parametrize("field, value", [("wheel_coulomb_friction", 1e-4), ("wheel_viscous_friction", 1e-6),
                                          ("max_wheel_torque", 0.1), ("max_wheel_speed", 600.0)])
def test_refuses_friction_and_limits(field, value):
    with pytest.raises(ValueError, match=field):
        BasiliskPlant(dataclasses.replace(CFG, **{field: value}))


@pytest.mark.parametrize("command, duration, match", [
    ([1.0, 0.0, 0.0], 1.0, "4 finite numbers"),
    ([np.nan, 0.0, 0.0, 0.0], 1.0, "4 finite numbers"),
    ([0.0] * 4, 0.015, "whole number"),
    ([0.0] * 4, -1.0, "positive"),
])
def test_refuses_bad_commands(command, duration, match):
    with pytest.raises(ValueError, match=match):
        BasiliskPlant(CFG).step(command, duration)


@pytest.mark.parametrize("dt", [0.0, -0.01, float("nan"), 1.5e-10])
def test_refuses_bad_step(dt):
    with pytest.raises(ValueError, match="dt"):
        BasiliskPlant(CFG, dt=dt)


def test_truth_seconds_drives_the_paper_nominal_from_rest():
    from testbed.benchmark import truth_seconds
    from testbed.physics.nominal import paper_nominal

    plant = BasiliskPlant(CFG)
    plant.step(np.ones(CFG.n_wheels), 1.0)
    assert truth_seconds(plant, 3.0) > 0.0
    s = plant.state
    assert s.t == pytest.approx(3.0, abs=1e-12)
    nu = sum(paper_nominal(float(k)) for k in range(3))
    assert np.abs(s.nu - nu).max() <= 1e-12


def test_six_skewed_wheels_agree_with_analytic_twin():
    rng = np.random.default_rng(5)
    cfg = dataclasses.replace(CFG, name="six", spin_axes_B=tuple(map(tuple, rng.normal(size=(6, 3)))),
                              wheel_positions_B=None)
    truth, twin = BasiliskPlant(cfg), AnalyticPlant(cfg)
    start = {"omega_BN_B": TUMBLE["omega_BN_B"], "nu": rng.uniform(-50.0, 50.0, 6)}
    truth.reset(**start)
    twin.reset(**start)
    for u in rng.uniform(-1.0, 1.0, size=(4, 6)):
        sb, sa = truth.step(u, 1.0), twin.step(u, 1.0)
    assert np.abs(truth.G_B - cfg.G_B).max() <= 1e-15
    assert np.abs(sb.nu - sa.nu).max() <= 3e-12
    assert np.abs(sb.omega_BN_B - sa.omega_BN_B).max() <= 2e-15
    assert quat_angle(sb.q_BN, sa.q_BN) <= 1e-13
