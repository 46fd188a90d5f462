"""One identification run: plant -> sensors -> estimator -> planner -> wheel command.

The plant never sees the estimate; the estimator and the planner never see the true axes.
The truth reaches the flight side only where a part says so: the momentum model told the
initial H_N (the paper's assumption) and, for the errors-in-variables reference, the flight
model's ``regressor_rates = "true"``. Only the summary compares estimate and truth.

At every control instant ``t_k = k control_dt`` (k = 0..N):
1. the sensors measure the true state; for k >= 1 the estimator absorbs
   ``y = C(q)^T H_N - J omega`` (eq. 8) with the measured wheel rates in the regressor (the
   true ones where the flight model says so), H_N from the momentum model
   (:mod:`testbed.run.momentum`: known from t = 0, or nothing told to an estimator that
   estimates it) and ``J`` the flight model's locked inertia (the ``[model]``'s where a
   mismatch study sets it apart from the truth's). A lost sample (dropout) is skipped; a
   covariance that lost symmetry or definiteness is repaired;
2. for k < N the planner returns n_k (n = 0 for a step where it fails numerically) and the
   plant holds ``nu_dot = D(t_k) - Gamma(theta_hat) n_k`` (eq. 5) until t_{k+1}, with D the
   controller part's command: the nominal D(t) open loop (the paper's), or the attitude
   controller's allocated torque from the last measurement that arrived and theta_hat;
   ``Gamma`` projects on the null space of the model's ``G diag(I_w)``.
A controlled run starts on its reference, turning with it (``omega0_BN_B`` beyond its rate; the
hold and the slews start at the identity, at rest). Its summary adds the controller's section
(:mod:`testbed.run.control_summary`: its pointing, and the payoff slews flown after it).
Every fault handled is counted in the summary and flagged in the series. The run is written
as allocate (a :class:`~testbed.run.results.SeriesBuffer` for every row), step (sample,
command) and finish (the series and the summary from the completed rows).
"""

from __future__ import annotations

import time
import warnings
from typing import Callable

import numpy as np

from estimators.consistency import nees
from estimators.identifiability import cumulative_gram, weakest_information
from estimators.measurement import measurement
from estimators.protocol import UpdateContext
from estimators.regressor import all_finite, spin_inertia_scale
from estimators.unit_axes import project_unit_axes
from testbed.config import Scenario
from testbed.geometry import axes_from_theta, axis_angles_deg, nullspace_projector, quat_to_dcm, theta_from_axes
from testbed.physics.plant import PlantInstability, PlantState
from testbed.planning import Planner, limit_excitation
from testbed.control.attitude import pointing_error
from testbed.run.control_summary import control_section
from testbed.run.inorbit import InOrbit
from testbed.run.parts import Parts, build_parts, part_name
from testbed.run.results import RunResult, RunSeries, RunSummary, SeriesBuffer

# What a planner may fail with numerically; anything else is a bug and propagates.
NUMERICAL_FAILURES = (ArithmeticError, np.linalg.LinAlgError)


def _plan_or_reason(planner: Planner, t, theta_hat, P, nu, D) -> tuple[np.ndarray | None, str]:
    """The planner's excitation, or None and why, when it failed numerically or returned something non-finite."""
    if not (all_finite(theta_hat) and (P is None or all_finite(P))):
        return None, "the estimate or its covariance is not finite"
    try:
        n = np.asarray(planner.plan(t, theta_hat, P, nu, D), dtype=float)
    except NUMERICAL_FAILURES as e:
        return None, f"raised {type(e).__name__}: {e}"
    if n.shape == nu.shape and all_finite(n):
        return n, ""
    return None, f"returned {n!r}"


