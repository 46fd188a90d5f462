"""The receding-horizon NME problem (6)-(7) on a line: four wheels, a 1-D null space, trace criterion.

With four wheels the estimated null space is one direction ``g``, the optimal excitation is
``n_k = s_k g`` and only the coordinate ``e_k = g^T nu_k`` of the predicted rates moves
(:class:`LineProblem`). The plan is then ``Nc`` scalars, solved by damped Newton
(:func:`solve_newton`) on an exact gradient and Hessian. Cost, derivatives and the solver are
compiled with numba (``cache=True``: compiled once per machine, then loaded): in NumPy the
same arithmetic was about 110 calls on arrays of a few dozen numbers, 0.3 ms per plan spent
in call overhead.

**Trace criterion along the line** (eq. 9, information form). The rates are
``nu_k = b_k + (e_k - g^T b_k) g``, k = 1..N, with fixed ``b_k``. With
``Lambda_0 = c I + I_w^2 G_0 kron R^-1`` (see :func:`estimators.covariance.criterion_horizon_kron`)
and ``a_l = I_w^2 r_l`` (``r_l`` the eigenvalues of ``R^-1``), ``trace P_k = sum_l
trace (t_l I + G_k)^-1 / a_l``, ``t_l = c / a_l``, ``G_k = G_0 + sum_{j<=k} nu_j nu_j^T``. In the
orthonormal basis ``[V, g]`` the rates have coordinates ``(p_k, e_k)``, ``p_k = V^T b_k``, and
``G_k`` has the blocks ``Gamma_k = V^T G_k V`` (fixed), ``beta_k = V^T G_k g = beta_0 +
sum_{j<=k} e_j p_j`` and ``alpha_k = alpha_0 + sum_{j<=k} e_j^2``. With ``M_kl = (t_l I +
Gamma_k)^-1`` (3 x 3, once per problem) the Schur complement on the fixed block gives

    ``trace (t_l I + G_k)^-1 = trace M_kl + kappa_kl``,  ``kappa_kl = n_kl / sigma_kl``,
    ``sigma_kl = t_l + alpha_k - beta_k^T y_kl``, ``n_kl = 1 + |y_kl|^2``, ``y_kl = M_kl beta_k``.

**Derivatives.** With ``z = M y``, ``q = 1 / sigma``, ``u = z + kappa y``: ``d f / d beta =
2 q u``, ``d f / d alpha = -kappa q`` (``f = n / sigma``), and in the augmented coordinates
``(beta, alpha)`` the second derivative is ``2 q [[M^2 + kappa M, 0], [0, 0]] + 4 q^2 (u~ y~^T +
y~ u~^T)``, ``u~ = (u, -kappa/2)``, ``y~ = (y, -1/2)``. The variables enter through
``d beta_k / d e_j = p_j``, ``d alpha_k / d e_j = 2 e_j`` (j <= k). Summing over ``l`` (weights
``w_l = 1/a_l``) into per-step ``C_k`` (3 x 3), ``v_k`` (3), ``d_k``, ``gb_k`` (3), ``ga_k`` and
over ``k >= m`` by reverse cumulative sums (capitals), for ``m = max(j, j')``:

    ``grad_j = p_j . GB_j - e_j GA_j``,
    ``hess_jj' = p_j^T C_m p_j' - (e_j' p_j + e_j p_j') . V_m + e_j e_j' D_m - delta_jj' GA_j``,

O(N L + N^2) work per evaluation. The tests compare value, gradient and Hessian with the
Joseph recursion, the Kronecker form, the full ``4 Nc`` problem and finite differences.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from estimators.covariance import kron_residual2

MERGE_RTOL = 0.1  # Newton points closer than this (relative, in e - e_nominal) share a basin
DECREMENT_FLOOR = 1e-14  # relative Newton decrement at which the cost changes by round-off only
_ARMIJO = 1e-4  # sufficient decrease of the backtracking line search
_MIN_STEP = 1e-10  # smallest step fraction of the line search
_EPS = float(np.finfo(float).eps)

# What the compiled plan reports (status):
PLANNED = 0  # solved
NOT_A_LINE = 1  # the estimated axes (NaN included) do not have rank 3: no 1-D null space
GUESS_REJECTED = 2  # the guessed Kronecker form of P failed its test
NOT_CONVERGED = 3  # the Newton solve did not meet its decrement test


@njit(cache=True)
def null_line_basis(theta_hat):
    """Orthonormal basis ``[V, g]`` (4, 4) of wheel space from the SVD of the four estimated
    axes ``theta_hat`` (12,), and whether they have rank 3 (numpy.linalg.pinv's cutoff, so
    ``g g^T`` is :func:`testbed.geometry.nullspace_projector`); not for NaN or inf."""
    if not np.all(np.isfinite(theta_hat)):
        return np.eye(4), False
    u, sv, _ = np.linalg.svd(theta_hat.reshape(4, 3))  # G_B^T = u diag(sv) vt: row space first
    return u, sv[2] > 4.0 * _EPS * sv[0]


@njit(cache=True)
def _rates(e0, gD, dT, s):
    """``e`` (B, N) [rad/s] under the excitation ``s`` (B, N): (6) along ``g``."""
    e = np.empty_like(s)
    for b in range(s.shape[0]):
        acc = e0
        for k in range(s.shape[1]):
            acc += dT * (gD - s[b, k])
            e[b, k] = acc
    return e


@njit(cache=True)
def _excitation(e0, gD, dT, e):
    """``s`` (B, N) [rad/s^2] that produces the rates ``e`` (B, N)."""
    s = np.empty_like(e)
    for b in range(e.shape[0]):
        previous = e0
        for k in range(e.shape[1]):
            s[b, k] = gD - (e[b, k] - previous) / dT
            previous = e[b, k]
    return s


@njit(cache=True)
def _setup(c, G0, a, basis, b):
    """``p`` (N, 3), ``M`` and ``M^2`` (N, L, 3, 3), ``beta_0`` (3,), ``t_l + alpha_0`` (L,), ``sum trace M_kl / a_l``."""
    N, L = b.shape[0], a.size
    p = np.zeros((N, 3))
    for k in range(N):
        for i in range(3):
            for r in range(4):
                p[k, i] += b[k, r] * basis[r, i]
    G0q = np.zeros((4, 4))  # basis^T G0 basis
    for i in range(4):
        for j in range(4):
            for r in range(4):
                for s in range(4):
                    G0q[i, j] += basis[r, i] * G0[r, s] * basis[s, j]
    Gam = G0q[:3, :3].copy()
    M = np.empty((N, L, 3, 3))
    M2 = np.empty((N, L, 3, 3))
    F = np.empty((3, 3))
    trace_fixed = 0.0
    for k in range(N):
        for i in range(3):
            for j in range(3):
                Gam[i, j] += p[k, i] * p[k, j]
        for l in range(L):
            F[:, :] = Gam
            for i in range(3):
                F[i, i] += c / a[l]
            # cofactors: F is positive definite with eigenvalues >= t_l, so this is well conditioned
            for i in range(3):
                for j in range(3):
                    i1, i2, j1, j2 = (i + 1) % 3, (i + 2) % 3, (j + 1) % 3, (j + 2) % 3
                    M[k, l, j, i] = F[i1, j1] * F[i2, j2] - F[i1, j2] * F[i2, j1]
            det = F[0, 0] * M[k, l, 0, 0] + F[0, 1] * M[k, l, 1, 0] + F[0, 2] * M[k, l, 2, 0]
            for i in range(3):
                for j in range(3):
                    M[k, l, i, j] /= det
            for i in range(3):
                for j in range(3):
                    M2[k, l, i, j] = M[k, l, i, 0] * M[k, l, 0, j] + M[k, l, i, 1] * M[k, l, 1, j] + M[k, l, i, 2] * M[k, l, 2, j]
            trace_fixed += (M[k, l, 0, 0] + M[k, l, 1, 1] + M[k, l, 2, 2]) / a[l]
    sigma0 = c / a + G0q[3, 3]
    return p, M, M2, G0q[3, :3].copy(), sigma0, trace_fixed


@njit(cache=True)
def _evaluate(p, M, M2, beta0, sigma0, w, const, e0, gD, dT, rho, e, grad, hess, derivatives):
    """Cost (7) at ``e`` (N,); with ``derivatives`` also writes its gradient and Hessian into ``grad`` (N,), ``hess`` (N, N)."""
    N, L = M.shape[0], M.shape[1]
    beta = beta0.copy()
    alpha = 0.0
    J = const
    y, z, u = np.empty(3), np.empty(3), np.empty(3)
    gb, ga = np.zeros((N, 3)), np.zeros(N)
    C, v, d = np.zeros((N, 3, 3)), np.zeros((N, 3)), np.zeros(N)
    for k in range(N):
        for i in range(3):
            beta[i] += e[k] * p[k, i]
        alpha += e[k] * e[k]
        for l in range(L):
            by = 0.0
            yy = 0.0
            for i in range(3):
                y[i] = M[k, l, i, 0] * beta[0] + M[k, l, i, 1] * beta[1] + M[k, l, i, 2] * beta[2]
                by += beta[i] * y[i]
                yy += y[i] * y[i]
            q = 1.0 / (sigma0[l] + alpha - by)
            kappa = (1.0 + yy) * q
            J += w[l] * kappa
            if not derivatives:
                continue
            c2 = 2.0 * w[l] * q
            c4 = 2.0 * c2 * q
            for i in range(3):
                z[i] = M2[k, l, i, 0] * beta[0] + M2[k, l, i, 1] * beta[1] + M2[k, l, i, 2] * beta[2]
                u[i] = z[i] + kappa * y[i]
                gb[k, i] += c2 * u[i]
                v[k, i] += c4 * (u[i] + kappa * y[i])
            ga[k] += c2 * kappa
            d[k] += 2.0 * c4 * kappa
            for i in range(3):
                for j in range(3):
                    C[k, i, j] += c2 * (M2[k, l, i, j] + kappa * M[k, l, i, j]) + c4 * (u[i] * y[j] + y[i] * u[j])
    # rho |s|^2 with s_k = gD - (e_k - e_{k-1}) / dT, e_{-1} = e0
    s = np.empty(N)
    previous = e0
    for k in range(N):
        s[k] = gD - (e[k] - previous) / dT
        previous = e[k]
        J += rho * s[k] * s[k]
    if not derivatives:
        return J
    for k in range(N - 2, -1, -1):
        gb[k] += gb[k + 1]
        ga[k] += ga[k + 1]
        C[k] += C[k + 1]
        v[k] += v[k + 1]
        d[k] += d[k + 1]
    pen = 2.0 * rho / (dT * dT)
    for j in range(N):
        grad[j] = p[j, 0] * gb[j, 0] + p[j, 1] * gb[j, 1] + p[j, 2] * gb[j, 2] - e[j] * ga[j] - 2.0 * rho * s[j] / dT
        if j + 1 < N:
            grad[j] += 2.0 * rho * s[j + 1] / dT
        for jj in range(j, N):  # m = max(j, jj) = jj
            Cp = 0.0
            for i in range(3):
                Cp += p[j, i] * (C[jj, i, 0] * p[jj, 0] + C[jj, i, 1] * p[jj, 1] + C[jj, i, 2] * p[jj, 2])
                Cp -= (e[jj] * p[j, i] + e[j] * p[jj, i]) * v[jj, i]
            hess[j, jj] = Cp + e[j] * e[jj] * d[jj]
            hess[jj, j] = hess[j, jj]
        hess[j, j] += pen * (2.0 if j + 1 < N else 1.0) - ga[j]
        if j + 1 < N:
            hess[j, j + 1] -= pen
            hess[j + 1, j] -= pen
    return J


@njit(cache=True)
def _newton_step(grad, hess, step):
    """Writes the Newton step into ``step``; returns the decrement ``-grad . step`` and whether
    ``hess`` was positive definite. Where it is not, the step uses ``|eigenvalues|`` (floored
    at 1e-8 of the largest), still a descent direction, so the line search can leave a
    saddle or a concave region."""
    N = grad.size
    Lc = np.zeros((N, N))
    pd = True
    for j in range(N):  # Cholesky, hess = Lc Lc^T
        acc = hess[j, j]
        for r in range(j):
            acc -= Lc[j, r] * Lc[j, r]
        if not acc > 0.0:
            pd = False
            break
        Lc[j, j] = np.sqrt(acc)
        for i in range(j + 1, N):
            acc = hess[i, j]
            for r in range(j):
                acc -= Lc[i, r] * Lc[j, r]
            Lc[i, j] = acc / Lc[j, j]
    if pd:
        for i in range(N):  # forward, then back substitution of Lc Lc^T step = -grad
            acc = -grad[i]
            for r in range(i):
                acc -= Lc[i, r] * step[r]
            step[i] = acc / Lc[i, i]
        for i in range(N - 1, -1, -1):
            acc = step[i]
            for r in range(i + 1, N):
                acc -= Lc[r, i] * step[r]
            step[i] = acc / Lc[i, i]
    else:
        lam, Q = np.linalg.eigh(hess)
        absl = np.abs(lam)
        coef = (Q.T @ grad) / np.maximum(absl, 1e-8 * absl.max())
        step[:] = -(Q @ coef)
    dec = 0.0
    for i in range(N):
        dec -= grad[i] * step[i]
    return dec, pd


@njit(cache=True)
def _solve(p, M, M2, beta0, sigma0, w, const, e0, gD, dT, rho, e_nominal, starts, tol, max_iter):
    """:func:`solve_newton` compiled: returns the best point, its cost, Hessian evaluations, converged."""
    B, N = starts.shape
    e = starts.copy()
    grad, hess, step = np.empty((B, N)), np.empty((B, N, N)), np.empty((B, N))
    J, dec, pred = np.empty(B), np.empty(B), np.empty(B)
    pd = np.empty(B, dtype=np.bool_)
    heads = np.empty((B + 1, N))
    keep = np.empty(B, dtype=np.int64)
    best_point, best_dev = np.empty(N), np.empty(N)
    best_pred = np.inf
    have_best = False
    n_active = B
    n_iter = 0
    for it in range(1, max_iter + 1):
        n_iter = it
        finite = True
        for b in range(n_active):
            J[b] = _evaluate(p, M, M2, beta0, sigma0, w, const, e0, gD, dT, rho, e[b], grad[b], hess[b], True)
            finite = finite and np.isfinite(J[b])
        if not finite:
            break
        for b in range(n_active):
            dec[b], pd[b] = _newton_step(grad[b], hess[b], step[b])
            pred[b] = J[b] - 0.5 * dec[b]
        n_heads = 0
        if have_best:
            heads[0] = best_dev
            n_heads = 1
        limit = tol if it == 1 else max(tol * tol, DECREMENT_FLOOR)
        n_keep = 0
        for b in np.argsort(pred[:n_active], kind="mergesort"):  # best predicted cost first
            if pd[b]:
                dev = e[b] + step[b] - e_nominal
                same = False
                for h in range(n_heads):
                    if np.sum((dev - heads[h]) ** 2) <= MERGE_RTOL**2 * np.sum(heads[h] ** 2):
                        same = True
                if same:
                    continue  # heads for a minimum already covered
                heads[n_heads] = dev
                n_heads += 1
                if dec[b] <= limit * J[b]:
                    if not have_best or pred[b] < best_pred:
                        best_pred = pred[b]
                        best_point[:] = e[b] + step[b]
                        best_dev[:] = dev
                        have_best = True
                    continue
            keep[n_keep] = b
            n_keep += 1
        if n_keep == 0:
            break
        survivors = keep[:n_keep]  # in the order visited
        e[:n_keep] = e[survivors]  # fancy indexing copies first
        J[:n_keep] = J[survivors]
        step[:n_keep] = step[survivors]
        dec[:n_keep] = dec[survivors]
        n_active = n_keep
        for b in range(n_active):  # Armijo backtracking by halving
            t = 1.0
            while True:
                trial = e[b] + t * step[b]
                value = _evaluate(p, M, M2, beta0, sigma0, w, const, e0, gD, dT, rho, trial, grad[b], hess[b], False)
                if value <= J[b] - _ARMIJO * t * dec[b] or t < _MIN_STEP:  # NaN counts as no decrease
                    break
                t *= 0.5
            e[b] = trial
    if have_best:
        return best_point, best_pred, n_iter, True
    b_best, J_best = 0, np.nan
    for b in range(n_active):
        value = _evaluate(p, M, M2, beta0, sigma0, w, const, e0, gD, dT, rho, e[b], grad[b], hess[b], False)
        if np.isfinite(value) and not value >= J_best:
            b_best, J_best = b, value
    if not np.isfinite(J_best):
        J_best = _evaluate(p, M, M2, beta0, sigma0, w, const, e0, gD, dT, rho, e[0], grad[0], hess[0], False)
    return e[b_best].copy(), J_best, n_iter, False


class LineProblem:
    """The problem (6)-(7) for four wheels and a 1-D null space ``Gamma = g g^T``, in ``Nc`` scalars.

    The optimum has ``n_k = s_k g`` (the trace terms see ``n_k`` only through ``Gamma n_k``
    and the penalty pulls the rest to zero), so (6) becomes ``nu_{k+1} = nu_k + D dT - s_k g dT``:
    only the coordinate ``e_k = g^T nu_k`` of the predicted rates moves,
    ``e_{k+1} = e_k + (g^T D - s_k) dT`` from ``e_0 = g^T nu_0``, and the other coordinates
    follow the nominal rates ``b_k = nu_0 + k D dT``. The variables are ``e = (e_1 .. e_Nc)``
    [rad/s], so ``s_k = g^T D - (e_{k+1} - e_k) / dT`` [rad/s^2]. Cost (7):
    ``trace P_0 + sum_{k=1..Nc} trace P_k + rho |s|^2`` (the module docstring).

    Candidates are rows: ``e`` and ``s`` are (B, Nc).

    Parameters
    ----------
    c : float
        Isotropic part of the information ``P_0^-1 = c I + I_w^2 G_0 kron R^-1``.
    G0 : (4, 4) array
        Gram matrix of the rates absorbed so far [rad^2/s^2].
    a : (L,) array
        ``I_w^2 r_l`` for the eigenvalues ``r_l`` of ``R^-1``.
    basis : (4, 4) array
        Orthonormal ``[V, g]``: the null direction ``g`` is the last column.
    b : (Nc, 4) array
        Rates [rad/s] whose components off ``g`` are kept (the planner: ``nu_0 + k D dT``).
    e0 : float
        ``g^T nu_0`` [rad/s].
    gD : float
        ``g^T D`` [rad/s^2].
    dT : float
        Step [s].
    rho : float
        Excitation weight.
    trace_P0 : float
        ``trace P_0``.

    Attributes
    ----------
    e_nominal : (Nc,) array
        ``g^T b_k``: the rates without excitation.
    """

    def __init__(self, c: float, G0: np.ndarray, a: np.ndarray, basis: np.ndarray, b: np.ndarray, e0: float,
                 gD: float, dT: float, rho: float, trace_P0: float):
        if G0.shape != (4, 4) or basis.shape != (4, 4) or b.ndim != 2 or b.shape[1] != 4:
            raise ValueError(f"LineProblem is for four wheels: got G0 {G0.shape}, basis {basis.shape}, b {b.shape}")
        p, M, M2, beta0, sigma0, trace_fixed = _setup(c, G0, a, basis, b)
        self._args = (p, M, M2, beta0, sigma0, 1.0 / a, trace_P0 + trace_fixed, e0, gD, dT, rho)
        self.e0, self.gD, self.dT = e0, gD, dT
        self.e_nominal = b @ basis[:, 3]

    def excitation(self, e: np.ndarray) -> np.ndarray:
        """``s`` (B, Nc) [rad/s^2] that produces the rates ``e`` (B, Nc)."""
        return _excitation(self.e0, self.gD, self.dT, np.asarray(e, dtype=float))

    def rates(self, s: np.ndarray) -> np.ndarray:
        """``e`` (B, Nc) [rad/s] under the excitation ``s`` (B, Nc): (6) along ``g``."""
        return _rates(self.e0, self.gD, self.dT, np.asarray(s, dtype=float))

    def value(self, e: np.ndarray) -> np.ndarray:
        """Cost (7) (B,) of each row of ``e``."""
        dummy = np.empty((e.shape[1], e.shape[1]))
        return np.array([_evaluate(*self._args, row, dummy[0], dummy, False) for row in np.asarray(e, dtype=float)])

    def value_grad_hess(self, e: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Cost (7) (B,), gradient (B, Nc) and Hessian (B, Nc, Nc) w.r.t. ``e``."""
        e = np.asarray(e, dtype=float)
        grad, hess = np.empty_like(e), np.empty((*e.shape, e.shape[1]))
        J = np.array([_evaluate(*self._args, row, grad[i], hess[i], True) for i, row in enumerate(e)])
        return J, grad, hess


