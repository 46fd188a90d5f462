"""One identification run: plant -> sensors -> estimator -> planner -> wheel command.

The plant never sees the estimate; the estimator and the planner never see the true axes.
Only the summary compares the two.

At every control instant ``t_k = k control_dt`` (k = 0..N):
1. the sensors measure the true state; for k >= 1 the estimator absorbs
   ``y = C(q)^T H_N - J omega`` (eq. 8) with the measured wheel rates in the regressor
   (the true ones with ``estimator.regressor_rates = "true"``) and the total momentum H_N
   known from t = 0, the paper's assumption ('rls-unknown-H' gets ``-J omega`` and the
   measured attitude instead, and estimates H_N). A lost sample (dropout) is skipped; a
   covariance that lost symmetry or definiteness is repaired;
2. for k < N the planner returns n_k (n = 0 for a step where it fails) and the plant
   holds ``nu_dot = D(t_k) - Gamma(theta_hat) n_k`` (eq. 5) until t_{k+1}.
Every fault handled is counted in the summary and flagged in the series.
"""

from __future__ import annotations

import time
import warnings
from dataclasses import dataclass
from typing import Callable

import numpy as np

from estimators.augmented_momentum import AugmentedMomentumRLS
from estimators.bias_compensated import BiasCompensatedLeastSquares
from estimators.gradient_law import GradientAdaptation
from estimators.identifiability import cumulative_gram, weakest_information
from estimators.measurement import measurement, measurement_covariance
from estimators.regressor import regressor
from estimators.rls import RecursiveLeastSquares
from estimators.unit_axes import project_unit_axes
from testbed.physics.nominal import paper_nominal
from testbed.geometry import axes_from_theta, axis_angles_deg, nullspace_projector, quat_to_dcm, theta_from_axes, unit_axes
from testbed.physics.analytic_plant import AnalyticPlant
from testbed.physics.mujoco_plant import MujocoPlant, PlantInstability
from testbed.planning import LocalGradient, NoExcitation, RecedingHorizon, RhoSchedule, limit_excitation
from testbed.config import Scenario
from testbed.config.scenario import PLANTS
from testbed.physics.sensors import Sensors


PER_COMMAND = ("n", "rho", "drive_error", "planner_fallback")  # series sampled once per command interval (N,)


def make_plant(kind: str, scn: Scenario):
    if kind not in PLANTS:
        raise ValueError(f"--plant must be one of {', '.join(PLANTS)}; got {kind!r}")
    return MujocoPlant(scn.spacecraft) if kind == "mujoco" else AnalyticPlant(scn.spacecraft)


def true_axes(plant) -> np.ndarray:
    """The truth's spin axes (3, n): as MuJoCo compiled them, or the configured unit axes."""
    return plant.G_B if isinstance(plant, MujocoPlant) else plant.cfg.G_B


def noise_covariance(scn: Scenario) -> np.ndarray:
    """R of eq. (8) from the noise levels and J (see estimators.measurement)."""
    sc, se = scn.spacecraft, scn.sensors
    G = None if scn.estimator.R_wheel_model == "paper" else unit_axes(np.array(scn.estimator.theta0).T)
    return measurement_covariance(sc.J_B_array, se.sigma_gyro, se.sigma_wheel, sc.I_spin, G_B=G)


def make_estimator(scn: Scenario, R: np.ndarray):
    e, I_w = scn.estimator, scn.spacecraft.I_spin
    theta0 = theta_from_axes(np.array(e.theta0, dtype=float).T)
    if e.kind == "rls":
        return RecursiveLeastSquares(theta0, e.p0 * np.eye(theta0.size), R, I_w)
    if e.kind == "rls-bc":
        # The true rates carry no noise to compensate.
        sigma = scn.sensors.sigma_wheel if e.regressor_rates == "measured" else 0.0
        return BiasCompensatedLeastSquares(theta0, e.p0, R, I_w, sigma)
    if e.kind == "rls-unknown-H":
        return AugmentedMomentumRLS(theta0, e.p0 * np.eye(theta0.size), R, I_w, pH0=e.pH0)
    return GradientAdaptation(theta0, I_w, gamma=e.gamma)


def make_planner(scn: Scenario, R: np.ndarray):
    p, I_w = scn.planner, scn.spacecraft.I_spin
    if p.kind == "none":
        return NoExcitation()
    if p.kind == "local-gradient":
        return LocalGradient(I_w, gain=p.gain, window=p.window)
    return RecedingHorizon(I_w, R, horizon=p.horizon, dT=scn.control_dt,
                           rho=RhoSchedule(p.rho_start, p.rho_floor, p.rho_t_floor), criterion=p.criterion)


def _plan_or_reason(planner, t, theta_hat, P, nu, D) -> tuple[np.ndarray | None, str]:
    """The planner's excitation, or None and why, when it raised or returned something non-finite."""
    try:
        n = np.asarray(planner.plan(t, theta_hat, P, nu, D), dtype=float)
    except (ValueError, ArithmeticError, np.linalg.LinAlgError) as e:
        return None, f"raised {type(e).__name__}: {e}"
    if n.shape == nu.shape and np.all(np.isfinite(n)):
        return n, ""
    return None, f"returned {n!r}"


