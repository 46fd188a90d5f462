"""The baseline gradient adaptation law of Leve & Jah (eq. 12), sampled exactly."""

from __future__ import annotations

import numpy as np

from estimators.measurement import as_measurement
from estimators.protocol import UpdateContext
from estimators.regressor import as_spin_inertia, as_theta, regressor, regressor_gain, require_positive


class GradientAdaptation:
    """Gradient law ``dtheta/dt = gamma Y_1(nu)^T (y - Y_1(nu) theta)`` (eq. 12).

    The paper writes ``-J omega`` for ``y`` because its ``H_B = 0``; here ``y = H_B - J omega``
    (eq. 8) so a non-zero known momentum works too. ``gamma`` is a scalar (the paper's
    ``gamma I_12``, ``gamma = 10``).

    :meth:`update` integrates the law exactly over a sample interval ``dt`` with ``nu`` and
    ``y`` held (zero-order hold). ``Y_1 Y_1^T = s I_3`` with ``s = |I_w nu|^2``, so the
    residual ``e = y - Y_1 theta`` obeys ``de/dt = -gamma s e`` and decays as
    ``exp(-lam t)``, ``lam = gamma s``. Integrating ``gamma Y_1^T e``:

        ``theta+ = theta + (1 - exp(-lam dt)) / s * Y_1^T (y - Y_1 theta)``,

    which tends to the Euler step ``gamma dt Y_1^T (...)`` as ``|nu| -> 0``. Unlike an Euler
    step it cannot overshoot however large ``gamma dt`` is. Only a scalar gamma keeps this
    closed form (``Y_1^T Y_1 / s`` is then a projector).

    Parameters
    ----------
    theta0 : (3n,) array
        Initial estimate ``[a_1; ...; a_n]`` (bus frame).
    I_w : float or (n,) array
        Wheel spin inertia [kg m^2], common or per wheel.
    gamma : float
        Adaptation gain [(N m s)^-2 s^-1], > 0.

    Attributes
    ----------
    theta_ : (3n,) array
        Current estimate.
    P_ : None
        The law carries no covariance.
    n_updates_ : int
        Number of hold intervals integrated.
    """

    P_ = None
    estimates_momentum = False
    nu_hat_ = None  # uses the rates it is given

    def __init__(self, theta0: np.ndarray, I_w: float | np.ndarray, gamma: float = 10.0):
        self.theta_ = as_theta(theta0, name="theta0").copy()
        self.I_w = as_spin_inertia(I_w)
        self.gamma = require_positive("gamma", gamma)
        self.n_updates_ = 0

    def update(self, nu: np.ndarray, y: np.ndarray, dt: float | None = None,
               context: UpdateContext | None = None) -> None:
        """Integrate (12) over ``dt`` [s] with ``nu`` (n,) [rad/s] and ``y`` (3,) [N m s] held.

        ``context`` is accepted for the common call; the law uses none of it (it has no ``R``).
        """
        y = as_measurement(y)
        dt = require_positive("dt", dt)
        Y1 = regressor(nu, self.I_w)
        if Y1.shape[1] != self.theta_.size:
            raise ValueError(f"nu has {Y1.shape[1] // 3} wheel rates; the estimate has {self.theta_.size // 3} wheels")
        x = self.gamma * regressor_gain(nu, self.I_w) ** 2 * dt  # lam dt
        # (1 - exp(-x)) / x without cancellation; its limit at x = 0 is 1.
        phi = 1.0 if x == 0.0 else -np.expm1(-x) / x
        self.theta_ = self.theta_ + self.gamma * dt * phi * (Y1.T @ (y - Y1 @ self.theta_))
        self.n_updates_ += 1

    def repair_covariance(self) -> bool:
        """Nothing to repair: the law carries no covariance."""
        return False
