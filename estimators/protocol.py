"""What every estimator of the spin axes answers, so a loop can drive any of them the same way.

``update(nu, y, dt, context)`` absorbs one sample: ``nu`` (n,) the wheel rates for the regressor
[rad/s], ``y`` (3,) the measurement of eq. (8) [N m s], ``dt`` the time since the last sample
[s], and ``context`` what only some estimators use (:class:`UpdateContext`). ``theta_`` (3n,) is
the estimate, ``P_`` (3n, 3n) its covariance or None, ``repair_covariance()`` restores a
symmetric positive-definite ``P_`` after round-off and says whether it had to. An estimator
with ``estimates_momentum = True`` is told nothing of the total momentum: its ``y`` is
``-J omega`` and it estimates ``H_N_`` (3,) [N m s] itself. ``nu_hat_`` (n,) is the estimator's
own estimate of the wheel rates [rad/s] where it has one (None otherwise, and before the first
sample): a planner then plans from it instead of the tachometers.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np


@dataclass(frozen=True)
class UpdateContext:
    """What one sample carries beyond ``nu``, ``y`` and ``dt``.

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
    estimates_momentum: bool
    nu_hat_: np.ndarray | None

    @property
    def theta_(self) -> np.ndarray: ...

    @property
    def P_(self) -> np.ndarray | None: ...

    def update(self, nu: np.ndarray, y: np.ndarray, dt: float | None = None,
               context: UpdateContext | None = None) -> None: ...

    def repair_covariance(self) -> bool: ...
