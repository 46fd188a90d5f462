"""The parts of a run built from its scenario: truth, sensors, estimator and planner.

:func:`testbed.run.loop.run` builds whatever it is not given from these, so a test or a
benchmark injects its own part and lets the scenario build the rest. The truth and the
sensors come from ``scn.spacecraft`` and ``scn.sensors``; the estimator, its R and the
planner from the filter's model of them (``scn.model_J_B``, ``scn.model_I_w``,
``scn.model_sensors``: the truth's values unless ``[model]`` says otherwise).
:func:`build_parts` builds them all and is the start of a run: everything a run can refuse
before it simulates is refused there (``testbed validate`` and ``testbed run`` both call it).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np

from estimators.augmented_momentum import AugmentedMomentumRLS
from estimators.axes_rates_ekf import AxesRatesEKF
from estimators.bias_compensated import BiasCompensatedLeastSquares
from estimators.gradient_law import GradientAdaptation
from estimators.measurement import measurement_covariance
from estimators.protocol import Estimator
from estimators.rate_filtered_rls import RateFilteredRLS
from estimators.residual_torque_ekf import ResidualTorqueEKF
from estimators.rls import RecursiveLeastSquares
from testbed.config import Scenario
from testbed.config.scenario import PLANTS, RATE_ESTIMATORS
from testbed.config.spacecraft import SpacecraftConfig
from testbed.config.validation import file_key
from testbed.geometry import axes_from_rows, theta_from_axes, unit_axes
from testbed.physics.analytic_plant import AnalyticPlant
from testbed.physics.environment import Environment, make_environment
from testbed.physics.mujoco_plant import MujocoPlant
from testbed.physics.nominal import paper_nominal
from testbed.physics.plant import EngineUnavailable, Plant, steps_in
from testbed.physics.sensors import Sensors
from testbed.planning import ComplementDither, LocalGradient, NoExcitation, Planner, RecedingHorizon, RhoSchedule


def build_plant(kind: str, cfg: SpacecraftConfig, dt: float | None = None,
                environment: Environment | None = None) -> Plant:
    """The engine ``kind`` ("mujoco", "basilisk" or "analytic") for ``cfg`` at the physics step
    ``dt`` [s] (None: the engine's default, 0.01 s, or an MJCF spacecraft's own time step in
    MuJoCo; the analytic twin chooses its own steps), under the external torque of
    ``environment`` (None: the vacuum).

    Basilisk is an optional dependency, imported only here: without it this raises
    :class:`testbed.physics.plant.EngineUnavailable`; for a spacecraft it cannot simulate,
    ValueError saying why.
    """
    if kind == "mujoco":
        return MujocoPlant(cfg, dt, environment=environment)
    if kind == "analytic":
        return AnalyticPlant(cfg, environment=environment)
    if kind == "basilisk":
        try:
            from testbed.physics.basilisk_plant import BasiliskPlant
        except ImportError as e:
            raise EngineUnavailable(str(e)) from None
        return BasiliskPlant(cfg, 0.01 if dt is None else dt, environment=environment)
    raise ValueError(f"unknown plant {kind!r}; choose from {', '.join(PLANTS)}")


def scenario_environment(scn: Scenario) -> Environment | None:
    """The truth's external torque of ``scn`` (None in the vacuum), J the truth's locked inertia."""
    return make_environment(scn.orbit, scn.environment, scn.spacecraft.J_B_array, scn.seed)


def make_plant(scn: Scenario) -> Plant:
    """The truth engine ``scn.plant`` for ``scn.spacecraft`` at ``scn.physics_dt`` (None: its own),
    under ``scn``'s environment."""
    return build_plant(scn.plant, scn.spacecraft, scn.physics_dt, scenario_environment(scn))


def make_sensors(scn: Scenario) -> Sensors:
    """The sensors with one generator seeded by ``scn.seed``."""
    return Sensors(scn.sensors, np.random.default_rng(scn.seed))


def noise_covariance(scn: Scenario) -> np.ndarray:
    """R of eq. (8) from the model's noise levels, J and I_w (see estimators.measurement)."""
    se = scn.model_sensors
    G = None if scn.estimator.R_wheel_model == "paper" else unit_axes(axes_from_rows(scn.estimator.theta0))
    # Estimated rates: what remains of the tachometer noise falls as 1/k and is left out here
    # (the estimator itself adds it to every sample's R).
    sigma_wheel = 0.0 if scn.estimator.kind in RATE_ESTIMATORS else se.sigma_wheel
    return measurement_covariance(scn.model_J_B, se.sigma_gyro, sigma_wheel, scn.model_I_w, G_B=G)


