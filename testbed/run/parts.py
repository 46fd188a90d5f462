"""The parts of a run built from its scenario: truth, sensors, estimator and planner.

:func:`testbed.run.loop.run` builds whatever it is not given from these, so a test or a
benchmark injects its own part and lets the scenario build the rest. The truth and the
sensors come from ``scn.spacecraft`` and ``scn.sensors``; the estimator, its R and the
planner from the filter's model of them (``scn.model_J_B``, ``scn.model_I_w``,
``scn.model_sensors``: the truth's values unless ``[model]`` says otherwise).
"""

from __future__ import annotations

import numpy as np

from estimators.augmented_momentum import AugmentedMomentumRLS
from estimators.bias_compensated import BiasCompensatedLeastSquares
from estimators.gradient_law import GradientAdaptation
from estimators.measurement import measurement_covariance
from estimators.protocol import Estimator
from estimators.rate_filtered_rls import RateFilteredRLS
from estimators.rls import RecursiveLeastSquares
from testbed.config import Scenario
from testbed.config.scenario import PLANTS
from testbed.config.spacecraft import SpacecraftConfig
from testbed.geometry import axes_from_rows, theta_from_axes, unit_axes
from testbed.physics.analytic_plant import AnalyticPlant
from testbed.physics.mujoco_plant import MujocoPlant
from testbed.physics.plant import EngineUnavailable, Plant
from testbed.physics.sensors import Sensors
from testbed.planning import ComplementDither, LocalGradient, NoExcitation, Planner, RecedingHorizon, RhoSchedule


def build_plant(kind: str, cfg: SpacecraftConfig, dt: float | None = None) -> Plant:
    """The engine ``kind`` ("mujoco", "basilisk" or "analytic") for ``cfg`` at the physics step
    ``dt`` [s] (None: the engine's default, 0.01 s, or an MJCF spacecraft's own time step in
    MuJoCo; the analytic twin chooses its own steps).

    Basilisk is an optional dependency, imported only here: without it this raises
    :class:`testbed.physics.plant.EngineUnavailable`; for a spacecraft it cannot simulate,
    ValueError saying why.
    """
    if kind == "mujoco":
        return MujocoPlant(cfg, dt)
    if kind == "analytic":
        return AnalyticPlant(cfg)
    if kind == "basilisk":
        try:
            from testbed.physics.basilisk_plant import BasiliskPlant
        except ImportError as e:
            raise EngineUnavailable(str(e)) from None
        return BasiliskPlant(cfg) if dt is None else BasiliskPlant(cfg, dt)
    raise ValueError(f"unknown plant {kind!r}; choose from {', '.join(PLANTS)}")


def make_plant(scn: Scenario) -> Plant:
    """The truth engine ``scn.plant`` for ``scn.spacecraft`` at ``scn.physics_dt`` (None: its own)."""
    return build_plant(scn.plant, scn.spacecraft, scn.physics_dt)


def make_sensors(scn: Scenario) -> Sensors:
    """The sensors with one generator seeded by ``scn.seed``."""
    return Sensors(scn.sensors, np.random.default_rng(scn.seed))


def noise_covariance(scn: Scenario) -> np.ndarray:
    """R of eq. (8) from the model's noise levels, J and I_w (see estimators.measurement)."""
    se = scn.model_sensors
    G = None if scn.estimator.R_wheel_model == "paper" else unit_axes(axes_from_rows(scn.estimator.theta0))
    # Estimated rates: what remains of the tachometer noise falls as 1/k and is left out here
    # (the estimator itself adds it to every sample's R).
    sigma_wheel = 0.0 if scn.estimator.kind == "rls-rate-filter" else se.sigma_wheel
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
    if e.kind == "rls-rate-filter":
        se = scn.model_sensors
        return RateFilteredRLS(theta0, e.p0 * np.eye(theta0.size), scn.model_J_B, se.sigma_gyro, se.sigma_wheel,
                               e.sigma_drive, I_w)
    if e.kind == "rls-unknown-H":
        return AugmentedMomentumRLS(theta0, e.p0 * np.eye(theta0.size), R, I_w, pH0=e.pH0)
    return GradientAdaptation(theta0, I_w, gamma=e.gamma)


def make_planner(scn: Scenario, R: np.ndarray) -> Planner:
    p, I_w = scn.planner, scn.model_I_w
    if p.kind == "none":
        return NoExcitation()
    if p.kind == "local-gradient":
        return LocalGradient(I_w, gain=p.gain, window=p.window)
    planner = RecedingHorizon(I_w, R, horizon=p.horizon, dT=scn.control_dt,
                              rho=RhoSchedule(p.rho_start, p.rho_floor, p.rho_t_floor), criterion=p.criterion,
                              information=p.information)
    if p.dither_bus_rate > 0:
        return ComplementDither(planner, scn.model_J_B, I_w, p.dither_bus_rate, p.dither_period,
                                p.dither_max_accel, p.dither_start)
    return planner
