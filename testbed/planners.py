"""Null-motion excitation (NME) planners: none, local gradient (eqs. 13-14), receding horizon (eqs. 6-7).

Every planner answers one call, ``plan(t, theta_hat, P, nu, D) -> n``: the excitation
``n`` (n,) [rad/s^2] that the runner applies as ``nu_dot = D - Gamma(theta_hat) n`` (eq. 5),
with ``t`` [s], ``theta_hat`` (3n,) the current estimate, ``P`` (3n, 3n) its covariance (None
from an estimator without one), ``nu`` (n,) the measured wheel rates [rad/s] and ``D`` (n,)
the nominal command at ``t`` [rad/s^2]. ``reset()`` forgets what a planner kept between calls.
The planners never see the true axes.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass
from typing import Protocol

import numpy as np
from scipy.optimize import minimize

from estimators.covariance import TraceHorizon, trace_horizon_fn, trace_horizon_kron
from estimators.regressor import as_covariance, as_theta, as_wheel_rates, require_positive
from testbed.geometry import axes_from_theta, nullspace_projector


class Planner(Protocol):
    """What the runner calls: see the module docstring."""

    def plan(self, t: float, theta_hat: np.ndarray, P: np.ndarray | None, nu: np.ndarray, D: np.ndarray) -> np.ndarray: ...

    def reset(self) -> None: ...


def _as_command(D: np.ndarray, n_wheels: int) -> np.ndarray:
    D = np.asarray(D, dtype=float)
    if D.shape != (n_wheels,) or not np.all(np.isfinite(D)):
        raise ValueError(f"D must be a finite ({n_wheels},) wheel acceleration command [rad/s^2], got shape {D.shape}")
    return D


class NoExcitation:
    """``n = 0``: the nominal command alone (the paper's Case 1 and Fig. 18)."""

    def plan(self, t: float, theta_hat: np.ndarray, P: np.ndarray | None, nu: np.ndarray, D: np.ndarray) -> np.ndarray:
        return np.zeros(as_wheel_rates(nu).size)

    def reset(self) -> None:
        pass


def excitation_objective(nu_window: np.ndarray, I_w: float) -> tuple[float, np.ndarray]:
    """Leve & Jah's ``f = sum_ij q_i^T q_j`` (eq. 13) and its gradient w.r.t. the newest rates.

    ``q_i`` are the columns of ``Q = sum_s Y_1(nu_s)^T Y_1(nu_s)`` over the window (eq. 14), so
    ``f = |Q 1|^2``. With ``Y_1^T Y_1 = I_w^2 (nu nu^T) kron I_3`` and
    ``(nu nu^T kron I_3) 1 = (1^T nu) (nu kron 1_3)``: ``Q 1 = I_w^2 v kron 1_3`` with
    ``v = sum_s (1^T nu_s) nu_s``, hence ``f = 3 I_w^4 |v|^2`` and, for the newest sample
    ``nu``, ``df/dnu = 6 I_w^4 [(1^T nu) v + (v^T nu) 1]``.

    Parameters
    ----------
    nu_window : (Nb, n) array
        Wheel rates [rad/s] of the window, oldest first; the last row is ``nu(t)``.
    I_w : float
        Wheel spin inertia [kg m^2].

    Returns
    -------
    f : float [(N m s)^4]
    grad : (n,) array
        ``df / dnu(t)``.
    """
    v = nu_window.T @ nu_window.sum(axis=1)
    nu = nu_window[-1]
    I_w4 = I_w**4
    return 3.0 * I_w4 * float(v @ v), 6.0 * I_w4 * (nu.sum() * v + (v @ nu) * np.ones(nu.size))


class LocalGradient:
    """Local-gradient NME of Leve & Jah (eqs. 13-14, the paper's Case 2).

    ``n = -gain * grad / |grad|``, ``grad = df/dnu(t)`` from :func:`excitation_objective` over
    the last ``window`` calls (current one included). The paper gives neither gain, window
    nor normalisation; these choices are ours:

    * sign: with ``nu_dot = D - Gamma n`` the excitation adds ``gain Gamma grad / |grad|`` to
      ``nu_dot``, whose rate of change of ``f`` is ``grad^T Gamma grad / |grad| >= 0``: it
      climbs ``f`` within the null space;
    * ``n`` lies along the full gradient as the paper states; ``Gamma`` removes the part the
      bus would feel. Unit normalisation makes ``|n| = gain``; ``gain = 1`` gives the order-1
      excitation of the paper's Fig. 10;
    * ``window = 10`` samples; ``n = 0`` where the gradient vanishes (all rates zero).

    Parameters
    ----------
    I_w : float
        Wheel spin inertia [kg m^2].
    gain : float
        ``|n|`` [rad/s^2], > 0.
    window : int
        ``Nb``, the number of samples in ``Q`` (eq. 14), >= 1.
    """

    def __init__(self, I_w: float, gain: float = 1.0, window: int = 10):
        self.I_w = require_positive("I_w", I_w)
        self.gain = require_positive("gain", gain)
        if not isinstance(window, (int, np.integer)) or window < 1:
            raise ValueError(f"window must be an integer >= 1 (samples), got {window!r}")
        self.window = int(window)
        self._history: deque[np.ndarray] = deque(maxlen=self.window)

    def plan(self, t: float, theta_hat: np.ndarray, P: np.ndarray | None, nu: np.ndarray, D: np.ndarray) -> np.ndarray:
        """Excitation for this sample; only ``nu`` is used (``f`` does not depend on the rest)."""
        nu = as_wheel_rates(nu)
        if self._history and self._history[-1].size != nu.size:
            raise ValueError(f"nu has {nu.size} wheel rates; earlier calls had {self._history[-1].size} (call reset())")
        self._history.append(nu.copy())
        _, grad = excitation_objective(np.array(self._history), self.I_w)
        norm = np.linalg.norm(grad)
        return np.zeros(nu.size) if norm == 0.0 else -self.gain / norm * grad

    def reset(self) -> None:
        self._history.clear()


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
        if not np.isfinite(t) or t < 0:
            raise ValueError(f"t must be a finite time >= 0 [s], got {t!r}")
        return self.start + (self.floor - self.start) * min(t / self.t_floor, 1.0)


@dataclass(frozen=True, eq=False)
class HorizonProblem:
    """One receding-horizon NME problem (eqs. 6-7), frozen at time t.

    Decision variables ``n_k = n(t+k|t)``, k = 0..Nc-1, flattened row-wise to (Nc n,).
    Prediction (6): ``nu_{k+1} = nu_k + D dT - Gamma n_k dT`` from the measured ``nu_0``;
    ``P_k`` follows (9) at ``nu_k`` from the filter's ``P_0`` (k = 1..Nc). Cost (7):
    ``sum_{k=0..Nc} trace P_k + rho sum_k |n_k|^2``. ``n(t+Nc|t)`` would only add penalty
    (no ``P_k`` in the horizon depends on it), so it is zero and left out.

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
        Excitation weight [(s^2/rad)^2 per unit trace].
    trace_P0 : float
        ``trace P_0`` (a constant of the cost).
    trace_horizon : callable
        ``nus (Nc, n) -> (trace P_k (Nc,), gradient (Nc, n))``, see
        :func:`estimators.covariance.trace_horizon_fn`.
    """

    nu0: np.ndarray
    D: np.ndarray
    Gamma: np.ndarray
    dT: float
    rho: float
    trace_P0: float
    trace_horizon: TraceHorizon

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
        traces, grad_nu = self.trace_horizon(self.predicted_rates(n_seq))
        grad_tail = np.cumsum(grad_nu[::-1], axis=0)[::-1]  # row m: sum over nu_{m+1} .. nu_Nc
        cost = self.trace_P0 + traces.sum() + self.rho * float(np.sum(n_seq**2))
        grad = -self.dT * grad_tail @ self.Gamma + 2.0 * self.rho * n_seq
        return cost, grad.ravel()


@dataclass(frozen=True, eq=False)
class PlanResult:
    """Diagnostics of the last receding-horizon solve."""

    cost: float  # cost (7) at the solution
    n_iter: int  # L-BFGS-B iterations, both starts
    success: bool  # whether the optimiser reported convergence
    kron_path: bool  # whether the covariance prediction used the Kronecker fast path
    n_seq: np.ndarray  # (Nc, n) optimal sequence n(t+k|t) [rad/s^2]


class RecedingHorizon:
    """Receding-horizon NME (Section 3, eqs. 6-7, the paper's Case 3).

    Each call builds a :class:`HorizonProblem` from the filter's covariance, minimises it with
    L-BFGS-B on the exact gradient, warm-started from the previous solution shifted by one
    step (last step repeated) and projected on the current null space, and returns ``n_0``.
    The objective is divided by its value at the start point: L-BFGS-B's tolerances are
    absolute below 1 and ``trace P`` falls by orders of magnitude during a run.

    The cost is not convex: moving the wheels one way or the other along the null space
    gives two basins, and a local solve stays in the one it starts in. Each call therefore
    solves a second time from the reflected solution ``-n`` and keeps the better one
    (twice the work; in the brute-force test case a start from zero finds the worse basin).

    ``Gamma`` is rank one for four wheels; the problem is solved in all ``Nc n`` variables
    anyway (correct for any n >= 4). The gradient's trace part lies in the range of
    ``Gamma`` and the penalty pulls the rest to zero, so the optimum has ``Gamma n_k = n_k``.

    Parameters
    ----------
    I_w : float
        Wheel spin inertia [kg m^2].
    R : (3, 3) array
        Measurement noise covariance used in the prediction (9).
    horizon : int
        ``Nc`` >= 1 (the paper: 10).
    dT : float
        Prediction step [s] (the paper: 1).
    rho : RhoSchedule
        Excitation weight over time.
    max_iter : int
        L-BFGS-B iteration limit per call.
    gtol, ftol : float
        L-BFGS-B tolerances on the normalised objective.

    Attributes
    ----------
    last_result_ : PlanResult or None
    """

    def __init__(
        self,
        I_w: float,
        R: np.ndarray,
        horizon: int = 10,
        dT: float = 1.0,
        rho: RhoSchedule = RhoSchedule(),
        max_iter: int = 200,
        gtol: float = 1e-10,
        ftol: float = 1e-13,
    ):
        self.I_w = require_positive("I_w", I_w)
        self.R = as_covariance(R, 3, "R")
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
        self.reset()

    def reset(self) -> None:
        self._n_seq: np.ndarray | None = None
        self.last_result_: PlanResult | None = None

    def problem(self, t: float, theta_hat: np.ndarray, P: np.ndarray | None, nu: np.ndarray, D: np.ndarray) -> HorizonProblem:
        """The problem (6)-(7) at time ``t`` [s]; arguments as in :meth:`plan`."""
        nu = as_wheel_rates(nu)
        n = nu.size
        theta_hat = as_theta(theta_hat, n, "theta_hat")
        if P is None:
            raise ValueError("P is None: RecedingHorizon predicts the covariance, so pair it with an estimator that has one (RLS)")
        if np.shape(P) != (3 * n, 3 * n):
            raise ValueError(f"P must have shape ({3 * n}, {3 * n}) for {n} wheels, got shape {np.shape(P)}")
        return HorizonProblem(
            nu0=nu,
            D=_as_command(D, n),
            Gamma=nullspace_projector(axes_from_theta(theta_hat)),
            dT=self.dT,
            rho=self.rho(t),
            trace_P0=float(np.trace(P)),
            trace_horizon=trace_horizon_fn(P, self.R, self.I_w),
        )

    def plan(self, t: float, theta_hat: np.ndarray, P: np.ndarray | None, nu: np.ndarray, D: np.ndarray) -> np.ndarray:
        """Solve (6)-(7) and return ``n(t|t)`` (n,) [rad/s^2]."""
        problem = self.problem(t, theta_hat, P, nu, D)
        n = problem.nu0.size
        if self._n_seq is None or self._n_seq.shape[1] != n:
            x0 = np.zeros((self.horizon, n))
        else:
            x0 = np.vstack([self._n_seq[1:], self._n_seq[-1:]]) @ problem.Gamma
        scale = problem.cost_and_grad(x0)[0]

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
        self._n_seq = res.x.reshape(self.horizon, n)
        self.last_result_ = PlanResult(
            cost=float(res.fun) * scale,
            n_iter=int(first.nit + second.nit),
            success=bool(res.success),
            kron_path=problem.trace_horizon.func is trace_horizon_kron,
            n_seq=self._n_seq.copy(),
        )
        return self._n_seq[0].copy()
