"""The parts of a run built from its scenario: truth, sensors, estimator and planner.

:func:`testbed.run.loop.run` builds whatever it is not given from these, so a test or a
benchmark injects its own part and lets the scenario build the rest. :func:`build_parts`
builds them all and is the start of a run: everything a run can refuse before it simulates
is refused there (``testbed validate`` and ``testbed run`` both call it).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from estimators.augmented_momentum import AugmentedMomentumRLS
from estimators.bias_compensated import BiasCompensatedLeastSquares
from estimators.gradient_law import GradientAdaptation
from estimators.measurement import measurement_covariance
from estimators.protocol import Estimator
from estimators.rls import RecursiveLeastSquares
from testbed.config import Scenario
from testbed.config.validation import file_key
from testbed.geometry import axes_from_rows, theta_from_axes, unit_axes
from testbed.physics.analytic_plant import AnalyticPlant
from testbed.physics.mujoco_plant import MujocoPlant
from testbed.physics.plant import Plant, steps_in
from testbed.physics.sensors import Sensors
from testbed.planning import LocalGradient, NoExcitation, Planner, RecedingHorizon, RhoSchedule

PLANTS = {"mujoco": MujocoPlant, "analytic": AnalyticPlant}


def make_plant(scn: Scenario) -> Plant:
    """The truth engine ``scn.plant`` for ``scn.spacecraft``."""
    return PLANTS[scn.plant](scn.spacecraft)


def make_sensors(scn: Scenario) -> Sensors:
    """The sensors with one generator seeded by ``scn.seed``."""
    return Sensors(scn.sensors, np.random.default_rng(scn.seed))


def noise_covariance(scn: Scenario) -> np.ndarray:
    """R of eq. (8) from the noise levels and J (see estimators.measurement)."""
    sc, se = scn.spacecraft, scn.sensors
    G = None if scn.estimator.R_wheel_model == "paper" else unit_axes(axes_from_rows(scn.estimator.theta0))
    return measurement_covariance(sc.J_B_array, se.sigma_gyro, se.sigma_wheel, sc.I_w, G_B=G)


def make_estimator(scn: Scenario, R: np.ndarray) -> Estimator:
    e, I_w = scn.estimator, scn.spacecraft.I_w
    theta0 = theta_from_axes(axes_from_rows(e.theta0))
    if e.kind == "rls":
        return RecursiveLeastSquares(theta0, e.p0 * np.eye(theta0.size), R, I_w)
    if e.kind == "rls-bc":
        # The true rates carry no noise to compensate.
        sigma = scn.sensors.sigma_wheel if e.regressor_rates == "measured" else 0.0
        return BiasCompensatedLeastSquares(theta0, e.p0, R, I_w, sigma)
    if e.kind == "rls-unknown-H":
        return AugmentedMomentumRLS(theta0, e.p0 * np.eye(theta0.size), R, I_w, pH0=e.pH0)
    return GradientAdaptation(theta0, I_w, gamma=e.gamma)


def make_planner(scn: Scenario, R: np.ndarray) -> Planner:
    p, I_w = scn.planner, scn.spacecraft.I_w
    if p.kind == "none":
        return NoExcitation()
    if p.kind == "local-gradient":
        return LocalGradient(I_w, gain=p.gain, window=p.window)
    return RecedingHorizon(I_w, R, horizon=p.horizon, dT=scn.control_dt,
                           rho=RhoSchedule(p.rho_start, p.rho_floor, p.rho_t_floor), criterion=p.criterion)


@dataclass(frozen=True)
class Parts:
    """What :func:`testbed.run.loop.run` takes as injectable parts, built from one scenario."""

    plant: Plant
    sensors: Sensors
    estimator: Estimator
    planner: Planner


def build_parts(scn: Scenario) -> Parts:
    """Build every part of ``scn``'s run: the start-of-run checks.

    Beyond what the configuration validates on its own, a run needs a positive-definite
    measurement covariance R (every run reports its information eigenvalues through R) and a
    control interval that is a whole number of the truth plant's physics steps.

    Raises
    ------
    ValueError
        Naming the scenario-file keys to change.
    """
    R = noise_covariance(scn)
    try:
        np.linalg.cholesky(R)
    except np.linalg.LinAlgError:
        raise ValueError(f"{file_key('sensors.sigma_gyro')} = {scn.sensors.sigma_gyro:g} and "
                         f"{file_key('sensors.sigma_wheel')} = {scn.sensors.sigma_wheel:g} give a measurement covariance "
                         f"R (eq. 8) that is not positive definite (smallest eigenvalue "
                         f"{np.linalg.eigvalsh(R)[0]:.3g} (N m s)^2); raise either") from None
    plant = make_plant(scn)
    dt = getattr(plant, "dt", None)  # a fixed-step engine; the analytic twin integrates adaptively
    if dt is not None:
        try:
            steps_in(scn.control_dt, dt)
        except ValueError:
            raise ValueError(f"control_dt = {scn.control_dt:g} s must be a whole number of the {plant.engine} "
                             f"plant's {dt:g} s physics step") from None
        sc = scn.spacecraft
        # Viscous friction decays a wheel's rate with time constant I_w / b; an explicit step
        # longer than that is unstable.
        if sc.wheel_viscous_friction * dt > sc.I_w:
            raise ValueError(f"{file_key('spacecraft.wheel_viscous_friction')} = {sc.wheel_viscous_friction:g} N m s/rad "
                             f"gives the wheels a time constant {file_key('spacecraft.I_w')} / viscous_friction = "
                             f"{sc.I_w / sc.wheel_viscous_friction:.3g} s, shorter than the {plant.engine} plant's "
                             f"{dt:g} s physics step: at most I_w / {dt:g} s = {sc.I_w / dt:.3g} N m s/rad")
    return Parts(plant=plant, sensors=make_sensors(scn), estimator=make_estimator(scn, R),
                 planner=make_planner(scn, R))
