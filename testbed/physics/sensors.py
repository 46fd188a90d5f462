"""Gyro, wheel-rate and attitude measurements with seeded Gaussian noise."""

from __future__ import annotations

import math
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
        n = s.nu.shape[0]
        # One draw for gyro, wheels and attitude: the same stream as three draws in that order.
        z = rng.standard_normal(6 + n)
        omega = s.omega_BN_B + c.sigma_gyro * z[:3]
        nu = s.nu + c.sigma_wheel * z[3:3 + n]
        # Always draw the dropout so the noise history does not depend on the probability.
        valid = bool(rng.random() >= c.dropout_probability)
        if c.sigma_attitude == 0.0:  # a rotation by zero: the true attitude
            return Measurement(s.t, omega, nu, s.q_BN.copy(), valid)
        dphi = c.sigma_attitude * z[3 + n:]
        angle = math.sqrt(float(dphi @ dphi))  # numpy.linalg.norm's arithmetic for a vector
        # sin(angle / 2) / (angle / 2) as numpy.sinc(angle / 2 / pi) computes it, at a fifth of its cost
        y = np.pi * (angle / 2 / np.pi or 1e-20)
        dq = np.concatenate([[np.cos(angle / 2)], np.sin(y) / y * dphi / 2])
        return Measurement(s.t, omega, nu, quat_mul(s.q_BN, dq), valid)
