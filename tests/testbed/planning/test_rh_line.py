"""The line problem (testbed.planning.rh_line) against the plain equations, on both kernels
(compiled C and its NumPy twin; tests/testbed/planning/test_rh_kernels.py compares the two)."""

import numpy as np
import pytest

from estimators.covariance import KronInformation, criterion_horizon_kron, predict_covariance_joseph
from estimators.measurement import measurement_covariance
from testbed.planning import _rh_line_numpy, rh_line
from testbed.geometry import axes_from_theta, nullspace_projector
from testbed.planning.rh_line import LineProblem, null_line_basis, solve_newton
from tests.helpers import THETA0

try:
    from testbed.planning import _rh_line as compiled
except ImportError:  # an install without a C compiler: only the NumPy kernel
    compiled = None
KERNELS = {"c": compiled, "numpy": _rh_line_numpy}
needs_compiled = pytest.mark.skipif(compiled is None, reason="the C kernel was not built")


@pytest.fixture(autouse=True, params=sorted(KERNELS))
def kernel(request, monkeypatch):
    """Every test of this module on each kernel."""
    if KERNELS[request.param] is None:
        pytest.skip("the C kernel was not built")
    monkeypatch.setattr(rh_line, "kernel", KERNELS[request.param])
    return request.param

I_W = 1e-3
R = measurement_covariance(np.diag([10.0, 20.0, 60.0]), 5e-4, 2.0, I_W)
P0 = np.eye(12) / 3
KRON = KronInformation(R, I_W)
A = I_W**2 * KRON.R_inv_eigvals


def rel(a, b):
    return np.linalg.norm(a - b) / np.linalg.norm(b)


def line_case(seed, N=10, B=3, rho=0.0):
    """P after 20 RLS updates from P0, a random line direction with its complement, rates b,
    B rows of e, and the LineProblem (trace_P0 = 0, so with rho = 0 its value is sum_k trace P_k)."""
    rng = np.random.default_rng(seed)
    P = predict_covariance_joseph(P0, rng.normal(0.0, 30.0, (20, 4)), R, I_W)[-1]
    basis = np.linalg.qr(rng.normal(size=(4, 4)))[0]  # [V, g]
    b = rng.normal(0.0, 40.0, (N, 4))
    E = b @ basis[:, 3] + rng.normal(0.0, 20.0, (B, N))
    return P, basis, b, E, LineProblem(*KRON.fit(P), A, basis, b, 3.0, 0.5, 1.0, rho, 0.0)


def line_rates(basis, b, e):
    g = basis[:, 3]
    return b + np.outer(e - b @ g, g)


@pytest.mark.parametrize("seed", [7, 8])
def test_trace_along_line_equals_joseph_and_kron(seed):
    P, basis, b, E, line = line_case(seed)
    c, G = KRON.fit(P)
    total, grad, _ = line.value_grad_hess(E)
    np.testing.assert_array_equal(line.value(E), total)
    for row, e in enumerate(E):
        nus = line_rates(basis, b, e)
        joseph = np.trace(predict_covariance_joseph(P, nus, R, I_W), axis1=1, axis2=2).sum()
        kron_traces, kron_grad = criterion_horizon_kron(c, G, nus, KRON.R_inv_eigvals, I_W)
        assert total[row] == pytest.approx(joseph, rel=1e-9)
        assert total[row] == pytest.approx(kron_traces.sum(), rel=1e-12)
        assert rel(grad[row], kron_grad @ basis[:, 3]) < 1e-10  # d/de_j = (d/dnu_j) . g


@pytest.mark.parametrize("rho", [0.0, 0.3])
def test_hessian_matches_central_differences_of_the_gradient(rho):
    _, _, _, E, line = line_case(9, N=6, B=2, rho=rho)
    _, grad, hess = line.value_grad_hess(E)
    h = 1e-4 * np.abs(E).max()
    for row in range(E.shape[0]):
        steps = h * np.eye(E.shape[1])
        fd_grad = np.array([(line.value(E[row] + d[None]) - line.value(E[row] - d[None]))[0] / (2 * h) for d in steps])
        fd_hess = np.array([(line.value_grad_hess(E[row] + d[None])[1] - line.value_grad_hess(E[row] - d[None])[1])[0]
                            / (2 * h) for d in steps])
        assert rel(grad[row], fd_grad) < 1e-7
        assert rel(hess[row], fd_hess) < 1e-7
        np.testing.assert_array_equal(hess[row], hess[row].T)


