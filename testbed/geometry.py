"""Wheel-array geometry, the null-space projector and attitude helpers.

Conventions
-----------
* ``G_B`` is a (3, n) array whose columns are the wheel spin axes in the bus frame B.
* ``theta`` is the paper's parameter vector ``[a_1; a_2; ...; a_n]`` (3n,), so
  ``theta == G_B.T.ravel()``.
* Configurations and files hold axes as rows, ``((a_1x, a_1y, a_1z), ...)`` (n, 3).
  These three layouts convert only through the functions below.
* Quaternions are scalar-first ``(w, x, y, z)`` as in MuJoCo. ``q_BN`` rotates bus-frame
  vectors into the inertial frame N: ``v_N = C(q_BN) @ v_B``.
"""

from __future__ import annotations

import numpy as np

AXIS_MIN_NORM = 1e-9  # an axis shorter than this has no direction
SPAN_MIN_SINGULAR = 1e-6  # smallest singular value of G_B for the axes to span R^3
INERTIA_TRIANGLE_TOL = 1e-12  # relative slack on A + B >= C


def theta_from_axes(G_B: np.ndarray) -> np.ndarray:
    """Stack the columns of ``G_B`` (3, n) into ``theta`` (3n,)."""
    return np.asarray(G_B, dtype=float).T.reshape(-1).copy()


def axes_from_theta(theta: np.ndarray) -> np.ndarray:
    """Inverse of :func:`theta_from_axes`: ``theta`` (3n,) -> ``G_B`` (3, n)."""
    theta = np.asarray(theta, dtype=float)
    return theta.reshape(-1, 3).T.copy()


def axes_from_rows(rows) -> np.ndarray:
    """Axes given as rows (n, 3) -> ``G_B`` (3, n), a transposed view of a new array."""
    return np.array(rows, dtype=float).T


def rows_from_axes(G_B: np.ndarray) -> tuple:
    """``G_B`` (3, n) -> rows (n, 3) as nested tuples of floats, the configuration layout."""
    return tuple(tuple(float(x) for x in a) for a in np.asarray(G_B, dtype=float).T)


def unit_axes(G_B: np.ndarray) -> np.ndarray:
    """Normalise the columns of ``G_B``; refuse a zero-length or non-finite axis."""
    G_B = np.asarray(G_B, dtype=float)
    if G_B.ndim != 2 or G_B.shape[0] != 3:
        raise ValueError(f"wheel axes must be a (3, n) array of column vectors, got shape {G_B.shape}")
    if not np.all(np.isfinite(G_B)):
        raise ValueError("wheel axes contain NaN or inf")
    norms = np.linalg.norm(G_B, axis=0)
    short = np.flatnonzero(norms < AXIS_MIN_NORM)
    if short.size:
        raise ValueError(f"wheel axis {int(short[0]) + 1} has zero length; give every wheel a direction")
    return G_B / norms


def check_wheel_set(G_B: np.ndarray) -> None:
    """Refuse a wheel set that cannot control three axes with redundancy.

    Needs at least 4 wheels (the null space must be non-empty) whose axes span R^3.
    """
    G_B = np.asarray(G_B, dtype=float)
    n = G_B.shape[1]
    if n < 4:
        raise ValueError(f"{n} wheels given; null motion needs at least 4")
    s = np.linalg.svd(unit_axes(G_B), compute_uv=False)
    if s[2] < SPAN_MIN_SINGULAR:
        raise ValueError(
            "wheel axes do not span R^3 (coplanar or parallel: smallest singular value "
            f"{s[2]:.3g} < {SPAN_MIN_SINGULAR}); tilt at least one axis out of the plane"
        )


def nullspace_projector(G_B: np.ndarray, inertia_scale: float | np.ndarray = 1.0) -> np.ndarray:
    """Gamma = I_n - J_a^+ J_a, the projector onto the null space of J_a = G_B diag(I_w) (eq. 5).

    A common wheel inertia cancels, so the projector then depends on the axes only. With
    per-wheel inertias ``I_w = I_ref s`` pass their ratios ``inertia_scale = s`` (n,) (see
    ``estimators.regressor.spin_inertia_scale``): the null motions are those with
    ``sum_i I_wi a_i nu_dot_i = 0``. Returns an (n, n) symmetric idempotent matrix.
    """
    G_B = np.asarray(G_B, dtype=float)
    n = G_B.shape[1]
    A = G_B if np.ndim(inertia_scale) == 0 else G_B * np.asarray(inertia_scale, dtype=float)
    return np.eye(n) - np.linalg.pinv(A) @ A


