"""Receding-horizon null motion excitation, RH-NME (Section 3, eqs. 6-7, the paper's Case 3)."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.optimize import minimize

from estimators.covariance import (
    CriterionHorizon,
    KronInformation,
    as_criterion,
    criterion_horizon_fn,
    criterion_horizon_kron,
    criterion_value,
)
from estimators.regressor import (as_covariance, as_spin_inertia, as_theta, as_wheel_rates, require_positive,
                                  spin_inertia_scale)
from testbed.geometry import PROJECTOR_CLOSED_FORM_MIN, axes_from_theta, nullspace_projector
from testbed.planning import rh_line
from testbed.planning.limits import saturate
from testbed.planning.protocol import as_command


@dataclass(frozen=True)
class RhoSchedule:
    """Excitation weight ``rho(t)`` of (7): linear from ``start`` at t = 0 to ``floor`` at
    ``t_floor`` [s], constant after (the paper's Fig. 11 gives the shape, not the numbers)."""

    start: float = 1.0
    floor: float = 0.1
    t_floor: float = 1000.0

    def __post_init__(self):
        if not (np.isfinite(self.start) and np.isfinite(self.floor) and self.start >= self.floor > 0):
            raise ValueError(f"need start >= floor > 0, got start={self.start!r}, floor={self.floor!r}")
        require_positive("t_floor", self.t_floor)

    def __call__(self, t: float) -> float:
        if not (0.0 <= t < math.inf):  # NaN fails it too
            raise ValueError(f"t must be a finite time >= 0 [s], got {t!r}")
        return self.start + (self.floor - self.start) * min(t / self.t_floor, 1.0)


@dataclass(frozen=True, eq=False)
class HorizonProblem:
    """One receding-horizon NME problem (eqs. 6-7), frozen at time t.

    Decision variables ``n_k = n(t+k|t)``, k = 0..Nc-1, flattened row-wise to (Nc n,).
    Prediction (6): ``nu_{k+1} = nu_k + D dT - Gamma n_k dT`` from the measured ``nu_0``;
    ``P_k`` follows (9) at ``nu_k`` from the filter's ``P_0`` (k = 1..Nc). Cost (7):
    ``sum_{k=0..Nc} phi(P_k) + rho sum_k |n_k|^2``, ``phi`` the design criterion (the paper:
    ``trace``; see :data:`estimators.covariance.CRITERIA`). ``n(t+Nc|t)`` would only add
    penalty (no ``P_k`` in the horizon depends on it), so it is zero and left out.

    Attributes
    ----------
    nu0 : (n,) array
        Measured wheel rates [rad/s].
    D : (n,) array
        Nominal command, held over the horizon [rad/s^2].
    Gamma : (n, n) array
        Null-space projector at the estimate, held over the horizon.
    dT : float
        Step [s].
    rho : float
        Excitation weight [(s^2/rad)^2 per unit of phi].
    phi_P0 : float
        ``phi(P_0)`` (a constant of the cost).
    horizon : callable
        ``nus (Nc, n) -> (phi(P_k) (Nc,), gradient (Nc, n))``, see
        :func:`estimators.covariance.criterion_horizon_fn`.
    inertia_scale : float or (n,) array
        ``s`` of per-wheel spin inertias ``I_w = I_ref s``: ``horizon`` sees the scaled rates
        ``s nu`` (see :func:`estimators.regressor.spin_inertia_scale`); 1.0 for one inertia.
    """

    nu0: np.ndarray
    D: np.ndarray
    Gamma: np.ndarray
    dT: float
    rho: float
    phi_P0: float
    horizon: CriterionHorizon
    inertia_scale: float | np.ndarray = 1.0

    def predicted_rates(self, n_seq: np.ndarray) -> np.ndarray:
        """``nu_1 .. nu_Nc`` (Nc, n) [rad/s] under the excitation sequence ``n_seq`` (Nc, n) (eq. 6)."""
        k = np.arange(1, n_seq.shape[0] + 1)[:, None]
        # Gamma is symmetric, so the rows n_k @ Gamma are (Gamma n_k)^T.
        return self.nu0 + self.dT * (k * self.D - np.cumsum(n_seq @ self.Gamma, axis=0))

    def cost_and_grad(self, n_flat: np.ndarray) -> tuple[float, np.ndarray]:
        """Cost (7) and its exact gradient w.r.t. ``n_flat`` (Nc n,).

        ``nu_k`` depends on ``n_m`` for m < k through ``-dT Gamma``, so
        ``dJ/dn_m = -dT Gamma sum_{k>m} dJ/dnu_k + 2 rho n_m``.
        """
        n_seq = np.reshape(n_flat, (-1, self.nu0.size))
        values, grad_nu = self.horizon(self.predicted_rates(n_seq) * self.inertia_scale)
        grad_nu = grad_nu * self.inertia_scale
        grad_tail = np.cumsum(grad_nu[::-1], axis=0)[::-1]  # row m: sum over nu_{m+1} .. nu_Nc
        cost = self.phi_P0 + values.sum() + self.rho * float(np.sum(n_seq**2))
        grad = -self.dT * grad_tail @ self.Gamma + 2.0 * self.rho * n_seq
        return cost, grad.ravel()


@dataclass(frozen=True, eq=False)
class PlanResult:
    """Diagnostics of the last receding-horizon solve."""

    cost: float  # cost (7) at the solution, planner's criterion (Newton: J - lambda^2 / 2 of the last quadratic model)
    n_iter: int  # Newton: Hessian evaluations; L-BFGS-B: iterations, both starts
    success: bool  # whether the optimiser reported convergence
    kron_path: bool  # whether the covariance prediction used the Kronecker structure
    solver: str  # "newton" (4 wheels, 1-D null space, Kronecker structure) or "lbfgs"
    n_seq: np.ndarray  # (Nc, n) optimal sequence n(t+k|t) [rad/s^2]


class RecedingHorizon:
    """Receding-horizon NME (Section 3, eqs. 6-7, the paper's Case 3).

    Each call solves (6)-(7) from the filter's covariance, warm-started from the previous
    solution shifted by one step (last step repeated) and projected on the current null
    space, and returns ``n_0``.

    The cost is not convex: moving the wheels one way or the other along the null space
    gives two basins, and a local solve stays in the one it starts in. Each call therefore
    also starts from the reflected sequence ``-n`` and keeps the better solution (in the
    brute-force test case a start from zero finds the worse basin).

    The design criterion ``phi`` of (7) is ``trace P`` (A-optimal, the paper's), ``log det P``
    (D-optimal) or ``lambda_max(P)`` (E-optimal), see :data:`estimators.covariance.CRITERIA`.
    Their scales differ (``log det P`` is not on the scale of ``trace P`` and its gradient,
    ``-trace(P dLambda)``, does not shrink with ``P`` as ``-trace(P^2 dLambda)`` does), so one
    ``rho`` schedule weighs the excitation differently against each; none is rescaled here.

    Two solvers, the same problem:

    * ``"newton"`` (default), for the trace criterion where it applies: four wheels with a
      1-D estimated null space ``Gamma = g g^T`` and ``P^-1 = c I + I_w^2 G kron R^-1`` (any
      RLS run with ``P(0) = p0 I``, see :class:`~estimators.covariance.KronInformation`). The
      problem is then :class:`~testbed.planning.rh_line.LineProblem`, ``Nc`` scalars with an exact
      gradient and Hessian, solved by :func:`~testbed.planning.rh_line.solve_newton` from both starts,
      all in one compiled call (:class:`testbed.planning.rh_line.LineStep`). From the warm start one Newton
      step usually meets the decrement test. This path checks shapes only: the fit of ``P`` is its
      test (a ``P`` that is not symmetric positive definite fails it), and any NaN or inf
      makes the fit, the SVD or the cost fail; then the L-BFGS-B path, which checks every
      argument, takes over.
    * ``"lbfgs"``, and the fallback otherwise (the ``"logdet"`` and ``"maxeig"`` criteria,
      more wheels, per-wheel spin inertias, no Kronecker structure, a Newton solve that did
      not converge):
      :class:`HorizonProblem` in all ``Nc n`` variables (the gradient's criterion part lies in
      the range of ``Gamma`` and the penalty pulls the rest to zero, so the optimum has
      ``Gamma n_k = n_k``), L-BFGS-B on the exact gradient from the
      warm start, then from the reflection of its solution. The objective is divided by its
      magnitude at the start point: L-BFGS-B's tolerances are absolute below 1, ``trace P``
      falls by orders of magnitude during a run and ``log det P`` is negative.

    Parameters
    ----------
    I_w : float or (n,) array
        Wheel spin inertia [kg m^2], common or per wheel. Per-wheel inertias ``I_ref s`` enter
        through the scaled rates ``s nu`` (:func:`estimators.regressor.spin_inertia_scale`) and
        the null space of ``G diag(s)``.
    R : (3, 3) array
        Measurement noise covariance used in the prediction (9).
    horizon : int
        ``Nc`` >= 1 (the paper: 10).
    dT : float
        Prediction step [s] (the paper: 1).
    rho : RhoSchedule
        Excitation weight over time.
    max_iter : int
        Iteration limit per call and start (Newton steps; L-BFGS-B iterations).
    gtol, ftol : float
        L-BFGS-B tolerances on the normalised objective.
    solver : {"newton", "lbfgs"}
        See above; ``"newton"`` means L-BFGS-B for a criterion other than ``"trace"``.
    newton_tol : float
        Decrement test of :func:`~testbed.planning.rh_line.solve_newton`, relative to the cost. At 1e-3, on
        the 5000 states of a paper-case3 run, the cost reached was within 1.9e-9 (relative) of
        the fully converged one (tol 1e-12, same starts; the model's predicted cost within
        6.0e-7), and 4930 calls took one Hessian evaluation.
    criterion : {"trace", "logdet", "maxeig"}
        ``phi`` in (7); the paper's ``"trace"`` by default.
    information : {"filter", "rates"}
        Where the Newton path takes the information ``P^-1 = c I + I_w^2 G kron R^-1`` from:
        ``"filter"`` (the paper's: fitted to the filter's ``P`` every call, L-BFGS-B where it
        does not fit) or ``"rates"``: fitted to the filter's ``P`` while it has that form,
        then, from the first call where it does not, kept up to date from the rates the
        planner is given (``G += nu nu^T`` per call, with no more fits), for an estimator
        whose ``P`` loses the form for good: one whose samples each carry their own ``R``
        (:class:`estimators.rate_filtered_rls.RateFilteredRLS`, where the per-sample part of
        ``R`` falls as 1/k) or the joint filter of the axes and the rates
        (:class:`estimators.axes_rates_ekf.AxesRatesEKF`).
    max_norm : float
        Largest ``|n(t|t)|`` returned [rad/s^2] (inf: no limit, the paper's): the first move
        is scaled down to it, its direction kept; the later moves of the horizon are planned
        without it (a saturation of the command, not a constraint of the problem, so the fast
        path stays unconstrained Newton).

    Attributes
    ----------
    last_result_ : PlanResult or None
    """

    in_null_space = True

    def __init__(
        self,
        I_w: float | np.ndarray,
        R: np.ndarray,
        horizon: int = 10,
        dT: float = 1.0,
        rho: RhoSchedule = RhoSchedule(),
        max_iter: int = 200,
        gtol: float = 1e-10,
        ftol: float = 1e-13,
        solver: str = "newton",
        newton_tol: float = 1e-3,
        criterion: str = "trace",
        information: str = "filter",
        max_norm: float = float("inf"),
    ):
        self.I_w = as_spin_inertia(I_w)
        I_ref, self.inertia_scale = spin_inertia_scale(self.I_w)
        self._per_wheel = bool(np.ndim(self.inertia_scale))
        self.R = as_covariance(R, 3, "R")
        self.kron = KronInformation(self.R, I_ref)
        if not isinstance(horizon, (int, np.integer)) or horizon < 1:
            raise ValueError(f"horizon must be an integer >= 1 (steps), got {horizon!r}")
        self.horizon = int(horizon)
        self.dT = require_positive("dT", dT)
        if not isinstance(rho, RhoSchedule):
            raise ValueError(f"rho must be a RhoSchedule, got {rho!r}")
        self.rho = rho
        if not isinstance(max_iter, (int, np.integer)) or max_iter < 1:
            raise ValueError(f"max_iter must be an integer >= 1, got {max_iter!r}")
        self.max_iter = int(max_iter)
        self.gtol = require_positive("gtol", gtol)
        self.ftol = require_positive("ftol", ftol)
        if solver not in ("newton", "lbfgs"):
            raise ValueError(f"solver must be 'newton' or 'lbfgs', got {solver!r}")
        self.solver = solver
        self.newton_tol = require_positive("newton_tol", newton_tol)
        as_criterion(criterion)
        self.criterion = criterion
        if information not in ("filter", "rates"):
            raise ValueError(f"information must be 'filter' or 'rates', got {information!r}")
        self.information = information
        if not max_norm > 0:
            raise ValueError(f"max_norm must be > 0 [rad/s^2] (inf: no limit), got {max_norm!r}")
        self.max_norm = float(max_norm)
        self.info_weights = I_ref**2 * self.kron.R_inv_eigvals
        #: The Newton path's compiled call, with this planner's constants.
        self.line_step = rh_line.LineStep(self.horizon, self.info_weights, self.kron.W, self.kron.rtol,
                                          PROJECTOR_CLOSED_FORM_MIN, self.dT, self.newton_tol, self.max_iter)
        self.reset()

    def excitation_weight(self, t: float) -> float:
        return self.rho(t)

    def memory(self) -> tuple:
        """What the planner carries from one call to the next (last fit of P, last solution)."""
        return self._fit, self._n_seq, self._form_lost

    def restore(self, memory: tuple) -> None:
        """Return to a :meth:`memory`, to replay one call exactly (benchmarks)."""
        self._fit, self._n_seq, self._form_lost = memory

    def reset(self) -> None:
        self._n_seq: np.ndarray | None = None
        self._fit: tuple[float, np.ndarray] | None = None  # (c, G0) of the last Newton-path call
        self._form_lost = False  # information "rates": the filter's P has lost the Kronecker form
        self.last_result_: PlanResult | None = None

    def check_arguments(self, theta_hat, P, nu, D) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        nu = as_wheel_rates(nu)
        n = nu.size
        theta_hat = as_theta(theta_hat, n, "theta_hat")
        if P is None:
            raise ValueError("P is None: RecedingHorizon predicts the covariance, so pair it with an estimator that has one (RLS)")
        if np.shape(P) != (3 * n, 3 * n):
            raise ValueError(f"P must have shape ({3 * n}, {3 * n}) for {n} wheels, got shape {np.shape(P)}")
        return theta_hat, nu, as_command(D, n)

    def problem(self, t: float, theta_hat: np.ndarray, P: np.ndarray | None, nu: np.ndarray, D: np.ndarray) -> HorizonProblem:
        """The problem (6)-(7) at time ``t`` [s] in all ``Nc n`` variables; arguments as in :meth:`plan`."""
        theta_hat, nu, D = self.check_arguments(theta_hat, P, nu, D)
        if np.ndim(self.inertia_scale) and self.inertia_scale.size != nu.size:
            raise ValueError(f"nu has {nu.size} wheel rates; I_w has {self.inertia_scale.size} spin inertias")
        horizon = criterion_horizon_fn(P, self.kron, self.criterion)
        return HorizonProblem(
            nu0=nu,
            D=D,
            Gamma=nullspace_projector(axes_from_theta(theta_hat), self.inertia_scale),
            dT=self.dT,
            rho=self.rho(t),
            horizon=horizon,
            phi_P0=criterion_value(P, self.criterion),  # after criterion_horizon_fn has checked P
            inertia_scale=self.inertia_scale,
        )

    def plan(self, t: float, theta_hat: np.ndarray, P: np.ndarray | None, nu: np.ndarray, D: np.ndarray) -> np.ndarray:
        """Solve (6)-(7) and return ``n(t|t)`` (n,) [rad/s^2]."""
        newton = self.solver == "newton" and self.criterion == "trace" and not self._per_wheel
        result = self._plan_newton(t, theta_hat, P, nu, D) if newton else None
        if result is None:
            result = self._plan_lbfgs(t, theta_hat, P, nu, D)
        self._n_seq = result.n_seq
        self.last_result_ = result
        return saturate(result.n_seq[0].copy(), self.max_norm)

    def warm_start(self, n: int) -> np.ndarray | None:
        """The previous solution shifted by one step, last step repeated (Nc, n), or None."""
        if self._n_seq is None or self._n_seq.shape[1] != n:
            return None
        return np.concatenate([self._n_seq[1:], self._n_seq[-1:]])

    def _plan_newton(self, t, theta_hat, P, nu, D) -> PlanResult | None:
        """:attr:`line_step` where it applies: the null direction in closed form (the SVD where
        that form's margin fails), and the fit of ``P`` tested first as the last fit plus one
        update at ``nu`` (``G0 + nu nu^T``), fitted anew where that fails.

        Only shapes are checked here: a NaN or inf anywhere makes the fit, the SVD or the
        cost fail, and the L-BFGS-B path, which checks every argument, takes over.
        """
        step = self.line_step
        step.start(theta_hat, P, nu, D, self._n_seq, self.rho(t))
        if not (step.nu.shape == (4,) and step.theta_hat.shape == (12,) and step.D.shape == (4,)
                and step.P.shape == (12, 12)):
            self._fit, self._form_lost = None, False
            return None
        if self._fit is None:
            fit_mode, c, G0 = rh_line.FIT_NONE, 0.0, step.G
        elif self._form_lost:  # kept up to date from the rates alone
            fit_mode, c, G0 = rh_line.FIT_GIVEN, self._fit[0], self._fit[1] + step.nu[:, None] * step.nu
        else:
            fit_mode, (c, G0) = rh_line.FIT_PREVIOUS, self._fit
        while True:
            status, cost, n_iter = step.run(fit_mode, c, G0)
            if status == rh_line.NO_CLOSED_FORM:  # nearly coplanar axes, NaN or inf: the SVD decides
                svd_basis, is_line = rh_line.null_line_basis(step.theta_hat)
                if not is_line:
                    self._fit, self._form_lost = None, False
                    return None
                step.give_basis(svd_basis)
            elif status == rh_line.NEEDS_FIT:
                fit = self.kron.fit(step.P)
                if fit is None and fit_mode == rh_line.FIT_PREVIOUS and self.information == "rates":
                    fit, self._form_lost = (c, step.G.copy()), True  # the rejected guess: the last fit plus this update
                if fit is None:
                    self._fit, self._form_lost = None, False
                    return None
                fit_mode, (c, G0) = rh_line.FIT_GIVEN, fit
            else:
                break
        self._fit = (c, step.G)
        if status != rh_line.PLANNED:
            return None
        return PlanResult(cost=cost, n_iter=n_iter, success=True, kron_path=True, solver="newton", n_seq=step.n_seq)

    def _plan_lbfgs(self, t, theta_hat, P, nu, D) -> PlanResult:
        problem = self.problem(t, theta_hat, P, nu, D)
        n = problem.nu0.size
        warm = self.warm_start(n)
        x0 = np.zeros((self.horizon, n)) if warm is None else warm @ problem.Gamma
        scale = abs(problem.cost_and_grad(x0)[0]) or 1.0

        def normalised(x):
            cost, grad = problem.cost_and_grad(x)
            return cost / scale, grad / scale

        def solve(start):
            return minimize(normalised, start, jac=True, method="L-BFGS-B",
                            options={"maxiter": self.max_iter, "gtol": self.gtol, "ftol": self.ftol})

        first = solve(x0.ravel())
        # Pushing the wheels either way along the null space gives two basins; try the other.
        second = solve(-first.x)
        res = min((first, second), key=lambda r: r.fun)
        return PlanResult(
            cost=float(res.fun) * scale,
            n_iter=int(first.nit + second.nit),
            success=bool(res.success),
            kron_path=problem.horizon.func is criterion_horizon_kron,
            solver="lbfgs",
            n_seq=res.x.reshape(self.horizon, n),
        )