def test_rates_and_excitation_are_inverse_and_follow_the_prediction():
    _, _, _, E, line = line_case(10)
    S = line.excitation(E)
    np.testing.assert_allclose(line.rates(S), E, rtol=1e-13)
    # (6) along g: e_1 = e0 + (gD - s_0) dT, e_{k+1} = e_k + (gD - s_k) dT
    np.testing.assert_allclose(E[:, 0], 3.0 + (0.5 - S[:, 0]), rtol=1e-13)
    np.testing.assert_allclose(np.diff(E, axis=1), 0.5 - S[:, 1:], rtol=1e-12, atol=1e-12)


def test_penalty_is_rho_times_the_squared_excitation():
    P, basis, b, E, line = line_case(11)
    penalised = LineProblem(*KRON.fit(P), A, basis, b, 3.0, 0.5, 1.0, 0.7, 2.0)
    np.testing.assert_allclose(penalised.value(E) - line.value(E), 2.0 + 0.7 * (line.excitation(E) ** 2).sum(axis=1),
                               rtol=1e-12)


@pytest.mark.parametrize("N", [1, 2, 10, 50])
def test_newton_step_equals_the_dense_solve(N):
    """The O(Nc) quasiseparable LDL^T step is H^-1 (-grad) with the dense Hessian."""
    _, _, _, E, line = line_case(16, N=N, B=1, rho=0.3)
    _, grad, hess = line.value_grad_hess(E)
    assert np.all(np.linalg.eigvalsh(hess[0]) > 0)
    e, J, n_iter, converged = solve_newton(line, E, 1e300, 1)  # any decrement passes: the first Newton point
    assert converged and n_iter == 1
    np.testing.assert_allclose(e - E[0], np.linalg.solve(hess[0], -grad[0]), rtol=1e-9, atol=1e-12)


def test_newton_finds_the_minimum_from_far_starts():
    """From three scattered starts the solver reaches a point where the gradient vanishes and
    no candidate of a fine random search around it is lower."""
    _, _, _, E, line = line_case(12, N=4, rho=0.05)
    e, J, n_iter, converged = solve_newton(line, E, 1e-12, 200)
    assert converged and n_iter >= 2
    value, grad, hess = line.value_grad_hess(e[None])
    assert value[0] == pytest.approx(J, rel=1e-12)
    assert np.linalg.norm(grad) < 1e-6 * np.linalg.norm(line.value_grad_hess(E)[1])
    assert np.all(np.linalg.eigvalsh(hess[0]) > 0)
    probes = e + np.random.default_rng(0).normal(0.0, 1.0, (2000, 4))
    assert line.value(probes).min() >= J * (1 - 1e-12)


def test_null_line_basis_spans_the_projectors_null_space():
    basis, is_line = null_line_basis(THETA0)
    assert is_line
    np.testing.assert_allclose(basis.T @ basis, np.eye(4), atol=1e-12)
    np.testing.assert_allclose(np.outer(basis[:, 3], basis[:, 3]), nullspace_projector(axes_from_theta(THETA0)),
                               atol=1e-12)
    coplanar = THETA0.copy()
    coplanar[2::3] = 0.0  # every axis in the x-y plane: rank 2, a 2-D null space
    assert not null_line_basis(coplanar)[1]
    assert not null_line_basis(np.full(12, np.nan))[1]
    assert not null_line_basis(np.full(12, np.inf))[1]


