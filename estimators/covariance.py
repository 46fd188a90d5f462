"""Covariance prediction along a horizon of wheel rates (eq. 9), for the RH planner (eq. 7).

Implementations of the same recursion:

* :func:`predict_covariance_joseph`, the step-by-step Joseph form (9), the reference;
* information form, exact because ``F = I``, ``Q = 0``: with ``Lambda = P^-1``,
  ``Y_1^T R^-1 Y_1 = I_w^2 (nu nu^T) kron R^-1`` and

      ``Lambda_k = Lambda_0 + I_w^2 (sum_{j=1..k} nu_j nu_j^T) kron R^-1``.

  :func:`criterion_horizon_generic` eigen-decomposes the 3n x 3n ``Lambda_k``. When
  ``Lambda_0 = c I + I_w^2 G_0 kron R^-1`` (true whenever ``P(0) = p0 I`` and ``R`` is
  constant, ``c = 1/p0``; :class:`KronInformation` tests and fits it), rotating by the
  eigenvectors of ``R^-1`` (eigenvalues ``r_l``) splits ``Lambda_k`` into three n x n blocks
  ``B_l = c I + I_w^2 r_l G_k``, so with ``G_k = U diag(g) U^T`` the eigenvalues of
  ``Lambda_k`` are ``lambda_il = c + I_w^2 r_l g_i`` (eigenvectors ``u_i kron w_l``):
  :func:`criterion_horizon_kron` needs one n x n eigen-decomposition per step;
* :mod:`testbed.planning.rh_line`: the trace criterion for four wheels whose rates vary along one
  direction only (the planner's case, a 1-D null space), with a Hessian, in C.

Design criteria (:data:`CRITERIA`), ``phi(P)`` in the cost (7) (the paper: the trace), all
spectral functions of ``Lambda = P^-1`` with eigenvalues ``lambda_i``:

* ``"trace"`` (A-optimal): ``trace P = sum_i 1 / lambda_i``;
* ``"logdet"`` (D-optimal): ``log det P = -sum_i log lambda_i``;
* ``"maxeig"`` (E-optimal): ``lambda_max(P) = 1 / min_i lambda_i``. It is not differentiable
  where the smallest two eigenvalues of ``Lambda`` cross; the gradient used is that of the
  active (smallest) one, a subgradient there.

Gradient (both forms): for a spectral ``phi``, ``d phi = -trace(A dLambda)`` with
``A = Q diag(w) Q^T``, ``Lambda = Q diag(lambda) Q^T``, ``w_i = -d phi / d lambda_i >= 0``
(trace: ``w = lambda^-2``, ``A = P^2``; logdet: ``w = lambda^-1``, ``A = P``; maxeig:
``w = lambda_min^-2`` on the smallest eigenvalue only, ``A = P v v^T P`` with ``v`` the top
unit eigenvector of ``P``). With ``trace(A (B kron C)) = trace(S B)``, ``S_ab = trace(A_ab C)``
(``A_ab`` the 3 x 3 blocks), ``d phi(P_k) / d nu_j = -2 I_w^2 S_k nu_j`` for every ``j <= k``,
``S_k = [trace(A_ab R^-1)]_ab``; in the Kronecker form ``S_k = U diag(sum_l r_l w_il) U^T``.
"""

from __future__ import annotations

from functools import partial
from typing import Callable

import numpy as np
from scipy.linalg import lapack

from estimators.regressor import as_covariance, regressor, require_positive

KRON_RTOL = 1e-6  # allowed |P (Lambda_fit - Lambda)|_F: relative error of the fitted covariance

CriterionHorizon = Callable[[np.ndarray], tuple[np.ndarray, np.ndarray]]


def axis_block_traces(P: np.ndarray, n: int) -> np.ndarray:
    """``T`` (n, n): ``T_ij = trace(P_ij)``, ``P_ij`` the 3x3 block of axes i and j of the
    leading (3n, 3n) block of ``P`` (the axes' covariance; a filter's P may hold more states)."""
    return np.trace(np.asarray(P, dtype=float)[: 3 * n, : 3 * n].reshape(n, 3, n, 3), axis1=1, axis2=3)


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


