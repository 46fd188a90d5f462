from functools import partial

import numpy as np
import pytest

from estimators.covariance import (
    joseph_step,
    kron_information,
    predict_covariance_joseph,
    trace_horizon_fn,
    trace_horizon_generic,
    trace_horizon_kron,
)
from estimators.measurement import measurement_covariance
from estimators.regressor import regressor

I_W = 1e-3
R = measurement_covariance(np.diag([10.0, 20.0, 60.0]), 5e-4, 2.0, I_W)
R_INV = np.linalg.inv(R)
P0 = np.eye(12) / 3


def learned_covariance(seed, n_past=20):
    """P after n_past RLS updates from the paper's P0: P^-1 = 3 I + I_w^2 G0 kron R^-1."""
    past = np.random.default_rng(seed).normal(0.0, 30.0, (n_past, 4))
    return predict_covariance_joseph(P0, past, R, I_W)[-1], past.T @ past


def horizon(seed, N=10):
    return np.random.default_rng(seed + 100).normal(0.0, 40.0, (N, 4))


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
    traces, _ = trace_horizon_generic(np.linalg.inv(P), nus, R_INV, I_W)
    np.testing.assert_allclose(traces, np.trace(P_k, axis1=1, axis2=2), rtol=1e-9)


def test_kron_fit_recovers_structure_and_fast_path_equals_generic():
    P, G0 = learned_covariance(2)
    Lambda = np.linalg.inv(P)
    c, G_fit = kron_information(0.5 * (Lambda + Lambda.T), R_INV, I_W)
    assert c == pytest.approx(3.0, rel=1e-9)
    np.testing.assert_allclose(G_fit, G0, rtol=1e-8, atol=1e-8 * np.abs(G0).max())
    nus = horizon(2)
    t_kron, g_kron = trace_horizon_kron(c, G_fit, nus, np.linalg.eigvalsh(R_INV), I_W)
    t_gen, g_gen = trace_horizon_generic(Lambda, nus, R_INV, I_W)
    np.testing.assert_allclose(t_kron, t_gen, rtol=1e-9)
    assert rel(g_kron, g_gen) < 1e-9


def test_dispatch_picks_fast_path_only_for_kronecker_information():
    P, _ = learned_covariance(3)
    assert trace_horizon_fn(P, R, I_W).func is trace_horizon_kron
    A = np.random.default_rng(3).normal(size=(12, 12))
    P_unstructured = P + 1e-3 * A @ A.T
    fn = trace_horizon_fn(P_unstructured, R, I_W)
    assert fn.func is trace_horizon_generic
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
    assert trace_horizon_fn(P, R, I_W).func is trace_horizon_kron


@pytest.mark.parametrize("path", ["kron", "generic"])
def test_trace_gradient_matches_central_differences(path):
    P, G0 = learned_covariance(4)
    fn = (partial(trace_horizon_kron, 3.0, G0, R_inv_eigvals=np.linalg.eigvalsh(R_INV), I_w=I_W) if path == "kron"
          else partial(trace_horizon_generic, np.linalg.inv(P), R_inv=R_INV, I_w=I_W))
    nus = horizon(4, N=5)
    _, grad = fn(nus)
    h = 1e-3 * np.abs(nus).max()
    fd = np.zeros_like(nus)
    for idx in np.ndindex(*nus.shape):
        e = np.zeros_like(nus)
        e[idx] = h
        fd[idx] = (fn(nus + e)[0].sum() - fn(nus - e)[0].sum()) / (2 * h)
    assert rel(grad, fd) < 1e-6


def test_bad_horizon_is_refused():
    with pytest.raises(ValueError, match="nus"):
        predict_covariance_joseph(P0, np.ones((3, 5)), R, I_W)
    with pytest.raises(ValueError, match="P must"):
        trace_horizon_fn(-P0, R, I_W)
