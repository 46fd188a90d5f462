"""Excitation of the wheel direction that null motion cannot reach, within a bus-rate budget.

With four wheels the estimated null space is one direction ``g`` and the paper's nominal
command moves wheels 2 and 3 only, so once ``theta_hat`` has settled the wheel rates stay in
``span{e_2, e_3, g}``: the fourth wheel-space direction ``w`` is never visited, and the three
parameter combinations it carries (``sum_i w_i a_i`` along each bus axis) are never learned,
whatever a null-motion planner does (``testbed identifiability`` shows it: the smallest Gram
eigenvalue stays near the noise floor). Reaching ``w`` moves the bus, because ``w`` is not in
the null space; the bus is allowed to move a little (the paper's own nominal command turns it
at up to 0.017 rad/s).

:class:`ComplementDither` adds to an inner null-motion planner's excitation a slow sinusoid
of the wheel rates along the least-visited wheel direction ``w`` (the eigenvector of the
smallest eigenvalue of the Gram of the rates it has planned from),
``nu_w(t) = A sin(2 pi (t - t_0) / T)`` from ``t_0`` on, i.e. the wheel acceleration
``A (2 pi / T) cos(2 pi (t - t_0) / T) w``, whose amplitude ``A`` keeps the bus rate it causes,
``|J^-1 I_w G_hat w| A`` (eq. 1 with H = 0), within ``bus_rate_budget`` and its acceleration
within ``max_accel``. It starts at ``t_0`` (``start``), once the null-motion excitation has
settled the estimate in the directions it does reach: the predicted bus rate uses the
estimated axes, and with the initial estimate (an axis 95 degrees off in the paper) it would
be wrong. The inner planner's part stays in the null space; this part does not,
which is why it answers ``in_null_space = False`` and returns the whole wheel acceleration
to subtract from D.
"""

from __future__ import annotations

import numpy as np

from estimators.regressor import as_spin_inertia, require_positive, spin_inertia_scale
from testbed.geometry import axes_from_theta, nullspace_projector
from testbed.planning.protocol import Planner


class ComplementDither:
    """An inner null-motion planner plus a bus-rate-budgeted sinusoid along the unvisited wheel direction.

    Parameters
    ----------
    inner : Planner
        The null-motion planner (e.g. :class:`~testbed.planning.receding_horizon.RecedingHorizon`).
    J_B : (3, 3) array
        Locked inertia [kg m^2] (the model's, for the predicted bus rate).
    I_w : float or (n,) array
        Wheel spin inertia [kg m^2], common or per wheel (the bus then feels ``G_hat diag(I_w)``).
    bus_rate_budget : float
        Largest bus rate the sinusoid may cause [rad/s], > 0.
    period : float
        ``T`` [s], > 0.
    max_accel : float
        Largest wheel acceleration of the sinusoid [rad/s^2], > 0.
    start : float
        ``t_0`` [s], >= 0.
    """

    in_null_space = False

    def __init__(self, inner: Planner, J_B: np.ndarray, I_w: float | np.ndarray, bus_rate_budget: float = 0.002,
                 period: float = 1000.0, max_accel: float = 0.2, start: float = 500.0):
        self.inner = inner
        self.J_inv = np.linalg.inv(np.asarray(J_B, dtype=float))
        self.I_w = as_spin_inertia(I_w)
        self.inertia_scale = spin_inertia_scale(self.I_w)[1]
        self.bus_rate_budget = require_positive("bus_rate_budget", bus_rate_budget)
        self.period = require_positive("period", period)
        self.max_accel = require_positive("max_accel", max_accel)
        if not np.isfinite(start) or start < 0:
            raise ValueError(f"start must be a finite time >= 0 [s], got {start!r}")
        self.start = float(start)
        self.reset()

    def reset(self) -> None:
        self.inner.reset()
        self._gram: np.ndarray | None = None
        self.last_direction_: np.ndarray | None = None

    def excitation_weight(self, t: float) -> float | None:
        return self.inner.excitation_weight(t)

    def direction(self, theta_hat: np.ndarray) -> np.ndarray:
        """The least-visited wheel direction (n,), outside the estimated null space, unit length."""
        # Only directions the bus feels (the null space is the inner planner's): an orthonormal
        # basis B of the range of G_hat^T, and the least-visited direction within it.
        B = np.linalg.svd(axes_from_theta(theta_hat) * self.inertia_scale, full_matrices=False)[2].T
        w = B @ np.linalg.eigh(B.T @ self._gram @ B)[1][:, 0]
        return w * np.sign(w[np.argmax(np.abs(w))])

    def amplitude(self, theta_hat: np.ndarray, w: np.ndarray) -> float:
        """``A`` [rad/s]: the bus-rate budget and the acceleration limit, whichever binds."""
        bus_rate_per_wheel_rate = np.linalg.norm(self.J_inv @ (self.I_w * axes_from_theta(theta_hat) @ w))
        omega = 2.0 * np.pi / self.period
        return min(self.bus_rate_budget / bus_rate_per_wheel_rate, self.max_accel / omega)

    def plan(self, t: float, theta_hat: np.ndarray, P: np.ndarray | None, nu: np.ndarray, D: np.ndarray) -> np.ndarray:
        """The wheel acceleration to subtract from D (n,) [rad/s^2]: ``Gamma n_inner - a(t) w``."""
        nu = np.asarray(nu, dtype=float)
        self._gram = np.outer(nu, nu) if self._gram is None else self._gram + np.outer(nu, nu)
        n_inner = np.asarray(self.inner.plan(t, theta_hat, P, nu, D), dtype=float)
        Gamma = nullspace_projector(axes_from_theta(theta_hat), self.inertia_scale)
        w = self.direction(theta_hat)
        self.last_direction_ = w
        if t < self.start:
            return Gamma @ n_inner
        omega = 2.0 * np.pi / self.period
        accel = self.amplitude(theta_hat, w) * omega * np.cos(omega * (t - self.start))
        return Gamma @ n_inner - accel * w
