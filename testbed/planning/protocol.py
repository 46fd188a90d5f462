"""What every null motion excitation planner answers.

A planner's ``plan(t, theta_hat, P, nu, D) -> n`` returns the excitation ``n`` (n,) [rad/s^2]
that the loop applies as ``nu_dot = D - Gamma(theta_hat) n`` (eq. 5), with ``t`` [s],
``theta_hat`` (3n,) the current estimate, ``P`` (3n, 3n) its covariance (None from an
estimator without one), ``nu`` (n,) the measured wheel rates [rad/s] and ``D`` (n,) the nominal
command at ``t`` [rad/s^2]. ``reset()`` forgets what a planner kept between calls, and
``excitation_weight(t)`` is the weight rho(t) of the excitation in its cost (None for a planner
without one), recorded beside ``n``. A planner with ``in_null_space = False`` returns the whole
wheel acceleration to subtract from D instead (``nu_dot = D - n``), for an excitation that is
allowed to move the bus. The planners never see the true axes.
"""

from __future__ import annotations

from typing import Protocol

import numpy as np

from estimators.regressor import all_finite


class Planner(Protocol):
    """What the loop calls: see the module docstring."""

    in_null_space: bool

    def plan(self, t: float, theta_hat: np.ndarray, P: np.ndarray | None, nu: np.ndarray, D: np.ndarray) -> np.ndarray: ...

    def reset(self) -> None: ...

    def excitation_weight(self, t: float) -> float | None: ...


def as_command(D: np.ndarray, n_wheels: int) -> np.ndarray:
    D = np.asarray(D, dtype=float)
    if D.shape != (n_wheels,) or not all_finite(D):
        raise ValueError(f"D must be a finite ({n_wheels},) wheel acceleration command [rad/s^2], got shape {D.shape}")
    return D


class RecordingPlanner:
    """A planner that keeps the arguments of every call to the planner it wraps, then delegates.

    ``states`` holds ``(t, theta_hat, P, nu, D)`` copies in call order: the states of a run,
    for replaying them to another planner (benchmarks, tests).
    """

    def __init__(self, planner: Planner):
        self.planner = planner
        self.in_null_space = planner.in_null_space
        self.states: list[tuple] = []

    def __getattr__(self, name: str):
        return getattr(self.planner, name)  # the rest (a registry's name label included) is the planner's

    def plan(self, t: float, theta_hat: np.ndarray, P: np.ndarray | None, nu: np.ndarray, D: np.ndarray) -> np.ndarray:
        self.states.append((t, np.array(theta_hat, dtype=float), None if P is None else np.array(P, dtype=float),
                            np.array(nu, dtype=float), np.array(D, dtype=float)))
        return self.planner.plan(t, theta_hat, P, nu, D)

    def reset(self) -> None:
        self.planner.reset()

    def excitation_weight(self, t: float) -> float | None:
        return self.planner.excitation_weight(t)
