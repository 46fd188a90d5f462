"""A null motion held to the bus torque the filter predicts it to leak (beyond the paper).

Null motion moves the bus only through the error of the axes: ``J_alpha(theta_hat) Gamma = 0``
(eq. 5), so the torque the wheels exert for ``m = Gamma(theta_hat) n`` is
``-J_alpha(theta) m = -Y_1(m) (theta - theta_hat)`` (eqs. 3-4, ``Y_1`` at the accelerations in
place of the rates). With ``theta - theta_hat`` of covariance ``P`` (the filter's), its mean square
is ``trace(Y_1(m) P Y_1(m)^T) = sum_ij I_w,i I_w,j m_i m_j trace(P_ij)`` (``P_ij`` the 3x3 block
of axes i and j). :class:`LeakBudget` scales the inner planner's ``n`` so that this predicted
torque (1 sigma) stays within a budget: a small excitation while the axes are poorly known, the
planner's own once ``P`` has shrunk. Under an attitude controller this is the excitation's
predicted pointing cost (a torque ``L`` held on a PD loop of gain ``K`` turns the bus by about
``4 L / K`` rad).
"""

from __future__ import annotations

import math

import numpy as np

from estimators.covariance import axis_block_traces
from estimators.regressor import as_spin_inertia, require_positive, spin_inertia_scale
from testbed.geometry import axes_from_theta, nullspace_projector
from testbed.planning.protocol import Planner


def predicted_leak_torque(m: np.ndarray, P: np.ndarray, I_w: float | np.ndarray) -> float:
    """The 1-sigma torque [N m] the null-space accelerations ``m`` (n,) [rad/s^2] exert on the bus
    through axis errors of covariance ``P`` (at least (3n, 3n); its leading block is the axes'):
    ``sqrt(trace(Y_1(m) P Y_1(m)^T))``, ``Y_1`` of eq. (4)."""
    w = m * I_w
    return math.sqrt(max(float(w @ axis_block_traces(P, m.size) @ w), 0.0))


class LeakBudget:
    """``inner``'s excitation, scaled down where its predicted leak torque exceeds ``max_torque``.

    Parameters
    ----------
    inner : Planner
        A null-space planner (``in_null_space``), e.g. RH-NME.
    I_w : float or (n,) array
        The model's spin inertias [kg m^2].
    max_torque : float
        The budget [N m], > 0: the largest 1-sigma bus torque the excitation is predicted to leak.

    Attributes
    ----------
    last_scale_ : float or None
        The factor on ``inner``'s last excitation, in (0, 1].
    """

    in_null_space = True

    def __init__(self, inner: Planner, I_w: float | np.ndarray, max_torque: float):
        if not inner.in_null_space:
            raise ValueError("LeakBudget bounds a null motion; the inner planner must act in the null space")
        self.inner = inner
        self.I_w = as_spin_inertia(I_w)
        self.inertia_scale = spin_inertia_scale(self.I_w)[1]
        self.max_torque = require_positive("max_torque", max_torque)
        self.reset()

    def __getattr__(self, name: str):
        return getattr(self.inner, name)  # the rest (the registry's name label, the RH's state) is the inner's

    def reset(self) -> None:
        self.inner.reset()
        self.last_scale_: float | None = None

    def excitation_weight(self, t: float) -> float | None:
        return self.inner.excitation_weight(t)

    def plan(self, t: float, theta_hat: np.ndarray, P: np.ndarray | None, nu: np.ndarray, D: np.ndarray) -> np.ndarray:
        """``inner``'s ``n`` (n,) [rad/s^2], times ``min(1, max_torque / predicted leak)``."""
        if P is None:
            raise ValueError("P is None: the leak budget is predicted from the estimator's covariance")
        n = np.asarray(self.inner.plan(t, theta_hat, P, nu, D), dtype=float)
        m = nullspace_projector(axes_from_theta(theta_hat), self.inertia_scale) @ n
        leak = predicted_leak_torque(m, P, self.I_w)
        self.last_scale_ = 1.0 if leak <= self.max_torque else self.max_torque / leak
        return n * self.last_scale_
