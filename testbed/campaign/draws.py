"""The dispersions and seeds of each run (common random numbers across scenarios)."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from testbed.campaign.spec import Campaign
from testbed.config import Scenario
from testbed.geometry import axes_from_rows, unit_axes

# Children of each run's SeedSequence, by purpose (the order is part of the results).
NOISE, TRUE_AXES, ESTIMATE, SCALES = range(4)


@dataclass(frozen=True)
class Draws:
    """One run's dispersed values.

    true_axes, theta0 : (n, 3) unit spin axes of the truth and of theta_hat(0)
    misalignment_deg, estimate_error_deg : (n,) their tilt angles [deg]
    noise_scale : (gyro, wheel) factors [-]
    inertia_scale : (x, y, z) factors on the principal moments of J [-]
    """

    true_axes: tuple
    misalignment_deg: tuple
    theta0: tuple
    estimate_error_deg: tuple
    noise_scale: tuple
    inertia_scale: tuple

    def columns(self) -> dict:
        """Summary-table columns of the draws (the axes themselves are in the series' t = 0)."""
        cols = {f"misalignment_deg_{i + 1}": a for i, a in enumerate(self.misalignment_deg)}
        cols |= {f"estimate_error_deg_{i + 1}": a for i, a in enumerate(self.estimate_error_deg)}
        cols |= {"noise_scale_gyro": self.noise_scale[0], "noise_scale_wheel": self.noise_scale[1]}
        return cols | {f"inertia_scale_{c}": f for c, f in zip("xyz", self.inertia_scale)}


def _stream(campaign_seed: int, index: int, purpose: int) -> np.random.SeedSequence:
    """``SeedSequence(campaign_seed).spawn(...)[index].spawn(...)[purpose]``, without the spawn state."""
    return np.random.SeedSequence(campaign_seed, spawn_key=(index, purpose))


def tilt_axes(axes: np.ndarray, sigma_deg: float, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """Tilt each unit axis (rows of ``axes``, (n, 3)) by a Gaussian normal vector of 1-sigma ``sigma_deg``.

    Returns the tilted unit axes (n, 3) and the tilt angles (n,) [deg]. The normal draws are
    taken whatever ``sigma_deg`` is, so later draws do not depend on it.
    """
    axes = unit_axes(axes_from_rows(axes)).T
    z = rng.standard_normal((len(axes), 2))
    # Transverse basis (u, v) of each axis, from the coordinate axis least aligned with it.
    ref = np.eye(3)[np.argmin(np.abs(axes), axis=1)]
    u = np.cross(axes, ref)
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    v = np.cross(axes, u)
    phi = np.radians(sigma_deg) * (z[:, :1] * u + z[:, 1:] * v)
    angle = np.linalg.norm(phi, axis=1)
    tilted = np.cos(angle)[:, None] * axes + np.sinc(angle / np.pi)[:, None] * phi  # sin|phi| phi/|phi|
    return tilted, np.degrees(angle)


def draw(campaign: Campaign, scn: Scenario, index: int) -> tuple[int, Draws]:
    """The sensor noise seed and the dispersions of run ``index`` of ``scn``."""
    d = campaign.dispersions
    noise_seed = int(_stream(campaign.seed, index, NOISE).generate_state(1, np.uint64)[0]) >> 1  # fits int64
    true_axes, misalignment = tilt_axes(scn.spacecraft.spin_axes_B, d.axis_misalignment_deg,
                                        np.random.default_rng(_stream(campaign.seed, index, TRUE_AXES)))
    reference = scn.estimator.theta0 if d.initial_estimate == "base" else true_axes
    theta0, estimate_error = tilt_axes(reference, d.estimate_error_deg,
                                       np.random.default_rng(_stream(campaign.seed, index, ESTIMATE)))
    rng = np.random.default_rng(_stream(campaign.seed, index, SCALES))
    noise_scale = np.exp(d.noise_scale_sigma * rng.standard_normal(2))
    inertia_scale = np.exp(d.inertia_scale_sigma * rng.standard_normal(3))
    return noise_seed, Draws(_tuples(true_axes), tuple(misalignment.tolist()), _tuples(theta0),
                             tuple(estimate_error.tolist()), tuple(noise_scale.tolist()),
                             tuple(inertia_scale.tolist()))


def _tuples(a: np.ndarray) -> tuple:
    return tuple(tuple(row) for row in a.tolist())




def dispersed_scenario(spec: RunSpec) -> Scenario:
    """The scenario of ``spec`` with its draws applied (validated by the config dataclasses)."""
    scn, d = spec.scenario, spec.draws
    S = np.diag(np.sqrt(d.inertia_scale))
    spacecraft = dataclasses.replace(scn.spacecraft, spin_axes_B=d.true_axes,
                                     J_B=_tuples(S @ scn.spacecraft.J_B_array @ S))
    gyro, wheel = d.noise_scale
    sensors = dataclasses.replace(scn.sensors, sigma_gyro=scn.sensors.sigma_gyro * gyro,
                                  sigma_wheel=scn.sensors.sigma_wheel * wheel)
    estimator = dataclasses.replace(scn.estimator, theta0=d.theta0)
    return scn.replace(spacecraft=spacecraft, sensors=sensors, estimator=estimator, seed=spec.seed)
