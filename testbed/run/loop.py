"""One identification run: plant -> sensors -> estimator -> planner -> wheel command.

The plant never sees the estimate; the estimator and the planner never see the true axes.
Only the summary compares the two.

At every control instant ``t_k = k control_dt`` (k = 0..N):
1. the sensors measure the true state; for k >= 1 the estimator absorbs
   ``y = C(q)^T H_N - J omega`` (eq. 8) with the measured wheel rates in the regressor
   (the true ones with ``estimator.regressor_rates = "true"``) and the total momentum H_N
   known from t = 0, the paper's assumption (an estimator that estimates H_N gets
   ``-J omega`` and the measured attitude instead). ``J`` is the filter's model of the
   locked inertia (``scn.model_J_B``), which a mismatch study sets apart from the truth's. A
   lost sample (dropout) is skipped; a covariance that lost symmetry or definiteness is
   repaired;
2. for k < N the planner returns n_k (n = 0 for a step where it fails numerically) and the
   plant holds ``nu_dot = D(t_k) - Gamma(theta_hat) n_k`` (eq. 5) until t_{k+1}; ``Gamma``
   projects on the null space of the model's ``G diag(I_w)``.
Every fault handled is counted in the summary and flagged in the series.
"""

from __future__ import annotations

import time
import warnings
from typing import Callable

import numpy as np

from estimators.consistency import nees
from estimators.identifiability import cumulative_gram, weakest_information
from estimators.measurement import measurement
from estimators.protocol import Estimator, UpdateContext
from estimators.regressor import all_finite, spin_inertia_scale
from estimators.unit_axes import project_unit_axes
from testbed.config import Scenario
from testbed.geometry import axes_from_theta, axis_angles_deg, nullspace_projector, quat_to_dcm, theta_from_axes
from testbed.physics.plant import Plant, PlantInstability
from testbed.physics.sensors import Sensors
from testbed.planning import Planner, limit_excitation
from testbed.run.inorbit import InOrbit
from testbed.run.parts import build_parts, noise_covariance, nominal_command
from testbed.run.results import RunResult, RunSeries, RunSummary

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


