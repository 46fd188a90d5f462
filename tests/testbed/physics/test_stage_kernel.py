"""The compiled stage callback (testbed/physics/_stage_kernel.c) against the Python callbacks it replaces.

Every comparison is bit for bit: the kernel repeats the Python arithmetic operation for
operation, so the same run gives the same series with either (the Python callbacks are what
runs where the kernel is not built).
"""

from __future__ import annotations

import os
import subprocess
import sys

import mujoco
import numpy as np
import pytest

from testbed.config import get_scenario
from testbed.config.environment import EnvironmentConfig, OrbitConfig
from testbed.config.spacecraft import REALIZABLE
from testbed.physics import mujoco_plant
from testbed.physics.environment import Environment
from testbed.physics.mujoco_plant import MujocoPlant
from testbed.physics.stage_kernel import KERNEL_ENV, kernel
from testbed.run import run

pytestmark = pytest.mark.skipif(kernel() is None, reason="the stage kernel is not compiled")

ORBIT = OrbitConfig(altitude_km=650.0, inclination_deg=51.6, raan_deg=40.0, arg_latitude0_deg=-20.0)


def _python_callbacks(monkeypatch) -> None:
    monkeypatch.setattr(mujoco_plant, "kernel", lambda: None)


def _full_J_environment(seed: int) -> Environment:
    J = np.array([[31.0, 1.4, -0.9], [1.4, 42.0, 2.2], [-0.9, 2.2, 58.0]])
    config = EnvironmentConfig(residual_torque_N=(2e-6, -1e-6, 5e-7), residual_torque_B=(-3e-7, 4e-7, 1e-6),
                               residual_torque_walk=3e-8)
    return Environment(ORBIT, config, J, seed=seed)


def _trajectory(plant: MujocoPlant, commands: np.ndarray, duration: float) -> list[np.ndarray]:
    out = []
    for u in commands:
        s = plant.step(u, duration)
        out += [s.omega_BN_B, s.nu, s.q_BN, s.H_N, np.array([plant.last_drive_error_])]
    return out


@pytest.mark.parametrize("integrator", ["RK4", "Euler"])
def test_a_tumbling_bus_under_a_full_inertia_environment_steps_to_the_same_bits(monkeypatch, integrator):
    """A tumble (the drive's gyroscopic torque changes at every stage) with the gravity gradient of
    a full J, residual torques in N and B and a walk, two physics steps per command."""
    rng = np.random.default_rng(5)
    commands = rng.normal(0.0, 0.05, (60, REALIZABLE.n_wheels))
    runs = []
    for compiled in (True, False):
        with monkeypatch.context() as mp:
            if not compiled:
                _python_callbacks(mp)
            plant = MujocoPlant(REALIZABLE, dt=0.5, integrator=integrator, environment=_full_J_environment(7))
            assert (plant._stage is not None) == compiled
            plant.reset(omega_BN_B=np.array([0.02, -0.015, 0.01]), nu=np.array([10.0, -20.0, 15.0, 5.0]))
            runs.append(_trajectory(plant, commands, 1.0))
    assert all(np.array_equal(a, b) for a, b in zip(*runs))
    assert np.max(np.abs(runs[0][-2] - runs[0][3])) > 1e-7  # the torque moved the momentum


@pytest.mark.parametrize("name", ["inorbit-case3-best", "inorbit-nadir-case3-best", "tumble-unknown-H"])
def test_registered_runs_on_the_kernel_equal_the_python_callbacks(monkeypatch, name):
    scenario = get_scenario(name).replace(duration=60.0, seed=11)
    compiled = run(scenario)
    _python_callbacks(monkeypatch)
    python = run(scenario)
    for field in ("omega_BN_B", "nu", "q_BN", "theta_hat", "trace_P", "drive_error"):
        assert np.array_equal(getattr(compiled.series, field), getattr(python.series, field), equal_nan=True), field


def test_plants_that_take_turns_rebind_the_kernel():
    """Two plants stepping in turn (MuJoCo's callbacks are global): each command binds its own
    plant again, so each follows the trajectory it follows alone."""
    u = np.array([0.01, -0.02, 0.015, 0.0])

    def plant(seed):
        p = MujocoPlant(REALIZABLE, dt=1.0, environment=_full_J_environment(seed))
        p.reset(omega_BN_B=np.array([0.01, 0.0, -0.01]))
        return p

    alone = [_trajectory(plant(seed), [u] * 5, 1.0) for seed in (1, 2)]
    a, b = plant(1), plant(2)
    turns = [[], []]
    for _ in range(5):
        turns[0] += _trajectory(a, [u], 1.0)
        turns[1] += _trajectory(b, [u], 1.0)
    for x, y in zip(alone, turns):
        assert all(np.array_equal(p, q) for p, q in zip(x, y))


def test_a_stage_for_another_model_is_refused():
    """The callback serves the MjData it was bound to; called for another it does nothing and
    the plant says so after the command."""
    a = MujocoPlant(REALIZABLE, dt=1.0, environment=_full_J_environment(1))
    a.reset(omega_BN_B=np.array([0.01, 0.0, 0.0]))
    a.step(np.zeros(4), 1.0)  # binds a
    other = MujocoPlant(REALIZABLE, dt=1.0)
    mujoco.set_mjcb_control(kernel().callback)
    try:
        mujoco.mj_step(other.model, other.data)
    finally:
        mujoco.set_mjcb_control(None)
    with pytest.raises(RuntimeError, match="another MuJoCo model"):
        a._stage.check()
    a._stage.check()  # the error is reported once


def test_the_kernel_choice_is_checked():
    env = dict(os.environ, **{KERNEL_ENV: "fortran"})
    out = subprocess.run([sys.executable, "-c", "import testbed.physics.stage_kernel"], env=env,
                         capture_output=True, text=True)
    assert out.returncode != 0 and f"{KERNEL_ENV} must be 'c' or 'python'" in out.stderr
