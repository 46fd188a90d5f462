from functools import partial

import numpy as np
import pytest

from estimators.covariance import (
    CRITERIA,
    KronInformation,
    as_criterion,
    joseph_step,
    predict_covariance_joseph,
    criterion_horizon_fn,
    criterion_horizon_generic,
    criterion_horizon_kron,
    criterion_value,
)
from estimators.measurement import measurement_covariance
from estimators.regressor import regressor

I_W = 1e-3
R = measurement_covariance(np.diag([10.0, 20.0, 60.0]), 5e-4, 2.0, I_W)
R_INV = np.linalg.inv(R)
P0 = np.eye(12) / 3
KRON = KronInformation(R, I_W)


def learned_covariance(seed, n_past=20):
    """P after n_past RLS updates from the paper's P0: P^-1 = 3 I + I_w^2 G0 kron R^-1."""
    past = np.random.default_rng(seed).normal(0.0, 30.0, (n_past, 4))
    return predict_covariance_joseph(P0, past, R, I_W)[-1], past.T @ past


def horizon(seed, N=10):
    return np.random.default_rng(seed + 100).normal(0.0, 40.0, (N, 4))


def central_difference(fn, nus):
    """d (sum of fn(nus)[0]) / d nus by central differences, step 1e-3 of the largest rate."""
    h = 1e-3 * np.abs(nus).max()
    fd = np.zeros_like(nus)
    for idx in np.ndindex(*nus.shape):
        e = np.zeros_like(nus)
        e[idx] = h
        fd[idx] = (fn(nus + e)[0].sum() - fn(nus - e)[0].sum()) / (2 * h)
    return fd


def rel(a, b):
    return np.linalg.norm(a - b) / np.linalg.norm(b)


def test_joseph_step_equals_information_update():
    P, _ = learned_covariance(0)
    Y1 = regressor(horizon(0)[0], I_W)
    P_info = np.linalg.inv(np.linalg.inv(P) + Y1.T @ R_INV @ Y1)
    assert rel(joseph_step(P, Y1, R), P_info) < 1e-9


def test_joseph_recursion_equals_information_form_at_every_step():
    P, G0 = learned_covariance(1)
    nus = horizon(1)
    P_k = predict_covariance_joseph(P, nus, R, I_W)
    G = G0.copy()
    for k, nu in enumerate(nus):
        G += np.outer(nu, nu)
        assert rel(P_k[k], np.linalg.inv(3.0 * np.eye(12) + I_W**2 * np.kron(G, R_INV))) < 1e-9
    traces, _ = criterion_horizon_generic(np.linalg.inv(P), nus, R_INV, I_W)
    np.testing.assert_allclose(traces, np.trace(P_k, axis1=1, axis2=2), rtol=1e-9)


def test_kron_fit_recovers_structure_and_fast_path_equals_generic():
    P, G0 = learned_covariance(2)
    c, G_fit = KRON.fit(P)
    assert c == pytest.approx(3.0, rel=1e-9)
    np.testing.assert_allclose(G_fit, G0, rtol=1e-8, atol=1e-8 * np.abs(G0).max())
    nus = horizon(2)
    t_kron, g_kron = criterion_horizon_kron(c, G_fit, nus, KRON.R_inv_eigvals, I_W)
    t_gen, g_gen = criterion_horizon_generic(np.linalg.inv(P), nus, R_INV, I_W)
    np.testing.assert_allclose(t_kron, t_gen, rtol=1e-9)
    assert rel(g_kron, g_gen) < 1e-9


def test_kron_fit_equals_least_squares_over_the_basis():
    """The closed form is the linear least-squares fit of Lambda over {I, E_ab kron I_w^2 R^-1}."""
    A = np.random.default_rng(5).normal(size=(12, 12))
    Lambda = 3.0 * np.eye(12) + I_W**2 * np.kron(learned_covariance(5)[1], R_INV) + 1e-3 * (A + A.T)
    a, b = np.triu_indices(4)
    E = np.zeros((a.size, 4, 4))
    E[np.arange(a.size), a, b] = E[np.arange(a.size), b, a] = 1.0
    basis = np.concatenate([np.eye(12)[None], I_W**2 * np.einsum("qab,ij->qaibj", E, R_INV).reshape(-1, 12, 12)])
    coef = np.linalg.lstsq(basis.reshape(basis.shape[0], -1).T, Lambda.ravel(), rcond=None)[0]
    c, G = KronInformation(R, I_W, rtol=1e9).fit(np.linalg.inv(Lambda))
    assert c == pytest.approx(coef[0], rel=1e-8)
    np.testing.assert_allclose(G[a, b], coef[1:], rtol=1e-8, atol=1e-8 * np.abs(coef[1:]).max())


def test_kron_fit_refuses_what_it_cannot_represent():
    P, _ = learned_covariance(3)
    A = np.random.default_rng(3).normal(size=(12, 12))
    assert KRON.fit(P + 1e-3 * A @ A.T) is None  # no Kronecker structure
    assert KRON.fit(-P) is None  # not positive definite
    P_nan = P.copy()
    P_nan[0, 5] = P_nan[5, 0] = np.nan
    assert KRON.fit(P_nan) is None


