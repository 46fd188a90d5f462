import numpy as np
import pytest
from scipy.optimize import minimize

from estimators.covariance import CRITERIA, predict_covariance_joseph
from estimators.measurement import measurement_covariance
from estimators.regressor import regressor
from testbed.geometry import axes_from_theta, nullspace_projector
from testbed.planning import LocalGradient, NoExcitation, RecedingHorizon, RhoSchedule
from testbed.planning.local_gradient import excitation_objective
from testbed.planning.reference import joseph_cost, solve_naive
from testbed.planning.rh_line import LineProblem, null_line_basis
from testbed.run import run
from testbed.config import PlannerConfig, get_scenario
from tests.helpers import THETA0

I_W = 1e-3
R = measurement_covariance(np.diag([10.0, 20.0, 60.0]), 5e-4, 2.0, I_W)
D = np.array([0.0, 1.0, np.sin(np.pi / 4), 0.0])  # the paper's D(0) [rad/s^2]


def paper_state(n_past=30):
    """Covariance and rates after n_past seconds of the nominal command alone (P0 = I/3)."""
    past = np.outer(np.arange(1, n_past + 1), D)
    return predict_covariance_joseph(np.eye(12) / 3, past, R, I_W)[-1], past[-1]


def constant_rho(rho):
    return RhoSchedule(rho, rho, 1.0)


def rel(a, b):
    return np.linalg.norm(a - b) / np.linalg.norm(b)


def central_differences(f, x, h):
    fd = np.zeros_like(x)
    for i in range(x.size):
        e = np.zeros_like(x)
        e[i] = h
        fd[i] = (f(x + e) - f(x - e)) / (2 * h)
    return fd


def test_no_excitation_is_zero():
    P, nu = paper_state()
    n = NoExcitation().plan(0.0, THETA0, P, nu, D)
    np.testing.assert_array_equal(n, np.zeros(4))


def test_excitation_objective_matches_explicit_Q_and_its_gradient_matches_fd():
    nus = np.random.default_rng(0).normal(0.0, 50.0, (10, 4))
    Q = sum(regressor(nu, I_W).T @ regressor(nu, I_W) for nu in nus)
    f, grad = excitation_objective(nus, I_W)
    assert f == pytest.approx(sum(Q[:, i] @ Q[:, j] for i in range(12) for j in range(12)), rel=1e-12)

    def f_of_current(nu):
        return excitation_objective(np.vstack([nus[:-1], nu]), I_W)[0]

    assert rel(grad, central_differences(f_of_current, nus[-1], 1e-3)) < 1e-6


def test_local_gradient_is_unit_gain_ascent_over_its_window():
    planner = LocalGradient(I_W, gain=0.7, window=3)
    nus = np.random.default_rng(1).normal(0.0, 50.0, (5, 4))
    for nu in nus:
        n = planner.plan(0.0, THETA0, None, nu, D)
    _, grad = excitation_objective(nus[-3:], I_W)
    np.testing.assert_allclose(n, -0.7 * grad / np.linalg.norm(grad), rtol=1e-12)
    assert np.linalg.norm(n) == pytest.approx(0.7, rel=1e-12)
    Gamma = nullspace_projector(axes_from_theta(THETA0))
    assert grad @ (-Gamma @ n) > 0  # the applied nu_dot = D - Gamma n climbs f
    np.testing.assert_allclose(I_W * axes_from_theta(THETA0) @ Gamma @ n, 0.0, atol=1e-15)
    planner.reset()
    np.testing.assert_allclose(planner.plan(0.0, THETA0, None, nus[-1], D),
                               LocalGradient(I_W, gain=0.7, window=3).plan(0.0, THETA0, None, nus[-1], D))


def test_local_gradient_is_zero_at_rest():
    np.testing.assert_array_equal(LocalGradient(I_W).plan(0.0, THETA0, None, np.zeros(4), D), np.zeros(4))


def test_rho_schedule_is_linear_then_constant():
    rho = RhoSchedule(start=1.0, floor=0.1, t_floor=1000.0)
    assert rho(0.0) == 1.0
    assert rho(500.0) == pytest.approx(0.55)
    assert rho(1000.0) == pytest.approx(0.1)
    assert rho(4000.0) == pytest.approx(0.1)