def _a_optimal(lam: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``trace P = sum 1/lambda`` and ``w = lambda^-2``."""
    inv = 1.0 / lam
    return inv.sum(axis=1), inv * inv


def _d_optimal(lam: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``log det P = -sum log lambda`` and ``w = 1/lambda``."""
    return -np.log(lam).sum(axis=1), 1.0 / lam


def _e_optimal(lam: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``lambda_max(P) = 1 / min lambda`` and ``w = lambda_min^-2`` on the smallest eigenvalue
    only (the active one where two are equal: a subgradient)."""
    rows = np.arange(lam.shape[0])
    low = np.argmin(lam, axis=1)
    inv = 1.0 / lam[rows, low]
    w = np.zeros_like(lam)
    w[rows, low] = inv * inv
    return inv, w


Criterion = Callable[[np.ndarray], tuple[np.ndarray, np.ndarray]]
#: Design criteria ``phi(P)`` of the cost (7) by name: eigenvalues ``lambda`` (N, m) of
#: ``Lambda_k = P_k^-1`` -> ``phi(P_k)`` (N,) and ``w = -d phi / d lambda`` (N, m), see the module docstring.
CRITERIA: dict[str, Criterion] = {"trace": _a_optimal, "logdet": _d_optimal, "maxeig": _e_optimal}


def as_criterion(name: str) -> Criterion:
    """The criterion called ``name`` in :data:`CRITERIA`, or raise ValueError."""
    if not isinstance(name, str) or name not in CRITERIA:
        raise ValueError(f"criterion must be one of {', '.join(CRITERIA)}; got {name!r}")
    return CRITERIA[name]


def criterion_value(P: np.ndarray, criterion: str = "trace") -> float:
    """``phi(P)`` of a symmetric positive definite (m, m) covariance ``P``."""
    return float(as_criterion(criterion)(1.0 / np.linalg.eigvalsh(P)[None])[0][0])


def _criterion_gradient(S: np.ndarray, nus: np.ndarray, I_w: float) -> np.ndarray:
    """Gradient of ``sum_k phi(P_k)`` w.r.t. each ``nu_j`` from the matrices ``S_k`` (N, n, n)."""
    # phi(P_k) depends on every nu_j with j <= k: accumulate S from the end of the horizon.
    S_tail = np.cumsum(S[::-1], axis=0)[::-1]
    return -2.0 * I_w**2 * np.einsum("kab,kb->ka", S_tail, nus)


def criterion_horizon_generic(
    Lambda0: np.ndarray, nus: np.ndarray, R_inv: np.ndarray, I_w: float, criterion: str = "trace"
) -> tuple[np.ndarray, np.ndarray]:
    """``phi(P_1) .. phi(P_N)`` and the gradient of their sum, information form, any ``Lambda0``.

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
    criterion : {"trace", "logdet", "maxeig"}
        ``phi``, see :data:`CRITERIA`.

    Returns
    -------
    values : (N,) array
        ``phi(P_k)``, k = 1..N.
    grad : (N, n) array
        ``d (sum_k phi(P_k)) / d nu_j`` [per rad/s].
    """
    N, n = nus.shape
    kron = np.einsum("kab,ij->kaibj", _outer_cumsum(nus), R_inv).reshape(N, 3 * n, 3 * n)
    lam, Q = np.linalg.eigh(Lambda0 + I_w**2 * kron)
    values, w = as_criterion(criterion)(lam)
    A = np.einsum("kpi,ki,kqi->kpq", Q, w, Q).reshape(N, n, 3, n, 3)  # -d phi / d Lambda_k
    S = np.einsum("kaibj,ji->kab", A, R_inv)
    return values, _criterion_gradient(S, nus, I_w)


def criterion_horizon_kron(
    c: float, G0: np.ndarray, nus: np.ndarray, R_inv_eigvals: np.ndarray, I_w: float, criterion: str = "trace"
) -> tuple[np.ndarray, np.ndarray]:
    """As :func:`criterion_horizon_generic` for ``Lambda0 = c I + I_w^2 G0 kron R^-1``, in n x n blocks.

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
    criterion : {"trace", "logdet", "maxeig"}
        ``phi``, see :data:`CRITERIA`.

    Returns
    -------
    values : (N,) array
    grad : (N, n) array
    """
    N, n = nus.shape
    g, U = np.linalg.eigh(G0 + _outer_cumsum(nus))
    lam = c + I_w**2 * g[:, :, None] * R_inv_eigvals  # (N, n, 3): eigenvalues of Lambda_k
    values, w = as_criterion(criterion)(lam.reshape(N, 3 * n))
    w = w.reshape(N, n, 3) @ R_inv_eigvals  # eigenvalues of S_k = sum_l r_l (-d phi / d B_l)
    S = np.einsum("kai,ki,kbi->kab", U, w, U)
    return values, _criterion_gradient(S, nus, I_w)


class KronInformation:
    """Test and fit ``P^-1 = c I + I_w^2 G kron R^-1`` for one ``R`` and ``I_w``.

    Linear least squares over ``c`` and the symmetric ``G`` (n, n), in closed form. With
    ``W = I_w^2 R^-1``, the 3 x 3 blocks ``Lambda_ab`` of ``Lambda = P^-1`` and
    ``<A, B> = trace(A^T B)``, the normal equations give

        ``G = (Pi - c trace(W) I) / <W, W>``,  ``Pi_ab = <Lambda_ab, W>``,
        ``c = (trace Lambda - trace(W) trace(Pi) / <W, W>) / (n (3 - trace(W)^2 / <W, W>))``.

    The fit is accepted when ``|P Lambda_fit - I|_F = |P (Lambda_fit - Lambda)|_F <= rtol``:
    the error is measured in the metric of ``Lambda`` itself, because ``trace P`` is ruled by
    its smallest eigenvalues, which a plain relative norm would not see.

    Parameters
    ----------
    R : (3, 3) array
        Measurement noise covariance.
    I_w : float
        Wheel spin inertia [kg m^2].
    rtol : float
        Acceptance tolerance of the fit.

    Attributes
    ----------
    R_inv : (3, 3) array
        ``R^-1``, symmetrised.
    R_inv_eigvals : (3,) array
        Its eigenvalues ``r_l``, ascending.
    """

    def __init__(self, R: np.ndarray, I_w: float, rtol: float = KRON_RTOL):
        R_inv = np.linalg.inv(as_covariance(R, 3, "R"))
        self.R_inv = 0.5 * (R_inv + R_inv.T)
        self.R_inv_eigvals = np.linalg.eigvalsh(self.R_inv)
        self.I_w = require_positive("I_w", I_w)
        self.rtol = require_positive("rtol", rtol)
        self._W = self.I_w**2 * self.R_inv
        W2 = float(np.sum(self._W**2))
        self._trW = float(np.trace(self._W))
        self._W2 = W2
        self._c_scale = 3.0 - self._trW**2 / W2

    def fit(self, P: np.ndarray, guess: tuple[float, np.ndarray] | None = None) -> tuple[float, np.ndarray] | None:
        """``(c, G)`` for a symmetric (3n, 3n) ``P``; None if ``P`` is not positive definite or
        the structure does not hold (NaN and inf included).

        A ``guess`` that passes the acceptance test is returned as it is, with no fit: a
        filter's ``P`` after one more update at ``nu`` has ``G + nu nu^T`` (same ``c``).
        """
        if guess is not None and self._accepts(P, *guess):
            return guess
        if abs(self._c_scale) < 1e-9:  # R^-1 proportional to I_3: c and G are not separable
            return None
        m = P.shape[0]
        n = m // 3
        U, info = lapack.dpotrf(P)
        if info:
            return None
        Lam, info = lapack.dpotri(U)  # upper triangle of P^-1
        if info:
            return None
        Lam = Lam + Lam.T
        Lam.ravel()[:: m + 1] *= 0.5  # ravel of a contiguous array: a view, faster than .flat
        Pi = (Lam.reshape(n, 3, n, 3) * self._W[:, None, :]).sum(axis=(1, 3))
        c = (np.trace(Lam) - self._trW / self._W2 * np.trace(Pi)) / (n * self._c_scale)
        G = Pi / self._W2
        G.ravel()[:: n + 1] -= c * self._trW / self._W2
        return (float(c), G) if self._accepts(P, c, G) else None

    @property
    def W(self) -> np.ndarray:
        """``I_w^2 R^-1`` (3, 3), the block the fit's ``G`` multiplies."""
        return self._W

    def _accepts(self, P: np.ndarray, c: float, G: np.ndarray) -> bool:
        return kron_form_accepts(P, c, G, self._W, self.rtol)


def kron_form_accepts(P: np.ndarray, c: float, G: np.ndarray, W: np.ndarray, rtol: float) -> bool:
    """``|P (c I + G kron W) - I|_F <= rtol`` (False for NaN): the acceptance test of :class:`KronInformation`."""
    m = P.shape[0]
    Lam_fit = (G[:, None, :, None] * W[:, None, :]).reshape(m, m)
    Lam_fit.ravel()[:: m + 1] += c
    resid = P @ Lam_fit
    resid.ravel()[:: m + 1] -= 1.0
    return bool(np.vdot(resid, resid) <= rtol**2)


def criterion_horizon_fn(P: np.ndarray, kron: KronInformation, criterion: str = "trace") -> CriterionHorizon:
    """Criterion prediction ``nus (N, n) -> (phi(P_k) (N,), grad (N, n))`` starting from covariance ``P``.

    Returns :func:`criterion_horizon_kron` bound to the fitted ``(c, G0)`` when ``P^-1`` has the
    Kronecker structure (see :class:`KronInformation`), else :func:`criterion_horizon_generic`
    bound to ``P^-1``; the returned ``functools.partial`` tells which by its ``func``.

    Parameters
    ----------
    P : (3n, 3n) array
        Error covariance at the start of the horizon.
    kron : KronInformation
        ``R``, ``I_w`` and the fit's tolerance.
    criterion : {"trace", "logdet", "maxeig"}
        ``phi``, see :data:`CRITERIA`.
    """
    as_criterion(criterion)
    P = as_covariance(P, np.shape(P)[0], "P")
    fit = kron.fit(P)
    if fit is None:
        Lambda = np.linalg.inv(P)
        return partial(criterion_horizon_generic, 0.5 * (Lambda + Lambda.T), R_inv=kron.R_inv, I_w=kron.I_w,
                       criterion=criterion)
    return partial(criterion_horizon_kron, *fit, R_inv_eigvals=kron.R_inv_eigvals, I_w=kron.I_w, criterion=criterion)
