"""Covariance prediction along a horizon of wheel rates (eq. 9), for the RH planner (eq. 7).

Two implementations of the same recursion:

* :func:`predict_covariance_joseph`, the step-by-step Joseph form (9), the reference;
* information form, exact because ``F = I``, ``Q = 0``: with ``Lambda = P^-1``,
  ``Y_1^T R^-1 Y_1 = I_w^2 (nu nu^T) kron R^-1`` and

      ``Lambda_k = Lambda_0 + I_w^2 (sum_{j=1..k} nu_j nu_j^T) kron R^-1``.

  :func:`trace_horizon_generic` inverts the 3n x 3n ``Lambda_k``. When
  ``Lambda_0 = c I + I_w^2 G_0 kron R^-1`` (true whenever ``P(0) = p0 I`` and ``R`` is
  constant, ``c = 1/p0``), rotating by the eigenvectors of ``R^-1`` (eigenvalues ``r_l``)
  splits ``Lambda_k`` into three n x n blocks ``B_l = c I + I_w^2 r_l G_k``, so with
  ``G_k = U diag(g) U^T``, ``trace P_k = sum_{i,l} 1 / (c + I_w^2 r_l g_i)``:
  :func:`trace_horizon_kron` needs one n x n eigen-decomposition per step.

Gradient (both forms): ``d trace(Lambda^-1) = -trace(P^2 dLambda)`` and
``trace(A (B kron C)) = trace(S B)`` with ``S_ab = trace(A_ab C)`` (``A_ab`` the 3 x 3 blocks),
so ``d trace P_k / d nu_j = -2 I_w^2 S_k nu_j`` for every ``j <= k``, with
``S_k = [trace((P_k^2)_ab R^-1)]_ab``; in the Kronecker form ``S_k = sum_l r_l B_l^-2``.
"""

from __future__ import annotations

from functools import partial
from typing import Callable

import numpy as np

from estimators.regressor import as_covariance, regressor, require_positive

KRON_RTOL = 1e-6  # allowed |P (Lambda_fit - Lambda)|_F: relative error of the fitted covariance

TraceHorizon = Callable[[np.ndarray], tuple[np.ndarray, np.ndarray]]


def joseph_step(P: np.ndarray, Y1: np.ndarray, R: np.ndarray) -> np.ndarray:
    """One RLS covariance update in Joseph form (eq. 9).

    Parameters
    ----------
    P : (m, m) array
        Prior error covariance.
    Y1 : (3, m) array
        Regressor at this sample.
    R : (3, 3) array
        Measurement noise covariance.

    Returns
    -------
    P_plus : (m, m) array
        ``(I - K Y1) P (I - K Y1)^T + K R K^T``, ``K = P Y1^T (Y1 P Y1^T + R)^-1``.
    """
    PYt = P @ Y1.T
    K = np.linalg.solve(Y1 @ PYt + R, PYt.T).T  # S is symmetric, so K^T = S^-1 (P Y1^T)^T
    I_KY = np.eye(P.shape[0]) - K @ Y1
    return I_KY @ P @ I_KY.T + K @ R @ K.T


def as_horizon_rates(nus: np.ndarray, n_wheels: int) -> np.ndarray:
    """Return ``nus`` as a finite (N, n_wheels) float array, N >= 1, or raise ValueError."""
    nus = np.asarray(nus, dtype=float)
    if nus.ndim != 2 or nus.shape[0] == 0 or nus.shape[1] != n_wheels or not np.all(np.isfinite(nus)):
        raise ValueError(f"nus must be a finite (N, {n_wheels}) array of wheel rates [rad/s], got shape {nus.shape}")
    return nus