def run(scenario: Scenario, parts: Parts | None = None, *, progress: Callable[[int, int], None] | None = None,
        **given) -> RunResult:
    """Run ``scenario`` with ``parts`` and return its summary and series.

    ``parts`` (:class:`~testbed.run.parts.Parts`) are every part of the run; without them the
    parts ``given`` by name (``plant=``, ``estimator=``, ... the fields of ``Parts``) are used
    as they are and the others built from the scenario (:func:`~testbed.run.parts.build_parts`,
    which refuses what cannot run with a ValueError before anything is simulated). Everything
    the loop uses comes from the parts: the scenario gives only the run's clock (duration,
    control_dt), the initial state, and the labels of what is not a part (name, seed); the
    summary labels the estimator and the planner by their own names
    (:func:`~testbed.run.parts.part_name`). ``progress(k, N)`` is called after each command.

    A run stopped by Ctrl-C (KeyboardInterrupt), a plant instability or a numerical failure
    (``ArithmeticError``, ``LinAlgError``) returns what it completed, with ``summary.status``
    saying why ("interrupted", "failed: ...").
    """
    wall0 = time.perf_counter()
    if parts is None:
        parts = build_parts(scenario, **given)
    elif given:
        raise TypeError(f"run() takes parts or parts by name, not both (got {', '.join(given)})")
    N, dt = scenario.control_steps, scenario.control_dt
    q0_BN, omega0_BN_B = parts.controller.start(scenario.omega0_BN_B)  # a controlled run: on its reference
    state = parts.plant.reset(omega0_BN_B, scenario.nu0, q0_BN)
    H_N_true = state.H_N.copy()  # the truth's, for the summary
    parts.momentum.start(H_N_true)  # the paper's assumption, where the momentum model makes it
    # In orbit, or a bus-rate-predicting planner with a known non-zero momentum: the in-orbit record.
    told_momentum = hasattr(parts.planner, "momentum_B") and np.linalg.norm(H_N_true) > 0
    orbit = InOrbit(scenario, parts, H_N_true, N + 1) if scenario.in_orbit or told_momentum else None
    loop = _ControlLoop(parts, dt, SeriesBuffer(N, parts.model.n_wheels), orbit)
    status, k_done = "completed", 0
    try:
        for k in range(N + 1):
            loop.sample(k, state)
            k_done = k + 1
            if k == N:
                break
            state = loop.command(k)
            if progress is not None:
                progress(k + 1, N)
    except KeyboardInterrupt:
        status = "interrupted"
    except PlantInstability as e:
        status = f"failed: {e}"
    except NUMERICAL_FAILURES as e:  # an estimator or plant that broke down numerically: keep what came before
        status = f"failed: {type(e).__name__} at t = {(k_done - 1) * dt:g} s: {e}"
    series = _series(parts, loop.buffer.finish(k_done), k_done, {} if orbit is None else orbit.series(k_done))
    in_orbit = {} if orbit is None else orbit.summary(k_done, series.theta_true)
    control = None if parts.controller.reference is None or status != "completed" else control_section(
        scenario, parts.controller, series, loop.inertia_scale, parts.estimator.P_)
    return RunResult(_summarise(scenario, parts, series, status, loop.faults, H_N_true, wall0, control, in_orbit),
                     series)


