"""The environment torque in the truth engines: MuJoCo (passive callback at every RK4 stage), the
analytic twin and Basilisk (its own gravity-gradient effector) agree, and the truth's momentum
moves by exactly the integral of the torque."""

import mujoco
import numpy as np
import pytest

from testbed.config.environment import EnvironmentConfig, OrbitConfig
from testbed.config.spacecraft import REALIZABLE
from estimators.gravity_gradient import gravity_gradient_torque_B, gravity_gradient_xyz
from testbed.geometry import quat_to_dcm
from testbed.physics.environment import WALK_KNOT_S, Environment
from testbed.run.crosscheck import STARTS, compare, drive_engines, momentum_balance_error
from testbed.run.parts import build_plant
from tests.helpers import has_basilisk

ORBIT = OrbitConfig(altitude_km=450.0, inclination_deg=51.6, raan_deg=40.0, arg_latitude0_deg=75.0)
RESIDUAL = EnvironmentConfig(residual_torque_N=(2e-6, -1e-6, 5e-7), residual_torque_B=(0.0, 3e-6, -1e-6))


def environment(walk=0.0, seed=0, orbit=ORBIT, gravity_gradient=True):
    env = EnvironmentConfig(gravity_gradient=gravity_gradient, residual_torque_N=RESIDUAL.residual_torque_N,
                            residual_torque_B=RESIDUAL.residual_torque_B, residual_torque_walk=walk)
    return Environment(orbit, env, REALIZABLE.J_B_array, seed)


def test_walk_is_seeded_continuous_and_has_its_intensity():
    a, b, c = environment(1e-6, seed=5), environment(1e-6, seed=5), environment(1e-6, seed=6)
    ts = np.arange(0.0, 8000.0, WALK_KNOT_S)
    wa = np.array([a.walk_B(t) for t in ts])
    # The same seed gives the same walk whatever the order of the queries.
    assert np.array_equal(wa[::-1], np.array([b.walk_B(t) for t in ts[::-1]]))
    assert not np.allclose(wa, [c.walk_B(t) for t in ts])
    assert np.array_equal(wa[0], np.zeros(3))
    steps = np.diff(wa, axis=0)
    # Independent increments of variance walk^2 dt per axis (24000 of them: 1.8 % standard error).
    assert np.var(steps) / (1e-6**2 * WALK_KNOT_S) == pytest.approx(1.0, rel=0.06)
    assert abs(np.corrcoef(steps[:-1, 0], steps[1:, 0])[0, 1]) < 0.05
    # Linear between knots: continuous.
    assert np.allclose(a.walk_B(10.25), 0.75 * wa[10] + 0.25 * wa[11], rtol=0, atol=1e-20)
    assert np.array_equal(environment(0.0).walk_B(123.4), np.zeros(3))


@pytest.mark.parametrize("J_B", [REALIZABLE.J_B_array, np.array([[30.0, 1.5, -0.7], [1.5, 40.0, 2.1], [-0.7, 2.1, 60.0]])],
                         ids=["diagonal", "full"])
def test_the_stage_torque_on_floats_is_the_array_formula_bit_for_bit(J_B):
    """What MuJoCo's callback evaluates at every stage (Python floats, from an unnormalised stage
    quaternion) equals the formula written on arrays (C^T r_N, J r, cross product; C^T tau_N +
    tau_B + w): to round-off against numpy's J r and cross product, to the bit with J r summed
    term by term (the stage callback's order, which the compiled one repeats)."""
    env = Environment(ORBIT, EnvironmentConfig(residual_torque_N=RESIDUAL.residual_torque_N,
                                               residual_torque_B=RESIDUAL.residual_torque_B,
                                               residual_torque_walk=2e-8), J_B, seed=3)
    rng = np.random.default_rng(23)
    knots = np.array([env.walk_B(float(k)) for k in range(0, 202)])
    for t in rng.uniform(0.0, 200.0, 300):
        q = rng.standard_normal(4) * (1.0 + 1e-9 * rng.standard_normal())
        C = quat_to_dcm(q / np.sqrt(q @ q))
        i, f = int(t), t - int(t)
        walk = (1.0 - f) * knots[i] + f * knots[i + 1]
        r_B = C.T @ env.orbit.position_N(t)
        gravity_gradient = 3.0 * env.orbit.mu / (r_B @ r_B) ** 2.5 * np.cross(r_B, J_B @ r_B)
        assert np.allclose(gravity_gradient_torque_B(r_B, J_B, env.orbit.mu), gravity_gradient, rtol=1e-15, atol=0)
        Jr_B = J_B[:, 0] * r_B[0] + J_B[:, 1] * r_B[1] + J_B[:, 2] * r_B[2]
        gravity_gradient = np.array(gravity_gradient_xyz(tuple(r_B.tolist()), tuple(Jr_B.tolist()), env.orbit.mu))
        reference = (gravity_gradient
                     + (C.T @ np.array(RESIDUAL.residual_torque_N) + np.array(RESIDUAL.residual_torque_B) + walk))
        assert np.array_equal(np.array(env.torque_at_quaternion(t, q)), reference)
        assert np.array_equal(env.torque_B(t, C), reference)


