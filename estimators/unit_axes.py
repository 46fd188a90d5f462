"""Estimates of the wheel axes that respect ``|a_i| = 1``.

The paper's ``theta`` (eq. 4) treats the 3n components as free; the axes are unit vectors.
Two estimates that respect it:

* :func:`normalised_axes` scales each ``a_i`` to unit length. It keeps every direction, so
  the axis errors in degrees are those of the raw estimate.
* :func:`project_unit_axes` is the most likely unit-norm ``theta`` given the estimate and its
  covariance: ``min (theta - theta_hat)^T P^-1 (theta - theta_hat)`` subject to
  ``|a_i| = 1``. Where ``P`` is large along a combination of axes (an unexcited wheel
  direction, see :mod:`estimators.identifiability`) the constraint fixes what the data
  could not, and the directions change.

The projection runs Newton's method on the product of spheres: with tangent bases ``T_i``
(3 x 2, orthonormal, normal to ``a_i``) and ``W = P^-1``, the Riemannian gradient is
``T^T W (theta - theta_hat)`` and the Hessian ``T^T W T - diag(lambda_i I_2)`` with the
Lagrange multipliers ``lambda_i = a_i . [W (theta - theta_hat)]_i``. Steps fall back to
Gauss-Newton (``T^T W T``) where that Hessian is not positive definite, and are halved until
the cost decreases; the update is retracted onto the spheres by normalising each axis.
Starts from every sign pattern of the normalised axes find the global minimum where a
single start finds a local one (checked against multi-start SLSQP in the tests).
"""

from __future__ import annotations

import itertools

import numpy as np

from estimators.regressor import as_covariance, as_theta

PROJECTION_TOL = 1e-12  # [rad]: stop when no axis turns by more than this in a step
PROJECTION_MAX_ITER = 100


def normalised_axes(theta: np.ndarray) -> np.ndarray:
    """Each axis of an estimate scaled to unit length (its direction kept).

    Parameters
    ----------
    theta : (3n,) array
        Stacked axes ``[a_1; ...; a_n]``; none of zero length (ValueError).

    Returns
    -------
    theta_unit : (3n,) array
        ``[a_1 / |a_1|; ...; a_n / |a_n|]``.
    """
    A = as_theta(theta).reshape(-1, 3)
    norms = np.linalg.norm(A, axis=1)
    if np.any(norms == 0):
        raise ValueError(f"axis {int(np.argmin(norms)) + 1} of the estimate has zero length: no direction to keep")
    return (A / norms[:, None]).ravel()


def _tangent_bases(A: np.ndarray) -> np.ndarray:
    """(n, 3, 2): orthonormal bases of the planes normal to the unit rows ``a`` of ``A``: the
    first two columns of the Householder reflection ``I - v v^T / v_3``, ``v = sign(a_3) a + e_3``
    (``|v|^2 = 2 v_3``, no cancellation), which maps ``e_3`` to ``-sign(a_3) a`` (a closed form
    where an SVD per axis costs several times the whole step)."""
    v = A * np.where(A[:, 2:] >= 0.0, 1.0, -1.0)
    v[:, 2] += 1.0
    T = -v[:, :, None] * (v[:, None, :2] / v[:, 2, None, None])
    T[:, 0, 0] += 1.0
    T[:, 1, 1] += 1.0
    return T


def _riemannian_newton(theta: np.ndarray, theta_hat: np.ndarray, W: np.ndarray) -> np.ndarray:
    """Newton's method on the product of spheres from unit axes ``theta`` (module docstring)."""
    n = theta.size // 3

    def cost(th: np.ndarray) -> float:
        d = th - theta_hat
        return float(d @ W @ d)

    for _ in range(PROJECTION_MAX_ITER):
        A = theta.reshape(n, 3)
        T = np.zeros((3 * n, 2 * n))
        for i, T_i in enumerate(_tangent_bases(A)):
            T[3 * i:3 * i + 3, 2 * i:2 * i + 2] = T_i
        grad = W @ (theta - theta_hat)
        lam = np.einsum("ij,ij->i", A, grad.reshape(n, 3))
        H_gn = T.T @ W @ T
        H = H_gn - np.diag(np.repeat(lam, 2))
        rgrad = T.T @ grad
        try:
            np.linalg.cholesky(H)
            step = -np.linalg.solve(H, rgrad)
        except np.linalg.LinAlgError:
            step = -np.linalg.solve(H_gn, rgrad)
        f0 = cost(theta)
        while True:
            trial = normalised_axes(theta + T @ step)
            if cost(trial) <= f0 or np.abs(step).max() < PROJECTION_TOL:
                break
            step = 0.5 * step
        theta = trial
        if np.abs(step).max() < PROJECTION_TOL:
            break
    return theta


def project_unit_axes(theta_hat: np.ndarray, P: np.ndarray) -> np.ndarray:
    """Most likely unit-norm axes: ``argmin (theta - theta_hat)^T P^-1 (theta - theta_hat)``, ``|a_i| = 1``.

    The cost can have several local minima on the spheres when ``P`` is very anisotropic;
    they differ mainly in which side of the sphere an ill-determined axis lands on. Newton is
    therefore started from the normalised estimate with each of the 2^n sign patterns of the
    axes, and the lowest end point is returned.

    Parameters
    ----------
    theta_hat : (3n,) array
        Unconstrained estimate ``[a_1; ...; a_n]``.
    P : (3n, 3n) array
        Its error covariance (symmetric positive definite).

    Returns
    -------
    theta : (3n,) array
        Unit axes.
    """
    theta_hat = as_theta(theta_hat)
    W = np.linalg.inv(as_covariance(P, theta_hat.size, "P"))
    W = 0.5 * (W + W.T)
    A0 = normalised_axes(theta_hat).reshape(-1, 3)
    best, best_cost = None, np.inf
    for signs in itertools.product((1.0, -1.0), repeat=A0.shape[0]):
        theta = _riemannian_newton((A0 * np.array(signs)[:, None]).ravel(), theta_hat, W)
        cost = float((theta - theta_hat) @ W @ (theta - theta_hat))
        if cost < best_cost:
            best, best_cost = theta, cost
    return best
