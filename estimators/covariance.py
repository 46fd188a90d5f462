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
* :class:`TraceAlongLine`: the trace criterion for four wheels whose rates vary along one
  direction only (the planner's case, a 1-D null space), with a Hessian, in elementwise
  operations after a set-up per horizon.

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

from functools import lru_cache, partial
from typing import Callable

import numpy as np
from scipy.linalg import lapack

from estimators.regressor import as_covariance, regressor, require_positive

KRON_RTOL = 1e-6  # allowed |P (Lambda_fit - Lambda)|_F: relative error of the fitted covariance

CriterionHorizon = Callable[[np.ndarray], tuple[np.ndarray, np.ndarray]]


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
        m = P.shape[0]
        n = m // 3
        U, info = lapack.dpotrf(P)
        if info:
            return None
        Lam, info = lapack.dpotri(U)  # upper triangle of P^-1
        if info:
            return None
        Lam = Lam + Lam.T
        Lam.flat[:: m + 1] *= 0.5
        Pi = (Lam.reshape(n, 3, n, 3) * self._W[:, None, :]).sum(axis=(1, 3))
        c = (np.trace(Lam) - self._trW / self._W2 * np.trace(Pi)) / (n * self._c_scale)
        G = Pi / self._W2
        G.flat[:: n + 1] -= c * self._trW / self._W2
        return (float(c), G) if self._accepts(P, c, G) else None

    def _accepts(self, P: np.ndarray, c: float, G: np.ndarray) -> bool:
        """``|P (c I + I_w^2 G kron R^-1) - I|_F <= rtol`` (False for NaN)."""
        m = P.shape[0]
        Lam_fit = (G[:, None, :, None] * self._W[:, None, :]).reshape(m, m)
        Lam_fit.flat[:: m + 1] += c
        resid = P @ Lam_fit
        resid.flat[:: m + 1] -= 1.0
        return bool(np.vdot(resid, resid) <= self.rtol**2)


# For a 3 x 3 matrix F (row-major, flat index 3 r + c) the cofactor
# C_rc = F_{r+1,c+1} F_{r+2,c+2} - F_{r+1,c+2} F_{r+2,c+1} (indices mod 3): four gathers.
_R, _C = np.divmod(np.arange(9), 3)
_COFACTOR = np.array([3 * ((_R + i) % 3) + (_C + j) % 3 for i, j in ((1, 1), (2, 2), (1, 2), (2, 1))])
_EYE3_FLAT = np.eye(3).ravel()


def _inverse_shifted_3x3(Gamma: np.ndarray, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(t_l I + Gamma_k)^-1`` flat (K, L, 9) and its trace (K, L), for symmetric positive
    semidefinite ``Gamma`` (K, 9) (flat 3 x 3) and ``t`` (L,) > 0, by cofactors: the matrix is
    positive definite with all eigenvalues >= t, so the cofactor expansion is well conditioned."""
    F = Gamma[:, None, :] + t[:, None] * _EYE3_FLAT
    g = F[..., _COFACTOR]
    C = g[..., 0, :] * g[..., 1, :] - g[..., 2, :] * g[..., 3, :]
    inv_det = 1.0 / np.einsum("kli,kli->kl", F[..., :3], C[..., :3])
    return C * inv_det[..., None], C[..., ::4].sum(axis=-1) * inv_det


@lru_cache(maxsize=8)
def _line_constants(N: int, L: int) -> tuple:
    """Constants of :class:`TraceAlongLine` for N steps and L blocks: ``[j <= k]`` as (N_j, N_k),
    as (N_k, N_j) and as (N_k, 1, 1, N_j), the upper triangle (N, N), the flat diagonal index of
    (N, N), the flat positions of the diagonal blocks (k, :, k, :) of a (N, 3, N, 6L) array and
    the (N, 2L, 10) array with 1 in the last column of the first L rows."""
    tri = np.tri(N).T  # [j <= k] on (j, k)
    k, i, r = np.meshgrid(np.arange(N), np.arange(3), np.arange(6 * L), indexing="ij")
    blocks = np.ravel_multi_index((k, i, k, r), (N, 3, N, 6 * L))
    ones = np.zeros((N, 2 * L, 10))
    ones[:, :L, 9] = 1.0
    return tri, tri.T.copy(), tri.T[:, None, None, :], np.triu(np.ones((N, N), dtype=bool)), np.arange(0, N * N, N + 1), blocks, ones


class TraceAlongLine:
    """``sum_k trace P_k`` (eq. 9, information form) for four wheels whose predicted rates move
    along one unit direction ``g`` only, with its gradient and Hessian.

    The rates are ``nu_k = b_k + (e_k - g^T b_k) g``, k = 1..N: fixed ``b_k`` but for their
    coordinate ``e_k = g^T nu_k``, the variables. The information is
    ``Lambda_0 = c I + I_w^2 G_0 kron R^-1`` (see :func:`criterion_horizon_kron`).

    In the orthonormal basis ``[V, g]`` the rates have coordinates ``(p_k, e_k)``,
    ``p_k = V^T b_k``, and ``G_k = G_0 + sum_{j<=k} nu_j nu_j^T`` has the blocks
    ``Gamma_k = V^T G_k V`` (fixed), ``beta_k = V^T G_k g = beta_0 + sum_{j<=k} e_j p_j`` and
    ``alpha_k = g^T G_k g = alpha_0 + sum_{j<=k} e_j^2``. With ``a_l = I_w^2 r_l``,
    ``t_l = c / a_l`` and ``M_kl = (t_l I + Gamma_k)^-1`` (3 x 3, computed once), the Schur
    complement on the fixed block gives, for each of the three blocks of ``Lambda_k``,

        ``trace (c I + a_l G_k)^-1 = (trace M_kl + n_kl / sigma_kl) / a_l``,
        ``sigma_kl = t_l + alpha_k - beta_k^T y_kl``, ``n_kl = 1 + |y_kl|^2``, ``y_kl = M_kl beta_k``.

    Derivatives, for j <= k (zero otherwise), with ``z_kl = M_kl y_kl``:
    ``d sigma_kl / d e_j = -2 U_klj``, ``U_klj = p_j^T y_kl - e_j``;
    ``d n_kl / d e_j = 2 V_klj``, ``V_klj = p_j^T z_kl``;
    ``d^2 sigma_kl / d e_j d e_j' = 2 delta_jj' - 2 p_j^T M_kl p_j'`` and
    ``d^2 n_kl / d e_j d e_j' = 2 p_j^T M_kl^2 p_j'``. The last two are summed over
    ``k >= max(j, j')`` before the products with ``p``, so a call costs O(N^2) elementwise
    work and a few matrix products.

    Parameters
    ----------
    c : float
        Isotropic part of the information.
    G0 : (4, 4) array
        Gram matrix of the rates absorbed so far [rad^2/s^2].
    a : (L,) array
        ``I_w^2 r_l`` for the eigenvalues ``r_l`` of ``R^-1`` [(kg m^2)^2 / (N m s)^2].
    basis : (4, 4) array
        Orthonormal ``[V, g]``: the direction ``g`` along which the rates move is the last column.
    b : (N, 4) array
        Rates [rad/s] whose components off ``g`` are kept.
    """

    def __init__(self, c: float, G0: np.ndarray, a: np.ndarray, basis: np.ndarray, b: np.ndarray):
        if G0.shape != (4, 4) or basis.shape != (4, 4) or b.ndim != 2 or b.shape[1] != 4:
            raise ValueError(f"TraceAlongLine is for four wheels: got G0 {G0.shape}, basis {basis.shape}, b {b.shape}")
        N, L = b.shape[0], a.size
        t = c / a
        self._w = 1.0 / a  # trace (c I + a G)^-1 = trace (t I + G)^-1 / a
        self._w2 = 2.0 / a
        p = (b @ basis)[:, :3]
        self._p, self._pT = p, p.T.copy()
        G0q = basis.T @ (G0 @ basis)
        self._tri, lower, self._mask, self._upper, self._diag, blocks, ones = _line_constants(N, L)
        Gamma = lower @ (p[:, :, None] * p[:, None, :]).reshape(N, 9) + G0q[:3, :3].ravel()
        M, trace_M = _inverse_shifted_3x3(Gamma, t)
        # (N, 2L, 10): [M_kl, M_kl^2] flat, then 1 on the M rows, which sums their weights
        self._MM1 = ones.copy()
        self._MM1[:, :L, :9] = M
        self._MM1[:, L:, :9] = (M.reshape(N, L, 3, 3) @ M.reshape(N, L, 3, 3)).reshape(N, L, 9)
        # [y; z]_k = [M; M^2]_k beta_k for all k at once: one block-diagonal product (M symmetric)
        self._block = np.zeros(9 * L * N * N * 2)
        self._block[blocks] = self._MM1[:, :, :9].reshape(N, 6 * L, 3).transpose(0, 2, 1)
        self._block = self._block.reshape(3 * N, 6 * L * N)
        self._beta_sums = (self._tri[:, :, None] * p[:, None, :]).reshape(N, 3 * N)  # [j <= k] p_j
        self._beta0 = G0q[3, :3]
        self._sigma0 = t + G0q[3, 3]
        self._trace_fixed = float(trace_M.sum(axis=0) @ self._w)

    def _schur(self, e: np.ndarray):
        """``[y; z]`` (B, N, 2L, 3), ``1/sigma`` and ``n/sigma`` (B, N, L) and the total (B,)."""
        B, N = e.shape
        beta = (e @ self._beta_sums).reshape(B, N, 3) + self._beta0
        yz = (beta.reshape(B, -1) @ self._block).reshape(B, N, -1, 3)
        bMb = np.einsum("bkri,bki->bkr", yz, beta)  # beta^T [M; M^2] beta
        L = self._w.size
        q = 1.0 / (((e * e) @ self._tri)[:, :, None] + self._sigma0 - bMb[:, :, :L])
        kappa = (1.0 + bMb[:, :, L:]) * q
        return yz, q, kappa, self._trace_fixed + (kappa @ self._w).sum(axis=1)

    def value(self, e: np.ndarray) -> np.ndarray:
        """``sum_k trace P_k`` (B,) for each row of ``e`` (B, N) [rad/s]."""
        return self._schur(e)[3]

    def value_grad_hess(self, e: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``sum_k trace P_k`` (B,), its gradient (B, N) and Hessian (B, N, N) w.r.t. ``e`` (B, N)."""
        B, N = e.shape
        yz, q, kappa, total = self._schur(e)
        L = q.shape[2]
        # phi = sum_l w_l n_l / sigma_l, d phi = sum_l w q (d n - kappa d sigma) = 2 sum_l wq (kappa U + V),
        # d^2 phi (outer part) = sum_l 4 w q^2 (2 kappa U U^T + U V^T + V U^T) = X + X^T with
        # X = sum_l 4 w q^2 U (V + kappa U)^T.
        c1 = self._w2 * q
        UV = (yz.reshape(B, -1, 3) @ self._pT).reshape(B, N, 2, L, N)  # p_j^T [y; z]_kl
        UV[:, :, 0] -= e[:, None, None, :]
        UV *= self._mask
        U = UV[:, :, 0].reshape(B, -1, N)
        Vk = (UV[:, :, 1] + kappa[..., None] * UV[:, :, 0]).reshape(B, -1, N)
        grad = (c1.reshape(B, 1, -1) @ Vk)[:, 0]
        X = np.swapaxes(U, 1, 2) @ ((2.0 * q * c1).reshape(B, -1, 1) * Vk)
        hess = X + np.swapaxes(X, 1, 2)
        # p_j^T S_max(j,j') p_j', S_q = sum_{k>=q} sum_l (2 w kappa q M + 2 w q M^2); the tenth
        # column sums 2 w kappa q for the 2 delta_jj' of d^2 sigma / d e_j^2
        S = (np.concatenate([c1 * kappa, c1], axis=2)[:, :, None, :] @ self._MM1)[:, ::-1, 0].cumsum(axis=1)[:, ::-1]
        A = (S[..., :9].reshape(B, N, 3, 3) @ self._p[:, :, None])[..., 0] @ self._pT  # (B, N_j', N_j)
        hess += np.where(self._upper, np.swapaxes(A, 1, 2), A)
        hess.reshape(B, -1)[:, self._diag] -= S[..., 9]
        return total, grad, hess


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