def test_gravity_gradient_magnitude_on_the_realizable_bus():
    """At 500 km with the orbit's radial in the bus x-z plane at 45 deg: 3 mu / r^3 (J_z - J_x) / 2."""
    env = Environment(OrbitConfig(altitude_km=500.0, inclination_deg=0.0), EnvironmentConfig(), REALIZABLE.J_B_array)
    c, s = np.cos(np.pi / 4), np.sin(np.pi / 4)
    C_BN = np.array([[c, 0, -s], [0, 1, 0], [s, 0, c]]).T  # r_N = x_N seen as (c, 0, s) in B
    tau = env.torque_B(0.0, C_BN)
    r = env.orbit.radius_m
    assert np.linalg.norm(tau) == pytest.approx(3 * env.orbit.mu / r**3 * (60.0 - 30.0) / 2, rel=1e-12)
    assert np.linalg.norm(tau) == pytest.approx(5.5e-5, rel=0.02)


@pytest.mark.parametrize("start", ["rest", "tumble"])
def test_mujoco_and_the_twin_agree_under_gravity_gradient_and_residual_torques(start):
    env = environment(walk=3e-8)
    plants = {e: build_plant(e, REALIZABLE, 0.01, env) for e in ("mujoco", "analytic")}
    tr = drive_engines(plants, start, 40.0)
    s = compare(("mujoco", "analytic"), tr["mujoco"], tr["analytic"], REALIZABLE, env)
    assert s["max_omega_err"] < 1e-12 and s["max_nu_err"] < 1e-10 and s["max_attitude_err"] < 1e-11, s
    assert s["max_drive_accel_err"] < 1e-10  # the drive still delivers the commanded accelerations
    assert s["momentum_balance_err"] is None and s["passes"]  # a walk: not smooth enough for the balance
    # The callbacks are global: none is left installed after a step.
    assert mujoco.get_mjcb_passive() is None and mujoco.get_mjcb_control() is None
    # The torque does act: the vacuum's motion differs.
    vacuum = drive_engines({"mujoco": build_plant("mujoco", REALIZABLE, 0.01)}, start, 40.0)["mujoco"]
    assert np.abs(vacuum.omega_BN_B - tr["mujoco"].omega_BN_B).max() > 1e3 * s["max_omega_err"]


def test_momentum_balance_of_the_truth():
    """H_N(t) - H_N(0) = int tau_N dt, the integral by Boole's rule of the torque at the trace's attitudes."""
    env = environment()
    for start in ("rest", "tumble"):
        tr = drive_engines({"mujoco": build_plant("mujoco", REALIZABLE, 0.01, env)}, start, 80.0)["mujoco"]
        change = np.linalg.norm(tr.H_N[-1] - tr.H_N[0])
        assert change > 1e-4  # the torque moved it
        assert momentum_balance_error(tr, env) < 1e-12 * max(1.0, change / 1e-4)
        # Against the torque of another orbit, the balance fails: the check can fail.
        other = environment(orbit=OrbitConfig(altitude_km=450.0, inclination_deg=51.6, raan_deg=41.0,
                                              arg_latitude0_deg=75.0))
        assert momentum_balance_error(tr, other) > 1e-8


@pytest.mark.skipif(not has_basilisk(), reason="needs the basilisk extra")
def test_basilisk_gravity_gradient_effector_agrees_with_mujoco():
    env = environment()
    plants = {e: build_plant(e, REALIZABLE, 0.01, env) for e in ("basilisk", "mujoco")}
    for start in ("rest", "tumble"):
        tr = drive_engines(plants, start, 30.0)
        s = compare(("basilisk", "mujoco"), tr["basilisk"], tr["mujoco"], REALIZABLE, env)
        assert s["max_omega_err"] < 1e-12 and s["max_nu_err"] < 1e-9, (start, s)
    # Basilisk without the environment parts from MuJoCo with it: the agreement above is Basilisk's
    # effector matching the testbed's torque, not a torque too small to matter.
    bare = build_plant("basilisk", REALIZABLE, 0.01)
    tr_bare = drive_engines({"basilisk": bare, "mujoco": build_plant("mujoco", REALIZABLE, 0.01, env)}, "tumble", 30.0)
    assert np.abs(tr_bare["basilisk"].omega_BN_B - tr_bare["mujoco"].omega_BN_B).max() > 1e-9