@pytest.mark.parametrize("kwargs", [{"floor": 2.0}, {"floor": 0.0}, {"t_floor": -1.0}])
def test_bad_rho_schedule_is_refused(kwargs):
    with pytest.raises(ValueError):
        RhoSchedule(**kwargs)


def wheel_set(n_wheels):
    """Estimate, learned covariance, rates and command for the paper's 4 wheels or a random set."""
    rng = np.random.default_rng(n_wheels)
    if n_wheels == 4:
        return (THETA0, *paper_state(), D)
    P = predict_covariance_joseph(np.eye(3 * n_wheels) / 3, rng.normal(0.0, 30.0, (20, n_wheels)), R, I_W)[-1]
    return rng.normal(size=3 * n_wheels), P, rng.normal(0.0, 30.0, n_wheels), np.resize(D, n_wheels)


@pytest.mark.parametrize("criterion", list(CRITERIA))
@pytest.mark.parametrize("n_wheels", [4, 5])
def test_rh_gradient_matches_central_differences(n_wheels, criterion):
    theta_hat, P, nu, D_n = wheel_set(n_wheels)
    problem = RecedingHorizon(I_W, R, rho=constant_rho(0.05), criterion=criterion).problem(0.0, theta_hat, P, nu, D_n)
    x = np.random.default_rng(2).normal(0.0, 1.0, 10 * n_wheels)
    _, grad = problem.cost_and_grad(x)
    fd = central_differences(lambda v: problem.cost_and_grad(v)[0], x, 1e-4)
    assert rel(grad, fd) < 1e-6


def direct_criterion(P, criterion):
    """phi(P) of a 12 x 12 covariance straight from its definition."""
    return {"trace": np.trace(P), "logdet": np.linalg.slogdet(P)[1], "maxeig": np.linalg.eigvalsh(P)[-1]}[criterion]


@pytest.mark.parametrize("criterion", list(CRITERIA))
def test_rh_cost_equals_joseph_recursion_cost(criterion):
    P, nu = paper_state()
    rho = 0.05
    problem = RecedingHorizon(I_W, R, rho=constant_rho(rho), criterion=criterion).problem(0.0, THETA0, P, nu, D)
    n_seq = np.random.default_rng(3).normal(0.0, 1.0, (10, 4))
    Gamma = nullspace_projector(axes_from_theta(THETA0))
    nus, nu_k = [], nu.copy()
    for n_k in n_seq:  # eq. (6) step by step
        nu_k = nu_k + D - Gamma @ n_k
        nus.append(nu_k)
    P_k = predict_covariance_joseph(P, np.array(nus), R, I_W)
    cost = sum(direct_criterion(P_j, criterion) for P_j in (P, *P_k)) + rho * np.sum(n_seq**2)
    assert problem.cost_and_grad(n_seq.ravel())[0] == pytest.approx(cost, rel=1e-9)
    if criterion == "trace":
        assert joseph_cost(P, nu, D, Gamma, R, I_W, rho, 1.0, n_seq) == pytest.approx(cost, rel=1e-12)


def test_criterion_changes_the_plan_and_the_new_ones_take_lbfgs():
    """On a state with a full-rank past (after the nominal command alone, six eigenvalues of
    P^-1 stay at 1/p0 over any horizon, lambda_max(P) cannot move and the E-optimal plan is 0)."""
    rng = np.random.default_rng(7)
    P = predict_covariance_joseph(np.eye(12) / 3, rng.normal(0.0, 30.0, (20, 4)), R, I_W)[-1]
    nu = rng.normal(0.0, 30.0, 4)
    plans = {}
    for criterion in CRITERIA:
        planner = RecedingHorizon(I_W, R, rho=constant_rho(0.01), criterion=criterion)
        plans[criterion] = planner.plan(0.0, THETA0, P, nu, D)
        result = planner.last_result_
        assert result.solver == ("newton" if criterion == "trace" else "lbfgs") and result.kron_path
        # a stationary point of its own cost, no worse than the reflected or the zero sequence
        problem = planner.problem(0.0, THETA0, P, nu, D)
        J, grad = problem.cost_and_grad(result.n_seq.ravel())
        assert J <= problem.cost_and_grad(-result.n_seq.ravel())[0] * (1 + 1e-12)
        assert J < problem.cost_and_grad(np.zeros(result.n_seq.size))[0]
        assert np.linalg.norm(grad) < 1e-5 * abs(J)
    for a, b in (("trace", "logdet"), ("trace", "maxeig"), ("logdet", "maxeig")):
        size = max(np.linalg.norm(plans[a]), np.linalg.norm(plans[b]))
        assert np.linalg.norm(plans[a] - plans[b]) > 0.1 * size, (a, b)
    P_nominal, nu_nominal = paper_state()
    maxeig = RecedingHorizon(I_W, R, rho=constant_rho(0.01), criterion="maxeig")
    np.testing.assert_allclose(maxeig.plan(0.0, THETA0, P_nominal, nu_nominal, D), 0.0, atol=1e-12)


