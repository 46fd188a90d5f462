"""The total momentum H_N the flight software subtracts in the measurement (8), as a part of a run.

``y = C(q)^T H_N - J omega`` needs H_N, which no sensor measures. The paper assumes it known
(:class:`KnownMomentum`): the spacecraft starts from a known state and no external torque
acts, so H_N stays what it was at t = 0. That assumption is the one place where the truth
reaches the flight side, and it is this part's whole job: :meth:`MomentumModel.start` is
told the truth's H_N at t = 0, and the loop asks :meth:`MomentumModel.at` at every sample.
In orbit :class:`PropagatedMomentumModel` replaces it without touching the loop: H_N(t) moved
by the modelled gravity gradient from the measured attitudes (estimators.gravity_gradient). An estimator that estimates H_N itself (``estimates_momentum``) is told nothing
(:class:`UnknownMomentum`: H_N = 0, so ``y = -J omega``).
"""

from __future__ import annotations

from typing import Protocol

import numpy as np

from estimators.gravity_gradient import CircularOrbit, PropagatedMomentum


class MomentumModel(Protocol):
    """What the loop asks of the flight side's total momentum.

    name : the label of the model ("known", "unknown")
    """

    name: str

    def start(self, H_N0: np.ndarray) -> None:
        """Be told the truth's total momentum (3,) [N m s] at t = 0 (the paper's assumption)."""

    def at(self, t: float, C_BN: np.ndarray) -> np.ndarray:
        """H_N (3,) [N m s] at ``t`` [s], with ``C_BN`` (3, 3) the measured attitude at ``t``."""


class KnownMomentum:
    """The paper's assumption: H_N known from t = 0 and constant (no external torque)."""

    name = "known"

    def __init__(self) -> None:
        self._H_N: np.ndarray | None = None

    def start(self, H_N0: np.ndarray) -> None:
        self._H_N = np.array(H_N0, dtype=float)

    def at(self, t: float, C_BN: np.ndarray) -> np.ndarray:
        return self._H_N


class UnknownMomentum:
    """Nothing told: H_N = 0, for an estimator that estimates H_N with the axes."""

    name = "unknown"

    def __init__(self) -> None:
        self._H_N = np.zeros(3)

    def start(self, H_N0: np.ndarray) -> None:
        pass

    def at(self, t: float, C_BN: np.ndarray) -> np.ndarray:
        return self._H_N


class PropagatedMomentumModel:
    """H_N known at t = 0 and moved by the modelled gravity gradient of ``orbit`` (None: none, H_N
    stays H_N(0)) with the flight software's ``J_B``, from the measured attitude of every sample
    (:class:`estimators.gravity_gradient.PropagatedMomentum`, trapezoid rule between samples).

    ``H_N_`` (3,) [N m s] is the model's momentum at the last sample; what the model leaves out (a
    residual torque) is the estimator's (:mod:`estimators.residual_torque_ekf`).
    """

    name = "propagated"

    def __init__(self, orbit: CircularOrbit | None, J_B: np.ndarray) -> None:
        self.orbit, self.J_B = orbit, np.asarray(J_B, dtype=float)
        self._model: PropagatedMomentum | None = None

    def start(self, H_N0: np.ndarray) -> None:
        self._model = PropagatedMomentum(H_N0, self.orbit, self.J_B)

    @property
    def H_N_(self) -> np.ndarray:
        return self._model.H_N_.copy()

    def at(self, t: float, C_BN: np.ndarray) -> np.ndarray:
        """H_N at ``t``; a time already propagated to is answered as it was."""
        if self._model.t_ is not None and t == self._model.t_:
            return self._model.H_N_.copy()
        return self._model.advance(t, C_BN)