def predict_covariance_joseph(P: np.ndarray, nus: np.ndarray, R: np.ndarray, I_w: float) -> np.ndarray:
    """Covariances ``P_1 .. P_N`` after updates at wheel rates ``nu_1 .. nu_N`` (eq. 9, reference).

    Parameters
    ----------
    P : (3n, 3n) array
        Covariance ``P_0`` before the first update.
    nus : (N, n) array
        Wheel rates [rad/s] at the N updates.
    R : (3, 3) array
        Measurement noise covariance.
    I_w : float
        Wheel spin inertia [kg m^2].

    Returns
    -------
    P_k : (N, 3n, 3n) array
    """
    P = as_covariance(P, np.shape(P)[0], "P")
    R = as_covariance(R, 3, "R")
    out = []
    for nu in as_horizon_rates(nus, P.shape[0] // 3):
        P = joseph_step(P, regressor(nu, I_w), R)
        out.append(P)
    return np.array(out)


def _outer_cumsum(nus: np.ndarray) -> np.ndarray:
    """``sum_{j<=k} nu_j nu_j^T`` for k = 1..N, shape (N, n, n)."""
    return np.cumsum(nus[:, :, None] * nus[:, None, :], axis=0)


def _trace_gradient(S: np.ndarray, nus: np.ndarray, I_w: float) -> np.ndarray:
    """Gradient of ``sum_k trace P_k`` w.r.t. each ``nu_j`` from the matrices ``S_k`` (N, n, n)."""
    # trace P_k depends on every nu_j with j <= k: accumulate S from the end of the horizon.
    S_tail = np.cumsum(S[::-1], axis=0)[::-1]
    return -2.0 * I_w**2 * np.einsum("kab,kb->ka", S_tail, nus)


def trace_horizon_generic(
    Lambda0: np.ndarray, nus: np.ndarray, R_inv: np.ndarray, I_w: float
) -> tuple[np.ndarray, np.ndarray]:
    """Traces of ``P_1 .. P_N`` and the gradient of their sum, information form, any ``Lambda0``.

    Parameters
    ----------
    Lambda0 : (3n, 3n) array
        Information matrix ``P_0^-1`` at the start of the horizon.
    nus : (N, n) array
        Wheel rates [rad/s] at the N updates.
    R_inv : (3, 3) array
        Inverse measurement noise covariance.
    I_w : float
        Wheel spin inertia [kg m^2].

    Returns
    -------
    traces : (N,) array
        ``trace P_k``, k = 1..N.
    grad : (N, n) array
        ``d (sum_k trace P_k) / d nu_j`` [per rad/s].
    """
    N, n = nus.shape
    kron = np.einsum("kab,ij->kaibj", _outer_cumsum(nus), R_inv).reshape(N, 3 * n, 3 * n)
    P = np.linalg.inv(Lambda0 + I_w**2 * kron)
    P2 = (P @ P).reshape(N, n, 3, n, 3)
    S = np.einsum("kaibj,ji->kab", P2, R_inv)
    return np.trace(P, axis1=1, axis2=2), _trace_gradient(S, nus, I_w)


def trace_horizon_kron(
    c: float, G0: np.ndarray, nus: np.ndarray, R_inv_eigvals: np.ndarray, I_w: float
) -> tuple[np.ndarray, np.ndarray]:
    """As :func:`trace_horizon_generic` for ``Lambda0 = c I + I_w^2 G0 kron R^-1``, in n x n blocks.

    Parameters
    ----------
    c : float
        Isotropic part of the information (``1/p0`` for ``P(0) = p0 I``).
    G0 : (n, n) array
        Gram matrix ``sum nu nu^T`` of the rates absorbed so far [rad^2/s^2].
    nus : (N, n) array
        Wheel rates [rad/s] at the N updates.
    R_inv_eigvals : (3,) array
        Eigenvalues of ``R^-1``.
    I_w : float
        Wheel spin inertia [kg m^2].

    Returns
    -------
    traces : (N,) array
    grad : (N, n) array
    """
    g, U = np.linalg.eigh(G0 + _outer_cumsum(nus))
    denom = c + I_w**2 * g[:, :, None] * R_inv_eigvals  # (N, n, 3): eigenvalues of Lambda_k
    w = np.sum(R_inv_eigvals / denom**2, axis=2)  # eigenvalues of S_k = sum_l r_l B_l^-2
    S = np.einsum("kai,ki,kbi->kab", U, w, U)
    return np.sum(1.0 / denom, axis=(1, 2)), _trace_gradient(S, nus, I_w)


def kron_information(
    Lambda: np.ndarray, R_inv: np.ndarray, I_w: float, rtol: float = KRON_RTOL
) -> tuple[float, np.ndarray] | None:
    """Fit ``Lambda = c I + I_w^2 G kron R^-1``; return ``(c, G)`` or None if it does not fit.

    Linear least squares over ``c`` and the symmetric ``G`` (n, n). The fit is accepted when
    ``|P (Lambda_fit - Lambda)|_F <= rtol`` with ``P = Lambda^-1``: the error is measured in
    the metric of ``Lambda`` itself, because ``trace P`` is ruled by its smallest eigenvalues,
    which a plain relative norm would not see.
    """
    m = Lambda.shape[0]
    n = m // 3
    a, b = np.triu_indices(n)
    E = np.zeros((a.size, n, n))
    E[np.arange(a.size), a, b] = 1.0
    E[np.arange(a.size), b, a] = 1.0
    basis = np.concatenate([np.eye(m)[None], I_w**2 * np.einsum("qab,ij->qaibj", E, R_inv).reshape(-1, m, m)])
    A = basis.reshape(basis.shape[0], -1).T
    coef = np.linalg.lstsq(A, Lambda.ravel(), rcond=None)[0]
    misfit = (A @ coef).reshape(m, m) - Lambda
    if np.linalg.norm(np.linalg.solve(Lambda, misfit)) > rtol:
        return None
    G = np.zeros((n, n))
    G[a, b] = G[b, a] = coef[1:]
    return float(coef[0]), G


def trace_horizon_fn(P: np.ndarray, R: np.ndarray, I_w: float, rtol: float = KRON_RTOL) -> TraceHorizon:
    """Trace prediction ``nus (N, n) -> (traces (N,), grad (N, n))`` starting from covariance ``P``.

    Returns :func:`trace_horizon_kron` bound to the fitted ``(c, G0)`` when ``P^-1`` has the
    Kronecker structure (see :func:`kron_information`), else :func:`trace_horizon_generic`
    bound to ``P^-1``; the returned ``functools.partial`` tells which by its ``func``.

    Parameters
    ----------
    P : (3n, 3n) array
        Error covariance at the start of the horizon.
    R : (3, 3) array
        Measurement noise covariance.
    I_w : float
        Wheel spin inertia [kg m^2].
    rtol : float
        Acceptance tolerance of the Kronecker fit.
    """
    P = as_covariance(P, np.shape(P)[0], "P")
    R_inv = np.linalg.inv(as_covariance(R, 3, "R"))
    R_inv = 0.5 * (R_inv + R_inv.T)
    I_w = require_positive("I_w", I_w)
    Lambda = np.linalg.inv(P)
    Lambda = 0.5 * (Lambda + Lambda.T)
    fit = kron_information(Lambda, R_inv, I_w, require_positive("rtol", rtol))
    if fit is None:
        return partial(trace_horizon_generic, Lambda, R_inv=R_inv, I_w=I_w)
    return partial(trace_horizon_kron, *fit, R_inv_eigvals=np.linalg.eigvalsh(R_inv), I_w=I_w)