def test_dispatch_picks_fast_path_only_for_kronecker_information():
    P, _ = learned_covariance(3)
    assert criterion_horizon_fn(P, KRON).func is criterion_horizon_kron
    A = np.random.default_rng(3).normal(size=(12, 12))
    P_unstructured = P + 1e-3 * A @ A.T
    fn = criterion_horizon_fn(P_unstructured, KRON)
    assert fn.func is criterion_horizon_generic
    nus = horizon(3)
    np.testing.assert_allclose(
        fn(nus)[0], np.trace(predict_covariance_joseph(P_unstructured, nus, R, I_W), axis1=1, axis2=2), rtol=1e-9
    )


def test_fit_holds_for_a_filter_covariance_after_a_long_run():
    t = np.arange(3000.0)
    nus = np.column_stack([5 * np.sin(0.3 * t), 20 * np.sin(0.05 * t), 100 * np.sin(0.01 * t), 5 * np.cos(0.2 * t)])
    P = P0
    for nu in nus:  # the filter's own recursion, not the information form
        P = joseph_step(P, regressor(nu, I_W), R)
    assert criterion_horizon_fn(P, KRON).func is criterion_horizon_kron


@pytest.mark.parametrize("path", ["kron", "generic"])
def test_trace_gradient_matches_central_differences(path):
    P, G0 = learned_covariance(4)
    fn = (partial(criterion_horizon_kron, 3.0, G0, R_inv_eigvals=np.linalg.eigvalsh(R_INV), I_w=I_W) if path == "kron"
          else partial(criterion_horizon_generic, np.linalg.inv(P), R_inv=R_INV, I_w=I_W))
    nus = horizon(4, N=5)
    _, grad = fn(nus)
    assert rel(grad, central_difference(fn, nus)) < 1e-6


def direct_criterion(P, criterion):
    """phi(P) of a 12 x 12 covariance straight from its definition."""
    return {"trace": np.trace(P), "logdet": np.linalg.slogdet(P)[1], "maxeig": np.linalg.eigvalsh(P)[-1]}[criterion]


@pytest.mark.parametrize("criterion", list(CRITERIA))
def test_criterion_horizon_equals_the_direct_12x12_value_along_the_joseph_recursion(criterion):
    P, G0 = learned_covariance(11)
    nus = horizon(11)
    expected = [direct_criterion(P_k, criterion) for P_k in predict_covariance_joseph(P, nus, R, I_W)]
    c, G_fit = KRON.fit(P)
    kron_values, kron_grad = criterion_horizon_kron(c, G_fit, nus, KRON.R_inv_eigvals, I_W, criterion)
    generic_values, generic_grad = criterion_horizon_generic(np.linalg.inv(P), nus, R_INV, I_W, criterion)
    np.testing.assert_allclose(kron_values, expected, rtol=1e-9)
    np.testing.assert_allclose(generic_values, expected, rtol=1e-9)
    assert rel(kron_grad, generic_grad) < 1e-8
    assert criterion_value(P, criterion) == pytest.approx(direct_criterion(P, criterion), rel=1e-12)
    fn = criterion_horizon_fn(P, KRON, criterion)
    assert fn.func is criterion_horizon_kron
    np.testing.assert_array_equal(fn(nus)[0], kron_values)


@pytest.mark.parametrize("criterion", ["logdet", "maxeig"])
@pytest.mark.parametrize("path", ["kron", "generic"])
def test_new_criteria_gradients_match_central_differences(path, criterion):
    P, G0 = learned_covariance(12)
    fn = (partial(criterion_horizon_kron, 3.0, G0, R_inv_eigvals=KRON.R_inv_eigvals, I_w=I_W, criterion=criterion)
          if path == "kron" else
          partial(criterion_horizon_generic, np.linalg.inv(P), R_inv=R_INV, I_w=I_W, criterion=criterion))
    nus = horizon(12, N=5)
    _, grad = fn(nus)
    assert rel(grad, central_difference(fn, nus)) < 1e-6


def test_maxeig_gradient_is_a_subgradient_where_two_eigenvalues_cross():
    """At k = 1 the two smallest eigenvalues of G_1 = diag(2500, 2500, 1e4, 1e4) are equal: the
    value is continuous, its one-sided derivatives in nu_1 differ, and the gradient (that of a
    unit eigenvector of the tied pair, as eigh returns it) lies between them."""
    nus = np.array([[50.0, 0.0, 0.0, 0.0], [0.0, 50.0, 0.0, 0.0]])
    G0 = np.diag([0.0, 2500.0, 1e4, 1e4])
    fn = partial(criterion_horizon_kron, 3.0, G0, R_inv_eigvals=KRON.R_inv_eigvals, I_w=I_W, criterion="maxeig")
    value, grad = fn(nus)[0].sum(), fn(nus)[1]
    h = 1e-6
    step = np.zeros_like(nus)
    step[0, 0] = h
    right, left = (fn(nus + step)[0].sum() - value) / h, (value - fn(nus - step)[0].sum()) / h
    assert abs(right - left) > 0.1 * abs(left)  # a kink indeed
    tol = 1e-4 * max(abs(right), abs(left))
    assert min(right, left) - tol <= grad[0, 0] <= max(right, left) + tol


def test_bad_criterion_is_refused():
    P, _ = learned_covariance(13)
    with pytest.raises(ValueError, match="criterion must be one of trace, logdet, maxeig"):
        as_criterion("det")
    with pytest.raises(ValueError, match="criterion"):
        criterion_horizon_fn(P, KRON, "a-optimal")


def test_bad_horizon_is_refused():
    with pytest.raises(ValueError, match="nus"):
        predict_covariance_joseph(P0, np.ones((3, 5)), R, I_W)
    with pytest.raises(ValueError, match="P must"):
        criterion_horizon_fn(-P0, KRON)