def solve_newton(problem: LineProblem, e: np.ndarray, tol: float, max_iter: int) -> tuple[np.ndarray, float, int, bool]:
    """Minimise ``problem`` by damped Newton from each row of ``e`` (B, Nc); keep the best.

    A candidate is done when its Hessian is positive definite and its Newton decrement
    ``lambda^2 = grad^T H^-1 grad`` is at most ``tol J`` at the first evaluation, ``tol^2 J``
    (not below :data:`DECREMENT_FLOOR` ``J``, round-off) at later ones: its Newton point is
    taken, with the cost the quadratic model predicts, ``J - lambda^2 / 2``. The first
    evaluation is at the warm start, normally where Newton converges quadratically, so one
    step from ``lambda^2 = tol J`` leaves an error of order ``tol^2 J``; a solve that needed
    more steps (a cold start, a start in a non-convex region) was not there, and goes on to
    the tighter test. Candidates are visited in the order of that prediction; one whose Newton
    point lies within :data:`MERGE_RTOL` of an earlier one's, or of the best point so far
    (measured on ``e - e_nominal``, the part of the rates the excitation moves), heads for a
    minimum already covered and is dropped. The rest take a step with Armijo backtracking
    (halving, sufficient decrease 1e-4, each candidate on its own) and iterate.

    Returns
    -------
    e : (Nc,) array
        The best point found.
    J : float
        Its cost.
    n_iter : int
        Hessian evaluations.
    converged : bool
        Whether that point met the decrement test (False: the best last iterate).
    """
    e_best, J, n_iter, converged = _solve(*problem._args, problem.e_nominal, np.asarray(e, dtype=float), tol, max_iter)
    return e_best, float(J), int(n_iter), bool(converged)