def principal_moments(J: np.ndarray) -> np.ndarray:
    """Eigenvalues of a symmetric inertia matrix, ascending."""
    return np.linalg.eigvalsh(0.5 * (J + J.T))


def inertia_problem(J: np.ndarray) -> str | None:
    """Why ``J`` (3, 3) is not a symmetric positive-definite inertia, or None."""
    J = np.asarray(J, dtype=float)
    if J.shape != (3, 3) or not np.all(np.isfinite(J)):
        return f"inertia must be a finite 3x3 matrix, got shape {J.shape}"
    if not np.allclose(J, J.T, rtol=0, atol=1e-12 * max(1.0, np.abs(J).max())):
        return "inertia matrix is not symmetric"
    a, b, c = principal_moments(J)
    if a <= 0:
        return f"principal moments {a:.6g}, {b:.6g}, {c:.6g} are not all positive"
    return None


def triangle_problem(J: np.ndarray) -> str | None:
    """Why the principal moments of ``J`` violate A + B >= C (no rigid body), or None."""
    a, b, c = principal_moments(np.asarray(J, dtype=float))
    if a + b < c * (1 - INERTIA_TRIANGLE_TOL):
        return f"principal moments {a:.6g} + {b:.6g} < {c:.6g} violate the triangle inequality A + B >= C"
    return None


def skew(v: np.ndarray) -> np.ndarray:
    """Cross-product matrix: ``skew(a) @ b == cross(a, b)``."""
    x, y, z = v
    return np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])


def quat_mul(p: np.ndarray, q: np.ndarray) -> np.ndarray:
    """Hamilton product of wxyz quaternions."""
    pw, px, py, pz = p
    qw, qx, qy, qz = q
    return np.array([
        pw * qw - px * qx - py * qy - pz * qz,
        pw * qx + px * qw + py * qz - pz * qy,
        pw * qy - px * qz + py * qw + pz * qx,
        pw * qz + px * qy - py * qx + pz * qw,
    ])


def quat_to_dcm(q: np.ndarray) -> np.ndarray:
    """Rotation matrix C with ``v_N = C @ v_B`` for ``q = q_BN`` (wxyz, unit)."""
    w, x, y, z = q
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
    ])


def quat_angle(q1: np.ndarray, q2: np.ndarray) -> float:
    """Angle [rad] of the rotation that takes attitude ``q1`` to ``q2`` (wxyz).

    Uses atan2 of the vector and scalar parts of ``conj(q1) q2``, which keeps full
    precision for tiny angles (an arccos of the dot product cannot resolve below ~1e-8).
    """
    q1 = np.asarray(q1, dtype=float) / np.linalg.norm(q1)
    q2 = np.asarray(q2, dtype=float) / np.linalg.norm(q2)
    dq = quat_mul(q1 * np.array([1.0, -1.0, -1.0, -1.0]), q2)
    return 2.0 * float(np.arctan2(np.linalg.norm(dq[1:]), abs(dq[0])))


def axis_angles_deg(G_hat_B: np.ndarray, G_B: np.ndarray) -> np.ndarray:
    """Angle [deg] between each estimated axis and the true one: columns of (..., 3, n) arrays
    (stacks broadcast, e.g. a series of estimates against one truth), result (..., n)."""
    a = G_hat_B / np.linalg.norm(G_hat_B, axis=-2, keepdims=True)
    b = G_B / np.linalg.norm(G_B, axis=-2, keepdims=True)
    cross = np.linalg.norm(np.cross(np.swapaxes(a, -1, -2), np.swapaxes(b, -1, -2)), axis=-1)
    dot = np.sum(a * b, axis=-2)
    return np.degrees(np.arctan2(cross, dot))
