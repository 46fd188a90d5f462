import warnings

import numpy as np
import pytest

from estimators.regressor import all_finite, as_covariance, momentum_from_theta, regressor, require_positive

I_W = 1e-3  # the paper's wheel spin inertia [kg m^2]


@pytest.mark.parametrize("n", [1, 4, 6])
def test_regressor_is_block_row_of_scaled_identities(n):
    nu = np.random.default_rng(n).normal(0.0, 50.0, n)
    Y1 = regressor(nu, I_W)
    assert Y1.shape == (3, 3 * n)
    for i in range(n):
        np.testing.assert_array_equal(Y1[:, 3 * i:3 * i + 3], I_W * nu[i] * np.eye(3))


def test_regressor_products_have_the_kronecker_structure():
    nu = np.random.default_rng(0).normal(0.0, 50.0, 4)
    Y1 = regressor(nu, I_W)
    np.testing.assert_allclose(Y1 @ Y1.T, I_W**2 * (nu @ nu) * np.eye(3), rtol=1e-14)
    np.testing.assert_allclose(Y1.T @ Y1, I_W**2 * np.kron(np.outer(nu, nu), np.eye(3)), rtol=1e-14, atol=0)


def test_momentum_is_sum_of_wheel_momenta_along_axes():
    rng = np.random.default_rng(1)
    nu, G_B = rng.normal(0.0, 50.0, 5), rng.normal(size=(3, 5))
    theta = G_B.T.ravel()
    h_B = sum(I_W * nu[i] * G_B[:, i] for i in range(5))
    np.testing.assert_allclose(momentum_from_theta(nu, theta, I_W), h_B, rtol=1e-13)
    np.testing.assert_allclose(regressor(nu, I_W) @ theta, h_B, rtol=1e-13)


@pytest.mark.parametrize(
    "call, match",
    [
        (lambda: regressor(np.ones(4), 0.0), "I_w"),
        (lambda: regressor(np.ones((2, 2)), I_W), "nu"),
        (lambda: regressor([1.0, np.nan], I_W), "nu"),
        (lambda: momentum_from_theta(np.ones(4), np.ones(9), I_W), "theta"),
        (lambda: require_positive("gain", "3"), "gain"),
        (lambda: as_covariance(np.diag([1.0, -1.0, 1.0]), 3, "R"), "positive definite"),
        (lambda: as_covariance(np.triu(np.ones((3, 3))), 3, "R"), "symmetric"),
        (lambda: as_covariance(np.eye(2), 3, "R"), r"\(3, 3\)"),
    ],
)
def test_bad_arguments_are_refused_by_name(call, match):
    with pytest.raises(ValueError, match=match):
        call()


def test_all_finite_is_the_entrywise_test_without_warnings():
    """Including the entries whose square overflows, where the fast test cannot decide."""
    cases = [[1.0, 2.0], [1.0, np.nan], [np.inf, -np.inf], [1e308, 1e308], [1e308, np.inf], [1e200, 1.0],
             [-np.inf], np.eye(3), np.full((2, 2), np.nan)]
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        for case in cases:
            x = np.array(case, dtype=float)
            assert all_finite(x) == bool(np.isfinite(x).all()), case