class _ControlLoop:
    """One run's steps: :meth:`sample` at every control instant, :meth:`command` between them,
    into one :class:`SeriesBuffer` (see the module docstring)."""

    def __init__(self, parts: Parts, dt: float, buffer: SeriesBuffer, orbit: InOrbit | None = None):
        m = parts.model
        self.plant, self.sensors, self.estimator, self.planner = parts.plant, parts.sensors, parts.estimator, parts.planner
        self.controller = parts.controller
        self.controller.reset()
        self.nominal, self.momentum, self.J_B, self.dt, self.buffer = parts.nominal, parts.momentum, m.J_B, dt, buffer
        self.true_rates, self.n_w, self.max_wheel_speed = m.regressor_rates == "true", m.n_wheels, m.max_wheel_speed
        self.inertia_scale = spin_inertia_scale(m.I_w)[1]
        self.in_null_space, self.speed_limited = parts.planner.in_null_space, bool(np.isfinite(m.max_wheel_speed))
        self.orbit = orbit  # the in-orbit record (testbed.run.inorbit), None in the vacuum
        self.faults = {"planner_fallbacks": 0, "covariance_repairs": 0, "dropouts": 0, "excitation_limited": 0}
        self.last_valid = None  # the last sample that arrived
        # The commanded change of the wheel rates since the last absorbed sample (what the flight
        # computer knows it asked for), for estimators that estimate the rates themselves.
        self.nu_cmd_change, self.elapsed_s = np.zeros(self.n_w), 0.0

    def sample(self, k: int, state: PlantState) -> None:
        """Measure ``state`` at t_k, let the estimator absorb it (k >= 1), record sample k."""
        est, S, dt = self.estimator, self.buffer, self.dt
        meas = self.sensors.measure(state)
        if not meas.valid:
            self.faults["dropouts"] += 1
            S.sample_lost[k] = True
        else:  # what the flight computer saw, for `testbed export`
            S.omega_meas_B[k], S.nu_meas[k], S.q_meas_BN[k] = meas.omega_BN_B, meas.nu, meas.q_BN
        if meas.valid:  # the momentum model sees every sample's attitude (one that propagates needs t = 0)
            C_BN = quat_to_dcm(meas.q_BN)
            H_N = self.momentum.at(k * dt, C_BN)
        if meas.valid and k > 0:
            y = measurement(C_BN.T @ H_N, self.J_B, meas.omega_BN_B)
            nu_reg = state.nu if self.true_rates else meas.nu
            est.update(nu_reg, y, dt, UpdateContext(C_BN=C_BN, nu_cmd_change=self.nu_cmd_change,
                                                    elapsed_s=self.elapsed_s))
            self.nu_cmd_change, self.elapsed_s = np.zeros(self.n_w), 0.0
            S.nu_regressor[k] = nu_reg if est.nu_hat_ is None else est.nu_hat_
            if est.repair_covariance():
                self.faults["covariance_repairs"] += 1
                S.covariance_repaired[k] = True
        if meas.valid:
            self.last_valid = meas
        self.theta_hat, self.P = theta_hat, P = est.theta_, est.P_
        S.t[k] = k * dt
        S.omega_BN_B[k], S.nu[k], S.theta_hat[k] = state.omega_BN_B, state.nu, theta_hat
        S.q_BN[k] = state.q_BN
        if self.controller.reference is not None:
            S.pointing_error[k] = pointing_error(state.q_BN, self.controller.reference(k * dt).q_RN)
        if est.estimates_momentum:
            S.H_N_hat[k] = est.H_N_
        if P is not None:
            S.record_covariance(k, P)
        if self.orbit is not None:
            self.orbit.record(k, state, None if self.last_valid is None else self.last_valid.q_BN)

    def command(self, k: int) -> PlantState:
        """Plan n_k, hold ``nu_dot = D(t_k) - Gamma(theta_hat) n_k`` (eq. 5) until t_{k+1}; the state then."""
        S, dt, theta_hat, planner = self.buffer, self.dt, self.theta_hat, self.planner
        t = k * dt
        D = self.controller.wheel_command(t, self.last_valid, theta_hat, self.P)
        if self.controller.reference is not None:
            S.control_torque_B[k] = self.controller.last_L_B
        # Plan from the estimator's own rates where it has them, else from the last sample that
        # arrived (the nominal rates before any did).
        nu_meas = self.last_valid.nu if self.last_valid is not None else np.zeros(self.n_w)
        if self.estimator.nu_hat_ is not None:
            nu_meas = self.estimator.nu_hat_
        n, reason = _plan_or_reason(planner, t, theta_hat, self.P, nu_meas, D)
        if n is None:
            if not self.faults["planner_fallbacks"]:
                warnings.warn(f"planner failed at t = {t:g} s ({reason}); using n = 0 for that step "
                              "(later failures are counted, not warned)", RuntimeWarning, stacklevel=3)
            self.faults["planner_fallbacks"] += 1
            S.planner_fallback[k] = True
            n = np.zeros(self.n_w)
        # n acts through the null-space projector, or as it is for a planner that may move the bus.
        Gamma = (nullspace_projector(axes_from_theta(theta_hat), self.inertia_scale) if self.in_null_space
                 else np.eye(self.n_w))
        if self.speed_limited:  # the speed limit as a constraint on the excitation
            n, limited = limit_excitation(n, Gamma, nu_meas, D, dt, self.max_wheel_speed)
            self.faults["excitation_limited"] += limited
        S.n[k] = n
        weight = planner.excitation_weight(t)
        if weight is not None:
            S.rho[k] = weight
        nu_dot_cmd = D - Gamma @ n
        S.nu_dot_cmd[k] = nu_dot_cmd
        state = self.plant.step(nu_dot_cmd, dt)
        self.nu_cmd_change, self.elapsed_s = self.nu_cmd_change + nu_dot_cmd * dt, self.elapsed_s + dt
        S.drive_error[k] = self.plant.last_drive_error_
        return state