def line_problem(planner, t, theta_hat, P, nu, D):
    """The :class:`LineProblem` of ``planner``'s Newton path at ``t`` and the null vector ``g``."""
    basis, is_line = null_line_basis(theta_hat)
    assert is_line
    g = basis[:, 3]
    b = nu + np.arange(1, planner.horizon + 1)[:, None] * planner.dT * D
    return LineProblem(*planner.kron.fit(P), planner.info_weights, basis, b, float(g @ nu), float(g @ D), planner.dT,
                       planner.rho(t), float(np.trace(P))), g


def test_line_problem_equals_the_full_problem_along_the_null_vector():
    P, nu = paper_state()
    planner = RecedingHorizon(I_W, R, rho=constant_rho(0.05))
    full = planner.problem(0.0, THETA0, P, nu, D)
    line, g = line_problem(planner, 0.0, THETA0, P, nu, D)
    np.testing.assert_allclose(np.outer(g, g), full.Gamma, atol=1e-12)
    S = np.random.default_rng(4).normal(0.0, 1.0, (2, 10))
    E = line.rates(S)
    np.testing.assert_allclose(line.excitation(E), S, atol=1e-12)
    J, grad_e, hess_e = line.value_grad_hess(E)
    np.testing.assert_allclose(line.value(E), J, rtol=1e-14)
    # e = e_nominal - dT cumsum(s): d/ds = -dT T^T d/de with T the lower-triangular ones
    T = np.tri(10)
    for row, s in enumerate(S):
        cost, grad_n = full.cost_and_grad(np.outer(s, g).ravel())
        assert J[row] == pytest.approx(cost, rel=1e-10)
        assert rel(-T.T @ grad_e[row], grad_n.reshape(10, 4) @ g) < 1e-8
        h = 1e-3
        fd = np.array([(line.value_grad_hess((E[row] + d)[None])[1][0] - line.value_grad_hess((E[row] - d)[None])[1][0])
                       / (2 * h) for d in h * np.eye(10)])
        assert rel(hess_e[row], fd) < 1e-6


@pytest.fixture(scope="module")
def run_states():
    """Planner arguments at every step of a 60 s paper-case3 run (MuJoCo truth, RLS, RH-NME)."""
    states = []
    plan = RecedingHorizon.plan

    def recording(self, t, theta_hat, P, nu, D):
        states.append((t, theta_hat.copy(), P.copy(), np.array(nu, dtype=float), np.array(D, dtype=float)))
        return plan(self, t, theta_hat, P, nu, D)

    RecedingHorizon.plan = recording
    try:
        run(get_scenario("paper-case3").replace(duration=60.0))
    finally:
        RecedingHorizon.plan = plan
    return states


def test_newton_planner_agrees_with_lbfgs_and_the_naive_reference_on_a_run(run_states):
    scn = get_scenario("paper-case3")
    newton = RecedingHorizon(I_W, R, rho=RhoSchedule(scn.planner.rho_start, scn.planner.rho_floor, scn.planner.rho_t_floor))
    lbfgs = RecedingHorizon(I_W, R, rho=newton.rho, solver="lbfgs")
    for k, state in enumerate(run_states):
        newton.plan(*state)
        lbfgs.plan(*state)
        assert newton.last_result_.solver == "newton" and newton.last_result_.success
        problem = newton.problem(*state)
        J_newton = problem.cost_and_grad(newton.last_result_.n_seq.ravel())[0]
        J_lbfgs = problem.cost_and_grad(lbfgs.last_result_.n_seq.ravel())[0]
        assert J_newton <= J_lbfgs * (1 + 1e-8)
        assert J_newton == pytest.approx(newton.last_result_.cost, rel=1e-6)
        if k == 40:
            t, theta_hat, P, nu, D_k = state
            n_naive, J_naive = solve_naive(newton, *state)
            Gamma = nullspace_projector(axes_from_theta(theta_hat))
            J_fast = joseph_cost(P, nu, D_k, Gamma, R, I_W, newton.rho(t), 1.0, newton.last_result_.n_seq)
            assert J_fast == pytest.approx(J_naive, rel=1e-6)
            assert J_fast <= J_naive * (1 + 1e-9)


