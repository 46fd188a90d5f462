import numpy as np
import pytest
from scipy.optimize import minimize

from estimators.unit_axes import _tangent_bases, normalised_axes, project_unit_axes


def anisotropic_problem(seed):
    """An estimate with axis norms 0.2..1.5 and a covariance with eigenvalues 1e-5..1 in random directions."""
    rng = np.random.default_rng(seed)
    A = rng.normal(size=(4, 3))
    A /= np.linalg.norm(A, axis=1)[:, None]
    theta_hat = (A * rng.uniform(0.2, 1.5, (4, 1))).ravel() + 0.1 * rng.normal(size=12)
    Q = np.linalg.qr(rng.normal(size=(12, 12)))[0]
    P = (Q * np.logspace(-5, 0, 12)) @ Q.T
    return theta_hat, 0.5 * (P + P.T)


def test_tangent_bases_are_orthonormal_and_normal_to_each_axis():
    """Every sign of the third component, the poles included (where a reflection built on the
    wrong side would cancel)."""
    A = np.random.default_rng(3).normal(size=(50, 3))
    A[:4] = [[0.0, 0.0, 1.0], [0.0, 0.0, -1.0], [1.0, 0.0, 0.0], [0.0, -1.0, 1e-300]]
    A /= np.linalg.norm(A, axis=1)[:, None]
    T = _tangent_bases(A)
    assert np.abs(np.einsum("nri,nrj->nij", T, T) - np.eye(2)).max() < 1e-15
    assert np.abs(np.einsum("nr,nri->ni", A, T)).max() < 1e-15


def test_normalised_axes_keep_directions():
    theta = np.array([3.0, 0, 0, 0, 0.5, 0.5, 0, 0, -2, 1, 1, 1])
    A = normalised_axes(theta).reshape(4, 3)
    np.testing.assert_allclose(np.linalg.norm(A, axis=1), 1.0)
    np.testing.assert_allclose(np.sum(A * theta.reshape(4, 3), axis=1), np.linalg.norm(theta.reshape(4, 3), axis=1))
    with pytest.raises(ValueError, match="zero length"):
        normalised_axes(np.zeros(12))


def test_isotropic_covariance_projects_onto_the_normalised_axes():
    theta_hat, _ = anisotropic_problem(0)
    np.testing.assert_allclose(project_unit_axes(theta_hat, 0.1 * np.eye(12)), normalised_axes(theta_hat), atol=1e-10)


@pytest.mark.parametrize("seed", [1, 6, 9])  # 6: a single Newton start ends in a local minimum
def test_projection_is_the_global_minimum_found_by_multistart_slsqp(seed):
    theta_hat, P = anisotropic_problem(seed)
    W = np.linalg.inv(P)
    cost = lambda th: (th - theta_hat) @ W @ (th - theta_hat)  # noqa: E731
    cost_grad = lambda th: 2.0 * W @ (th - theta_hat)  # noqa: E731
    theta = project_unit_axes(theta_hat, P)
    A = theta.reshape(4, 3)
    np.testing.assert_allclose(np.linalg.norm(A, axis=1), 1.0, atol=1e-12)
    # First-order optimality: each block of the gradient is parallel to its axis.
    grad = (W @ (theta - theta_hat)).reshape(4, 3)
    tangential = grad - np.sum(grad * A, axis=1)[:, None] * A
    assert np.abs(tangential).max() < 1e-7 * np.abs(grad).max()
    # Independent reference: SLSQP from 30 starts (the normalised estimate and random unit axes).
    rng = np.random.default_rng(100 + seed)
    blocks = [slice(3 * i, 3 * i + 3) for i in range(4)]
    constraints = [{"type": "eq", "fun": lambda x, b=b: x[b] @ x[b] - 1.0,
                    "jac": lambda x, b=b: np.r_[np.zeros(b.start), 2.0 * x[b], np.zeros(12 - b.stop)]} for b in blocks]
    starts = [normalised_axes(theta_hat)] + [normalised_axes(rng.normal(size=12)) for _ in range(29)]
    ref = min((minimize(cost, x0, jac=cost_grad, method="SLSQP", constraints=constraints,
                        options={"ftol": 1e-15, "maxiter": 2000}) for x0 in starts),
              key=lambda r: r.fun if r.success else np.inf)
    assert cost(theta) <= ref.fun * (1 + 1e-7)
    assert cost(theta) <= cost(normalised_axes(theta_hat))