def test_compiled_plan_equals_its_pieces():
    """rh_line.plan from a warm start is solve_newton on the LineProblem from (s, -s); from no
    warm start, the same from the solution of a solve that starts at zero excitation."""
    P = predict_covariance_joseph(P0, np.random.default_rng(13).normal(0.0, 30.0, (20, 4)), R, I_W)[-1]
    nu, D, dT, rho = np.array([10.0, -40.0, 25.0, 5.0]), np.array([0.0, 1.0, 0.7, 0.0]), 1.0, 0.2
    c, G = KRON.fit(P)
    basis, _ = null_line_basis(THETA0)
    g = basis[:, 3]
    b = nu + dT * np.arange(1, 11)[:, None] * D
    line = LineProblem(c, G, A, basis, b, float(g @ nu), float(g @ D), dT, rho, float(np.trace(P)))
    warm = np.random.default_rng(14).normal(0.0, 0.5, (10, 4))
    s, cost, n_iter, converged = rh_line.plan(c, G, A, basis, nu, D, dT, rho, np.trace(P), warm, 10, 1e-3, 200)
    s0 = warm @ g
    e, J, iters, ok = solve_newton(line, line.rates(np.array([s0, -s0])), 1e-3, 200)
    assert converged and ok and iters == n_iter and J == pytest.approx(cost, rel=1e-12)
    np.testing.assert_allclose(s, line.excitation(e[None])[0], rtol=1e-10, atol=1e-12)

    s_cold, cost_cold, n_cold, converged = rh_line.plan(c, G, A, basis, nu, D, dT, rho, np.trace(P), None, 10, 1e-3,
                                                        200)
    e, _, first, _ = solve_newton(line, line.e_nominal[None], 1e-3, 200)
    s0 = line.excitation(e[None])[0]
    e, J, second, ok = solve_newton(line, line.rates(np.array([s0, -s0])), 1e-3, 200)
    assert converged and n_cold == first + second and J == pytest.approx(cost_cold, rel=1e-12)
    np.testing.assert_allclose(s_cold, line.excitation(e[None])[0], rtol=1e-10, atol=1e-12)


def test_kernel_refuses_bad_buffers(kernel):
    _, basis, b, E, line = line_case(15)
    with pytest.raises(ValueError, match="e must have shape"):
        line.value(E[:, :5])
    if kernel != "c":
        return
    J = np.empty(3)
    with pytest.raises(ValueError, match="grad must be a C-contiguous float64 array of 30 values"):
        compiled.evaluate(*line._args, E, J, np.empty(29), np.empty(300), True)
    with pytest.raises(ValueError, match="E must be a C-contiguous"):
        compiled.evaluate(*line._args, np.asfortranarray(E), J, np.empty(30), np.empty(300), True)


def test_line_problem_is_for_four_wheels():
    with pytest.raises(ValueError, match="four wheels"):
        LineProblem(3.0, np.eye(5), A, np.eye(5), np.ones((10, 5)), 0.0, 0.0, 1.0, 0.1, 1.0)



def step_case(seed):
    """A filter's P after 20 updates, its fit, a perturbed estimate, rates, command and a previous solution."""
    rng = np.random.default_rng(seed)
    nus = rng.normal(0.0, 30.0, (21, 4))
    P = predict_covariance_joseph(P0, nus, R, I_W)[-1]
    theta = THETA0 + rng.normal(0.0, 0.05, 12)
    return P, KRON.fit(P), theta, nus[-1], np.array([0.0, 1.0, 0.7, 0.0]), rng.normal(0.0, 0.5, (10, 4))


def call_step(theta, P, nu, D, c, G, fit_mode, previous, basis=None):
    """One run of :class:`rh_line.LineStep` (Nc = 10, rho = 0.2), its outputs zeroed first so that
    what the kernel leaves alone shows; ``basis`` given where not None."""
    step = rh_line.LineStep(10, A, KRON.W, KRON.rtol, 1e-2, 1.0, 1e-3, 200)
    step.start(theta, P, nu, D, previous, 0.2)
    step.basis[:], step.G[:], step.n_seq[:] = 0.0, 0.0, 0.0
    if basis is not None:
        step.give_basis(basis)
    status, J, n_iter = step.run(fit_mode, c, G)
    return status, J, n_iter, step.basis, step.G, step.n_seq