def test_newton_path_falls_back_where_its_structure_is_missing():
    P, nu = paper_state()
    A = np.random.default_rng(3).normal(size=(12, 12))
    planner = RecedingHorizon(I_W, R, rho=constant_rho(0.05))
    planner.plan(0.0, THETA0, P + 1e-3 * A @ A.T, nu, D)  # no Kronecker structure
    assert planner.last_result_.solver == "lbfgs" and not planner.last_result_.kron_path
    P_bad = P.copy()
    P_bad[0, 1] += 1e-3  # not symmetric: refused by the full check after the fit fails
    with pytest.raises(ValueError, match="symmetric"):
        planner.plan(0.0, THETA0, P_bad, nu, D)


def brute_force_optimum(problem):
    """Global minimum of a 2-step problem along the null vector z of the rank-one Gamma: grid, then Nelder-Mead."""
    z = np.linalg.eigh(problem.Gamma)[1][:, -1]

    def cost(s):
        return problem.cost_and_grad(np.outer(s, z).ravel())[0]

    grid = np.linspace(-20.0, 20.0, 41)
    costs = np.array([[cost(np.array([a, b])) for b in grid] for a in grid])
    starts = [np.array([grid[i], grid[j]]) for i, j in zip(*np.unravel_index(np.argsort(costs, axis=None)[:3], costs.shape))]
    best = min((minimize(cost, s, method="Nelder-Mead", options={"xatol": 1e-9, "fatol": 1e-14})
                for s in starts), key=lambda r: r.fun)
    return np.outer(best.x, z), best.fun


@pytest.mark.parametrize("solver", ["newton", "lbfgs"])
@pytest.mark.parametrize("rho", [0.1, 0.01])  # 0.01: two basins, and a start from zero finds the worse one
def test_rh_optimum_matches_brute_force_on_a_short_horizon(rho, solver):
    P, nu = paper_state()
    n_best, J_best = brute_force_optimum(RecedingHorizon(I_W, R, horizon=2, rho=constant_rho(rho)).problem(0.0, THETA0, P, nu, D))
    for newton_tol in (1e-3, 1e-12):  # the default stops on the cost; a tight one pins the point
        planner = RecedingHorizon(I_W, R, horizon=2, rho=constant_rho(rho), solver=solver, newton_tol=newton_tol)
        for _ in range(2):  # cold, then warm-started from its own solution
            n0 = planner.plan(0.0, THETA0, P, nu, D)
            result = planner.last_result_
            assert result.solver == solver
            # L-BFGS-B may report a line-search stop at the optimum; the cost below is what counts
            assert result.success or solver == "lbfgs"
            exact = planner.problem(0.0, THETA0, P, nu, D).cost_and_grad(result.n_seq.ravel())[0]
            assert exact <= J_best * (1 + 1e-9)
            np.testing.assert_allclose(n0, result.n_seq[0])
        if newton_tol == 1e-12 or solver == "lbfgs":
            np.testing.assert_allclose(result.n_seq, n_best, rtol=0, atol=1e-5 * max(1.0, np.abs(n_best).max()))


@pytest.mark.parametrize("n_wheels", [4, 5])
def test_rh_excitation_stays_in_the_estimated_null_space(n_wheels):
    theta_hat, P, nu, D_n = wheel_set(n_wheels)
    planner = RecedingHorizon(I_W, R, rho=constant_rho(0.01))
    for t in range(3):  # the later calls are warm-started
        n = planner.plan(float(t), theta_hat, P, nu, D_n)
        assert planner.last_result_.success and planner.last_result_.kron_path
        assert planner.last_result_.solver == ("newton" if n_wheels == 4 else "lbfgs")
    Gamma = nullspace_projector(axes_from_theta(theta_hat))
    J_alpha = I_W * axes_from_theta(theta_hat)
    np.testing.assert_allclose(Gamma @ n, n, atol=1e-9 * np.linalg.norm(n))
    np.testing.assert_allclose(J_alpha @ Gamma @ n, 0.0, atol=1e-15)
    assert np.linalg.norm(n) > 0


