"""What every estimator of the spin axes answers, so a run or a log drives any of them the same way.

:class:`Estimator` is the protocol (its docstring says what each member means);
:class:`UpdateContext` is what one sample carries beyond ``nu``, ``y`` and ``dt``. A planner
plans from an estimator's ``nu_hat_`` where it has one instead of the tachometers.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np


@dataclass(frozen=True)
class UpdateContext:
    """What one sample carries beyond ``nu``, ``y`` and ``dt``.

    Attributes
    ----------
    C_BN : (3, 3) attitude matrix ``C(q_BN)`` at the sample (``v_N = C_BN v_B``), for estimators
        of the total momentum.
    R : (3, 3) measurement covariance of this sample [(N m s)^2], replacing the constructor's
        ``R`` (for example with the remaining wheel-rate uncertainty of a rate filter).
    nu_cmd_change : (n,) integral of the commanded relative wheel accelerations since the
        previous absorbed sample [rad/s], for estimators that estimate the wheel rates.
    elapsed_s : time since the previous absorbed sample [s].
    """

    C_BN: np.ndarray | None = None
    R: np.ndarray | None = None
    nu_cmd_change: np.ndarray | None = None
    elapsed_s: float | None = None


class Estimator(Protocol):
    """An estimator of the spin axes ``theta = [a_1; ...; a_n]`` (eq. 4), as a run or a log drives it.

    Attributes
    ----------
    theta_ : (3n,) array
        The estimate (bus frame), a copy.
    P_ : (3n, 3n) array or None
        Its error covariance (eq. 9), a copy; None for an estimator without one.
    estimates_momentum : bool
        True for an estimator of the total momentum: it is told nothing of it, its ``y`` is
        ``-J omega`` and it estimates ``H_N_`` (3,) [N m s] itself from ``context.C_BN``.
    nu_hat_ : (n,) array or None
        Its own estimate of the wheel rates [rad/s] where it has one (then also ``P_nu_``);
        None otherwise, and before the first sample.

    Methods
    -------
    update(nu, y, dt=None, context=None)
        Absorb one sample: ``nu`` (n,) the wheel rates for the regressor [rad/s], ``y`` (3,)
        the measurement of eq. (8) [N m s], ``dt`` the time since the last sample [s],
        ``context`` what only some estimators use (:class:`UpdateContext`).
    repair_covariance()
        Restore a symmetric positive-definite ``P_`` after round-off; returns whether it had to.
    """

    estimates_momentum: bool
    nu_hat_: np.ndarray | None

    @property
    def theta_(self) -> np.ndarray: ...

    @property
    def P_(self) -> np.ndarray | None: ...

    def update(self, nu: np.ndarray, y: np.ndarray, dt: float | None = None,
               context: UpdateContext | None = None) -> None:
        """Absorb one sample (see the class docstring)."""

    def repair_covariance(self) -> bool:
        """Restore a symmetric positive-definite ``P_``; returns whether it had to."""