@dataclass
class RunResult:
    """Summary (the ``testbed run --json`` object) and time series sampled at t_k.

    ``series`` holds: t (N+1,) [s]; omega_BN_B (N+1, 3) [rad/s]; nu (N+1, n) [rad/s];
    q_BN (N+1, 4) wxyz, the true attitude (``v_N = C(q_BN) v_B``);
    theta_hat (N+1, 3n); theta_error (N+1, 3n); axis_error_deg (N+1, n);
    h_error (N+1, 3) [N m s]; trace_P, max_sigma (N+1,) (NaN without covariance);
    nu_regressor (N+1, n) [rad/s] the rates the estimator absorbed (NaN at k = 0 and dropouts);
    gram_eig (N+1, n) [rad^2/s^2] eigenvalues g_i of the true-rate Gram sum nu nu^T of the
    absorbed samples and info_min_eig (N+1, n) the weakest information eigenvalue
    1/p0 + I_w^2 g_i min eig(R^-1) of each of its directions (estimators.identifiability),
    both ascending; H_N_hat (N+1, 3) [N m s] (NaN unless the estimator estimates H_N);
    n (N, n) [rad/s^2] applied on [t_k, t_k+1); rho (N,) (NaN unless RH-NME);
    drive_error (N,) [rad/s^2] |achieved - commanded| mean wheel acceleration per command;
    planner_fallback (N,) and covariance_repaired (N+1,) flags of the faults handled;
    theta_true (3n,).
    """

    summary: dict
    series: dict


