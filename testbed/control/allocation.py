"""Torque allocation: the wheel accelerations that exert a wanted torque on the bus.

The wheels exert ``-d/dt(J_alpha nu) = -J_alpha nu_dot`` on the bus (eqs. 2-3, the gyroscopic
part is the feedback law's), so a torque ``L_B`` asks for ``J_alpha nu_dot = -L_B``. Of the
accelerations that do, the minimum-norm one ``nu_dot = -J_alpha^+ L_B`` has no null-space part,
as Basilisk's ``rwMotorTorque`` takes ``u_s = -G_s^T (G_s G_s^T)^-1 L_r`` (motor torques, all
three body axes controlled). ``J_alpha`` here is the *allocation's* model of the axes; the wheels
act through the true ones, so the torque achieved is ``-J_alpha(theta) nu_dot``.
"""

from __future__ import annotations

import numpy as np

from estimators.covariance import axis_block_traces


def estimated_directions(theta_hat: np.ndarray) -> np.ndarray:
    """The spin directions (3, n) an estimate ``theta_hat`` (3n,) allocates with: its columns made unit.

    The wheels' axes are unit directions and their spin inertia is the model's ``I_w`` (eq. 3), so
    the length of an estimated column is estimation error, not a torque scale the wheels have: its
    raw columns would scale each wheel's torque by their lengths' errors (about 1.5 % here).
    """
    G_B = np.asarray(theta_hat, dtype=float).reshape(-1, 3).T
    return G_B / np.sqrt(np.einsum("ij,ij->j", G_B, G_B))


def spin_jacobian(G_B: np.ndarray, I_w) -> np.ndarray:
    """``J_alpha = G_B diag(I_w)`` (3, n) [kg m^2] (eq. 3); ``I_w`` a float or (n,)."""
    return np.asarray(G_B, dtype=float) * I_w


def allocate(L_B: np.ndarray, G_B: np.ndarray, I_w) -> np.ndarray:
    """Minimum-norm wheel accelerations (n,) [rad/s^2] for the bus torque ``L_B`` (3,) [N m] through
    the axes ``G_B`` (3, n): ``-J_alpha^T (J_alpha J_alpha^T)^-1 L_B``."""
    A = spin_jacobian(G_B, I_w)
    return -A.T @ np.linalg.solve(A @ A.T, np.asarray(L_B, dtype=float))


def allocation_error(L_B: np.ndarray, nu_dot: np.ndarray, G_true_B: np.ndarray, I_w) -> float:
    """``|J_alpha(theta) nu_dot + L_B| / |L_B|``: the share of the wanted torque ``L_B`` that the
    accelerations ``nu_dot`` miss through the true axes ``G_true_B`` (NaN for ``L_B = 0``)."""
    L_B = np.asarray(L_B, dtype=float)
    norm = float(np.linalg.norm(L_B))
    if norm == 0.0:
        return float("nan")
    return float(np.linalg.norm(spin_jacobian(G_true_B, I_w) @ nu_dot + L_B)) / norm


def torque_map(G_true_B: np.ndarray, G_alloc_B: np.ndarray, I_w) -> np.ndarray:
    """``M = J_alpha(theta) J_alpha(theta_alloc)^+`` (3, 3): the torque achieved is ``M L_B``;
    ``M = I`` for exact axes, ``M = R^T`` for allocation axes ``R G_true_B`` turned by a rotation R."""
    A = spin_jacobian(G_alloc_B, I_w)
    return spin_jacobian(G_true_B, I_w) @ A.T @ np.linalg.inv(A @ A.T)


def predicted_allocation_error(G_B: np.ndarray, P: np.ndarray) -> float:
    """The RMS torque allocation error [-] that allocating through the unit axes ``G_B`` (3, n) is
    predicted to make when the true axes differ from them by an error of covariance ``P``
    (3n, 3n): ``M - I = (G - G_B) G_B^+`` (:func:`torque_map`, one I_w), whose mean square
    Frobenius norm is ``sum_ij trace(P_ij) (G_B^+ G_B^+T)_ij`` (``P_ij`` the 3x3 blocks of axes i
    and j), over sqrt(3): the RMS over torque directions."""
    pinv = np.linalg.pinv(G_B)
    return float(np.sqrt(max(np.sum(axis_block_traces(P, G_B.shape[1]) * (pinv @ pinv.T)), 0.0) / 3.0))