@njit(cache=True)
def plan(theta_hat, P, nu, D, c, G, add_rate, W, a, dT, rho, warm, has_warm, tol, max_iter, rtol2):
    """One receding-horizon plan on the line, compiled: the steps of
    :meth:`testbed.planners.RecedingHorizon.plan` for four wheels in one call.

    The null direction from :func:`null_line_basis`; the Kronecker form ``(c, G)`` of ``P``
    (``G + nu nu^T`` with ``add_rate``: the filter absorbed ``nu`` since ``G`` was fitted)
    tested by :func:`estimators.covariance.kron_residual2` against ``rtol2``; the
    :class:`LineProblem` on ``b_k = nu + k D dT``; :func:`solve_newton` from the warm start
    ``warm`` (N, 4) projected on ``g`` and from its mirror image, or (``has_warm`` False) from
    the solution of a cold solve from zero excitation and its mirror.

    Returns
    -------
    status : int
        :data:`PLANNED`, :data:`NOT_A_LINE`, :data:`GUESS_REJECTED` or :data:`NOT_CONVERGED`.
    s : (N,) array
        Excitation ``n_k = s_k g`` [rad/s^2].
    g : (4,) array
        Null direction.
    G : (4, 4) array
        The Gram matrix of the fit used.
    cost : float
        Cost (7) at the solution (the quadratic model's prediction, see :func:`solve_newton`).
    n_iter : int
        Hessian evaluations.
    """
    N = warm.shape[0]
    s = np.zeros(N)
    basis, is_line = null_line_basis(theta_hat)
    g = basis[:, 3].copy()
    if not is_line:
        return NOT_A_LINE, s, g, G, np.nan, 0
    if add_rate:
        G = G + np.outer(nu, nu)
    if not kron_residual2(P, c, G, W) <= rtol2:
        return GUESS_REJECTED, s, g, G, np.nan, 0
    b = np.empty((N, 4))
    for k in range(N):
        b[k] = nu + ((k + 1) * dT) * D
    e0, gD = np.dot(g, nu), np.dot(g, D)
    p, M, M2, beta0, sigma0, trace_fixed = _setup(c, G, a, basis, b)
    args = (p, M, M2, beta0, sigma0, 1.0 / a, np.trace(P) + trace_fixed, e0, gD, dT, rho)
    e_nominal = b @ g
    n_iter = 0
    if has_warm:
        s = warm @ g
    else:
        e_cold, _, n_iter, _ = _solve(*args, e_nominal, e_nominal.reshape(1, N), tol, max_iter)
        s = _excitation(e0, gD, dT, e_cold.reshape(1, N))[0]
    starts = np.empty((2, N))
    starts[0] = s
    starts[1] = -s
    e_best, cost, iters, converged = _solve(*args, e_nominal, _rates(e0, gD, dT, starts), tol, max_iter)
    if not converged:
        return NOT_CONVERGED, s, g, G, cost, n_iter + iters
    return PLANNED, _excitation(e0, gD, dT, e_best.reshape(1, N))[0], g, G, cost, n_iter + iters
