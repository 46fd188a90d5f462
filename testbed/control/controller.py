"""The attitude controller in the loop: reference, MRP feedback and torque allocation.

It sees only what the flight computer has: the measured attitude and rates and the current
estimate of the axes; the allocation's axes are chosen by :data:`ALLOCATIONS`. Its command
replaces the nominal ``D(t)`` of eq. (5): ``nu_dot = u(t) - Gamma(theta_hat) n(t)``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np

from testbed.control.allocation import allocate, spin_jacobian
from testbed.control.attitude import tracking_error
from testbed.control.mrp_feedback import MrpFeedback
from testbed.geometry import axes_from_theta

#: Which axes the torque is allocated with: the live estimate theta_hat(t), the initial estimate
#: theta_hat(0) frozen, or the true axes (a reference the flight computer cannot have).
ALLOCATIONS = ("estimate", "initial", "true")


@dataclass(frozen=True)
class ControlCommand:
    """nu_dot (n,) [rad/s^2] allocated wheel accelerations; L_B (3,) [N m] the torque wanted on the
    bus; sigma_BR (3,) the measured attitude error (short-rotation MRP)."""

    nu_dot: np.ndarray
    L_B: np.ndarray
    sigma_BR: np.ndarray


def allocation_axes(allocation: str, G0_B: np.ndarray, G_true_B: np.ndarray) -> Callable[[np.ndarray], np.ndarray]:
    """theta_hat (3n,) -> the allocation's axes (3, n) for ``allocation`` in :data:`ALLOCATIONS`."""
    if allocation == "estimate":
        return axes_from_theta
    fixed = np.array(G0_B if allocation == "initial" else G_true_B, dtype=float)
    return lambda theta_hat: fixed


class AttitudeController:
    """Follow ``reference`` with ``law``, allocated through ``axes(theta_hat)``.

    Parameters
    ----------
    reference : callable t [s] -> :class:`testbed.control.reference.ReferenceState`
    law : :class:`testbed.control.mrp_feedback.MrpFeedback`
    J_B : (3, 3) [kg m^2] the controller's model of the locked inertia
    I_w : float or (n,) [kg m^2] its model of the spin inertias
    axes : theta_hat (3n,) -> (3, n) allocation axes (:func:`allocation_axes`)
    """

    def __init__(self, reference, law: MrpFeedback, J_B: np.ndarray, I_w, axes: Callable[[np.ndarray], np.ndarray]):
        self.reference, self.law, self.J_B, self.I_w, self.axes = reference, law, np.asarray(J_B, dtype=float), I_w, axes
        self.reset()

    def reset(self) -> None:
        self.law.reset()
        self._t_last = None

    def command(self, t: float, q_BN: np.ndarray, omega_BN_B: np.ndarray, nu: np.ndarray,
                theta_hat: np.ndarray) -> ControlCommand:
        """The command at ``t`` [s] from the measured ``q_BN`` (4,), ``omega_BN_B`` (3,) [rad/s] and
        wheel rates ``nu`` (n,) [rad/s], allocated with the axes of ``theta_hat`` (3n,)."""
        ref = self.reference(t)
        sigma_BR, omega_BR_B, omega_RN_B, domega_RN_B = tracking_error(
            q_BN, omega_BN_B, ref.q_RN, ref.omega_RN_R, ref.omega_dot_RN_R)
        G_B = self.axes(theta_hat)
        H_B = self.J_B @ omega_BN_B + spin_jacobian(G_B, self.I_w) @ nu  # eq. (1) as the controller knows it
        dt = 0.0 if self._t_last is None else t - self._t_last
        self._t_last = t
        L_B = self.law.torque(sigma_BR, omega_BR_B, omega_RN_B, domega_RN_B, omega_BN_B, self.J_B, H_B, dt)
        return ControlCommand(allocate(L_B, G_B, self.I_w), L_B, sigma_BR)
