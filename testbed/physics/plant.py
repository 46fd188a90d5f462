"""The plant interface shared by the MuJoCo truth and the analytic twin."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np

from testbed.config.spacecraft import SpacecraftConfig


@dataclass(frozen=True)
class PlantState:
    """True state at time ``t``.

    Attributes
    ----------
    t : float [s]
    omega_BN_B : (3,) [rad/s] bus angular velocity relative to N, in B
    nu : (n,) [rad/s] wheel rates relative to the bus
    q_BN : (4,) wxyz, bus attitude (``v_N = C(q_BN) v_B``)
    H_N : (3,) [N m s] total angular momentum about the centre of mass, in N
    """

    t: float
    omega_BN_B: np.ndarray
    nu: np.ndarray
    q_BN: np.ndarray
    H_N: np.ndarray


class PlantInstability(RuntimeError):
    """The engine reported a numerical failure; the run stops and keeps what it completed."""


class EngineUnavailable(ValueError):
    """The engine asked for needs an optional dependency this installation lacks."""


class Plant(Protocol):
    """A spacecraft driven by commanded wheel accelerations (eq. 5).

    Attributes
    ----------
    cfg : SpacecraftConfig
    engine : str
        Which truth this is ("mujoco", "basilisk", "analytic"), as the summary reports it.
    G_B : (3, n) array
        The true unit spin axes as the engine has them (MuJoCo: as compiled).
    dt : float or None
        The physics step [s] of a fixed-step engine (a command's duration must be a whole
        number of it); None for an engine that chooses its own steps (the analytic twin).
    last_drive_error_ : float
        |achieved - commanded| mean wheel acceleration over the last command [rad/s^2].
    clipped_commands_ : int
        Commands the drive had to clip (torque or speed limit) since the last reset.
    """

    cfg: SpacecraftConfig
    engine: str
    G_B: np.ndarray
    dt: float | None
    last_drive_error_: float
    clipped_commands_: int

    def reset(self, omega_BN_B: np.ndarray | None = None, nu: np.ndarray | None = None,
              q_BN: np.ndarray | None = None) -> PlantState:
        """Start from the given state (zeros and identity attitude by default)."""

    def step(self, nu_dot_cmd: np.ndarray, duration: float) -> PlantState:
        """Hold the relative wheel acceleration ``nu_dot_cmd`` (n,) [rad/s^2] for ``duration`` [s]."""

    @property
    def state(self) -> PlantState:
        """The current true state."""


def initial_state(cfg: SpacecraftConfig, omega_BN_B, nu, q_BN):
    """Validated initial state arrays with defaults (rest, identity attitude)."""
    omega = np.zeros(3) if omega_BN_B is None else np.asarray(omega_BN_B, dtype=float)
    nu = np.zeros(cfg.n_wheels) if nu is None else np.asarray(nu, dtype=float)
    q = np.array([1.0, 0, 0, 0]) if q_BN is None else np.asarray(q_BN, dtype=float)
    if omega.shape != (3,) or nu.shape != (cfg.n_wheels,) or q.shape != (4,):
        raise ValueError(f"initial state shapes must be omega (3,), nu ({cfg.n_wheels},), q (4,); "
                         f"got {omega.shape}, {nu.shape}, {q.shape}")
    if not (np.all(np.isfinite(omega)) and np.all(np.isfinite(nu)) and np.all(np.isfinite(q))):
        raise ValueError("initial state contains NaN or inf")
    if np.linalg.norm(q) < 1e-9:
        raise ValueError("initial attitude quaternion has zero length")
    return omega, nu, q / np.linalg.norm(q)


def steps_in(duration: float, dt: float) -> int:
    """Number of steps of ``dt`` in ``duration``; refuse a duration that is not a multiple."""
    if not np.isfinite(duration) or duration <= 0:
        raise ValueError(f"duration must be positive and finite, got {duration}")
    n = int(round(duration / dt))
    if n < 1 or abs(n * dt - duration) > 1e-9 * max(1.0, duration):
        raise ValueError(f"duration {duration} s is not a whole number of {dt} s physics steps")
    return n