def make_estimator(scn: Scenario, R: np.ndarray) -> Estimator:
    e, I_w = scn.estimator, scn.model_I_w
    theta0 = theta_from_axes(axes_from_rows(e.theta0))
    if e.kind == "rls":
        return RecursiveLeastSquares(theta0, e.p0 * np.eye(theta0.size), R, I_w)
    if e.kind == "rls-bc":
        # The true rates carry no noise to compensate.
        sigma = scn.model_sensors.sigma_wheel if e.regressor_rates == "measured" else 0.0
        return BiasCompensatedLeastSquares(theta0, e.p0, R, I_w, sigma)
    if e.kind == "ekf-axes-rates" and e.sigma_torque0 > 0:
        se = scn.model_sensors
        return ResidualTorqueEKF(theta0, e.p0 * np.eye(theta0.size), scn.model_J_B, se.sigma_gyro, se.sigma_wheel,
                                 e.sigma_drive, I_w, e.sigma_torque0, e.torque_walk, e.residual_frame)
    if e.kind in RATE_ESTIMATORS:
        se = scn.model_sensors
        cls = RateFilteredRLS if e.kind == "rls-rate-filter" else AxesRatesEKF
        return cls(theta0, e.p0 * np.eye(theta0.size), scn.model_J_B, se.sigma_gyro, se.sigma_wheel, e.sigma_drive, I_w)
    if e.kind == "rls-unknown-H":
        return AugmentedMomentumRLS(theta0, e.p0 * np.eye(theta0.size), R, I_w, pH0=e.pH0)
    return GradientAdaptation(theta0, I_w, gamma=e.gamma)


def nominal_command(scn: Scenario) -> Callable[[float], np.ndarray]:
    """``D(t)`` of ``scn``'s run (n,) [rad/s^2]: what the loop commands beside the excitation,
    and what the complement dither looks ahead at."""
    n_w = scn.spacecraft.n_wheels
    return lambda t: paper_nominal(t, n_w)


def make_planner(scn: Scenario, R: np.ndarray) -> Planner:
    p, I_w = scn.planner, scn.model_I_w
    if p.kind == "none":
        return NoExcitation()
    if p.kind == "local-gradient":
        return LocalGradient(I_w, gain=p.gain, window=p.window)
    planner = RecedingHorizon(I_w, R, horizon=p.horizon, dT=scn.control_dt,
                              rho=RhoSchedule(p.rho_start, p.rho_floor, p.rho_t_floor), criterion=p.criterion,
                              information=p.information, max_norm=p.max_excitation)
    if p.dither_max_bus_rate > 0:
        return ComplementDither(planner, scn.model_J_B, I_w, scn.control_dt, nominal_command(scn),
                                p.dither_max_bus_rate, p.dither_period, p.dither_max_accel, p.dither_start,
                                p.max_excitation)
    return planner


MAX_PHYSICS_STEPS = 10**8  # duration / physics step: about 20 min of MuJoCo at 11.5 us per RK4 step


@dataclass(frozen=True)
class Parts:
    """What :func:`testbed.run.loop.run` takes as injectable parts, built from one scenario."""

    plant: Plant
    sensors: Sensors
    estimator: Estimator
    planner: Planner


def _noise_keys(scn: Scenario) -> str:
    """The keys whose values make R: the [model]'s where it sets them, else the sensors'."""
    return " and ".join(
        f"{file_key(f'model.{k}') if getattr(scn.model, k) is not None else file_key(f'sensors.{k}')} = "
        f"{getattr(scn.model_sensors, k):g}" for k in ("sigma_gyro", "sigma_wheel"))


def build_parts(scn: Scenario) -> Parts:
    """Build every part of ``scn``'s run: the start-of-run checks.

    Beyond what the configuration validates on its own, a run needs a positive-definite
    measurement covariance R (every run reports its information eigenvalues through R), a
    control interval that is a whole number of the truth plant's physics steps, at most
    :data:`MAX_PHYSICS_STEPS` of those, and wheels whose viscous time constant is longer
    than one physics step (an explicit step beyond it is unstable).

    Raises
    ------
    ValueError
        Naming the scenario-file keys to change (:class:`EngineUnavailable` for an engine
        this installation lacks).
    """
    R = noise_covariance(scn)
    try:
        np.linalg.cholesky(R)
    except np.linalg.LinAlgError:
        raise ValueError(f"{_noise_keys(scn)} give a measurement covariance R (eq. 8"
                         f"{f', the gyro term only for {scn.estimator.kind}' if scn.estimator.kind in RATE_ESTIMATORS else ''}"
                         f") that is not positive definite (smallest eigenvalue {np.linalg.eigvalsh(R)[0]:.3g} "
                         "(N m s)^2); raise the noise level") from None
    plant = make_plant(scn)
    dt = getattr(plant, "dt", None)  # a fixed-step engine; the analytic twin integrates adaptively
    if dt is not None:
        try:
            steps_in(scn.control_dt, dt)
        except ValueError:
            raise ValueError(f"control_dt = {scn.control_dt:g} s must be a whole number of the {plant.engine} "
                             f"plant's {dt:g} s physics step") from None
        if scn.duration / dt > MAX_PHYSICS_STEPS:
            raise ValueError(f"duration = {scn.duration:g} s is {scn.duration / dt:.3g} physics steps of {dt:g} s; "
                             f"a run takes at most {MAX_PHYSICS_STEPS:.0e} (shorten duration or lengthen physics_dt)")
        sc = scn.spacecraft
        I_w = sc.I_w_array.min()
        if sc.wheel_viscous_friction * dt > I_w:
            raise ValueError(f"{file_key('spacecraft.wheel_viscous_friction')} = {sc.wheel_viscous_friction:g} N m s/rad "
                             f"gives the wheels a time constant {file_key('spacecraft.I_w')} / viscous_friction = "
                             f"{I_w / sc.wheel_viscous_friction:.3g} s, shorter than the {plant.engine} plant's "
                             f"{dt:g} s physics step: at most I_w / {dt:g} s = {I_w / dt:.3g} N m s/rad")
    return Parts(plant=plant, sensors=make_sensors(scn), estimator=make_estimator(scn, R),
                 planner=make_planner(scn, R))