def run(scenario: Scenario, *, plant: Plant | None = None, estimator: Estimator | None = None,
        planner: Planner | None = None, sensors: Sensors | None = None,
        recorder: Callable[[RunResult], None] | None = None,
        progress: Callable[[int, int], None] | None = None) -> RunResult:
    """Run ``scenario`` and return its summary and series.

    Parts not given are built from the scenario (:func:`testbed.run.parts.build_parts`, which
    refuses what cannot run with a ValueError before anything is simulated); a given part
    replaces the scenario's (its noise covariance, spacecraft and seed are then the part's
    own business). ``recorder`` receives the finished result: the series are written in
    columns once, which costs milliseconds where logging every step would cost seconds.
    ``progress(k, N)`` is called after each command.

    A run stopped by Ctrl-C (KeyboardInterrupt), a plant instability or a numerical failure
    (``ArithmeticError``, ``LinAlgError``) returns what it completed, with ``summary.status``
    saying why ("interrupted", "failed: ...").
    """
    scn = scenario
    wall0 = time.perf_counter()
    N = scn.control_steps
    dt = scn.control_dt
    sc = scn.spacecraft
    R = noise_covariance(scn)
    if None in (plant, estimator, planner, sensors):
        built = build_parts(scn)  # the start-of-run checks, as `testbed validate` makes them
        plant = built.plant if plant is None else plant
        estimator = built.estimator if estimator is None else estimator
        planner = built.planner if planner is None else planner
        sensors = built.sensors if sensors is None else sensors
    J = scn.model_J_B
    I_w = scn.model_I_w
    I_ref, inertia_scale = spin_inertia_scale(I_w)
    G_true = plant.G_B
    theta_true = theta_from_axes(G_true)

    state = plant.reset(scn.omega0_BN_B, scn.nu0)
    H_N_true = state.H_N.copy()
    estimates_H = estimator.estimates_momentum
    H_N_known = np.zeros(3) if estimates_H else H_N_true  # such an estimator is told nothing
    # In orbit: the measurement's momentum, the in-orbit record (testbed.run.inorbit); None in the vacuum.
    # A bus-rate-predicting planner also needs a known non-zero momentum.
    told_momentum = hasattr(planner, "momentum_B") and np.linalg.norm(H_N_true) > 0
    orbit = InOrbit(scn, plant, H_N_true, N + 1) if scn.in_orbit or told_momentum else None
    true_rates = scn.estimator.regressor_rates == "true"
    n_w = sc.n_wheels
    S = {
        "t": np.empty(N + 1), "omega_BN_B": np.empty((N + 1, 3)), "nu": np.empty((N + 1, n_w)),
        "q_BN": np.empty((N + 1, 4)),
        "theta_hat": np.empty((N + 1, 3 * n_w)), "n": np.zeros((N, n_w)), "rho": np.full(N, np.nan),
        "drive_error": np.zeros(N), "planner_fallback": np.zeros(N, dtype=bool),
        "covariance_repaired": np.zeros(N + 1, dtype=bool),
        "nu_regressor": np.full((N + 1, n_w), np.nan), "H_N_hat": np.full((N + 1, 3), np.nan),
    }
    P_diag = None  # (N + 1, dim P) diagonals of P: trace_P and max_sigma come from them after the loop
    # The commanded change of the wheel rates since the last absorbed sample (what the flight
    # computer knows it asked for), for estimators that estimate the rates themselves.
    nu_cmd_change, elapsed_s = np.zeros(n_w), 0.0
    status, k_done = "completed", 0
    faults = {"planner_fallbacks": 0, "covariance_repairs": 0, "dropouts": 0, "excitation_limited": 0}
    last_valid = None
    nominal = nominal_command(scn)
    # Per-step constants, bound once (the loop runs N times).
    in_null_space, speed_limited = planner.in_null_space, bool(np.isfinite(sc.max_wheel_speed))
    try:
        for k in range(N + 1):
            meas = sensors.measure(state)
            if orbit is not None and meas.valid and not estimates_H:
                H_N_known = orbit.measured_momentum(k * dt, meas.q_BN)
            if not meas.valid:
                faults["dropouts"] += 1
            elif k > 0:
                C_BN = quat_to_dcm(meas.q_BN)
                y = measurement(C_BN.T @ H_N_known, J, meas.omega_BN_B)
                nu_reg = state.nu if true_rates else meas.nu
                estimator.update(nu_reg, y, dt, UpdateContext(C_BN=C_BN, nu_cmd_change=nu_cmd_change,
                                                              elapsed_s=elapsed_s))
                nu_cmd_change, elapsed_s = np.zeros(n_w), 0.0
                S["nu_regressor"][k] = nu_reg if estimator.nu_hat_ is None else estimator.nu_hat_
                if estimator.repair_covariance():
                    faults["covariance_repairs"] += 1
                    S["covariance_repaired"][k] = True
            last_valid = meas if meas.valid else last_valid
            if orbit is not None:
                orbit.record(k, state, None if last_valid is None else last_valid.q_BN, estimator, planner)
            theta_hat, P = estimator.theta_, estimator.P_
            S["t"][k] = k * dt
            S["omega_BN_B"][k], S["nu"][k], S["theta_hat"][k] = state.omega_BN_B, state.nu, theta_hat
            S["q_BN"][k] = state.q_BN
            if estimates_H:
                S["H_N_hat"][k] = estimator.H_N_
            if P is not None:
                if P_diag is None:
                    P_diag = np.full((N + 1, P.shape[0]), np.nan)
                P_diag[k] = P.diagonal()
            k_done = k + 1
            if k == N:
                break
            t = k * dt
            D = nominal(t)
            # Plan from the estimator's own rates where it has them, else from the last sample that
            # arrived (the nominal rates before any did).
            nu_meas = last_valid.nu if last_valid is not None else np.zeros(n_w)
            if estimator.nu_hat_ is not None:
                nu_meas = estimator.nu_hat_
            n, reason = _plan_or_reason(planner, t, theta_hat, P, nu_meas, D)
            if n is None:
                if not faults["planner_fallbacks"]:
                    warnings.warn(f"planner failed at t = {t:g} s ({reason}); using n = 0 for that step "
                                  "(later failures are counted, not warned)", RuntimeWarning, stacklevel=2)
                faults["planner_fallbacks"] += 1
                S["planner_fallback"][k] = True
                n = np.zeros(n_w)
            # n acts through the null-space projector, or as it is for a planner that may move the bus.
            Gamma = nullspace_projector(axes_from_theta(theta_hat), inertia_scale) if in_null_space else np.eye(n_w)
            if speed_limited:  # the speed limit as a constraint on the excitation
                n, limited = limit_excitation(n, Gamma, nu_meas, D, dt, sc.max_wheel_speed)
                faults["excitation_limited"] += limited
            S["n"][k] = n
            weight = planner.excitation_weight(t)
            if weight is not None:
                S["rho"][k] = weight
            nu_dot_cmd = D - Gamma @ n
            state = plant.step(nu_dot_cmd, dt)
            nu_cmd_change, elapsed_s = nu_cmd_change + nu_dot_cmd * dt, elapsed_s + dt
            S["drive_error"][k] = plant.last_drive_error_
            if progress is not None:
                progress(k + 1, N)
    except KeyboardInterrupt:
        status = "interrupted"
    except PlantInstability as e:
        status = f"failed: {e}"
    except NUMERICAL_FAILURES as e:  # an estimator or plant that broke down numerically: keep what came before
        status = f"failed: {type(e).__name__} at t = {(k_done - 1) * dt:g} s: {e}"
    P_diag = np.full((N + 1, 1), np.nan) if P_diag is None else P_diag
    S["trace_P"], S["max_sigma"] = P_diag.sum(axis=1), np.sqrt(P_diag.max(axis=1))
    # Keep what was completed: samples 0..k_done-1 and the commands between them.
    for key in list(S):
        S[key] = S[key][: max(k_done - 1, 0) if key in RunSeries.PER_COMMAND else k_done]

    theta_error = S["theta_hat"] - theta_true
    absorbed = ~np.isnan(S["nu_regressor"][:, 0])
    # The information in scaled rates, one reference inertia (estimators.regressor).
    gram = cumulative_gram(np.where(absorbed[:, None], S["nu"] * inertia_scale, 0.0))
    series = RunSeries(
        **S, theta_true=theta_true, theta_error=theta_error,
        axis_error_deg=axis_angles_deg(np.swapaxes(S["theta_hat"].reshape(k_done, n_w, 3), 1, 2), G_true),
        h_error=np.einsum("kn,kni->ki", S["nu"] * I_w, theta_error.reshape(k_done, n_w, 3)),  # Y_1(nu_k) e_k (eq. 4)
        gram_eig=np.linalg.eigvalsh(gram),
        info_min_eig=weakest_information(gram, R, I_ref, 1.0 / scn.estimator.p0),
        **({} if orbit is None else orbit.series(k_done)))
    summary = _summarise(scn, plant, estimator, series, status, faults, H_N_true, wall0,
                         {} if orbit is None else orbit.summary(k_done, estimator, theta_true))
    result = RunResult(summary, series)
    if recorder is not None:
        recorder(result)
    return result


def _optional(x: float) -> float | None:
    return None if np.isnan(x) else float(x)


def _summarise(scn: Scenario, plant: Plant, estimator: Estimator, S: RunSeries, status: str, faults: dict,
               H_N_true: np.ndarray, wall0: float, in_orbit: dict) -> RunSummary:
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
        estimator=scn.estimator.kind,
        planner=scn.planner.kind,
        # Row-wise, as the recording's series computes it, so the two agree bit for bit.
        param_error_norm=float(np.linalg.norm(S.theta_error[-1:], axis=1)[0]),
        axis_error_deg=[float(a) for a in S.axis_error_deg[-1]],
        axis_error_unit_deg=unit_axes_deg,
        axis_norm=[float(a) for a in np.linalg.norm(axes_from_theta(S.theta_hat[-1]), axis=0)],
        regressor_rates=scn.estimator.regressor_rates,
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
        wall_s=time.perf_counter() - wall0,
        **in_orbit,
    )
