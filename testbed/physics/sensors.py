"""Gyro, wheel-rate and attitude measurements with seeded Gaussian noise."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from testbed.geometry import quat_mul
from testbed.physics.plant import PlantState


def _nonnegative(value, name: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not np.isfinite(value) or value < 0:
        raise ValueError(f"{name} must be a finite number >= 0, got {value!r}")
    return float(value)


@dataclass(frozen=True)
class SensorConfig:
    """1-sigma noise levels (the paper's Section 4 values by default).

    sigma_gyro [rad/s] per axis, sigma_wheel [rad/s] per wheel, sigma_attitude [rad] per
    axis of a small rotation. The paper assumes the attitude is measured but gives no
    noise level; with H = 0 it does not enter the measurement (8), so it defaults to 0.
    dropout_probability is the chance that a sample is lost (beyond the paper: 0).
    """

    sigma_gyro: float = 5e-4
    sigma_wheel: float = 2.0
    sigma_attitude: float = 0.0
    dropout_probability: float = 0.0

    def __post_init__(self) -> None:
        for name in ("sigma_gyro", "sigma_wheel", "sigma_attitude", "dropout_probability"):
            _nonnegative(getattr(self, name), f"sensors.{name}")
        if self.dropout_probability >= 1:
            raise ValueError(f"sensors.dropout_probability must be in [0, 1), got {self.dropout_probability!r}")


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
