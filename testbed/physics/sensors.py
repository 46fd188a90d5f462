"""Gyro, wheel-rate and attitude measurements with seeded Gaussian noise."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from testbed.config import SensorConfig
from testbed.geometry import quat_mul
from testbed.physics.plant import PlantState


@dataclass(frozen=True)
class Measurement:
    t: float  # [s]
    omega_BN_B: np.ndarray  # (3,) [rad/s]
    nu: np.ndarray  # (n,) [rad/s]
    q_BN: np.ndarray  # (4,) wxyz
    valid: bool = True  # False: the sample was lost (dropout) and must not be used


class Sensors:
    """Noisy measurements of a plant state; one generator, so one seed gives one noise history."""

    def __init__(self, cfg: SensorConfig, rng: np.random.Generator):
        self.cfg = cfg
        self.rng = rng

    def measure(self, s: PlantState) -> Measurement:
        c, rng = self.cfg, self.rng
        omega = s.omega_BN_B + c.sigma_gyro * rng.standard_normal(3)
        nu = s.nu + c.sigma_wheel * rng.standard_normal(s.nu.shape)
        dphi = c.sigma_attitude * rng.standard_normal(3)
        angle = np.linalg.norm(dphi)
        dq = np.concatenate([[np.cos(angle / 2)], np.sinc(angle / 2 / np.pi) * dphi / 2])
        # Always draw the dropout so the noise history does not depend on the probability.
        valid = bool(rng.random() >= c.dropout_probability)
        return Measurement(s.t, omega, nu, quat_mul(s.q_BN, dq), valid)
