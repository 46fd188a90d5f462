"""Reference solutions of the receding-horizon problem (6)-(7), written the way the paper states
it and with none of the structure the planner uses: the benchmark and the tests compare against them."""

from __future__ import annotations

import numpy as np
from scipy.optimize import minimize

from estimators.covariance import joseph_step
from estimators.regressor import regressor
from testbed.geometry import axes_from_theta, nullspace_projector
from testbed.planning.receding_horizon import RecedingHorizon


def joseph_cost(P: np.ndarray, nu: np.ndarray, D: np.ndarray, Gamma: np.ndarray, R: np.ndarray, I_w,
                rho: float, dT: float, n_seq: np.ndarray) -> float:
    """Cost (7) of ``n_seq`` (Nc, n) [rad/s^2] the plain way: (6) and the Joseph form (9), step by step.

    Parameters
    ----------
    P : (3n, 3n) array
        ``P_0``.
    nu : (n,) array
        ``nu_0`` [rad/s].
    D : (n,) array
        Nominal command [rad/s^2].
    Gamma : (n, n) array
        Null-space projector.
    R : (3, 3) array
        Measurement noise covariance.
    I_w : float or (n,) array
        Wheel spin inertia [kg m^2], common or per wheel.
    rho : float
        Excitation weight.
    dT : float
        Step [s].
    n_seq : (Nc, n) array
        Excitation sequence.
    """
    cost = float(np.trace(P))
    for n_k in n_seq:
        nu = nu + dT * (D - Gamma @ n_k)
        P = joseph_step(P, regressor(nu, I_w), R)
        cost += float(np.trace(P)) + rho * float(n_k @ n_k)
    return cost


def solve_naive(planner: RecedingHorizon, t: float, theta_hat: np.ndarray, P: np.ndarray, nu: np.ndarray,
                D: np.ndarray) -> tuple[np.ndarray, float]:
    """The reference: (6)-(7) solved the way the paper states it, with none of the structure.

    ``scipy.optimize.minimize`` (BFGS, forward-difference gradient) over the ``Nc n`` values of
    the excitation sequence, each cost by :func:`joseph_cost`, with the planner's settings and
    ``rho(t)``. As in :class:`RecedingHorizon`, a start from zero is followed by a start from
    the reflection of its solution and the better solution is kept, and the objective is
    divided by its value at the start (BFGS's ``gtol`` is absolute).

    Returns
    -------
    n_seq : (Nc, n) array
    cost : float
        :func:`joseph_cost` of ``n_seq``.
    """
    theta_hat, nu, D = planner.check_arguments(theta_hat, P, nu, D)
    n = nu.size
    Gamma = nullspace_projector(axes_from_theta(theta_hat) * planner.I_w)  # null space of J_a = G diag(I_w)
    args = (np.asarray(P, dtype=float), nu, D, Gamma, planner.R, planner.I_w, planner.rho(t), planner.dT)
    x0 = np.zeros(planner.horizon * n)
    scale = joseph_cost(*args, x0.reshape(-1, n))

    def objective(x):
        return joseph_cost(*args, x.reshape(-1, n)) / scale

    first = minimize(objective, x0, method="BFGS")
    second = minimize(objective, -first.x, method="BFGS")
    best = min((first, second), key=lambda r: r.fun)
    return best.x.reshape(-1, n), float(best.fun) * scale