def test_rh_needs_a_covariance_and_reset_forgets():
    P, nu = paper_state()
    planner = RecedingHorizon(I_W, R)
    with pytest.raises(ValueError, match="P is None"):
        planner.plan(0.0, THETA0, None, nu, D)
    with pytest.raises(ValueError, match="P must have shape"):
        planner.plan(0.0, THETA0, np.eye(3), nu, D)
    planner.plan(0.0, THETA0, P, nu, D)
    assert planner.last_result_ is not None
    planner.reset()
    assert planner.last_result_ is None


@pytest.mark.parametrize(
    "make, match",
    [
        (lambda: RecedingHorizon(I_W, R, horizon=0), "horizon"),
        (lambda: RecedingHorizon(I_W, R, dT=0.0), "dT"),
        (lambda: RecedingHorizon(I_W, R, rho=0.1), "rho"),
        (lambda: LocalGradient(I_W, window=0), "window"),
        (lambda: LocalGradient(I_W, gain=-1.0), "gain"),
        (lambda: RecedingHorizon(I_W, R, solver="bfgs"), "solver"),
        (lambda: RecedingHorizon(I_W, R, newton_tol=0.0), "newton_tol"),
        (lambda: RecedingHorizon(I_W, R, criterion="det"), "criterion must be one of trace, logdet, maxeig"),
        (lambda: PlannerConfig(kind="receding-horizon", criterion="D-optimal"), r"\[planner\] criterion must be one of"),
    ],
)
def test_bad_planner_settings_are_refused(make, match):
    with pytest.raises(ValueError, match=match):
        make()


def test_rh_saturates_its_first_move_to_max_norm_keeping_its_direction():
    P, nu = paper_state()
    free = RecedingHorizon(I_W, R, rho=constant_rho(1e-5)).plan(30.0, THETA0, P, nu, D)
    limit = 0.5 * np.linalg.norm(free)
    limited = RecedingHorizon(I_W, R, rho=constant_rho(1e-5), max_norm=limit).plan(30.0, THETA0, P, nu, D)
    assert np.linalg.norm(limited) == pytest.approx(limit, rel=1e-12)
    np.testing.assert_allclose(limited, free * limit / np.linalg.norm(free), rtol=1e-12)
    loose = RecedingHorizon(I_W, R, rho=constant_rho(1e-5), max_norm=4 * limit).plan(30.0, THETA0, P, nu, D)
    np.testing.assert_array_equal(loose, free)  # within the limit: untouched
    with pytest.raises(ValueError, match="max_norm"):
        RecedingHorizon(I_W, R, max_norm=0.0)


def test_rates_information_fits_while_the_form_holds_then_follows_the_rates(monkeypatch):
    """information="rates": the filter's P is fitted (and the guess G + nu nu^T tested) while it
    has the Kronecker form; from the first call where it has not, no more fits, and G is the
    last fit plus the rates given since. information="filter" leaves those calls to L-BFGS-B."""
    from estimators.covariance import KronInformation

    fits = []
    fit = KronInformation.fit
    monkeypatch.setattr(KronInformation, "fit", lambda self, *a: fits.append(1) or fit(self, *a))
    P, nu = paper_state()
    broken = P.copy()
    broken[:3, :3] *= 1.1  # still a covariance, no longer c I + I_w^2 G kron R^-1
    rates = [nu + k * D for k in range(1, 5)]
    for information, expected in (("rates", "newton"), ("filter", "lbfgs")):
        planner = RecedingHorizon(I_W, R, horizon=5, information=information)
        planner.plan(0.0, THETA0, P, nu, D)
        (c, G0), fits[:] = planner.memory()[0], []
        planner.plan(1.0, THETA0, P + 0.0, rates[0], D)  # P has not moved: G0 + nu nu^T is rejected, refitted
        assert len(fits) == 1 and planner.last_result_.solver == "newton"
        np.testing.assert_allclose(planner.memory()[0][1], G0, rtol=1e-9)
        for k, rate in enumerate(rates[1:], start=2):
            planner.plan(float(k), THETA0, broken, rate, D)
            assert planner.last_result_.solver == expected
        if information == "rates":
            assert len(fits) == 2  # the one that found the form lost, none after
            c_end, G_end = planner.memory()[0]
            assert c_end == c
            np.testing.assert_allclose(G_end, G0 + sum(np.outer(r, r) for r in rates[1:]), rtol=1e-12)
