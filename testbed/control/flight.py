"""A controlled flight without identification: the controller, the plant and the sensors only.

Used to fly one reference with fixed allocation axes (the payoff of a calibration, the closed
loop's checks). The wheel command is eq. (5) with the controller's allocation in place of ``D``:
``nu_dot = u(t) - Gamma(theta_alloc) n(t)``, ``n`` an optional null motion projected through
the allocation's own null space, as the planner's is through the estimate's.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np

from testbed.control.allocation import spin_jacobian
from testbed.control.attitude import pointing_error
from testbed.control.controller import AttitudeController
from testbed.geometry import axes_from_theta, nullspace_projector
from testbed.physics.plant import Plant, PlantState
from testbed.physics.sensors import Measurement, Sensors


class ExactSensors:
    """The true state as the measurement: a flight whose differences are the allocation's alone."""

    def measure(self, s: PlantState) -> Measurement:
        return Measurement(s.t, s.omega_BN_B.copy(), s.nu.copy(), s.q_BN.copy())


@dataclass(frozen=True)
class Flight:
    """The series of one flight: t (N+1,) [s]; pointing_error (N+1,) [rad] of the true attitude against
    the reference; slewing (N+1,) bool; omega_BN_B (N+1, 3) [rad/s]; nu (N+1, n) [rad/s];
    L_B (N, 3) [N m] the torques wanted; u (N, n) [rad/s^2] their allocation; n (N, n) [rad/s^2] the
    null motion before projection; leak_B (N, 3) [N m] the torque the projected null motion exerts
    through the true axes."""

    t: np.ndarray
    pointing_error: np.ndarray
    slewing: np.ndarray
    omega_BN_B: np.ndarray
    nu: np.ndarray
    L_B: np.ndarray
    u: np.ndarray
    n: np.ndarray
    leak_B: np.ndarray


def fly(plant: Plant, sensors: Sensors | ExactSensors, controller: AttitudeController, theta_alloc: np.ndarray, duration: float,
        dt: float, I_w, null_motion: Callable[[float], np.ndarray] | None = None,
        inertia_scale: float | np.ndarray = 1.0) -> Flight:
    """Fly ``controller.reference`` for ``duration`` [s] in commands of ``dt`` [s] from rest, allocating
    with ``theta_alloc`` (3n,); ``null_motion(t)`` (n,) [rad/s^2] is added through ``Gamma(theta_alloc)``."""
    N = int(round(duration / dt))
    state = plant.reset()
    controller.reset()
    n_w = state.nu.shape[0]
    G_true = plant.G_B
    Gamma = nullspace_projector(axes_from_theta(theta_alloc), inertia_scale)
    S = {"t": np.empty(N + 1), "pointing_error": np.empty(N + 1), "slewing": np.zeros(N + 1, dtype=bool),
         "omega_BN_B": np.empty((N + 1, 3)), "nu": np.empty((N + 1, n_w)), "L_B": np.empty((N, 3)),
         "u": np.empty((N, n_w)), "n": np.zeros((N, n_w)), "leak_B": np.zeros((N, 3))}
    for k in range(N + 1):
        t = k * dt
        ref = controller.reference(t)
        S["t"][k], S["slewing"][k] = t, ref.slewing
        S["pointing_error"][k] = pointing_error(state.q_BN, ref.q_RN)
        S["omega_BN_B"][k], S["nu"][k] = state.omega_BN_B, state.nu
        if k == N:
            break
        meas = sensors.measure(state)
        cmd = controller.command(t, meas.q_BN, meas.omega_BN_B, meas.nu, theta_alloc)
        nu_dot = cmd.nu_dot
        if null_motion is not None:
            S["n"][k] = null_motion(t)
            nu_dot = nu_dot - Gamma @ S["n"][k]
            S["leak_B"][k] = -spin_jacobian(G_true, I_w) @ (Gamma @ S["n"][k])
        S["L_B"][k], S["u"][k] = cmd.L_B, cmd.nu_dot
        state = plant.step(nu_dot, dt)
    return Flight(**S)