def run(scn: Scenario, plant_kind: str = "mujoco",
        progress: Callable[[int, int], None] | None = None) -> RunResult:
    """Run ``scn`` on the chosen plant and return summary and series.

    A run stopped by Ctrl-C (KeyboardInterrupt) or by a MuJoCo instability returns what it
    completed, with ``summary["status"]`` saying why ("interrupted", "failed: ...").
    """
    wall0 = time.perf_counter()
    N = int(round(scn.duration / scn.control_dt))
    if N < 1 or abs(N * scn.control_dt - scn.duration) > 1e-9 * scn.duration:
        raise ValueError(f"duration = {scn.duration} s must be a whole number of control_dt = {scn.control_dt} s")
    dt = scn.control_dt
    sc = scn.spacecraft
    plant = make_plant(plant_kind, scn)
    R = noise_covariance(scn)
    estimator, planner = make_estimator(scn, R), make_planner(scn, R)
    sensors = Sensors(scn.sensors, np.random.default_rng(scn.seed))
    J = sc.J_B_array
    G_true = true_axes(plant)
    theta_true = theta_from_axes(G_true)

    state = plant.reset(scn.omega0_BN_B, scn.nu0)
    H_N_true = state.H_N.copy()
    estimates_H = isinstance(estimator, AugmentedMomentumRLS)
    H_N_known = np.zeros(3) if estimates_H else H_N_true  # the augmented filter is told nothing
    true_rates = scn.estimator.regressor_rates == "true"
    n_w = sc.n_wheels
    S = {
        "t": np.empty(N + 1), "omega_BN_B": np.empty((N + 1, 3)), "nu": np.empty((N + 1, n_w)),
        "q_BN": np.empty((N + 1, 4)),
        "theta_hat": np.empty((N + 1, 3 * n_w)), "trace_P": np.full(N + 1, np.nan),
        "max_sigma": np.full(N + 1, np.nan), "n": np.zeros((N, n_w)), "rho": np.full(N, np.nan),
        "drive_error": np.zeros(N), "planner_fallback": np.zeros(N, dtype=bool),
        "covariance_repaired": np.zeros(N + 1, dtype=bool),
        "nu_regressor": np.full((N + 1, n_w), np.nan), "H_N_hat": np.full((N + 1, 3), np.nan),
    }
    status, k_done = "completed", 0
    faults = {"planner_fallbacks": 0, "covariance_repairs": 0, "dropouts": 0, "excitation_limited": 0}
    last_valid = None
    try:
        for k in range(N + 1):
            meas = sensors.measure(state)
            if not meas.valid:
                faults["dropouts"] += 1
            elif k > 0:
                C_BN = quat_to_dcm(meas.q_BN)
                y = measurement(C_BN.T @ H_N_known, J, meas.omega_BN_B)
                nu_reg = state.nu if true_rates else meas.nu
                if estimates_H:
                    estimator.update(nu_reg, y, dt, C_BN)
                else:
                    estimator.update(nu_reg, y, dt)
                S["nu_regressor"][k] = nu_reg
                if estimator.P_ is not None and estimator.repair_covariance():
                    faults["covariance_repairs"] += 1
                    S["covariance_repaired"][k] = True
            last_valid = meas if meas.valid else last_valid
            theta_hat, P = estimator.theta_, estimator.P_
            S["t"][k] = k * dt
            S["omega_BN_B"][k], S["nu"][k], S["theta_hat"][k] = state.omega_BN_B, state.nu, theta_hat
            S["q_BN"][k] = state.q_BN
            if estimates_H:
                S["H_N_hat"][k] = estimator.H_N_
            if P is not None:
                S["trace_P"][k] = np.trace(P)
                S["max_sigma"][k] = np.sqrt(np.max(np.diag(P)))
            k_done = k + 1
            if k == N:
                break
            t = k * dt
            D = paper_nominal(t)
            # Plan from the last sample that arrived (the nominal rates before any did).
            nu_meas = last_valid.nu if last_valid is not None else np.zeros(n_w)
            n, reason = _plan_or_reason(planner, t, theta_hat, P, nu_meas, D)
            if n is None:
                if not faults["planner_fallbacks"]:
                    warnings.warn(f"planner failed at t = {t:g} s ({reason}); using n = 0 for that step "
                                  "(later failures are counted, not warned)", RuntimeWarning, stacklevel=2)
                faults["planner_fallbacks"] += 1
                S["planner_fallback"][k] = True
                n = np.zeros(n_w)
            Gamma = nullspace_projector(axes_from_theta(theta_hat))
            if np.isfinite(sc.max_wheel_speed):  # the speed limit as a constraint on the excitation
                n, limited = limit_excitation(n, Gamma, nu_meas, D, dt, sc.max_wheel_speed)
                faults["excitation_limited"] += limited
            S["n"][k] = n
            if isinstance(planner, RecedingHorizon):
                S["rho"][k] = planner.rho(t)
            state = plant.step(D - Gamma @ n, dt)
            S["drive_error"][k] = plant.last_drive_error_
            if progress is not None:
                progress(k + 1, N)
    except KeyboardInterrupt:
        status = "interrupted"
    except PlantInstability as e:
        status = f"failed: {e}"
    # Keep what was completed: samples 0..k_done-1 and the commands between them.
    for key in list(S):
        S[key] = S[key][: max(k_done - 1, 0) if key in PER_COMMAND else k_done]

    S["theta_error"] = S["theta_hat"] - theta_true
    S["axis_error_deg"] = np.array([axis_angles_deg(axes_from_theta(th), G_true) for th in S["theta_hat"]])
    S["h_error"] = np.array([regressor(nu, sc.I_spin) @ e for nu, e in zip(S["nu"], S["theta_error"])])
    S["theta_true"] = theta_true
    absorbed = ~np.isnan(S["nu_regressor"][:, 0])
    gram = cumulative_gram(np.where(absorbed[:, None], S["nu"], 0.0))
    S["gram_eig"] = np.linalg.eigvalsh(gram)
    S["info_min_eig"] = weakest_information(gram, R, sc.I_spin, 1.0 / scn.estimator.p0)
    # Unit-norm axes (|a_i| = 1): the most likely ones under the final covariance.
    P_end = estimator.P_
    unit_axes_deg = None if P_end is None else [
        float(a) for a in axis_angles_deg(axes_from_theta(project_unit_axes(S["theta_hat"][-1], P_end)), G_true)]
    summary = {
        "scenario": scn.name,
        "plant": plant_kind,
        "status": status,
        "duration_s": float(scn.duration),
        "completed_s": float(S["t"][-1]),
        "seed": scn.seed,
        "estimator": scn.estimator.kind,
        "planner": scn.planner.kind,
        "param_error_norm": float(np.linalg.norm(S["theta_error"][-1])),
        "axis_error_deg": [float(a) for a in S["axis_error_deg"][-1]],
        "axis_error_unit_deg": unit_axes_deg,
        "axis_norm": [float(a) for a in np.linalg.norm(axes_from_theta(S["theta_hat"][-1]), axis=0)],
        "regressor_rates": scn.estimator.regressor_rates,
        "H_N_error_norm": float(np.linalg.norm(S["H_N_hat"][-1] - H_N_true)) if estimates_H else None,
        "gram_eig": [float(g) for g in S["gram_eig"][-1]],
        "max_excitation_norm": float(np.linalg.norm(S["n"], axis=1).max(initial=0.0)),
        "max_bus_rate": float(np.linalg.norm(S["omega_BN_B"], axis=1).max()),
        "momentum_error_norm": float(np.linalg.norm(S["h_error"][-1])),
        "trace_P": None if np.isnan(S["trace_P"][-1]) else float(S["trace_P"][-1]),
        "max_sigma": None if np.isnan(S["max_sigma"][-1]) else float(S["max_sigma"][-1]),
        "max_wheel_rate": float(np.abs(S["nu"]).max()),
        "max_drive_accel_err": float(S["drive_error"].max(initial=0.0)),
        "clipped_commands": int(plant.clipped_commands_),
        **faults,
        "wall_s": time.perf_counter() - wall0,
    }
    return RunResult(summary, S)
