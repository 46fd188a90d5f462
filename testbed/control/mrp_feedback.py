"""The MRP feedback law of Basilisk's ``mrpFeedback`` (Schaub and Junkins, *Analytical Mechanics of
Space Systems*, Example 8.14), control law type 0.

With the tracking errors of :func:`testbed.control.attitude.tracking_error`, the locked inertia ``J``
and the total angular momentum ``H_B = J omega + J_alpha nu`` the law asks for

    L_r = K sigma + P dw + P Ki z - (omega_r + Ki z) x H_B + J (omega x omega_r - domega_r)
    L   = -L_r                                    (the net torque wanted on the bus, in B)

with ``z = K int sigma dt + J dw`` when ``Ki > 0`` (each component of ``K int sigma dt`` clipped
to ``integral_limit``) and ``z = 0`` otherwise. Its Lyapunov function is
``V = dw^T J dw / 2 + 2 K ln(1 + sigma^T sigma)``: globally stabilising on the short-rotation
MRP. Linearised about the reference at rest (``sigma ~ phi / 4`` for a small rotation ``phi``,
``Ki = 0``), each principal axis ``i`` obeys ``J_i phi'' + P phi' + (K / 4) phi = 0``
(:func:`linear_poles`).

Basilisk writes ``[I] omega + [G_s] h_s`` with the hub inertia and the wheels' absolute spin
momenta; with the testbed's locked inertia and relative wheel rates that sum is ``H_B`` (eq. 1).
"""

from __future__ import annotations

import numpy as np

from testbed.geometry import skew  # skew(a) @ b: a x b at a tenth of numpy.cross's cost on 3-vectors


def linear_poles(J_B: np.ndarray, K: float, P: float) -> np.ndarray:
    """Poles (3, 2) [1/s] of the law linearised about rest, one row per principal axis of ``J_B``:
    the roots of ``J_i s^2 + P s + K / 4``."""
    moments = np.linalg.eigvalsh(np.asarray(J_B, dtype=float))
    return np.array([np.roots([J_i, P, K / 4.0]) for J_i in moments])


class MrpFeedback:
    """The law's gains and its one piece of state, the integral of the attitude error.

    Parameters
    ----------
    K : [N m] attitude gain (on the MRP)
    P : [N m s] rate gain
    Ki : [1/s] integral gain, 0 for none
    integral_limit : [N m s] bound on each component of ``K int sigma dt``
    """

    def __init__(self, K: float, P: float, Ki: float = 0.0, integral_limit: float = np.inf):
        self.K, self.P, self.Ki, self.integral_limit = float(K), float(P), float(Ki), float(integral_limit)
        self.reset()

    def reset(self) -> None:
        self.int_sigma = np.zeros(3)

    def torque(self, sigma_BR, omega_BR_B, omega_RN_B, domega_RN_B, omega_BN_B, J_B, H_B, dt: float) -> np.ndarray:
        """The net torque wanted on the bus, L (3,) [N m] in B; ``dt`` [s] since the last call (0 on the
        first), which moves the integral."""
        z = np.zeros(3)
        if self.Ki > 0.0:
            self.int_sigma = np.clip(self.int_sigma + self.K * dt * sigma_BR, -self.integral_limit, self.integral_limit)
            z = self.int_sigma + J_B @ omega_BR_B
        L_r = self.K * sigma_BR + self.P * omega_BR_B + self.P * self.Ki * z
        L_r = L_r - skew(omega_RN_B + self.Ki * z) @ H_B
        L_r = L_r + J_B @ (skew(omega_BN_B) @ omega_RN_B - domega_RN_B)
        return -L_r
