import numpy as np
import pytest

from estimators.identifiability import (cumulative_gram, excitation_threshold, excited_directions, information_eigen,
                                        information_matrix, noise_floor, noise_spread, weakest_information, wheel_gram)
from estimators.measurement import measurement_covariance
from estimators.rls import RecursiveLeastSquares

I_W = 1e-3
R_PAPER = measurement_covariance(np.diag([10.0, 20.0, 60.0]), 5e-4, 2.0, I_W)
R_FULL = R_PAPER + 2e-5 * np.array([[1.0, 0.5, 0.2], [0.5, 1.0, 0.3], [0.2, 0.3, 1.0]])  # not diagonal


def direct_eigen(G, R, c):
    """12 x 12 reference: the information matrix formed element by element and eigh."""
    n = G.shape[0]
    R_inv = np.linalg.inv(R)
    L = np.empty((3 * n, 3 * n))
    for i in range(n):
        for j in range(n):
            L[3 * i:3 * i + 3, 3 * j:3 * j + 3] = (c if i == j else 0.0) * np.eye(3) + I_W**2 * G[i, j] * R_inv
    return L, *np.linalg.eigh(L)


@pytest.mark.parametrize("rank", [4, 2])
def test_kronecker_eigen_structure_matches_a_direct_12x12_decomposition(rank):
    rng = np.random.default_rng(rank)
    nus = rng.normal(0.0, 30.0, (50, rank)) @ rng.normal(size=(rank, 4))  # rates in a rank-r subspace
    G = wheel_gram(nus)
    L, w, V = direct_eigen(G, R_FULL, 3.0)
    eig = information_eigen(G, R_FULL, I_W, 3.0)
    np.testing.assert_allclose(information_matrix(G, R_FULL, I_W, 3.0), L, rtol=1e-12, atol=0)
    np.testing.assert_allclose(eig.values, w, rtol=1e-9, atol=1e-9)
    X = eig.vectors
    np.testing.assert_allclose(X.T @ X, np.eye(12), atol=1e-12)
    np.testing.assert_allclose(L @ X, X * eig.values, rtol=0, atol=1e-8 * w.max())
    # Simple eigenvalues: the same eigenvector up to sign.
    simple = np.flatnonzero(np.min(np.abs(w[:, None] - w[None, :]) + np.eye(12) * 1e300, axis=1) > 1e-6 * w.max())
    assert simple.size >= (12 if rank == 4 else 6)
    np.testing.assert_allclose(np.abs(np.sum(X[:, simple] * V[:, simple], axis=0)), 1.0, atol=1e-8)
    if rank == 2:  # the two directions the rates never visit keep the prior: six eigenvalues c
        np.testing.assert_allclose(eig.values[:6], 3.0, rtol=1e-9)
        assert np.all(eig.gram_values[:2] < 1e-9 * eig.gram_values[-1])


def test_information_is_the_inverse_of_the_rls_covariance():
    rng = np.random.default_rng(3)
    nus = rng.normal(0.0, 40.0, (30, 4))
    rls = RecursiveLeastSquares(np.zeros(12), np.eye(12) / 3, R_FULL, I_W)
    for nu in nus:
        rls.update(nu, rng.normal(0.0, 1e-2, 3))
    np.testing.assert_allclose(information_matrix(wheel_gram(nus), R_FULL, I_W, 3.0), np.linalg.inv(rls.P_),
                               rtol=1e-7, atol=1e-6)


def test_weakest_information_over_time_is_the_smallest_eigenvalue_per_direction():
    rng = np.random.default_rng(4)
    nus = rng.normal(0.0, 20.0, (25, 4))
    Gs = cumulative_gram(nus)
    np.testing.assert_allclose(Gs[-1], nus.T @ nus, rtol=1e-12)
    np.testing.assert_allclose(Gs[9], nus[:10].T @ nus[:10], rtol=1e-12)
    low = weakest_information(Gs, R_PAPER, I_W, 3.0)
    assert low.shape == (25, 4)
    for k in (0, 12, 24):
        assert np.isclose(low[k, 0], direct_eigen(Gs[k], R_PAPER, 3.0)[1][0], rtol=1e-9)
    assert np.all(np.diff(low, axis=0) >= -1e-9)  # information only grows


def test_noise_floor_and_spread_of_pure_noise_rates():
    rng = np.random.default_rng(5)
    k, sigma = 400, 2.0
    diag = np.array([np.diag(wheel_gram(sigma * rng.standard_normal((k, 4)))) for _ in range(500)]).ravel()
    assert abs(diag.mean() - noise_floor(k, sigma)) < 4 * noise_spread(k, sigma) / np.sqrt(diag.size)
    assert abs(diag.std() / noise_spread(k, sigma) - 1.0) < 0.05
    assert excitation_threshold(k, sigma) == pytest.approx(3 * noise_spread(k, sigma))
    np.testing.assert_array_equal(excited_directions([100.0, 400.0, 1e6], k, sigma), [False, True, True])
    # Noise-free rates: everything but round-off (1e-12 of the largest) is excitation.
    np.testing.assert_array_equal(excited_directions([-1e-20, 1e-7, 1e-3, 1e6], k, 0.0), [False, False, True, True])


@pytest.mark.parametrize("G", [np.ones((3, 4)), np.full((4, 4), np.nan), np.zeros((0, 0))])
def test_refuses_a_bad_gram(G):
    with pytest.raises(ValueError, match="Gram"):
        information_eigen(G, R_PAPER, I_W, 3.0)