def _series(parts: Parts, S: dict[str, np.ndarray], k_done: int, in_orbit: dict) -> RunSeries:
    """The completed rows ``S`` (:meth:`SeriesBuffer.finish`) with what follows from them and the truth's axes."""
    m, G_true = parts.model, parts.plant.G_B
    theta_true, n_w = theta_from_axes(G_true), m.n_wheels
    theta_error = S["theta_hat"] - theta_true
    absorbed = ~np.isnan(S["nu_regressor"][:, 0])
    # The information in scaled rates, one reference inertia (estimators.regressor).
    I_ref, inertia_scale = spin_inertia_scale(m.I_w)
    gram = cumulative_gram(np.where(absorbed[:, None], S["nu"] * inertia_scale, 0.0))
    return RunSeries(
        **S, theta_true=theta_true, theta_error=theta_error,
        axis_error_deg=axis_angles_deg(np.swapaxes(S["theta_hat"].reshape(k_done, n_w, 3), 1, 2), G_true),
        h_error=np.einsum("kn,kni->ki", S["nu"] * m.I_w, theta_error.reshape(k_done, n_w, 3)),  # Y_1(nu_k) e_k (eq. 4)
        gram_eig=np.linalg.eigvalsh(gram),
        info_min_eig=weakest_information(gram, m.R, I_ref, m.prior_information), **in_orbit)


def _optional(x: float) -> float | None:
    return None if np.isnan(x) else float(x)


def _summarise(scn: Scenario, parts: Parts, S: RunSeries, status: str, faults: dict, H_N_true: np.ndarray,
               wall0: float, control: dict | None, in_orbit: dict) -> RunSummary:
    plant, estimator = parts.plant, parts.estimator
    G_true = axes_from_theta(S.theta_true)
    # Unit-norm axes (|a_i| = 1): the most likely ones under the final covariance.
    P_end = estimator.P_
    unit_axes_deg = None if P_end is None else [
        float(a) for a in axis_angles_deg(axes_from_theta(project_unit_axes(S.theta_hat[-1], P_end)), G_true)]
    return RunSummary(
        scenario=scn.name,
        plant=plant.engine,
        status=status,
        duration_s=float(scn.duration),
        completed_s=float(S.t[-1]),
        seed=scn.seed,
        estimator=part_name(estimator),
        planner=part_name(parts.planner),
        # Row-wise, as the recording's series computes it, so the two agree bit for bit.
        param_error_norm=float(np.linalg.norm(S.theta_error[-1:], axis=1)[0]),
        axis_error_deg=[float(a) for a in S.axis_error_deg[-1]],
        axis_error_unit_deg=unit_axes_deg,
        axis_norm=[float(a) for a in np.linalg.norm(axes_from_theta(S.theta_hat[-1]), axis=0)],
        regressor_rates=parts.model.regressor_rates,
        H_N_error_norm=float(np.linalg.norm(S.H_N_hat[-1] - H_N_true)) if estimator.estimates_momentum else None,
        gram_eig=[float(g) for g in S.gram_eig[-1]],
        max_excitation_norm=float(np.linalg.norm(S.n, axis=1).max(initial=0.0)),
        max_bus_rate=float(np.linalg.norm(S.omega_BN_B, axis=1).max()),
        momentum_error_norm=float(np.linalg.norm(S.h_error[-1])),
        trace_P=_optional(S.trace_P[-1]),
        max_sigma=_optional(S.max_sigma[-1]),
        theta_nees=None if P_end is None else nees(S.theta_hat[-1], S.theta_true, P_end),
        max_wheel_rate=float(np.abs(S.nu).max()),
        max_drive_accel_err=float(S.drive_error.max(initial=0.0)),
        clipped_commands=int(plant.clipped_commands_),
        **faults,
        theta_hat=[float(x) for x in S.theta_hat[-1]],
        theta_true=[float(x) for x in S.theta_true],
        control=control,
        wall_s=time.perf_counter() - wall0,
        **in_orbit,
    )