@pytest.mark.parametrize("seed", [31, 32])
def test_step_is_the_closed_form_basis_the_fit_and_the_plan(seed):
    """rh_line.LineStep: its basis is orthonormal with g g^T the null-space projector; with the fit
    given, it is rh_line.plan on that basis from the previous solution shifted by one step
    (last step repeated), and n_seq = s g^T."""
    P, (c, G), theta, nu, D, previous = step_case(seed)
    status, J, n_iter, basis, G_out, n_seq = call_step(theta, P, nu, D, c, G, rh_line.FIT_GIVEN, previous)
    assert status == rh_line.PLANNED and n_iter >= 1
    np.testing.assert_allclose(basis.T @ basis, np.eye(4), atol=1e-14)
    g = basis[:, 3]
    np.testing.assert_allclose(np.outer(g, g), nullspace_projector(axes_from_theta(theta)), atol=1e-14)
    np.testing.assert_array_equal(G_out, G)
    shifted = np.concatenate([previous[1:], previous[-1:]])
    s, cost, iters, converged = rh_line.plan(c, G, A, basis, nu, D, 1.0, 0.2, np.trace(P), shifted, 10, 1e-3, 200)
    assert converged and iters == n_iter and J == pytest.approx(cost, rel=1e-13)
    np.testing.assert_allclose(n_seq, np.outer(s, g), rtol=1e-13, atol=1e-15)


def test_step_tests_the_guess_and_asks_for_a_fit_where_it_fails():
    P, (c, G), theta, nu, D, previous = step_case(33)
    given = call_step(theta, P, nu, D, c, G, rh_line.FIT_GIVEN, previous)
    # The last fit one update before: accepted, the same plan.
    guessed = call_step(theta, P, nu, D, c, G - np.outer(nu, nu), rh_line.FIT_PREVIOUS, previous)
    assert guessed[0] == rh_line.PLANNED
    np.testing.assert_allclose(guessed[4], G, rtol=1e-12)
    np.testing.assert_allclose(guessed[5], given[5], rtol=1e-9, atol=1e-15)
    # A guess that is not P's form: rejected, nothing planned, G_out the guess.
    status, J, n_iter, basis, G_out, n_seq = call_step(theta, P, nu, D, c, 0.5 * G, rh_line.FIT_PREVIOUS, previous)
    assert (status, n_iter) == (rh_line.NEEDS_FIT, 0) and np.isnan(J) and not n_seq.any()
    np.testing.assert_array_equal(G_out, 0.5 * G + np.outer(nu, nu))
    assert call_step(theta, P, nu, D, c, G, rh_line.FIT_NONE, previous)[0] == rh_line.NEEDS_FIT
    # No previous solution: the cold start of rh_line.plan.
    cold = call_step(theta, P, nu, D, c, G, rh_line.FIT_GIVEN, None)
    s, cost, iters, _ = rh_line.plan(c, G, A, cold[3], nu, D, 1.0, 0.2, np.trace(P), None, 10, 1e-3, 200)
    assert cold[0] == rh_line.PLANNED and cold[2] == iters
    np.testing.assert_allclose(cold[5], np.outer(s, cold[3][:, 3]), rtol=1e-13, atol=1e-15)


def test_step_leaves_nearly_coplanar_or_non_finite_axes_to_the_svd():
    P, (c, G), theta, nu, D, previous = step_case(34)
    coplanar = theta.copy()
    coplanar[2::3] = 1e-4  # s_3 / s_1 ~ 1e-4, below the closed form's margin
    for bad in (coplanar, np.full(12, np.nan), np.full(12, np.inf)):
        status, J, n_iter, basis, _, _ = call_step(bad, P, nu, D, c, G, rh_line.FIT_GIVEN, previous)
        assert (status, n_iter) == (rh_line.NO_CLOSED_FORM, 0) and not basis.any()
    # Given a basis (the SVD's), it plans on it.
    svd_basis = null_line_basis(coplanar)[0]
    status, _, _, basis, _, n_seq = call_step(coplanar, P, nu, D, c, G, rh_line.FIT_GIVEN, previous, svd_basis.copy())
    assert status == rh_line.PLANNED
    np.testing.assert_array_equal(basis, svd_basis)
    assert np.abs(n_seq @ null_line_basis(coplanar)[0][:, :3]).max() < 1e-12 * np.abs(n_seq).max()
